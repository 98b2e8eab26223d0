"""The serial codec: layout, CRC, ranges, resync; hypothesis properties."""

import itertools
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from uwmanip_control.core.hardware import ServoMode
from uwmanip_driver.link import protocol as p
from uwmanip_driver.link.protocol import FrameType as T

HOLDING = (ServoMode.HOLD, ServoMode.TORQUE)


def state_frame(seq=1, q=(0.5, -1.2), v=(0.3, -6.0)):
    return p.encode(T.STATE, seq, p.State(q, v, HOLDING, (True, False), False, True, 7, 0.5))


def test_crc_is_ccitt_false():
    assert p.crc16(b'123456789') == 0x29B1


def test_frame_sizes_fit_the_link():
    assert p.frame_bytes(T.STATE) == 18 and p.frame_bytes(T.COMMAND) == 9
    budget = {row['baud']: row for row in p.link_budget()}
    assert budget[9600]['state_hz'] == pytest.approx(53.33, abs=0.01)
    assert budget[115200]['state_hz'] == pytest.approx(640.0)


def test_state_round_trip_and_layout():
    raw = state_frame()
    assert raw[0] == 0xA5 and raw[1] == 0x1E and raw[2] == 1 and len(raw) == 18
    # Flags: mode ch 0 = HOLD (2), ch 1 = TORQUE (1) << 2, LIMIT ch 0, FAULT.
    assert raw[3 + 10] == 2 | (1 << 2) | 0x10 | 0x80
    # Position is int24 counts of 2 pi / 800000 rad, little-endian.
    counts = int.from_bytes(raw[3:6], 'little')
    assert counts == round(0.5 / p.RAD_PER_COUNT)
    (frame,) = p.StreamDecoder().feed(raw)
    s = frame.payload
    assert s.positions == pytest.approx((0.5, -1.2), abs=p.RAD_PER_COUNT)
    assert s.velocities == pytest.approx((0.3, -6.0), abs=p.VEL_LSB)
    assert s.modes == HOLDING and s.limits == (True, False) and s.fault and not s.estop
    assert s.ack == 7 and not s.in_torque
    assert s.applied_fraction == pytest.approx(0.5, abs=1 / 250)


