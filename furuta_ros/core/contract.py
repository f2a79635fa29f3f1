"""
The topic contract's content rules, as pure functions (no rclpy): what a message must hold.

docs/architecture.md, "Topic contract": ``/joint_states`` names ``[arm_joint,
pendulum_joint]`` (any order, others ignored), with position and velocity for every name, all
finite; the command is ``data = [u]``, one finite torque in N*m. Violations raise
InvalidMessage with a reason a person can act on; the nodes log it (throttled) and drop the
message, so it never reaches a controller.
"""

import math
import struct

ARM_JOINT = 'arm_joint'
PENDULUM_JOINT = 'pendulum_joint'
JOINT_NAMES = (ARM_JOINT, PENDULUM_JOINT)


class InvalidMessage(ValueError):
    """A message breaks the topic contract."""


def _finite(values, what):
    for value in values:
        if not math.isfinite(value):
            raise InvalidMessage(f'{what} holds a non-finite value ({value})')


def state_from_joint_state(names, position, velocity):
    """
    Return (q0, q1, dq0, dq1) from the fields of a sensor_msgs/JointState.

    :raises InvalidMessage: missing joint names, lengths that do not match the names,
        non-finite values.
    """
    names = list(names)
    if not names:
        raise InvalidMessage('joint_states has no joint names')
    if len(position) != len(names) or len(velocity) != len(names):
        raise InvalidMessage(f'joint_states has {len(names)} names but {len(position)} '
                             f'positions and {len(velocity)} velocities')
    try:
        arm, pendulum = names.index(ARM_JOINT), names.index(PENDULUM_JOINT)
    except ValueError:
        raise InvalidMessage(f'joint_states must name {ARM_JOINT} and {PENDULUM_JOINT}, '
                             f'got {names}') from None
    state = (float(position[arm]), float(position[pendulum]), float(velocity[arm]),
             float(velocity[pendulum]))
    _finite(state, 'joint_states')
    return state


def torque_from_command(data):
    """
    Return the arm torque of a std_msgs/Float64MultiArray command ``data``.

    :raises InvalidMessage: a length other than 1, or a non-finite value.
    """
    if len(data) != 1:
        raise InvalidMessage(f'command must be data = [u] (one torque), got {len(data)} values')
    torque = float(data[0])
    _finite((torque,), 'command')
    return torque


def joint_torques(names, effort):
    """
    Return {joint index: torque} from a /disturbance JointState (effort per named joint).

    :raises InvalidMessage: unknown joint names, a length mismatch, non-finite torques.
    """
    names = list(names)
    if not names or len(effort) != len(names):
        raise InvalidMessage(f'disturbance needs one effort per joint name, got {len(names)} '
                             f'names and {len(effort)} efforts')
    torques = {}
    for name, torque in zip(names, effort):
        if name not in JOINT_NAMES:
            raise InvalidMessage(f'disturbance names unknown joint {name!r}')
        _finite((torque,), 'disturbance')
        torques[JOINT_NAMES.index(name)] = float(torque)
    return torques


def wrap_angle(angle):
    """Return ``angle`` wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


# Encapsulation identifiers of plain CDR (OMG DDS-XTypes 1.3, 7.6.3.1.2), the form the ROS 2
# middlewares give a raw reader: 0x0000 big-endian, 0x0001 little-endian.
_PLAIN_CDR = {b'\x00\x00': (struct.Struct('>I'), struct.Struct('>d')),
              b'\x00\x01': (struct.Struct('<I'), struct.Struct('<d'))}


def torque_from_serialized_command(buffer: bytes):
    """
    Return the torque of a serialized std_msgs/Float64MultiArray command, or None.

    Parsed in place, without building a message: a flood of bad commands then costs the reader
    a fraction of a microsecond each instead of a full deserialisation. CDR alignment is
    relative to the end of the 4-byte encapsulation header. None means an encapsulation other
    than plain CDR, which the caller deserialises with the middleware's own type support.

    :raises InvalidMessage: a truncated buffer, a length other than 1, a non-finite value.
    """
    formats = _PLAIN_CDR.get(bytes(buffer[:2]))
    if formats is None:
        if len(buffer) < 4:
            raise InvalidMessage(f'command of {len(buffer)} bytes is not a Float64MultiArray')
        return None
    try:
        count, end = _data_count(buffer, formats[0])
    except struct.error:
        raise InvalidMessage(f'command of {len(buffer)} bytes is truncated or not a '
                             'Float64MultiArray') from None
    if count != 1:
        raise InvalidMessage(f'command must be data = [u] (one torque), got {count} values')
    if len(buffer) < end:
        raise InvalidMessage(f'command of {len(buffer)} bytes is truncated')
    (torque,) = formats[1].unpack_from(buffer, end - 8)
    _finite((torque,), 'command')
    return torque


def _data_count(buffer, u32):
    """Walk the layout; return (len(data), the end offset of data[0])."""
    (dimensions,) = u32.unpack_from(buffer, 4)
    offset = 8
    if dimensions > len(buffer):
        raise struct.error('more dimensions than bytes')
    for _ in range(dimensions):
        (label_size,) = u32.unpack_from(buffer, offset)
        offset = _aligned(offset + 4 + label_size, 4) + 8  # label, then size and stride
    offset += 4  # data_offset
    (count,) = u32.unpack_from(buffer, offset)
    return count, _aligned(offset + 4, 8) + 8


def _aligned(offset, size):
    """Return ``offset`` (from the buffer's start) aligned to ``size`` past the 4-byte header."""
    return 4 + -(-(offset - 4) // size) * size
