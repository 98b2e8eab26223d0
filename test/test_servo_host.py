"""The host side of the servo protocol with a fake clock and a fake wire: every
serial_driver row of the README's safety section, without ROS or a port."""

import math

import pytest

from uwmanip_control.core import hardware
from uwmanip_control.core.hardware import ServoMode
from uwmanip_control.core.params import defaults
from uwmanip_control.core.rejects import Rejected
from uwmanip_control.core.validation import ParameterError
from uwmanip_driver.link import protocol as p
from uwmanip_driver.supervision.driver_params import Settings, SPECS
from uwmanip_driver.supervision.servo_host import sample_instant, ServoHost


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
HOLDING = (ServoMode.HOLD, ServoMode.HOLD)
DISABLED = (ServoMode.DISABLED, ServoMode.DISABLED)
VERSION = p.encode(p.FrameType.VERSION, 0, p.Version(p.PROTOCOL_VERSION, (2, 1)))


def state_bytes(seq, ack=0, fraction=1.0, modes=TORQUE, q=(0.1, 0.2), limits=(False, False),
                estop=False, qd=(0.0, 0.0)):
    return p.encode(p.FrameType.STATE, seq, p.State(q, qd, modes, limits, estop,
                                                    False, ack, fraction))


def ready(**overrides):
    """A host on a link that came up at -1 s: the board's VERSION and a disabled STATE came,
    the operator enabled it, and a STATE at -0.97 s shows it in torque mode; wire cleared."""
    host, wire = make(**overrides)
    host.link_up(-1.0)
    host.feed(VERSION + state_bytes(250, fraction=None, modes=DISABLED), -0.99)
    assert host.enable(True, -0.98)
    host.feed(state_bytes(251, fraction=None, modes=TORQUE), -0.97)
    assert host.enable_confirmed(-0.97) is True and host.accepts_commands()
    wire.frames.clear()
    host.drain_log()
    return host, wire


def test_link_up_asks_the_version_until_it_comes_and_never_enables_on_its_own():
    host, wire = make()
    host.link_up(0.0)
    assert wire.kinds() == [p.FrameType.VERSION_REQUEST]
    host.feed(state_bytes(0, fraction=None, modes=DISABLED), 0.02)
    assert host.enable_refusal(True) == 'no VERSION from the servo board yet'
    host.tick(0.6)  # asked again while unanswered
    assert wire.kinds().count(p.FrameType.VERSION_REQUEST) == 2
    host.feed(VERSION + state_bytes(1, fraction=None, modes=DISABLED), 0.61)
    assert p.FrameType.ENABLE not in wire.kinds()  # the operator enables, nothing else
    assert host.enable(True, 0.62)  # activate
    assert wire.kinds()[-1] is p.FrameType.ENABLE and wire.frames[-1].payload.mask == 0b111
    assert not host.enabled  # sent is not enabled: the board's STATE decides
    assert 'DISABLED' in host.active_lost()  # not active until STATE shows it
    host.feed(state_bytes(2, fraction=None, modes=HOLDING), 0.63)
    assert host.enabled and host.enable_confirmed(0.63)
    host.link_up(1.0)  # unplugged and back: nothing enables it again on its own
    host.feed(VERSION + state_bytes(0, fraction=None, modes=HOLDING), 1.02)
    assert p.FrameType.ENABLE not in wire.kinds()[wire.kinds().index(p.FrameType.ENABLE) + 1:]
    assert host.enabled and not host.armed and not host.accepts_commands()
    assert 'not enabled on this link' in host.command_refusal()
    assert host.active_lost() == 'the enable ended on this link'  # the node deactivates