@pytest.mark.parametrize('kind,payload', [
    (T.COMMAND, p.Command((27.5, -10.25))), (T.ENABLE, p.Enable(0b101)),
    (T.GRIPPER, p.Gripper(-1.5)), (T.HOLD, p.Empty()), (T.HEARTBEAT, p.Empty()),
    (T.VERSION_REQUEST, p.Empty()), (T.CLEAR_FAULTS, p.Empty()), (T.RELEASE, p.Empty()),
    (T.ESTOP, p.Estop(p.EstopAction.HOLD)), (T.ESTOP, p.Estop(p.EstopAction.DISABLE)),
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


EXAMPLES = {  # one frame of every type, with non-trivial payloads
    T.STATE: p.State((0.5, -1.2), (0.3, -6.0), HOLDING, (True, False), False, True, 7, 0.5),
    T.STATUS: p.Status((1, 2, 0), (0, 2, 0), 0.75, 513), T.VERSION: p.Version((2, 0), (2, 1)),
    T.COMMAND: p.Command((1.28, 1.379)), T.ENABLE: p.Enable(0b011), T.HOLD: p.Empty(),
    T.GRIPPER: p.Gripper(0.5), T.HEARTBEAT: p.Empty(), T.VERSION_REQUEST: p.Empty(),
    T.CLEAR_FAULTS: p.Empty(), T.ESTOP: p.Estop(p.EstopAction.DISABLE), T.RELEASE: p.Empty(),
    T.HOLD_TORQUE: p.HoldTorque((19.5, -3.25)),
}


def test_type_codes_are_at_least_4_bits_apart():
    codes = [int(k) for k in T]
    assert min(bin(a ^ b).count('1') for a, b in itertools.combinations(codes, 2)) == 4
    assert set(EXAMPLES) == set(T) and 0 not in codes and 0xFF not in codes


def _flip(frame: bytes, bits) -> bytes:
    bad = bytearray(frame)
    for b in bits:
        bad[b // 8] ^= 1 << (b % 8)
    return bytes(bad)


@pytest.mark.parametrize('kind', list(T))
def test_every_error_of_up_to_3_bits_in_every_frame_type_is_detected(kind):
    """Every 1-, 2- and 3-bit error of a frame of each type yields no frame.

    1 and 2 bits: every one through the decoder.  3 bits: every one by the CRC's residual,
    which is linear in the error (r(f ^ e) = r(f) ^ S(e)), so a 3-bit error passes the CRC
    only if the syndromes of its three bits cancel: none do; and 3000 of them, drawn with
    a seed, and every one inside the header, through the decoder as well.  (The TYPE codes
    are 4 bits apart, so no 3-bit error changes the frame's length or span.)

    Before version 2 the TYPE codes were 1 bit apart: COMMAND a5200000056305429d (seq 0,
    1.280 / 1.379 N m) with TYPE bit 0 flipped was a valid ENABLE with mask 0.
    """
    good = p.encode(kind, 0, EXAMPLES[kind])
    n = len(good) * 8
    assert len(p.StreamDecoder().feed(good)) == 1

    def rejected(bits) -> bool:
        return p.StreamDecoder().feed(_flip(good, bits)) == []
    for k in (1, 2):
        for bits in itertools.combinations(range(n), k):
            assert rejected(bits), (kind, bits)

    def residual(frame: bytes) -> int:
        return p.crc16(frame[:-p.CRC_BYTES]) ^ int.from_bytes(frame[-p.CRC_BYTES:], 'little')
    zero = bytes(len(good))
    syndrome = np.array([residual(_flip(zero, [b])) ^ residual(zero) for b in range(n)])
    assert residual(good) == 0 and np.all(syndrome != 0)
    pairs = syndrome[:, None] ^ syndrome[None, :]
    for c in range(2, n):  # every triple a < b < c
        hit = (pairs[:c, :c] ^ syndrome[c]) == 0
        assert not np.any(np.triu(hit, 1)), (kind, c)
    rng = np.random.default_rng(7)
    for _ in range(3000):
        bits = tuple(sorted(rng.choice(n, 3, replace=False)))
        assert rejected(bits), (kind, bits)
    for bits in itertools.combinations(range(8 * p.HEADER), 3):
        assert rejected(bits), (kind, bits)


def test_the_version_1_counterexample_is_no_longer_a_frame():
    v1 = bytes.fromhex('a5200000056305429d')
    assert p.StreamDecoder().feed(v1) == [] and p.StreamDecoder().feed(_flip(v1, [8])) == []


def test_crc_test_vectors_of_protocol_md():
    """The frames PROTOCOL.md prints, byte for byte (an implementation checks against them)."""
    vectors = {
        'a54b0000056305f801': (T.COMMAND, 0, p.Command((1.28, 1.379))),
        'a566007c3b': (T.HOLD, 0, p.Empty()),
        'a5b40301beb5': (T.ESTOP, 3, p.Estop(p.EstopAction.DISABLE)),
        'a5cc00c9c9': (T.RELEASE, 0, p.Empty()),
        'a55501039f64': (T.ENABLE, 1, p.Enable(0b011)),
        'a58709d689': (T.HEARTBEAT, 9, p.Empty()),
        'a51e01aef800dc052babfdd08a05077d22d0': (T.STATE, 1, p.State(
            (0.5, -1.2), (0.3, -6.0), (1, 1), (False, False), False, False, 7, 0.5)),
        'a51e02000000000000000000000000ff0f5b': (T.STATE, 2, p.State(
            (0.0, 0.0), (0.0, 0.0), (0, 0), applied_fraction=None)),
    }
    for hexstr, (kind, seq, payload) in vectors.items():
        assert p.encode(kind, seq, payload).hex() == hexstr, (kind, p.encode(kind, seq,
                                                                             payload).hex())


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


def test_no_ack_before_the_first_command_and_invalid_fraction_bytes():
    raw = p.encode(T.STATE, 3, p.State((0.1, 0.2), (0.0, 0.0), applied_fraction=None))
    (frame,) = p.StreamDecoder().feed(raw)
    assert frame.payload.applied_fraction is None and raw[3 + 12] == p.NO_ACK
    assert p.applied_torque(frame.payload, {0: [1.0, 1.0]}) is None
    bad = bytearray(raw)
    bad[3 + 12] = 251  # neither a fraction nor NO_ACK
    bad[-2:] = p.crc16(bytes(bad[:-2])).to_bytes(2, 'little')
    dec = p.StreamDecoder()
    assert dec.feed(bytes(bad)) == [] and dec.errors['out_of_range'] == 1


def test_applied_torque_pairs_with_the_previous_state():
    sent = {4: [1.0, 2.0], 5: [3.0, 4.0], 6: [5.0, 6.0]}
    prev = p.State((0, 0), (0, 0), ack=4, applied_fraction=1.0)
    now = p.State((0, 0), (0, 0), ack=6, applied_fraction=0.25)  # 5 was never in force
    assert p.applied_torque(now, sent, prev) == pytest.approx([0.25 * 5 + 0.75 * 1,
                                                               0.25 * 6 + 0.75 * 2])
    assert p.applied_torque(now, sent) == pytest.approx([0.25 * 5 + 0.75 * 3,
                                                         0.25 * 6 + 0.75 * 4])  # prev lost
    held = p.State((0, 0), (0, 0), modes=HOLDING, ack=4)
    assert p.applied_torque(now, sent, held) is None  # the rest ran under the hold loop
    assert p.applied_torque(held, sent) is None
