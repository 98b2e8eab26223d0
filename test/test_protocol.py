"""The serial codec: layout, CRC, ranges, resync; hypothesis properties."""

import math

from hypothesis import given, settings, strategies as st
import pytest

from uwmanip_driver.link import protocol as p
from uwmanip_driver.link.protocol import FrameType as T


def state_frame(seq=1, q=(0.5, -1.2), v=(0.3, -6.0)):
    return p.encode(T.STATE, seq, p.State(q, v, (p.Fault.LIMIT_HIT, 0), 7, 0.5))


def test_crc_is_ccitt_false():
    assert p.crc16(b'123456789') == 0x29B1


def test_frame_sizes_fit_the_link():
    assert p.frame_bytes(T.STATE) == 18 and p.frame_bytes(T.COMMAND) == 9
    budget = {row['baud']: row for row in p.link_budget()}
    assert budget[9600]['state_hz'] == pytest.approx(53.33, abs=0.01)
    assert budget[115200]['state_hz'] == pytest.approx(640.0)


def test_state_round_trip_and_layout():
    raw = state_frame()
    assert raw[0] == 0xA5 and raw[1] == 0x10 and raw[2] == 1 and len(raw) == 18
    # Position is int24 counts of 2 pi / 800000 rad, little-endian.
    counts = int.from_bytes(raw[3:6], 'little')
    assert counts == round(0.5 / p.RAD_PER_COUNT)
    (frame,) = p.StreamDecoder().feed(raw)
    s = frame.payload
    assert s.positions == pytest.approx((0.5, -1.2), abs=p.RAD_PER_COUNT)
    assert s.velocities == pytest.approx((0.3, -6.0), abs=p.VEL_LSB)
    assert s.faults == (p.Fault.LIMIT_HIT, 0) and s.ack == 7
    assert s.applied_fraction == pytest.approx(0.5, abs=1 / 250) and s.mode is None


@pytest.mark.parametrize('kind,payload', [
    (T.COMMAND, p.Command((27.5, -10.25))), (T.ENABLE, p.Enable(0b101)),
    (T.GRIPPER, p.Gripper(-1.5)), (T.HOLD, p.Empty()), (T.HEARTBEAT, p.Empty()),
    (T.VERSION_REQUEST, p.Empty()), (T.CLEAR_FAULTS, p.Empty()),
    (T.STATUS, p.Status((1, 2, 0), (0, p.Fault.OVER_TEMPERATURE, 0), 0.75, 513)),
    (T.VERSION, p.Version((1, 0), (2, 3))),
])
def test_every_frame_type_round_trips(kind, payload):
    (frame,) = p.StreamDecoder().feed(p.encode(kind, 200, payload))
    assert frame.kind is kind and frame.seq == 200
    assert frame.payload == payload or frame.payload == pytest.approx(payload)


def test_out_of_range_values_are_rejected():
    dec = p.StreamDecoder()
    assert dec.feed(p.encode(T.COMMAND, 1, p.Command((31.0, 0.0)))) == []
    assert dec.feed(state_frame(q=(20.0, 0.0))) == []
    assert dec.errors['out_of_range'] == 2
    assert dec.feed(state_frame()) and dec.frames == 1


def test_sequence_gaps_count_lost_frames():
    dec = p.StreamDecoder()
    for seq in (250, 251, 254, 255, 1):  # 252, 253 and 0 lost, across the wrap
        dec.feed(state_frame(seq))
    assert dec.lost[T.STATE] == 3


def test_frames_of_the_other_direction_are_not_accepted():
    dec = p.StreamDecoder(accept=p.SERVO_TO_HOST)
    assert dec.feed(p.encode(T.COMMAND, 0, p.Command((1.0, 1.0)))) == []
    assert dec.errors['unknown_type'] >= 1


@settings(max_examples=300)
@given(st.binary(max_size=400))
def test_random_bytes_never_raise(data):
    dec = p.StreamDecoder()
    frames = dec.feed(data)
    for f in frames:  # anything accepted passed the CRC and the range checks
        assert isinstance(f.kind, T)


@settings(max_examples=200)
@given(st.binary(max_size=60), st.binary(max_size=60), st.integers(0, 255),
       st.floats(-12.0, 12.0), st.floats(-6.4, 6.4), st.integers(1, 7))
def test_a_valid_frame_in_garbage_is_recovered(before, after, seq, q, v, chunk):
    good = state_frame(seq, (q, -q), (v, -v))
    dec = p.StreamDecoder(accept=p.SERVO_TO_HOST)
    stream = before + good + after + good
    frames = []
    for i in range(0, len(stream), chunk):  # arbitrary read sizes
        frames += dec.feed(stream[i:i + chunk])
    hits = [f for f in frames if f.seq == seq and
            f.payload.positions == pytest.approx((q, -q), abs=p.RAD_PER_COUNT)]
    assert len(hits) >= 1  # the garbage may swallow the first copy, never the second


@given(st.integers(0, 18 * 8 - 1))
def test_every_single_bit_flip_is_detected(bit):
    good = state_frame()
    bad = bytearray(good)
    bad[bit // 8] ^= 1 << (bit % 8)
    dec = p.StreamDecoder()
    frames = dec.feed(bytes(bad))
    assert not any(f.payload == p.StreamDecoder().feed(good)[0].payload and f.seq == 1
                   for f in frames)
    assert frames == []
    # The stream resynchronises on the next good frame.
    assert len(dec.feed(good)) == 1


def test_truncated_frame_then_good_frame_resyncs():
    dec = p.StreamDecoder()
    good = state_frame()
    assert dec.feed(good[:10]) == []
    assert len(dec.feed(good)) == 1


def test_encoder_clamps_to_the_field():
    raw = p.encode(T.COMMAND, 0, p.Command((1e6, -1e6)))
    tau = p.StreamDecoder().feed(raw)
    assert tau == []  # clamped to +-32.767 N m, then refused by the 30 N m range check
    assert math.isclose(int.from_bytes(raw[3:5], 'little', signed=True), 32767)


def test_state_reports_hold_instead_of_a_fraction():
    raw = p.encode(T.STATE, 3, p.State((0.1, 0.2), (0.0, 0.0), mode=p.StateMode.HOLD))
    (frame,) = p.StreamDecoder().feed(raw)
    assert frame.payload.mode is p.StateMode.HOLD and raw[3 + 12] == 251
    bad = bytearray(raw)
    bad[3 + 12] = 254  # neither a fraction nor a mode
    bad[-2:] = p.crc16(bytes(bad[:-2])).to_bytes(2, 'little')
    dec = p.StreamDecoder()
    assert dec.feed(bytes(bad)) == [] and dec.errors['out_of_range'] == 1
