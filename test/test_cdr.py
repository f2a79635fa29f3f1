"""core.cdr against the middleware's own serialisation (rclpy.serialization, rmw_fastrtps)."""

import struct

from furuta_ros.core.cdr import clock_message, Float64ArrayWriter, joint_state_fields
from furuta_ros.core.cdr import JointStateLayout, read_joint_state
from furuta_ros.core.contract import InvalidMessage, JOINT_NAMES
from hypothesis import given, settings
from hypothesis import strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

pytestmark = pytest.mark.unit

FLOATS = st.floats(allow_nan=False, width=64)
TEXT = st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'),
               max_size=12)
STAMPS = st.integers(0, 2**31 - 1).map(lambda sec: sec * 1_000_000_000)


def _joint_state(stamp_ns, names, position, velocity, effort, frame_id=''):
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity),
                     effort=list(effort))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.header.frame_id = frame_id
    return msg


@settings(max_examples=200, deadline=None)
@given(stamp_ns=STAMPS.flatmap(lambda s: st.integers(s, s + 999_999_999)),
       names=st.lists(TEXT, max_size=4), frame_id=TEXT, data=st.data())
def test_a_written_state_is_what_the_middleware_reads(stamp_ns, names, frame_id, data):
    count = len(names)
    values = [data.draw(st.lists(FLOATS, min_size=count, max_size=count)) for _ in range(3)]
    layout = JointStateLayout(names, frame_id)
    written = layout.write(stamp_ns, *values)
    expected = _joint_state(stamp_ns, names, *values, frame_id)
    assert deserialize_message(written, JointState) == expected
    assert layout.read(written) == (stamp_ns, tuple(names), *map(tuple, values))


@settings(max_examples=200, deadline=None)
@given(stamp_ns=STAMPS, names=st.lists(TEXT, max_size=4), frame_id=TEXT,
       lengths=st.tuples(*[st.integers(0, 5)] * 3), data=st.data())
def test_any_state_the_middleware_writes_is_read_back(stamp_ns, names, frame_id, lengths, data):
    values = [data.draw(st.lists(FLOATS, min_size=n, max_size=n)) for n in lengths]
    msg = _joint_state(stamp_ns, names, *values, frame_id)
    serialized = serialize_message(msg)
    expected = joint_state_fields(msg)
    assert read_joint_state(serialized) == expected
    assert JointStateLayout().read(serialized) == expected  # the fast path or the walk


def test_the_contracts_state_is_read_in_one_unpack_despite_unset_padding():
    msg = _joint_state(12_000_000_345, JOINT_NAMES, (0.1, -3.0), (2.5, 1e-9), (0.4, 0.0))
    serialized = bytearray(serialize_message(msg))
    # The pad bytes of this layout, by its offsets: after frame_id's NUL (17-19), after each
    # name (38-39, 59), and before each pair of doubles (64-67, 88-91, 112-115).
    pads = [17, 18, 19, 38, 39, 59] + [k for at in (64, 88, 112) for k in range(at, at + 4)]
    layout = JointStateLayout()
    written = layout.write(12_000_000_345, (0.1, -3.0), (2.5, 1e-9), (0.4, 0.0))
    assert len(written) == 132 and all(written[k] == 0 for k in pads)
    assert all(written[k] == serialized[k] for k in range(132) if k not in pads)
    for k in pads:  # rclpy leaves them unset: any garbage there is still the same message
        serialized[k] = 0xA5
    assert layout.read(bytes(serialized)) == joint_state_fields(msg)
    assert layout._struct.unpack_from(written, 4)[2:6] == layout._constants  # the fast path


def test_every_truncated_state_is_refused_and_other_encapsulations_left_to_rclpy():
    written = JointStateLayout().write(1, (0.0, 1.0), (2.0, 3.0), (4.0, 5.0))
    for cut in range(len(written)):
        with pytest.raises(InvalidMessage, match='JointState'):
            JointStateLayout().read(written[:cut])
    assert read_joint_state(b'\x00\x07' + written[2:]) is None  # XCDR2 little-endian


def test_a_big_endian_state_is_read():
    names = (b'arm_joint\x00', b'pendulum_joint\x00')
    parts = [struct.pack('>iI', 3, 4), struct.pack('>I', 1) + b'\x00\x00\x00\x00',
             struct.pack('>I', 2), struct.pack('>I', 10) + names[0] + b'\x00\x00',
             struct.pack('>I', 15) + names[1] + b'\x00']
    for values in ((1.5, -2.0), (0.25, 0.5), (0.0, 0.0)):
        parts.append(struct.pack('>I', 2))
        if (sum(map(len, parts)) % 8) != 0:
            parts.append(b'\x00' * 4)
        parts.append(struct.pack('>2d', *values))
    fields = read_joint_state(b'\x00\x00\x00\x00' + b''.join(parts))
    assert fields == (3_000_000_004, JOINT_NAMES, (1.5, -2.0), (0.25, 0.5), (0.0, 0.0))


@settings(max_examples=300, deadline=None)
@given(payload=st.binary(max_size=200))
def test_any_bytes_are_read_or_refused(payload):
    try:
        fields = JointStateLayout().read(b'\x00\x01\x00\x00' + payload)
    except InvalidMessage:
        return
    assert isinstance(fields.names, tuple) and len(fields) == 5


@pytest.mark.parametrize('dimensions', [(), (('stamp_s,u,x', 3, 1),),
                                        (('ab', 2, 1), ('abcde', 5, 7))])
@pytest.mark.parametrize('count', [0, 1, 4])
def test_a_written_array_is_what_the_middleware_reads(dimensions, count):
    data = [float(k) - 1.5 for k in range(count)]
    msg = Float64MultiArray(data=data)
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)
                      for label, size, stride in dimensions]
    writer = Float64ArrayWriter(dimensions)
    written = writer(data)
    assert deserialize_message(written, Float64MultiArray) == msg
    through_count = len(writer([]))  # the layout and len(data); then pad bytes rclpy leaves unset
    expected = serialize_message(msg)[:through_count]
    pads = _label_padding(dimensions)  # rclpy leaves these unset too: any byte, ours zero
    assert [b for k, b in enumerate(expected) if k not in pads] == [
        b for k, b in enumerate(written[:through_count]) if k not in pads]
    assert all(written[k] == 0 for k in pads)


def _label_padding(dimensions):
    """Return the offsets of the pad bytes after each label of a Float64MultiArray layout."""
    pads, offset = set(), 4 + 4  # encapsulation header, count of dimensions
    for label, _, _ in dimensions:
        offset += 4 + len(label) + 1  # length, bytes, NUL
        while (offset - 4) % 4:
            pads.add(offset)
            offset += 1
        offset += 8  # size, stride
    return pads


@given(st.integers(min_value=0, max_value=2**31 * 10**9 - 1))
def test_a_written_clock_is_what_rclpy_writes(stamp_ns):
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    sec, nanosec = divmod(stamp_ns, 10**9)
    expected = serialize_message(Clock(clock=Time(sec=sec, nanosec=nanosec)))
    assert clock_message(stamp_ns) == expected
    assert deserialize_message(clock_message(stamp_ns), Clock).clock.nanosec == nanosec