def test_deactivate_holds_and_ends_the_enable_and_a_disabled_channel_ends_active():
    host, wire = ready()
    assert host.active_lost() == '' and host.accepts_commands()
    assert host.deactivate(0.0) and wire.kinds()[-1] is p.FrameType.HOLD
    assert not host.armed and 'not enabled on this link' in host.command_refusal()
    with pytest.raises(Rejected):
        host.command([1.0, 1.0], 0.01)
    host, wire = ready()
    host.feed(state_bytes(252, fraction=None, modes=(ServoMode.DISABLED, ServoMode.TORQUE)),
              -0.95)  # an e-stop with estop_action disable, or a board power cycle
    assert host.active_lost() == 'the servos report joint1 DISABLED, joint2 TORQUE'
    host, wire = ready()
    host.feed(state_bytes(252, fraction=None, modes=(ServoMode.FAULT, ServoMode.HOLD)), -0.95)
    assert host.active_lost() == ''  # a servo fault holds: ~/clear_faults resumes it


def test_only_a_protocol_this_driver_does_not_speak_needs_a_person():
    host, wire = ready()
    assert host.needs_person() == ''
    host.overspeed = 'joint1 at 9 rad/s'  # latched: ~/clear_faults, not a person's restart
    assert host.needs_person() == ''
    host.feed(p.encode(p.FrameType.VERSION, 1, p.Version((3, 0), (3, 0))), -0.9)
    assert 'protocol 3.0' in host.needs_person() and not host.armed


def test_no_enable_and_no_command_before_a_version_of_this_major():
    host, wire = make()
    host.link_up(0.0)
    host.feed(state_bytes(0, fraction=None, modes=HOLDING), 0.01)
    assert not host.enable(True, 0.02)
    with pytest.raises(Rejected, match='no VERSION'):
        host.command([1.0, 1.0], 0.03)
    assert wire.kinds() == [p.FrameType.VERSION_REQUEST]
    assert host.state()[:2] == ('warn', 'no VERSION from the servo board yet')
    # A board that answers 3.0 late, after STATE frames: still never enabled or commanded.
    host.feed(p.encode(p.FrameType.VERSION, 0, p.Version((3, 0), (3, 0))), 0.05)
    assert not host.enable(True, 0.06) and host.incompatible
    assert wire.kinds() == [p.FrameType.VERSION_REQUEST]


def test_enable_is_confirmed_by_the_board_or_reported_as_ignored():
    host, wire = make()
    host.link_up(0.0)
    host.feed(VERSION + state_bytes(0, fraction=None, modes=DISABLED), 0.01)
    assert host.enable(True, 0.02) and host.enable_confirmed(0.03) is None  # waiting
    for k in range(1, 10):  # a board that ignores ENABLE: STATE goes on showing DISABLED
        host.feed(state_bytes(k, fraction=None, modes=DISABLED), 0.02 + 0.019 * k)
    host.tick(0.2)
    assert host.enable_confirmed(0.2) is False and not host.armed
    level, message, _ = host.state()
    assert level == 'error' and 'did not enable' in message
    with pytest.raises(Rejected, match='not enabled'):
        host.command([1.0, 1.0], 0.21)
    assert p.FrameType.COMMAND not in wire.kinds()


def test_commands_go_only_to_servos_the_board_shows_enabled():
    host, wire = ready()
    assert host.command([1.0, 1.0], 0.05)
    host.feed(state_bytes(252, ack=0, modes=DISABLED), 0.07)  # disabled on the board
    with pytest.raises(Rejected, match='servos are not enabled'):
        host.command([1.0, 1.0], 0.08)
    host.feed(state_bytes(253, ack=0, modes=(ServoMode.HOLD, ServoMode.FAULT)), 0.09)
    with pytest.raises(Rejected, match='FAULT'):
        host.command([1.0, 1.0], 0.10)
    host.feed(state_bytes(254, ack=0, modes=HOLDING, qd=(0.2, 0.0)), 0.11)
    with pytest.raises(Rejected, match='settling'):  # the hold has not caught the arm yet
        host.command([1.0, 1.0], 0.115)
    for k in range(10):  # a COMMAND acts on a hold, once it has settled (10 still frames)
        host.feed(state_bytes(k, ack=0, modes=HOLDING), 0.13 + 0.019 * k)
    assert host.command([1.0, 1.0], 0.4)
    assert [f.kind for f in wire.frames].count(p.FrameType.COMMAND) == 2


