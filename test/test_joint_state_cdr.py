"""The controller's JointState reader against rclpy's own serialiser and deserialiser."""

import math
import struct

from hypothesis import given, settings, strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from uwmanip_control.ros import joint_state_cdr

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
# ROS strings are UTF-8 and end at their NUL: neither a NUL inside one (rclpy cuts it
# there) nor a lone surrogate (not encodable) can be sent
text = st.text(alphabet=st.characters(blacklist_categories=('Cs',),
                                      blacklist_characters='\x00'), max_size=12)
names = st.lists(text, max_size=6)
arrays = st.lists(floats, max_size=6)


def _message(sec, nanosec, frame, name, position, velocity, effort) -> JointState:
    msg = JointState(name=name, position=position, velocity=velocity, effort=effort)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame
    return msg


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def _equal(fields, msg: JointState) -> bool:
    ref = joint_state_cdr.from_message(msg)
    return (fields.sec, fields.nanosec, list(fields.name)) == (ref.sec, ref.nanosec,
                                                               list(ref.name)) and all(
        len(x) == len(y) and all(_same(p, q) for p, q in zip(x, y))
        for x, y in ((fields.position, ref.position), (fields.velocity, ref.velocity),
                     (fields.effort, ref.effort)))


@settings(max_examples=300, deadline=None)
@given(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 2 ** 32 - 1), text,
       names, arrays, arrays, arrays)
def test_decode_reads_what_rclpy_writes(sec, nanosec, frame, name, position, velocity,
                                        effort):
    msg = _message(sec, nanosec, frame, name, position, velocity, effort)
    buf = serialize_message(msg)
    fields = joint_state_cdr.decode(buf)
    assert fields is not None and _equal(fields, msg)
    # the same as rclpy's decoder of the same bytes
    assert _equal(fields, deserialize_message(buf, JointState))


def test_a_truncated_buffer_is_refused_at_every_length():
    msg = _message(12, 345, 'base', ['joint1', 'joint2'], [0.1, 0.2], [0.0, -1.0], [3.0, 4.0])
    buf = serialize_message(msg)
    whole = joint_state_cdr.decode(buf)
    assert _equal(whole, msg)
    end = len(buf)
    while joint_state_cdr.decode(buf[:end - 1]) is not None:  # the writer's padding
        end -= 1
    assert len(buf) - end <= 8
    for k in range(end):
        assert joint_state_cdr.decode(buf[:k]) is None, k


def test_other_encodings_and_inconsistent_lengths_are_left_to_the_middleware():
    buf = bytearray(serialize_message(_message(1, 2, '', ['joint1', 'joint2'], [0.5, 0.25],
                                               [0.0, 0.0], [])))
    assert joint_state_cdr.decode(bytes(buf)) is not None
    big_endian = b'\x00\x00' + bytes(buf[2:])
    assert joint_state_cdr.decode(big_endian) is None
    # a name count far beyond the buffer, and a name whose NUL is missing
    offset = 4 + 12 + 4  # header, stamp and frame_id length, the empty frame_id (NUL, pad)
    bad = bytearray(buf)
    struct.pack_into('<I', bad, offset, 10 ** 6)
    assert joint_state_cdr.decode(bytes(bad)) is None
    bad = bytearray(buf)
    bad[offset + 4 + 4 + 6] = ord('x')  # joint1's NUL
    assert joint_state_cdr.decode(bytes(bad)) is None
    bad = bytearray(buf)
    bad[offset + 4 + 4] = 0xff  # not UTF-8
    assert joint_state_cdr.decode(bytes(bad)) is None


@given(st.binary(max_size=200))
def test_random_bytes_never_raise(data):
    fields = joint_state_cdr.decode(data)
    assert fields is None or isinstance(fields, joint_state_cdr.JointStateFields)


def test_a_huge_message_still_decodes_when_asked():
    """The 64 KiB refusal is the controller's; the reader itself has no size limit."""
    n = 5000
    msg = _message(0, 0, '', [f'j{i}' for i in range(n)], [0.0] * n, [], [])
    fields = joint_state_cdr.decode(serialize_message(msg))
    assert len(fields.name) == n and len(fields.position) == n
    assert fields.velocity == () and fields.effort == ()


@pytest.mark.parametrize('effort', [[], [1.5, -2.5]])
def test_the_fields_feed_the_controller_as_the_message_did(effort):
    """The controller's supervisor takes the fields exactly as it took the message."""
    from uwmanip_control.core.params import defaults
    from uwmanip_control.supervision.controller_params import Settings, SPECS
    from uwmanip_control.supervision.controller_supervisor import ControllerSupervisor
    outs = []
    for decoded in (True, False):
        sup = ControllerSupervisor(Settings(defaults(SPECS)))
        sup.set_estop(False, known=True)  # the arm side: no stop, torque acts
        sup.on_servo_modes({'joint1': 'TORQUE', 'joint2': 'TORQUE'}, True)
        sup.on_reference(['joint1', 'joint2'], [([0.5, 0.3], [0.0, 0.0], [0.0, 0.0], 0.0)],
                         1.0, 0.0, 1.0)
        taus = []
        for k in range(5):
            msg = _message(1, 1000000 * (k + 1), '', ['joint1', 'joint2'],
                           [0.1 * k, 0.2], [0.0, 0.1], effort)
            buf = serialize_message(msg)
            js = joint_state_cdr.decode(buf) if decoded else deserialize_message(buf, JointState)
            fields = js if decoded else joint_state_cdr.from_message(js)
            step = sup.on_joint_state(fields.name, fields.position, fields.velocity,
                                      fields.effort, fields.sec + fields.nanosec * 1e-9,
                                      0.001 * (k + 1), 1.0)
            taus.append(tuple(step.out.tau))
        outs.append(taus)
    assert outs[0] == outs[1]
