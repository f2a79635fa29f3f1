"""
Plain CDR of the two message types on the 1 kHz loop, written and read in place (no rclpy).

A node that publishes ``bytes`` skips rclpy's conversion of a Python message to its C form,
and one that subscribes ``raw=True`` skips the conversion back: on the project's two-vCPU
host these cost 20-70 us a message each (measured 2026-12-24: rclpy's serialize_message of
the contract's JointState 24 us in a tight loop, a typed publish 70 us above a raw one at
1 kHz). The layouts are those of OMG DDS-XTypes 1.3, 7.4.1 (XCDR version 1, the form
rmw_fastrtps gives ROS 2 messages): primitives aligned to their size, relative to the end of
the 4-byte encapsulation header; a string as its uint32 length (with the NUL), its bytes and
a NUL; a sequence as its uint32 count and then its elements. test_cdr.py holds every writer
to rclpy's own serialize_message and the reader to its output.

sensor_msgs/JointState: header (stamp: int32 sec, uint32 nanosec; string frame_id),
string[] name, float64[] position, velocity, effort. std_msgs/Float64MultiArray: layout
(MultiArrayDimension[] dim, uint32 data_offset), float64[] data. rosgraph_msgs/Clock (the
lockstep plant's, once a period): builtin_interfaces/Time clock (int32 sec, uint32 nanosec).
"""

import struct
from typing import NamedTuple

from .contract import InvalidMessage, JOINT_NAMES, ns_of, sec_nanosec, torque_from_command

# Encapsulation identifiers (XTypes 1.3, 7.6.3.1.2): plain CDR big- and little-endian, the
# form the ROS 2 middlewares give a raw reader. Any other (XCDR2, say) is left to rclpy.
LITTLE_ENDIAN_HEADER = b'\x00\x01\x00\x00'
_BYTE_ORDERS = {b'\x00\x00': '>', b'\x00\x01': '<'}
_UINT32 = {order: struct.Struct(order + 'I') for order in _BYTE_ORDERS.values()}
_DOUBLE = {order: struct.Struct(order + 'd') for order in _BYTE_ORDERS.values()}
_HEADER_SIZE = 4


def _padding(offset, size):
    """Return how many pad bytes align ``offset`` (from the buffer's start) to ``size``."""
    return -(offset - _HEADER_SIZE) % size


def _byte_order(buffer, what, type_name):
    """Return the struct byte order of a plain CDR buffer, None for another encapsulation."""
    order = _BYTE_ORDERS.get(bytes(buffer[:2]))
    if order is None and len(buffer) < _HEADER_SIZE:
        raise InvalidMessage(f'{what} of {len(buffer)} bytes is not a {type_name}')
    return order


def _string(text):
    data = text.encode('utf-8') + b'\x00'
    return struct.pack('<I', len(data)) + data


_CLOCK = struct.Struct('<iI')


def clock_message(stamp_ns: int) -> bytes:
    """Return the CDR bytes of rosgraph_msgs/Clock at ``stamp_ns`` (15 us less than rclpy's)."""
    return LITTLE_ENDIAN_HEADER + _CLOCK.pack(*sec_nanosec(stamp_ns))