def test_the_arm_is_not_enabled_outside_its_limits():
    host, wire = make()
    host.link_up(0.0)
    host.feed(VERSION + state_bytes(0, q=(2.0, 0.0), fraction=None, modes=DISABLED), 0.02)
    assert 'outside its limits' in host.enable_refusal(True)
    assert not host.enable(True, 0.03)
    assert wire.kinds() == [p.FrameType.VERSION_REQUEST]  # no ENABLE: the servos stay off
    assert any('outside its limits' in text for _, text in host.drain_log())
    host.feed(state_bytes(1, q=(1.0, 0.0), fraction=None, modes=DISABLED), 0.5)
    assert host.enable(True, 0.51) and wire.frames[-1].payload.mask == 0b111


def test_torque_pushing_past_a_limit_is_refused_with_a_hold():
    host, wire = ready()
    host.feed(state_bytes(0, q=(1.95, 0.0)), 0.5)  # past joint1's 1.9 rad (limits, later)
    with pytest.raises(Rejected, match='past its limit'):
        host.command([5.0, 0.0], 0.01)
    assert wire.kinds()[-1] is p.FrameType.HOLD
    assert host.command([-5.0, 0.0], 0.02)  # back inward: sent


def test_overspeed_holds_and_refuses_commands_until_cleared():
    host, wire = ready(velocity_limits=[2.0, 6.0])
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
    host, wire = ready(servo_ids=[1, 0], torque_limits=[11.0, 28.0])
    assert host.command([100.0, -100.0], 0.0)
    assert wire.frames[-1].payload.torques == (-28.0, 11.0)
    assert host.counters['commands_clamped'] == 1 and host.counters['commands_sent'] == 1


@pytest.mark.parametrize('torques,reason', [([1.0], 'wrong_length'),
                                            ([math.nan, 0.0], 'non_finite'),
                                            ([0.0, math.inf], 'non_finite')])
def test_bad_commands_are_refused_and_counted(torques, reason):
    host, wire = ready()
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
    host, wire = ready(command_timeout=0.1, heartbeat_period=0.1)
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
    host, wire = ready(heartbeat_period=0.1, command_timeout=10.0)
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


def test_effort_is_the_acknowledged_command_or_the_boards_hold_torque():
    host, _ = ready()
    host.command([2.0, 1.0], 0.1)  # seq 0
    host.command([4.0, 3.0], 0.11)  # seq 1
    (r,) = host.feed(state_bytes(0, ack=1, fraction=0.5), 0.12)
    assert r.effort == pytest.approx([3.0, 2.0], abs=2e-3)
    (r,) = host.feed(state_bytes(1, ack=1, modes=(ServoMode.HOLD, ServoMode.TORQUE)), 0.14)
    assert r.effort is None  # one channel holds, and the board has not said with what
    hold = p.encode(p.FrameType.HOLD_TORQUE, 0, p.HoldTorque((5.0, -1.0)))
    for k in range(2, 12):  # ten still frames: the hold has settled
        (r,) = host.feed(hold + state_bytes(k, ack=1, modes=HOLDING), 0.16 + 0.02 * k)
        assert r.effort == pytest.approx([5.0, -1.0], abs=2e-3)  # the drives' own loops
    host.command([4.0, 3.0], 0.5)  # seq 2: torque mode again, from the hold
    (r,) = host.feed(state_bytes(12, ack=2, fraction=0.5), 0.52)
    assert r.effort == pytest.approx([0.5 * 4.0 + 0.5 * 5.0, 0.5 * 3.0 - 0.5 * 1.0], abs=2e-3)
    (r,) = host.feed(state_bytes(13, ack=2, modes=DISABLED), 0.54)
    assert r.effort == [0.0, 0.0]  # a disabled servo applies nothing
    (r,) = host.feed(state_bytes(14, ack=1, fraction=None), 0.56)
    assert r.effort is None  # no command acknowledged yet (power-up)
    (r,) = host.feed(state_bytes(15, ack=200), 0.58)  # never sent: unknown
    assert r.effort is None


