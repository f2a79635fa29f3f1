"""
Decoding many sensor_msgs/JointState CDR payloads at once (numpy), for the bag analysis.

A recorded /joint_states stream is one layout repeated: same frame_id, same names, same array
lengths, so every value sits at the same byte offset of every message. The layout is read once
from the first message (XCDR1 little endian, as rmw_fastrtps writes it: a 4-byte encapsulation
header, then fields aligned to their size relative to the end of that header); the values of
all messages are then sliced out of one 2-D byte array, once the bytes that must agree (lengths,
frame_id, names; padding is left undefined by the serializer) are checked to agree. Streams
that do not share one layout (a length or a name differs) return None, and the caller falls
back to per-message decoding.
"""

import struct

import numpy as np

from ..core.contract import ns_of

_ENCAPSULATION = 4


def _align(offset, size):
    relative = offset - _ENCAPSULATION
    return offset + (-relative % size)


def joint_state_layout(buf):
    """
    Return the byte layout of one JointState payload.

    :return: dict with ``names`` (list of str), ``fixed`` (the byte positions that must be
        equal in every message of the stream: lengths, frame_id, names; not the padding, whose
        bytes the serializer leaves undefined) and ``arrays``: offsets and lengths of position,
        velocity and effort.
    """
    if len(buf) < 8 or buf[1] != 1:
        raise ValueError('not little-endian XCDR1 (encapsulation CDR_LE)')
    u32 = struct.Struct('<I').unpack_from
    fixed = list(range(_ENCAPSULATION))
    offset = _ENCAPSULATION + 8  # stamp: int32 sec, uint32 nanosec
    length, = u32(buf, offset)
    fixed += range(offset, offset + 4 + length)  # frame_id, with its terminating null
    offset += 4 + length
    offset = _align(offset, 4)
    count, = u32(buf, offset)
    fixed += range(offset, offset + 4)
    offset += 4
    names = []
    for _ in range(count):
        offset = _align(offset, 4)
        length, = u32(buf, offset)
        fixed += range(offset, offset + 4 + length)
        names.append(bytes(buf[offset + 4:offset + 3 + length]).decode('utf-8'))
        offset += 4 + length
    arrays = []
    for _ in range(3):
        offset = _align(offset, 4)
        count, = u32(buf, offset)
        fixed += range(offset, offset + 4)
        offset += 4
        if count:
            offset = _align(offset, 8)
        arrays.append((offset, count))
        offset += 8 * count
    if offset != len(buf):
        raise ValueError(f'JointState layout ends at {offset}, the payload at {len(buf)}')
    return {'names': names, 'fixed': np.array(fixed, dtype=np.intp), 'arrays': arrays}


def decode_joint_states(payloads):
    """
    Decode JointState payloads sharing one layout.

    :return: (stamps_ns (N,), names, position (N, J), velocity (N, J), effort (N, J')) or
        None when the payloads do not share one layout.
    """
    if isinstance(payloads, np.ndarray):
        raw = payloads  # already an (N, size) byte matrix (BagReader.payload_matrix)
    else:
        if not payloads or any(len(p) != len(payloads[0]) for p in payloads):
            return None
        raw = np.frombuffer(b''.join(payloads), dtype=np.uint8).reshape(len(payloads), -1)
    if raw.shape[0] == 0:
        return None
    try:
        layout = joint_state_layout(raw[0].tobytes())
    except (ValueError, struct.error):
        return None
    fixed = layout['fixed']
    if not np.array_equal(raw[:, fixed], np.broadcast_to(raw[0, fixed], (len(raw), len(fixed)))):
        return None
    sec = raw[:, 4:8].copy().view('<i4')[:, 0].astype(np.int64)
    nanosec = raw[:, 8:12].copy().view('<u4')[:, 0].astype(np.int64)
    columns = [raw[:, o:o + 8 * n].copy().view('<f8').reshape(len(payloads), n)
               for o, n in layout['arrays']]
    return (ns_of(sec, nanosec), layout['names'], *columns)