class JointStateLayout:
    """
    JointStates of fixed joint names and frame as one struct: ``write`` and ``read``.

    A message of this layout is one struct.pack or unpack (measured 2026-12-24: 3 us to write,
    9 us to read, against 24 us for rclpy to serialise and 61 us to deserialise one). Reading
    ignores the pad bytes, which rclpy leaves unset, and falls back to a walk of the buffer
    (read_joint_state) for a message of any other layout.
    """

    def __init__(self, names=JOINT_NAMES, frame_id=''):
        self.names = tuple(names)
        count = len(self.names)
        layout, offset = '<iI', _HEADER_SIZE + 8  # stamp.sec, stamp.nanosec
        constants = []

        def put(code, size, align=4):
            nonlocal layout, offset
            gap = _padding(offset, align)
            layout += 'x' * gap + code
            offset += gap + size

        for text in (frame_id,) + self.names:
            data = _string(text)
            put(f'{len(data)}s', len(data))
            constants.append(data)
            if text == frame_id and len(constants) == 1:
                put('I', 4)  # the count of names
                constants.append(count)
        for _ in range(3):  # position, velocity, effort: a uint32 count, then the doubles
            put('I', 4)
            if count:
                put(f'{count}d', 8 * count, align=8)
        self._struct = struct.Struct(layout)
        self._constants = tuple(constants)
        self._count = count
        fields = 2 + len(constants)
        self._slices = tuple(slice(fields + k * (count + 1) + 1, fields + (k + 1) * (count + 1))
                             for k in range(3))
        self._counts = tuple(fields + k * (count + 1) for k in range(3))

    def write(self, stamp_ns: int, position, velocity, effort) -> bytes:
        """Return the CDR bytes of a JointState stamped ``stamp_ns`` (ns since the epoch)."""
        count = self._count
        if not len(position) == len(velocity) == len(effort) == count:
            raise ValueError(f'JointStates of this layout have {count} values per field')
        sec, nanosec = sec_nanosec(stamp_ns)
        return LITTLE_ENDIAN_HEADER + self._struct.pack(
            sec, nanosec, *self._constants, count, *position, count, *velocity, count, *effort)

    def read(self, buffer: bytes):
        """Return the JointStateFields of ``buffer`` (None: another encapsulation)."""
        if (bytes(buffer[:2]) == LITTLE_ENDIAN_HEADER[:2]
                and len(buffer) >= _HEADER_SIZE + self._struct.size):
            values = self._struct.unpack_from(buffer, _HEADER_SIZE)
            if (values[2:2 + len(self._constants)] == self._constants
                    and all(values[index] == self._count for index in self._counts)):
                position, velocity, effort = (values[part] for part in self._slices)
                return JointStateFields(ns_of(values[0], values[1]), self.names,
                                        position, velocity, effort)
        return read_joint_state(buffer)


class Float64ArrayWriter:
    """
    Serialise std_msgs/Float64MultiArray of a fixed layout: ``writer(values)``.

    :param dimensions: the layout's (label, size, stride) triples; none by default.
    """

    def __init__(self, dimensions=()):
        fixed = bytearray(struct.pack('<I', len(dimensions)))
        for label, size, stride in dimensions:
            data = _string(label)
            fixed += data + b'\x00' * _padding(_HEADER_SIZE + len(fixed) + len(data), 4)
            fixed += struct.pack('<II', size, stride)
        fixed += struct.pack('<I', 0)  # data_offset
        self._fixed = LITTLE_ENDIAN_HEADER + bytes(fixed)
        self._data_at = _HEADER_SIZE + len(fixed) + 4  # past the count of data
        self._structs = {}

    def __call__(self, values) -> bytes:
        """Return the CDR bytes of the message with ``data = values``."""
        count = len(values)
        packer = self._structs.get(count)
        if packer is None:
            gap = _padding(self._data_at, 8) if count else 0
            packer = struct.Struct(f'<I{gap}x{count}d')
            self._structs[count] = packer
        return self._fixed + packer.pack(count, *values)


class JointStateFields(NamedTuple):
    """The fields of a JointState that the contract reads."""

    stamp_ns: int
    names: tuple
    position: tuple
    velocity: tuple
    effort: tuple


def joint_state_fields(msg) -> JointStateFields:
    """Return the JointStateFields of a sensor_msgs/JointState message object."""
    stamp = msg.header.stamp
    return JointStateFields(ns_of(stamp.sec, stamp.nanosec), tuple(msg.name),
                            tuple(msg.position), tuple(msg.velocity), tuple(msg.effort))