def test_a_failed_write_is_not_remembered_as_sent():
    host, wire = ready()
    wire.up = False
    assert not host.command([1.0, 1.0], 0.05)
    wire.up = True
    (r,) = host.feed(state_bytes(0, ack=0), 0.06)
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
    host, wire = ready()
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
    with pytest.raises(Rejected, match='protocol 1.0'):
        host.command([1.0, 1.0], 0.02)
    assert host.rejects.counts['not_accepting'] == 1
    assert not host.enable(True, 0.03) and not host.enabled  # never enabled
    assert wire.kinds() == [p.FrameType.VERSION_REQUEST]
    assert host.state()[0] == 'error' and any(lvl == 'error' for lvl, _ in host.drain_log())


def test_estop_and_release_frames_and_the_latched_flag():
    host, wire = make(estop_action='disable')
    assert host.estop(0.0) and host.release(0.1)
    assert wire.kinds()[-2:] == [p.FrameType.ESTOP, p.FrameType.RELEASE]
    assert wire.frames[-2].payload.action is p.EstopAction.DISABLE
    (r,) = host.feed(state_bytes(0, estop=True, limits=(False, True),
                                 modes=(ServoMode.HOLD, ServoMode.HOLD)), 0.2)
    assert r.limits == (False, True)
    level, message, values = host.state()
    assert values['estop_latched'] and values['joint2_limit'] and level == 'warn'


