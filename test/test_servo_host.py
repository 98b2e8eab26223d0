"""The host side of the servo protocol with a fake clock and a fake wire: every
serial_driver row of the README's safety section, without ROS or a port."""

import math

import pytest

from uwmanip_control.core.hardware import ServoMode
from uwmanip_control.core.params import defaults
from uwmanip_control.core.rejects import Rejected
from uwmanip_control.core.validation import ParameterError
from uwmanip_driver.link import protocol as p
from uwmanip_driver.supervision.driver_params import Settings, SPECS
from uwmanip_driver.supervision.servo_host import ServoHost


class Wire:
    """Records what the host writes; ``up`` False makes writes fail."""

    def __init__(self) -> None:
        self.up = True
        self.frames = []
        self.decoder = p.StreamDecoder(accept=p.HOST_TO_SERVO)

    def write(self, data: bytes) -> bool:
        if self.up:
            self.frames.extend(self.decoder.feed(data))
        return self.up

    def kinds(self):
        return [f.kind for f in self.frames]


def make(**overrides):
    values = defaults(SPECS)
    values.update(overrides)
    wire = Wire()
    return ServoHost(Settings(values), wire.write), wire


TORQUE = (ServoMode.TORQUE, ServoMode.TORQUE)


def state_bytes(seq, ack=0, fraction=1.0, modes=TORQUE, q=(0.1, 0.2), limits=(False, False),
                estop=False):
    return p.encode(p.FrameType.STATE, seq, p.State(q, (0.0, 0.0), modes, limits, estop,
                                                    False, ack, fraction))


def test_link_up_asks_the_version_then_enables():
    host, wire = make(enable_on_start=True)
    host.link_up(0.0)
    assert wire.kinds() == [p.FrameType.VERSION_REQUEST]  # ENABLE waits for a STATE
    host.feed(state_bytes(0, fraction=None, modes=(ServoMode.DISABLED,) * 2), 0.02)
    assert wire.kinds() == [p.FrameType.VERSION_REQUEST, p.FrameType.ENABLE]
    assert wire.frames[1].payload.mask == 0b111
    host, wire = make()  # the default: the arm stays disabled until ~/enable
    host.link_up(0.0)
    assert wire.frames[1].payload.mask == 0


def test_the_arm_is_not_enabled_outside_its_limits():
    host, wire = make(enable_on_start=True)
    host.link_up(0.0)
    host.feed(state_bytes(0, q=(2.0, 0.0), fraction=None), 0.02)  # joint1 past 1.9 rad
    assert wire.kinds() == [p.FrameType.VERSION_REQUEST]  # no ENABLE: the servos stay off
    assert any('outside its limits' in text for _, text in host.drain_log())
    host.feed(state_bytes(1, q=(1.0, 0.0), fraction=None), 0.04)
    assert host.enable(True, 0.05) and wire.frames[-1].payload.mask == 0b111


def test_torque_pushing_past_a_limit_is_refused_with_a_hold():
    host, wire = make()
    host.feed(state_bytes(0, q=(1.95, 0.0)), 0.0)  # past joint1's 1.9 rad
    with pytest.raises(Rejected, match='past its limit'):
        host.command([5.0, 0.0], 0.01)
    assert wire.kinds()[-1] is p.FrameType.HOLD
    assert host.command([-5.0, 0.0], 0.02)  # back inward: sent


def test_overspeed_holds_and_refuses_commands_until_cleared():
    host, wire = make(velocity_limits=[2.0, 6.0])
    raw = p.encode(p.FrameType.STATE, 0, p.State((0.1, 0.2), (2.5, 0.0), TORQUE,
                                                 (False, False), False, False, 0, 1.0))
    host.feed(raw, 0.0)
    assert host.overspeed and wire.kinds()[-1] is p.FrameType.HOLD
    with pytest.raises(Rejected, match='overspeed'):
        host.command([0.0, 0.0], 0.01)
    assert host.state()[0] == 'error' and host.counters['overspeeds'] == 1
    host.clear_faults(0.02)
    host.feed(state_bytes(1), 0.03)
    assert host.command([0.0, 0.0], 0.04)