def read_joint_state(buffer: bytes):
    """
    Return the JointStateFields of a serialized JointState, or None for another encapsulation.

    None leaves the message to the middleware's own type support (XCDR2, say), as
    torque_from_serialized_command does for commands.

    :raises InvalidMessage: a truncated buffer or one that is not a JointState.
    """
    order = _byte_order(buffer, 'joint_states', 'JointState')
    if order is None:
        return None
    try:
        return _Reader(buffer, order).joint_state()
    except (struct.error, UnicodeDecodeError, ValueError) as error:
        raise InvalidMessage(f'joint_states of {len(buffer)} bytes is truncated or not a '
                             f'JointState ({error})') from None


class _Reader:
    """Walk a plain CDR buffer from just past its encapsulation header."""

    def __init__(self, buffer, order):
        self.buffer = buffer
        self.order = order
        self.offset = _HEADER_SIZE
        self._u32 = _UINT32[order]

    def joint_state(self):
        sec, nanosec = struct.unpack_from(self.order + 'iI', self.buffer, self.offset)
        self.offset += 8
        self.string()  # frame_id
        names = tuple(self.string() for _ in range(self.count(4)))
        position, velocity, effort = (self.doubles() for _ in range(3))
        return JointStateFields(ns_of(sec, nanosec), names, position, velocity, effort)

    def count(self, element_size):
        """Read a sequence's length; refuse one longer than the bytes left could hold."""
        self.offset += _padding(self.offset, 4)
        (count,) = self._u32.unpack_from(self.buffer, self.offset)
        self.offset += 4
        if count * element_size > len(self.buffer) - self.offset:
            raise ValueError(f'a sequence of {count} does not fit')
        return count

    def string(self):
        size = self.count(1)
        end = self.offset + size
        data = bytes(self.buffer[self.offset:end])
        if size == 0 or data[-1:] != b'\x00':
            raise ValueError('a string without its NUL')
        self.offset = end
        return data[:-1].decode('utf-8')

    def doubles(self):
        count = self.count(8)
        if not count:
            return ()
        self.offset += _padding(self.offset, 8)
        values = struct.unpack_from(f'{self.order}{count}d', self.buffer, self.offset)
        self.offset += 8 * count
        return values


def torque_from_serialized_command(buffer: bytes):
    """
    Return the torque of a serialized std_msgs/Float64MultiArray command, or None.

    Parsed in place, without building a message: a flood of bad commands then costs the reader
    a fraction of a microsecond each instead of a full deserialisation. None means an
    encapsulation other than plain CDR, which the caller deserialises with the middleware's
    own type support.

    :raises InvalidMessage: a truncated buffer, a length other than 1, a non-finite value.
    """
    order = _byte_order(buffer, 'command', 'Float64MultiArray')
    if order is None:
        return None
    try:
        count, end = _data_count(buffer, _UINT32[order])
    except struct.error:
        raise InvalidMessage(f'command of {len(buffer)} bytes is truncated or not a '
                             'Float64MultiArray') from None
    if count != 1:
        raise InvalidMessage(f'command must be data = [u] (one torque), got {count} values')
    if len(buffer) < end:
        raise InvalidMessage(f'command of {len(buffer)} bytes is truncated')
    return torque_from_command(_DOUBLE[order].unpack_from(buffer, end - 8))


def _data_count(buffer, u32):
    """Walk a Float64MultiArray's layout; return (len(data), the end offset of data[0])."""
    (dimensions,) = u32.unpack_from(buffer, _HEADER_SIZE)
    offset = _HEADER_SIZE + 4
    if dimensions > len(buffer):
        raise struct.error('more dimensions than bytes')
    for _ in range(dimensions):
        (label_size,) = u32.unpack_from(buffer, offset)
        offset += 4 + label_size
        offset += _padding(offset, 4) + 8  # the label, then size and stride
    offset += 4  # data_offset
    (count,) = u32.unpack_from(buffer, offset)
    offset += 4
    return count, offset + _padding(offset, 8) + 8