def test_calibration_maps_servo_angles_to_the_joint_convention_both_ways():
    host, wire = ready(position_offsets=[0.5, -0.25], directions=[-1, 1], gripper_offset=0.2,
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
    host.link_up(0.0)
    host.feed(VERSION + p.encode(p.FrameType.STATUS, 0, p.Status((2, 2, 0), (0, 0, 0), 0.3,
                                                                 0)), 0.0)
    host.feed(p.encode(p.FrameType.STATE, 0, p.State((0.12, -0.05), (0.0, 0.0), HOLDING,
                                                     applied_fraction=None)), 0.0)
    zero = host.zero(0.01)
    assert zero['position_offsets'] == pytest.approx([0.12, -0.05], abs=1e-5)
    assert zero['gripper_offset'] == pytest.approx(0.3)
    host.enable(True, 0.015)
    for k in range(1, 11):  # the hold settles
        host.feed(p.encode(p.FrameType.STATE, k, p.State((0.12, -0.05), (0.0, 0.0), HOLDING,
                                                         applied_fraction=None)), 0.02 * k)
    host.command([0.0, 0.0], 0.21)
    with pytest.raises(Rejected, match='torque is being commanded'):
        host.zero(0.22)
    assert host.rejects.counts['zero_while_commanding'] == 1


def test_commands_faster_than_the_wire_are_conflated_never_queued():
    """At 9600 bps a COMMAND is 9.4 ms on the wire: a second within that waits, a third
    replaces it, and the newest goes out once the wire is free."""
    host, wire = ready()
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
    host, wire = ready()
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


def test_a_read_the_host_made_late_does_not_bring_the_next_samples_closer_than_the_wire():
    """On the serial chain a STATE was dated 1.0-1.7 ms after the one before (a late read
    then one on time), and the unfiltered TDE made it a torque step of 12 N m."""
    host, _ = make()
    frame_time = 18 * 10 / 9600
    shortest = frame_time * (1.0 - hardware.UART_BAUD_TOLERANCE)
    late = 0.040  # [s] the reader's delay on frame 10
    true = [1.0 + k * frame_time for k in range(120)]  # the board's sample instants
    dated = []
    for k, t in enumerate(true):
        read = t + frame_time + (late if k == 10 else 0.0)
        (r,) = host.feed(state_bytes(k & 0xFF), read)
        dated.append(read - r.age)
    gaps = [b - a for a, b in zip(dated, dated[1:])]
    assert min(gaps) >= shortest - 1e-12  # never closer than the wire carries frames
    assert all(d >= t - 1e-12 for d, t in zip(dated, true))  # never before the sample
    assert dated[10] == pytest.approx(true[10] + late)  # what the late read could know
    # ... and back on the receipt's date by 3 % of a frame per frame:
    back = 10 + math.ceil(late / (frame_time - shortest)) + 1
    assert dated[back:] == pytest.approx(true[back:], abs=1e-12)
    assert dated[:10] == pytest.approx(true[:10], abs=1e-12)  # on time: the receipt's date


def test_lost_states_widen_the_shortest_interval_by_their_count():
    host, _ = make()
    frame_time = 18 * 10 / 9600
    (r0,) = host.feed(state_bytes(7), 1.0)
    (r1,) = host.feed(state_bytes(10), 1.2)  # 8 and 9 lost on the wire, read late
    assert (1.2 - r1.age) - (1.0 - r0.age) == pytest.approx(0.2)  # the receipt's date
    assert sample_instant(0.5, 0.49, 3, 9600) == pytest.approx(
        0.49 + 3 * frame_time * (1.0 - hardware.UART_BAUD_TOLERANCE))
    assert sample_instant(0.9, 0.49, 3, 9600) == 0.9


def test_a_slow_or_late_link_is_called_degraded():
    wire = 9600 / 10 / 18  # 53.3 Hz
    assert ServoHost.link_degraded(52.4, wire, 0.6) is None  # as measured on a quiet host
    assert ServoHost.link_degraded(None, wire, None) is None  # nothing measured yet
    slow = ServoHost.link_degraded(40.0, wire, 0.6)
    assert slow is not None and '40.0 Hz' in slow and '53.3 Hz' in slow
    late = ServoHost.link_degraded(52.4, wire, 7.5)
    assert late is not None and '7.50 ms' in late


def test_a_state_that_jumped_further_than_the_actuators_move_is_refused():
    """A STATE 1.2 rad away from its neighbours (64 rad/s over one 18.75 ms frame, with
    velocity 0) is not published; three in a row are a real jump: taken, HOLD, a fault."""
    host, wire = ready()
    t = 0.1
    for k in range(5):
        assert len(host.feed(state_bytes(k, q=(0.1 + 0.001 * k, 0.2)), t)) == 1
        t += 0.01875
    assert host.feed(state_bytes(5, q=(1.3, 0.2)), t) == []
    assert host.counters['implausible_states'] == 1
    (r,) = host.feed(state_bytes(6, q=(0.106, 0.2)), t + 0.01875)
    assert r.q[0] == pytest.approx(0.106, abs=1e-5) and host.position_jump is None
    t += 0.0375
    for k in range(7, 10):  # the encoder really moved (re-homed): stays 1.2 rad away
        out = host.feed(state_bytes(k, q=(1.3, 0.2)), t)
        t += 0.01875
    assert len(out) == 1 and host.position_jump and wire.kinds()[-1] is p.FrameType.HOLD
    with pytest.raises(Rejected, match='jumped'):
        host.command([0.0, 0.0], t)
    assert host.state()[0] == 'error'
    host.clear_faults(t)
    host.feed(state_bytes(10, q=(1.3, 0.2)), t + 0.02)
    assert host.command([0.0, 0.0], t + 0.03)


def test_the_boards_own_estop_is_the_systems_and_a_lost_one_is_sent_again():
    host, wire = ready()
    host.feed(state_bytes(0, estop=True, modes=HOLDING), 0.1)  # its own stop button
    assert host.take_board_estop() and not host.take_board_estop()  # once per stop
    assert host.board_estop and host.stop_latched
    with pytest.raises(Rejected, match='emergency stop'):
        host.command([1.0, 1.0], 0.11)
    assert 'emergency stop' in host.enable_refusal(True)
    host.estop(0.12)  # the node's latch takes it: ESTOP (harmless, the board has one)
    host.release(0.5)
    # STATEs sampled before RELEASE arrived still show the stop: no new event in the grace
    host.feed(state_bytes(1, estop=True, modes=HOLDING), 0.52)
    assert not host.take_board_estop()
    for k in range(2, 13):  # (the hold settles: 10 still frames)
        host.feed(state_bytes(k, modes=HOLDING), 0.54 + 0.019 * k)
    assert host.command([1.0, 1.0], 0.8)
    # A board power-cycled during a stop comes back with none: ESTOP again, never ENABLE.
    host.estop(1.0)
    n_enable = wire.kinds().count(p.FrameType.ENABLE)
    host.feed(state_bytes(3, modes=DISABLED, fraction=None), 1.5)
    assert wire.kinds()[-1] is p.FrameType.ESTOP and host.counters['estops_resent'] == 1
    assert wire.kinds().count(p.FrameType.ENABLE) == n_enable
    host.link_up(2.0)  # and a link that comes back during a stop sends it at once
    assert wire.kinds()[-2:] == [p.FrameType.VERSION_REQUEST, p.FrameType.ESTOP]


def test_a_state_rate_the_wire_cannot_carry_is_an_error():
    wire = 9600 / 10 / 18
    assert ServoHost.rate_impossible(53.0, wire, 9600) is None
    assert ServoHost.rate_impossible(None, wire, 9600) is None
    why = ServoHost.rate_impossible(1877.0, wire, 9600)
    assert why and '1877 Hz' in why and 'baud' in why


def test_calibration_changes_only_with_the_arm_at_rest_and_zero_not_in_motion():
    """ros2 param set position_offsets / directions under a running loop moved the arm by
    the change (0.31 and 0.61 rad); a zero taken while a disabled joint swung was wrong."""
    host, _ = ready()
    moved = dict(defaults(SPECS), position_offsets=[0.3, 0.0])
    host.command([1.0, 1.0], 0.0)
    assert 'torque is being commanded' in host.change_refusal(Settings(moved), 0.01)
    flipped = dict(defaults(SPECS), directions=[-1, 1])
    assert 'directions' in host.change_refusal(Settings(flipped), 0.01)
    gains = dict(defaults(SPECS), command_timeout=0.2)  # not calibration: any time
    assert host.change_refusal(Settings(gains), 0.01) == ''
    host.feed(state_bytes(0, modes=DISABLED, qd=(1.0, 0.0)), 1.0)  # swinging, disabled
    assert 'moves at 1.000 rad/s' in host.change_refusal(Settings(moved), 1.0)
    with pytest.raises(Rejected, match='moves'):
        host.zero(1.0)
    host.feed(state_bytes(1, modes=DISABLED, q=(0.1, 0.2)), 1.02)
    assert host.change_refusal(Settings(moved), 1.02) == ''


def test_a_servo_of_protocol_2_0_is_refused_for_lack_of_hold_torque():
    host, wire = make()
    host.link_up(0.0)
    host.feed(p.encode(p.FrameType.VERSION, 0, p.Version((2, 0), (2, 0))) +
              state_bytes(0, fraction=None, modes=DISABLED), 0.01)
    assert host.incompatible and 'HOLD_TORQUE' in host.incompatible
    assert not host.enable(True, 0.02) and wire.kinds() == [p.FrameType.VERSION_REQUEST]