def test_commands_are_clamped_to_the_limits_and_sent_in_channel_order():
    host, wire = make(servo_ids=[1, 0], torque_limits=[11.0, 28.0])
    assert host.command([100.0, -100.0], 0.0)
    assert wire.frames[-1].payload.torques == (-28.0, 11.0)
    assert host.counters['commands_clamped'] == 1 and host.counters['commands_sent'] == 1


@pytest.mark.parametrize('torques,reason', [([1.0], 'wrong_length'),
                                            ([math.nan, 0.0], 'non_finite'),
                                            ([0.0, math.inf], 'non_finite')])
def test_bad_commands_are_refused_and_counted(torques, reason):
    host, wire = make()
    with pytest.raises(Rejected):
        host.command(torques, 0.0)
    assert wire.frames == [] and host.rejects.counts == {reason: 1}


def test_torque_limits_cannot_exceed_each_actuators_peak():
    values = defaults(SPECS)
    values['torque_limits'] = [28.0, 30.0]
    with pytest.raises(ParameterError, match='torque_limits'):
        Settings(values)
    values['torque_limits'] = [28.0, 11.0]
    values['servo_ids'] = [1, 0]  # joint 1 on the elbow's 11 N m channel
    with pytest.raises(ParameterError, match='torque_limits'):
        Settings(values)


def test_command_silence_sends_one_hold_then_heartbeats():
    host, wire = make(command_timeout=0.1, heartbeat_period=0.1)
    host.command([1.0, 1.0], 0.0)
    host.tick(0.05)
    assert p.FrameType.HOLD not in wire.kinds()
    host.tick(0.11)
    host.tick(0.15)
    assert wire.kinds().count(p.FrameType.HOLD) == 1 and host.counters['holds_sent'] == 1
    host.tick(0.30)
    assert wire.kinds()[-1] is p.FrameType.HEARTBEAT
    host.command([1.0, 1.0], 0.31)  # commands are back: a later silence holds again
    host.tick(0.5)
    assert wire.kinds().count(p.FrameType.HOLD) == 2


def test_no_hold_before_the_first_command():
    host, wire = make()
    host.tick(10.0)
    assert p.FrameType.HOLD not in wire.kinds()


def test_a_heartbeat_goes_out_only_when_nothing_else_did():
    host, wire = make(heartbeat_period=0.1, command_timeout=10.0)
    host.command([0.0, 0.0], 0.0)
    host.tick(0.05)
    assert p.FrameType.HEARTBEAT not in wire.kinds()
    host.tick(0.2)
    assert p.FrameType.HEARTBEAT in wire.kinds()


def test_state_silence_is_flagged_once_and_clears():
    host, _ = make(state_timeout=0.25)
    assert len(host.feed(state_bytes(0), 0.0)) == 1
    host.tick(0.2)
    assert not host.state_timed_out
    host.tick(0.3)
    host.tick(0.4)
    assert host.state_timed_out and host.counters['state_timeouts'] == 1
    assert host.state()[:2] == ('error', 'no STATE frames')
    host.feed(state_bytes(1), 0.5)
    host.tick(0.5)
    assert not host.state_timed_out


def test_effort_is_the_acknowledged_command_and_empty_while_holding():
    host, _ = make()
    host.command([2.0, 1.0], 0.0)  # seq 0
    host.command([4.0, 3.0], 0.01)  # seq 1
    (r,) = host.feed(state_bytes(0, ack=1, fraction=0.5), 0.02)
    assert r.effort == pytest.approx([3.0, 2.0], abs=2e-3)
    (r,) = host.feed(state_bytes(1, ack=1, modes=(ServoMode.HOLD, ServoMode.TORQUE)), 0.04)
    assert r.effort is None  # one channel holds: the applied torque is the drive's
    (r,) = host.feed(state_bytes(2, ack=1, fraction=None), 0.05)
    assert r.effort is None  # no command acknowledged yet (power-up)
    (r,) = host.feed(state_bytes(3, ack=200), 0.06)  # never sent: unknown
    assert r.effort is None


def test_a_failed_write_is_not_remembered_as_sent():
    host, wire = make()
    wire.up = False
    assert not host.command([1.0, 1.0], 0.0)
    wire.up = True
    (r,) = host.feed(state_bytes(0, ack=0), 0.01)
    assert r.effort is None and host.counters['commands_sent'] == 0


