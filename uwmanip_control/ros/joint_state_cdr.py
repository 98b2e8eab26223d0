"""sensor_msgs/JointState straight from its serialised form (CDR), for the 1 kHz hot path.

The controller takes ``joint_states`` serialised so that it can refuse an oversized message
before decoding it.  rclpy's ``deserialize_message`` then costs about 19 us a sample on
this machine; reading the few fields the controller needs with ``struct`` costs about 3.5.

The layout is the OMG CDR encoding (XCDR1) that ROS 2's DDS middlewares write: a 4-byte
encapsulation header (representation 0x0001 = little-endian CDR, then 2 option bytes), and
every primitive aligned to its own size counted from the end of that header.  JointState
is ``header`` (``stamp``: int32 sec, uint32 nanosec; ``frame_id``: string), then ``name``
(sequence of strings), ``position``, ``velocity``, ``effort`` (sequences of float64).  A
string is a uint32 length counting its terminating NUL, its UTF-8 bytes and the NUL; a
sequence is a uint32 count and its elements.

``decode`` reads only that little-endian layout and returns None for anything else (a
big-endian writer, a truncated or inconsistent buffer, invalid UTF-8): the caller then
hands the buffer to the middleware's own decoder.  Pure Python: no rclpy here.
"""

import struct
from typing import NamedTuple, Optional, Sequence

CDR_LE = b'\x00\x01'  # the encapsulation's representation identifier: CDR, little-endian
_HEADER = 4  # bytes of encapsulation before the payload; alignment counts from here
_U32 = struct.Struct('<I')
_STAMP_AND_FRAME = struct.Struct('<iII')  # stamp.sec, stamp.nanosec, frame_id length


class JointStateFields(NamedTuple):
    """What the controller reads of a JointState: stamp [s, ns], names, q [rad], qd, tau."""

    sec: int
    nanosec: int
    name: Sequence[str]
    position: Sequence[float]
    velocity: Sequence[float]
    effort: Sequence[float]


def _align(offset: int, size: int) -> int:
    """Round ``offset`` (from the buffer's start) up to ``size`` past the encapsulation."""
    return _HEADER + ((offset - _HEADER + size - 1) & ~(size - 1))


def decode(buf: bytes) -> Optional[JointStateFields]:
    """Return the fields of a serialised JointState, or None if it is not plain CDR_LE.

    Bytes after the message (a writer's padding) are ignored.
    """
    if buf[:2] != CDR_LE:
        return None
    try:
        sec, nanosec, frame_len = _STAMP_AND_FRAME.unpack_from(buf, _HEADER)
        offset = _HEADER + _STAMP_AND_FRAME.size + frame_len
        if frame_len < 1 or offset > len(buf):
            return None
        offset = _align(offset, 4)
        (count,) = _U32.unpack_from(buf, offset)
        offset += 4
        if 5 * count > len(buf) - offset:  # each name needs at least a length and its NUL
            return None
        names = []
        for _ in range(count):
            offset = _align(offset, 4)
            (length,) = _U32.unpack_from(buf, offset)
            offset += 4
            end = offset + length
            if length < 1 or end > len(buf) or buf[end - 1] != 0:
                return None
            names.append(buf[offset:end - 1].decode('utf-8'))
            offset = end
        arrays = []
        for _ in range(3):
            offset = _align(offset, 4)
            (count,) = _U32.unpack_from(buf, offset)
            offset += 4
            if count:
                offset = _align(offset, 8)
            if 8 * count > len(buf) - offset:
                return None
            arrays.append(struct.unpack_from(f'<{count}d', buf, offset))
            offset += 8 * count
    except (struct.error, UnicodeDecodeError):
        return None
    return JointStateFields(sec, nanosec, names, *arrays)


def from_message(msg) -> JointStateFields:
    """Return the same fields of a decoded sensor_msgs/JointState message."""
    st = msg.header.stamp
    return JointStateFields(st.sec, st.nanosec, list(msg.name), msg.position, msg.velocity,
                            msg.effort)