def test_servo_faults_are_logged_and_reported_as_error():
    host, _ = make()
    status = p.Status((1, 1, 1), (int(p.Fault.OVER_TEMPERATURE), 0, 0), 0.0, 0)
    host.feed(p.encode(p.FrameType.STATUS, 0, status), 0.0)
    level, message, values = host.state()
    assert level == 'error' and 'OVER_TEMPERATURE' in values['joint1_faults']
    assert any(lvl == 'error' and 'OVER_TEMPERATURE' in text for lvl, text in host.drain_log())


def test_holding_servos_are_reported_as_warn():
    host, _ = make()
    host.feed(p.encode(p.FrameType.STATUS, 0, p.Status((2, 2, 1), (0, 0, 0), 0.0, 0)), 0.0)
    assert host.state()[:2] == ('warn', 'servos holding position')


def test_gripper_targets_outside_the_range_are_refused():
    host, wire = make(gripper_open=0.0, gripper_closed=1.5)
    assert host.gripper(0.5, 0.0)
    with pytest.raises(Rejected):
        host.gripper(5.0, 0.0)
    with pytest.raises(Rejected):
        host.gripper(math.nan, 0.0)
    assert wire.kinds() == [p.FrameType.GRIPPER] and host.rejects.counts['gripper_range'] == 2


def test_hold_is_the_safe_stop():
    host, wire = make()
    assert host.hold(0.0) and wire.kinds() == [p.FrameType.HOLD]


def test_sequence_numbers_count_per_frame_type_and_wrap():
    host, wire = make()
    for i in range(300):
        host.command([0.0, 0.0], i * 0.01)  # slower than the wire: each one goes out
    seqs = [f.seq for f in wire.frames]
    assert seqs[:3] == [0, 1, 2] and seqs[256] == 0
    host.hold(3.5)
    assert wire.frames[-1].seq == 0  # HOLD has its own counter


def test_a_servo_of_another_protocol_major_is_refused():
    host, wire = make()
    host.link_up(0.0)
    host.feed(p.encode(p.FrameType.VERSION, 0, p.Version((1, 0), (1, 0))), 0.01)
    assert host.incompatible and 'protocol 1.0' in host.incompatible
    assert wire.frames[-1].kind is p.FrameType.ENABLE and wire.frames[-1].payload.mask == 0
    with pytest.raises(Rejected):
        host.command([1.0, 1.0], 0.02)
    assert host.rejects.counts['incompatible_servo'] == 1
    assert not host.enable(True, 0.03) and not host.enabled  # never enabled
    assert host.state()[0] == 'error' and any(lvl == 'error' for lvl, _ in host.drain_log())


def test_estop_and_release_frames_and_the_latched_flag():
    host, wire = make()
    assert host.estop(p.EstopAction.DISABLE, 0.0) and host.release(0.1)
    assert wire.kinds()[-2:] == [p.FrameType.ESTOP, p.FrameType.RELEASE]
    assert wire.frames[-2].payload.action is p.EstopAction.DISABLE
    (r,) = host.feed(state_bytes(0, estop=True, limits=(False, True),
                                 modes=(ServoMode.HOLD, ServoMode.HOLD)), 0.2)
    assert r.limits == (False, True)
    level, message, values = host.state()
    assert values['estop_latched'] and values['joint2_limit'] and level == 'warn'


def test_calibration_maps_servo_angles_to_the_joint_convention_both_ways():
    host, wire = make(position_offsets=[0.5, -0.25], directions=[-1, 1], gripper_offset=0.2,
                      gripper_direction=-1)
    assert host.command([2.0, 1.0], 0.0)
    assert wire.frames[-1].payload.torques == pytest.approx((-2.0, 1.0))  # servo's sign
    raw = p.encode(p.FrameType.STATE, 0, p.State((0.7, 0.25), (0.3, -0.1), TORQUE,
                                                 (False, False), False, False, 0, 1.0))
    (r,) = host.feed(raw, 0.01)
    assert r.q == pytest.approx([-(0.7 - 0.5), 0.25 + 0.25], abs=1e-5)
    assert r.qd == pytest.approx([-0.3, -0.1], abs=1e-3)
    assert r.effort == pytest.approx([2.0, 1.0], abs=2e-3)  # back in the joint's sign
    assert host.gripper(1.0, 0.02)
    assert wire.frames[-1].payload.position == pytest.approx(-1.0 + 0.2)


def test_set_zero_measures_the_offsets_and_is_refused_while_commanding():
    host, _ = make()
    with pytest.raises(Rejected):
        host.zero(0.0)  # nothing heard yet
    host.feed(p.encode(p.FrameType.STATUS, 0, p.Status((2, 2, 0), (0, 0, 0), 0.3, 0)), 0.0)
    held = (ServoMode.HOLD, ServoMode.HOLD)
    host.feed(p.encode(p.FrameType.STATE, 0, p.State((0.12, -0.05), (0.0, 0.0), held,
                                                     applied_fraction=None)), 0.0)
    zero = host.zero(0.01)
    assert zero['position_offsets'] == pytest.approx([0.12, -0.05], abs=1e-5)
    assert zero['gripper_offset'] == pytest.approx(0.3)
    host.command([0.0, 0.0], 0.02)
    with pytest.raises(Rejected, match='torque is being commanded'):
        host.zero(0.03)
    assert host.rejects.counts['zero_while_commanding'] == 1


def test_commands_faster_than_the_wire_are_conflated_never_queued():
    """At 9600 bps a COMMAND is 9.4 ms on the wire: a second within that waits, a third
    replaces it, and the newest goes out once the wire is free."""
    host, wire = make()
    t_frame = host.frame_time(p.FrameType.COMMAND)
    assert t_frame == pytest.approx(9 * 10 / 9600)
    assert host.command([1.0, 0.0], 0.0) and len(wire.frames) == 1
    assert host.command([2.0, 0.0], 0.002) and len(wire.frames) == 1  # waits
    assert host.command([3.0, 0.0], 0.004) and len(wire.frames) == 1  # replaces it
    assert host.counters['commands_conflated'] == 1
    assert not host.flush(0.009) and host.flush(t_frame + 1e-6)
    assert [f.payload.torques[0] for f in wire.frames] == [1.0, 3.0]  # 2.0 never went out
    assert host.counters['commands_sent'] == 2
    host.command([4.0, 0.0], t_frame + 0.001)  # waits behind 3.0
    host.hold(t_frame + 0.002)  # the safe stop drops it
    host.tick(1.0)
    assert 4.0 not in [f.payload.torques[0] for f in wire.frames
                       if f.kind is p.FrameType.COMMAND]  # never sent after the HOLD


def test_every_acknowledged_command_is_found_at_200_hz():
    host, wire = make()
    efforts = []
    t = 0.0
    for k in range(400):  # 2 s of commands at 200 Hz, STATE at 53.3 Hz
        t = k * 0.005
        host.command([float(k), 0.0], t)
        host.flush(t)
        if k % 4 == 3:
            seq = (k // 4) & 0xFF
            last = [f for f in wire.frames if f.kind is p.FrameType.COMMAND][-1]
            (r,) = host.feed(state_bytes(seq, ack=last.seq), t)
            efforts.append(r.effort)
    assert all(e is not None for e in efforts[1:])
    assert host.counters['commands_sent'] <= 2.0 / host.frame_time(p.FrameType.COMMAND) + 1


def test_a_state_is_dated_at_its_sample_not_at_its_receipt():
    host, _ = make()
    frame = state_bytes(0)
    (r,) = host.feed(frame, 1.0)
    assert r.age == pytest.approx(18 * 10 / 9600)  # 18.75 ms: the frame's wire time
    (r,) = host.feed(state_bytes(1) + b'\x00' * 6, 1.1)  # 6 bytes came after it
    assert r.age == pytest.approx((18 + 6) * 10 / 9600)


def test_a_slow_or_late_link_is_called_degraded():
    wire = 9600 / 10 / 18  # 53.3 Hz
    assert ServoHost.link_degraded(52.4, wire, 0.6) is None  # as measured on a quiet host
    assert ServoHost.link_degraded(None, wire, None) is None  # nothing measured yet
    slow = ServoHost.link_degraded(40.0, wire, 0.6)
    assert slow is not None and '40.0 Hz' in slow and '53.3 Hz' in slow
    late = ServoHost.link_degraded(52.4, wire, 7.5)
    assert late is not None and '7.50 ms' in late
