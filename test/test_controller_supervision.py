"""The controller's supervision layer with a fake clock: every controller row of the README's
safety section, without ROS."""

import math

import numpy as np
import pytest

from uwmanip_control.core.params import defaults
from uwmanip_control.core.rejects import Rejected, RejectLog
from uwmanip_control.supervision.controller_params import Settings, SPECS
from uwmanip_control.supervision.controller_supervisor import ControllerSupervisor
from uwmanip_control.supervision.feedback import FeedbackMonitor

NAMES = ['joint1', 'joint2']


TORQUE = {'joint1': 'TORQUE', 'joint2': 'TORQUE'}


def make(arm_ready: bool = True, **overrides) -> ControllerSupervisor:
    """A supervisor; ``arm_ready``: the arm side has said no stop is latched and torque acts.

    The default (Table 3) gains are for 1 kHz: at the periods these tests sample with the
    check may call them unstable, which only its own test is about.
    """
    values = defaults(SPECS)
    values['allow_unstable_gains'] = True
    values.update(overrides)
    sup = ControllerSupervisor(Settings(values))
    if arm_ready:
        sup.set_estop(False, known=True)
        sup.on_servo_modes(TORQUE, True)
    return sup


class Clock:
    """Steady time [s] and stamps [s] advanced by hand."""

    def __init__(self) -> None:
        self.now = 100.0
        self.stamp = 10.0

    def advance(self, dt: float) -> None:
        self.now += dt
        self.stamp += dt


def sample(sup, clock, q=(0.0, 0.0), qd=(0.0, 0.0), effort=(), dt=0.001, names=NAMES):
    clock.advance(dt)
    return sup.on_joint_state(names, list(q), list(qd), list(effort), clock.stamp, clock.now)


def reference(sup, clock, p, v=(0.0, 0.0), a=(0.0, 0.0), names=NAMES, stamp=None):
    return sup.on_reference(names, [(list(p), list(v), list(a), 0.0)],
                            clock.stamp if stamp is None else stamp, clock.now, clock.stamp)


def test_before_any_reference_it_holds_where_the_arm_is():
    sup, clock = make(), Clock()
    step = sample(sup, clock, q=(0.3, -0.2), effort=(4.0, 1.0))
    assert step.p == [0.3, -0.2] and step.v == [0.0, 0.0] and step.a == [0.0, 0.0]
    assert step.out.e == [0.0, 0.0]


def test_feedback_loss_stops_commanding_reports_error_and_resumes_from_the_measured_torque():
    sup, clock = make(feedback_timeout=0.1), Clock()
    reference(sup, clock, (1.0, 0.5))
    for _ in range(20):
        assert sample(sup, clock, q=(1.0, 0.5), effort=(12.0, 2.0)) is not None
    assert sup.state()[0] == 'ok'
    clock.now += 0.05
    assert not sup.tick(clock.now)  # within the timeout
    clock.now += 0.06
    assert sup.tick(clock.now)  # silent for 0.11 s > 0.1 s: lost, once
    assert not sup.tick(clock.now + 1.0)
    assert sup.state() == ('error', 'no joint_states: not commanding')
    assert sup.counts()['feedback_timeouts'] == 1
    assert any(level == 'error' for level, _ in sup.drain_log())
    # Feedback returns holding 12 / 2 N m with e = e_dot = 0; the arm side's word from
    # before the silence is not taken, so the sample waits for it to speak again, and the
    # first command is then exactly the held torque.
    reference(sup, clock, (1.0, 0.5))
    assert sample(sup, clock, q=(1.0, 0.5), effort=(12.0, 2.0), dt=0.3) is None
    sup.on_servo_modes(TORQUE, True)
    step = sup.retry(clock.now)
    assert step.out.tau == pytest.approx([12.0, 2.0], abs=1e-12)
    assert step.out.restarted and sup.state()[0] == 'ok'


def test_after_a_loss_of_feedback_the_arm_sides_old_word_is_not_taken():
    """The driver dies in torque mode and a new one starts: its samples can come before its
    word (another topic, matched on its own), and the word the controller holds is the dead
    driver's.  No command until the arm side speaks again, and then its word decides: the
    new driver holds, not enabled on this link, so still none; once enabled, the law starts."""
    sup, clock = make(feedback_timeout=0.1), Clock()
    for _ in range(20):
        assert sample(sup, clock, q=(1.0, 0.5), effort=(12.0, 2.0)) is not None
    clock.now += 0.2
    assert sup.tick(clock.now)
    for _ in range(5):  # the new driver's samples, before its word
        assert sample(sup, clock, q=(1.0, 0.5), effort=(12.0, 2.0), dt=0.02) is None
    assert any('has not spoken (servo_modes) since joint_states were lost' in text
               for _, text in sup.drain_log())
    sup.on_servo_modes({'joint1': 'HOLD', 'joint2': 'HOLD'}, False, 'not enabled on this link')
    assert sup.retry(clock.now) is None
    assert sample(sup, clock, q=(1.0, 0.5), effort=(12.0, 2.0), dt=0.02) is None
    sup.on_servo_modes({'joint1': 'HOLD', 'joint2': 'HOLD'}, True)
    step = sup.retry(clock.now)
    assert step is not None and step.out.tau == pytest.approx([12.0, 2.0], abs=1e-12)
    # Without the arm side's state (a simulator that publishes none) nothing waits for it.
    free, clock = make(arm_ready=False, feedback_timeout=0.1, require_arm_state=False), Clock()
    assert sample(free, clock, effort=(1.0, 1.0)) is not None
    clock.now += 0.2
    assert free.tick(clock.now)
    assert sample(free, clock, effort=(1.0, 1.0), dt=0.02) is not None


def test_reference_loss_comes_to_rest_without_a_step_and_warns():
    sup, clock = make(reference_timeout=0.2, reference_horizon=0.05), Clock()
    # The point is stamped at the first sample, where the arm is: the join from it is nil.
    reference(sup, clock, (0.5, 0.1), v=(1.0, 0.0), a=(0.0, 0.0), stamp=clock.stamp + 0.01)
    trace = [sample(sup, clock, q=(0.5, 0.1), qd=(1.0, 0.0), dt=0.01)]
    trace += [sample(sup, clock, q=(0.5, 0.1), dt=0.01) for _ in range(39)]
    p = np.array([s.p for s in trace])
    v = np.array([s.v for s in trace])
    assert trace[0].v == [1.0, 0.0] and trace[0].p[0] == pytest.approx(0.5)
    # No runaway and no snap: at 1 rad/s the rest's time constant is shortened from the
    # horizon to 0.015 s, so it travels 2 |v| tau = reference_stop_distance (0.03 rad).
    assert p[-1, 0] == pytest.approx(0.53, abs=1e-6) and abs(v[-1, 0]) < 1e-6
    assert np.max(np.abs(np.diff(p[:, 0]))) <= 0.01 + 1e-12  # never more than v dt a step
    assert np.all(np.diff(p[:, 0]) >= 0.0) and np.all(np.diff(v[:, 0]) <= 1e-12)
    assert sup.state() == ('warn', 'reference timed out: holding the last point')
    assert sup.counts()['reference_timeouts'] == 1


@pytest.mark.parametrize('v0, a0', [(1.0, 5.0), (6.0, -100.0), (0.55, 0.6), (0.0, 100.0)])
def test_a_stream_that_stops_stops_the_reference_within_the_stop_distance(v0, a0):
    """Whatever the speed, the acceleration, the horizon and the preview (issue 21, item 5)."""
    sup, clock = make(reference_timeout=3600.0, reference_horizon=1.0,
                      reference_lead_time=[0.5, 0.5]), Clock()
    reference(sup, clock, (0.0, 0.0), v=(v0, -v0), a=(a0, a0), stamp=clock.stamp + 0.01)
    sample(sup, clock, qd=(v0, -v0), dt=0.01)  # at the point: no join
    for _ in range(299):
        step = sample(sup, clock, dt=0.01)  # 3 s of silence
        assert max(abs(x) for x in step.p) <= 0.03 + 1e-9
        assert max(abs(x) for x in step.out.e) <= 0.03 + 1e-9  # the preview's too
    assert abs(step.v[0]) < 1e-6


def test_a_stream_that_resumes_is_joined_without_a_step():
    """Joined at join_speed (0.3 rad/s) and join_acceleration (1 rad/s^2) at most."""
    sup, clock = make(reference_timeout=0.1, blend_time=0.2), Clock()
    reference(sup, clock, (0.3, 0.3))
    for _ in range(30):
        last = sample(sup, clock, q=(0.3, 0.3), dt=0.01)
    assert sup.reference.timed_out
    reference(sup, clock, (0.8, 0.3))  # a restarted trajectory node, 0.5 rad away
    steps = [sample(sup, clock, q=(0.3, 0.3), dt=0.01) for _ in range(500)]
    p = np.array([last.p[0]] + [s.p[0] for s in steps])
    v = np.array([last.v[0]] + [s.v[0] for s in steps])
    assert abs(p[1] - p[0]) < 0.01 * 0.3 + 1e-9  # no step
    assert p[-1] == pytest.approx(0.8, abs=1e-6)  # joined the new stream
    assert np.max(np.abs(v)) <= 0.3 + 1e-9 and np.max(np.abs(np.diff(v))) <= 0.01 + 1e-9
    assert np.max(np.abs(np.diff(p))) <= 0.3 * 0.01 + 1e-9


def test_stale_future_and_implausible_points_are_refused_and_counted():
    sup, clock = make(reference_timeout=0.5), Clock()
    assert not reference(sup, clock, (0.1, 0.1), v=(1.0, 0.0), stamp=clock.stamp - 100.0)
    assert not reference(sup, clock, (0.1, 0.1), stamp=clock.stamp + 5.0)
    assert not reference(sup, clock, (1e9, 0.0))
    assert not reference(sup, clock, (0.0, 0.0), v=(1e308, 0.0))
    assert not reference(sup, clock, (0.0, 0.0), a=(0.0, 1e4))
    c = sup.counts()
    assert c['rejected_reference_stale'] == 1 and c['rejected_reference_future'] == 1
    assert c['rejected_reference_implausible'] == 3 and not sup.has_reference
    assert reference(sup, clock, (0.1, 0.1), stamp=clock.stamp - 0.4)  # old but not stale


def test_one_sample_stamped_in_the_future_cannot_stop_the_loop():
    sup, clock = make(), Clock()
    assert sample(sup, clock) is not None
    clock.advance(0.001)
    bad = sup.on_joint_state(NAMES, [0.0, 0.0], [0.0, 0.0], [], clock.stamp + 1e6, clock.now,
                             clock.stamp)
    assert bad is None and sup.counts()['rejected_future_stamp'] == 1
    assert all(sup.on_joint_state(NAMES, [0.0, 0.0], [0.0, 0.0], [], clock.stamp + k * 0.001,
                                  clock.now, clock.stamp + k * 0.001) is not None
               for k in range(1, 20))


def test_an_oversize_message_is_counted_and_leaves_the_loop_running():
    sup, clock = make(), Clock()
    assert sample(sup, clock) is not None
    sup.refuse_oversize(1_500_000, clock.now)
    assert sup.counts()['rejected_oversize'] == 1
    assert any('1500000 bytes' in text for _, text in sup.drain_log())
    clock.advance(0.001)
    assert sample(sup, clock) is not None


@pytest.mark.parametrize('effort', [(1e9, 0.0), (math.nan, 0.0), (0.0, -math.inf)])
def test_an_implausible_effort_is_counted_and_the_own_command_used(effort):
    sup, clock = make(), Clock()
    sample(sup, clock, effort=(2.0, 1.0))
    step = sample(sup, clock, effort=effort)
    assert step is not None and all(abs(x) <= 28.0 for x in step.out.tau)
    assert sup.counts()['rejected_effort_implausible'] == 1


@pytest.mark.parametrize('kwargs,reason', [
    ({'names': ['joint1']}, 'unknown_joint_names'),
    ({'names': ['joint1', 'gripper']}, 'unknown_joint_names'),
    ({'names': ['joint1', 'joint1']}, 'unknown_joint_names'),
    ({'q': (0.1,)}, 'wrong_length'),
    ({'qd': (0.0, 0.0, 0.0)}, 'wrong_length'),
    ({'effort': (1.0,)}, 'wrong_length'),
    ({'q': (math.nan, 0.0)}, 'non_finite'),
    ({'qd': (0.0, math.inf)}, 'non_finite'),
    ({'dt': 0.0}, 'stale_stamp'),
    ({'dt': -0.01}, 'stale_stamp'),
])
def test_malformed_joint_states_are_rejected_and_counted_by_reason(kwargs, reason):
    sup, clock = make(), Clock()
    assert sample(sup, clock) is not None
    assert sample(sup, clock, **kwargs) is None
    assert sup.counts()[f'rejected_{reason}'] == 1 and sup.rejects.total == 1


def test_extra_joints_in_any_order_are_mapped_by_name():
    sup, clock = make(), Clock()
    step = sample(sup, clock, names=['gripper', 'joint2', 'joint1'], q=(9.0, 0.3, 0.2),
                  qd=(0.0, 0.0, 0.0))
    assert step.p == [0.2, 0.3]


@pytest.mark.parametrize('kwargs,reason', [
    ({'names': ['a', 'b']}, 'reference_joint_names'),
    ({'p': (0.1,)}, 'reference_length'),
    ({'p': (math.nan, 0.0)}, 'reference_non_finite'),
    ({'p': (0.0, 0.0), 'v': (math.inf, 0.0)}, 'reference_non_finite'),
])
def test_malformed_references_are_rejected_and_counted(kwargs, reason):
    sup, clock = make(), Clock()
    p = kwargs.pop('p', (0.0, 0.0))
    assert not reference(sup, clock, p, **kwargs)
    assert sup.counts()[f'rejected_{reason}'] == 1 and not sup.has_reference


def test_a_trajectory_without_points_is_rejected():
    sup, clock = make(), Clock()
    assert not sup.on_reference(NAMES, [], 1.0, clock.now, clock.stamp)
    assert sup.counts()['rejected_reference_empty'] == 1


def test_the_copy_from_the_second_subscription_is_applied_once():
    sup, clock = make(), Clock()
    assert reference(sup, clock, (0.2, 0.2), stamp=clock.stamp)
    assert not reference(sup, clock, (0.2, 0.2), stamp=clock.stamp)
    assert sup.rejects.total == 0


def ramp(times=(0.0, 0.01, 0.02), q0=(0.1, -0.1), v=(1.0, 0.5)):
    """The points of a JointTrajectory on a ramp: (p, v, a, time_from_start) each."""
    return [([q0[0] + v[0] * t, q0[1] + v[1] * t], list(v), [0.0, 0.0], t) for t in times]


def test_a_message_of_several_points_is_followed_through_them():
    # join_from_arm off: the points are taken as they are (no join from the arm's hold).
    sup, clock = make(join_from_arm=False), Clock()
    assert sup.on_reference(NAMES, ramp(), clock.stamp + 0.001, clock.now, clock.stamp)
    assert sup.reference.point.stamp == pytest.approx(clock.stamp + 0.021)
    steps = [sample(sup, clock) for _ in range(20)]  # samples at +0.001 ... +0.020
    for k, step in enumerate(steps):  # the quintic between points: the ramp itself
        assert step.p == pytest.approx([0.1 + 1.0 * k * 0.001, -0.1 + 0.5 * k * 0.001])
        assert step.v == pytest.approx([1.0, 0.5])
    assert sup.rejects.total == 0


@pytest.mark.parametrize('bad, reason', [
    (lambda pts: [pts[0], pts[2], pts[1]], 'reference_time'),
    (lambda pts: pts[:2] + [([math.nan, 0.0],) + pts[2][1:]], 'reference_non_finite'),
    (lambda pts: pts[:2] + [([0.1],) + pts[2][1:]], 'reference_length'),
])
def test_one_bad_point_refuses_the_whole_message(bad, reason):
    sup, clock = make(join_from_arm=False), Clock()
    assert not sup.on_reference(NAMES, bad(ramp()), clock.stamp, clock.now, clock.stamp)
    assert sup.counts()[f'rejected_{reason}'] == 1
    assert sup.reference.point is None  # nothing of it applied
    step = sample(sup, clock, q=(0.3, -0.2))
    assert step.p == [0.3, -0.2]  # still held where the arm is


def test_the_copy_of_a_message_of_several_points_is_applied_once():
    sup, clock = make(join_from_arm=False), Clock()
    assert sup.on_reference(NAMES, ramp(), clock.stamp, clock.now, clock.stamp)
    assert not sup.on_reference(NAMES, ramp(), clock.stamp, clock.now, clock.stamp)
    assert sup.rejects.total == 0 and sup.reference.point.stamp == pytest.approx(clock.stamp
                                                                                 + 0.02)


def test_a_reference_stamped_zero_takes_the_node_clock():
    sup, clock = make(), Clock()
    assert reference(sup, clock, (0.2, 0.2), stamp=0.0)
    assert sup.reference.point.stamp == clock.stamp


def test_a_non_finite_law_output_is_never_published():
    sup, clock = make(), Clock()
    reference(sup, clock, (1e308, -1e308), v=(1e308, -1e308))
    steps = [sample(sup, clock) for _ in range(5)]
    published = [s for s in steps if s is not None]
    assert all(math.isfinite(x) for s in published for x in s.out.tau)
    refused = sup.counts().get('rejected_non_finite_output', 0)
    assert refused + len(published) == 5


def test_stop_means_no_further_commands():
    sup, clock = make(), Clock()
    assert sample(sup, clock) is not None
    sup.stop()
    assert sample(sup, clock) is None
    assert sup.state()[0] == 'error'


def test_changing_joints_builds_a_new_law_and_forgets_the_reference():
    sup, clock = make(), Clock()
    reference(sup, clock, (0.4, 0.4))
    sample(sup, clock)
    values = defaults(SPECS)
    values['joints'] = ['shoulder', 'elbow']
    sup.apply(Settings(values))
    assert not sup.has_reference
    assert sample(sup, clock) is None  # the old names no longer fit
    # and the arm side's modes name the old joints: nothing is commanded until they fit
    assert sample(sup, clock, names=['shoulder', 'elbow']) is None
    sup.on_servo_modes({'shoulder': 'TORQUE', 'elbow': 'HOLD'}, True)
    assert sample(sup, clock, names=['shoulder', 'elbow']) is not None


def test_a_gain_change_is_bumpless():
    sup, clock = make(), Clock()
    reference(sup, clock, (0.5, 0.2))
    for _ in range(50):
        last = sample(sup, clock, q=(0.45, 0.19), effort=())
    values = defaults(SPECS)
    values['law'] = 'smc'
    sup.apply(Settings(values))
    first = sample(sup, clock, q=(0.45, 0.19))
    assert first.out.tau == pytest.approx(last.out.tau, abs=1e-9)


def test_rejection_logs_are_throttled_per_reason():
    log = RejectLog(period=2.0)
    assert log.record(Rejected('x', 'a'), 0.0) is not None
    assert log.record(Rejected('x', 'a'), 1.0) is None
    assert log.record(Rejected('y', 'b'), 1.0) is not None
    assert log.record(Rejected('x', 'a'), 2.5) is not None
    assert log.counts == {'x': 3, 'y': 1} and log.total == 4


def test_a_long_rejection_detail_is_cut():
    err = Rejected('r', 'n' * 10_000)
    assert len(err.detail) <= 200


def test_feedback_monitor_reports_loss_and_resumption_once():
    fb = FeedbackMonitor(0.1)
    assert not fb.check(0.0)  # nothing seen yet: nothing to lose
    assert not fb.sample(0.0)
    assert fb.check(0.2) and not fb.check(0.3)
    assert fb.sample(0.4) and not fb.sample(0.41)
    assert fb.timeouts == 1


def test_the_first_command_starts_from_the_torque_the_arm_holds():
    sup, clock = make(), Clock()
    reference(sup, clock, (1.0, 0.5))
    step = sample(sup, clock, q=(1.0, 0.5), effort=(5.0, 1.0))
    assert step.out.tau == pytest.approx([5.0, 1.0], abs=1e-12)  # e = e_dot = 0: no kick


def test_a_new_law_after_a_joints_change_starts_from_the_measured_torque():
    sup, clock = make(), Clock()
    for _ in range(10):
        sample(sup, clock, q=(0.2, 0.1), effort=(3.0, 0.5))
    values = defaults(SPECS)
    values['joints'] = ['shoulder', 'elbow']
    sup.apply(Settings(values))
    sup.on_servo_modes({'shoulder': 'TORQUE', 'elbow': 'TORQUE'}, True)
    reference(sup, clock, (0.2, 0.1), names=['shoulder', 'elbow'])
    step = sample(sup, clock, q=(0.2, 0.1), effort=(9.0, 2.1), names=['shoulder', 'elbow'])
    assert step.out.tau == pytest.approx([9.0, 2.1], abs=1e-12)


@pytest.mark.parametrize('q,qd', [((1e9, 0.0), (0.0, 0.0)), ((0.0, 0.0), (0.0, 1e6))])
def test_an_implausible_state_is_refused_and_counted(q, qd):
    sup, clock = make(), Clock()
    assert sample(sup, clock, q=q, qd=qd) is None
    assert sup.counts()['rejected_implausible_state'] == 1


def test_an_emergency_stop_stops_commanding_and_resumes_from_the_measured_torque():
    sup, clock = make(feedback_timeout=0.1), Clock()
    reference(sup, clock, (1.0, 0.5))
    for _ in range(20):
        assert sample(sup, clock, q=(1.0, 0.5), effort=(12.0, 2.0)) is not None
    sup.set_estop(True)
    for _ in range(300):  # 0.3 s of samples: none commanded, no feedback timeout
        assert sample(sup, clock, q=(1.0, 0.5), effort=(9.0, 2.1)) is None
        assert not sup.tick(clock.now)
    assert sup.state() == ('warn', 'emergency stop: not commanding')
    assert sup.counts()['estops'] == 1 and sup.counts()['feedback_timeouts'] == 0
    sup.set_estop(False)
    step = sample(sup, clock, q=(1.0, 0.5), effort=(9.0, 2.1))
    # The servos held 9.0 / 2.1 N m: the first command is that torque (plus Mbar u ~ 0).
    assert step.out.tau == pytest.approx([9.0, 2.1], abs=0.05)
    assert any('emergency stop over' in text for _, text in sup.drain_log())


def test_the_estop_latch_ends_only_on_release_while_not_demanded():
    from uwmanip_control.core.estop import EstopLatch
    latch = EstopLatch()
    assert latch.on_demand(True) == 'engaged' and latch.active
    assert latch.on_demand(True) is None and latch.engagements == 1
    ok, why = latch.release()
    assert not ok and 'still true' in why and latch.active
    latch.on_demand(False)
    assert latch.active  # never ends by itself
    assert latch.release()[0] and not latch.active
    assert latch.trigger('service') == 'engaged' and latch.release()[0]
    assert latch.engagements == 2


def test_a_reference_beyond_the_soft_limits_is_clamped_and_counted():
    sup, clock = make(position_limits=[-1.0, 1.0, -2.0, 2.0]), Clock()
    reference(sup, clock, (1.5, 0.2), v=(0.4, 0.1))
    for _ in range(600):  # 6 s: the join from the arm is over
        step = sample(sup, clock, q=(0.9, 0.2), effort=(1.0, 0.0), dt=0.01)
    assert step.p[0] == 1.0 and step.v[0] == 0.0 and step.p[1] == pytest.approx(0.23, abs=0.01)
    assert sup.counts()['reference_clamped'] > 0


def test_the_command_count_carries_the_stamp_of_the_newest_commanded_sample():
    """A recorder counts the commands between two readings exactly by this stamp."""
    sup, clock = make(), Clock()
    assert 'commands_last_stamp_ns' not in sup.counts()  # no command yet
    for _ in range(3):
        assert sample(sup, clock) is not None
    stamp = clock.stamp
    assert sup.counts()['commands'] == 3
    assert sup.counts()['commands_last_stamp_ns'] == round(stamp * 1e9)
    clock.advance(0.001)  # a refused sample commands nothing and leaves the stamp
    assert sup.on_joint_state(NAMES, [0.0], [0.0], [], clock.stamp, clock.now) is None
    assert sup.counts()['commands'] == 3
    assert sup.counts()['commands_last_stamp_ns'] == round(stamp * 1e9)


@pytest.mark.parametrize('max_age,wall', [(0.1, True), (0.0, True), (0.1, False)])
def test_a_backlog_left_by_a_stalled_host_is_skipped_not_answered_late(max_age, wall):
    """Samples 20 ms apart, each 20 ms old at receipt (the link); then the host stalls 0.5 s
    and receives the 25 samples it missed at once, plus a fresh one.  Those older than
    max_sample_age get no command and leave the law alone; the first young one restarts TDE
    (the gap since the last answered sample exceeds feedback_timeout).  max_sample_age 0,
    or no wall clock (use_sim_time), answers every one as before."""
    sup, clock = make(feedback_timeout=0.2, max_sample_age=max_age), Clock()
    reference(sup, clock, (1.0, 0.5))

    def receive(stamp: float, wall_now: float):
        return sup.on_joint_state(NAMES, [1.0, 0.5], [0.0, 0.0], [12.0, 2.0], stamp,
                                  clock.now, clock.stamp, wall_now if wall else None)
    for _ in range(10):
        clock.advance(0.02)
        assert receive(clock.stamp, clock.stamp + 0.02) is not None
    stamps = [clock.stamp + 0.02 * (k + 1) for k in range(26)]
    clock.advance(0.52)  # the host wakes: every stamp at once, the newest 20 ms old
    steps = [receive(s, clock.stamp + 0.02) for s in stamps]
    answered = [s for s, step in zip(stamps, steps) if step is not None]
    if max_age and wall:
        # Sample k is 0.52 - 0.02 k s old: k >= 21 are within 0.1 s.
        assert answered == stamps[21:]
        assert sup.counts()['rejected_late_sample'] == 21
        assert steps[21].out.restarted  # 0.44 s since the last answered sample
        assert any('late_sample' in text and 'not answered' in text
                   for _, text in sup.drain_log())
    else:
        assert answered == stamps and 'rejected_late_sample' not in sup.counts()
        assert not any(step.out.restarted for step in steps)
    assert steps[-1].out.tau == pytest.approx([12.0, 2.0], abs=1e-9)  # no kick either way


def test_feedback_that_only_arrives_late_is_reported_as_late_not_silent():
    """Every sample 0.5 s old (the sender's clock behind): no command, and the watchdog's
    ERROR says why instead of calling the stream silent."""
    sup, clock = make(feedback_timeout=0.1, max_sample_age=0.1), Clock()
    reference(sup, clock, (1.0, 0.5))
    assert sample(sup, clock, q=(1.0, 0.5), effort=(12.0, 2.0)) is not None
    sup.drain_log()
    for _ in range(20):
        clock.advance(0.01)
        assert sup.on_joint_state(NAMES, [1.0, 0.5], [0.0, 0.0], [12.0, 2.0], clock.stamp,
                                  clock.now, clock.stamp, clock.stamp + 0.5) is None
        sup.tick(clock.now)
    level, message = sup.state()
    assert level == 'error' and 'late (20 older than max_sample_age 0.1 s' in message
    assert any(lv == 'error' and 'joint_states late' in text for lv, text in sup.drain_log())
    # A fresh sample, and the arm side's word repeated after it, end it: the law restarts
    # from the measured torque.
    assert sample(sup, clock, q=(1.0, 0.5), effort=(12.0, 2.0)) is None
    sup.on_servo_modes(TORQUE, True)
    step = sup.retry(clock.now)
    assert step.out.restarted and sup.state()[0] == 'ok'


@pytest.mark.parametrize('lead', [0.0, 0.0286])
def test_the_reference_preview_gives_each_joint_its_reference_that_far_ahead(lead):
    """reference_lead_time [s] per joint, on top of lead_time: the law's error is against
    the reference at the sample + lead + preview, the same function of time as at the sample
    (the quintic between the points published ahead, exact for a cubic); the published
    reference is the one at the sample.  Without points ahead the preview sees the last
    point's rest, and with the horizon 0 the last point held."""
    p, v, a, j = (0.2, -0.1), (0.3, 0.5), (-0.4, 1.0), (2.0, -3.0)

    def x(i, h):
        return (p[i] + v[i] * h + a[i] * h * h / 2 + j[i] * h ** 3 / 6,
                v[i] + a[i] * h + j[i] * h * h / 2, a[i] + j[i] * h)

    def plan(sup, clock, ahead=(0.0, 0.3), qd=v):
        for h in ahead:  # stamped from the first sample's time on (trajectory lookahead)
            reference(sup, clock, [x(i, h)[0] for i in range(2)],
                      [x(i, h)[1] for i in range(2)], [x(i, h)[2] for i in range(2)],
                      stamp=clock.stamp + 0.01 + h)
        return sample(sup, clock, q=p, qd=qd, effort=(1.0, 0.0), dt=0.01)

    preview = (0.05, 0.2)
    sup, clock = make(reference_lead_time=list(preview), lead_time=lead), Clock()
    step = plan(sup, clock)
    assert step.p == pytest.approx(p, abs=1e-12) and step.v == pytest.approx(v, abs=1e-12)
    assert step.e == pytest.approx([0.0, 0.0], abs=1e-12)  # published: at the sample
    for i in range(2):
        h = lead + preview[i]
        # (the first sample: the lead's state prediction is q + qd lead, no acceleration)
        assert step.out.e[i] == pytest.approx(x(i, h)[0] - p[i] - v[i] * lead, abs=1e-12)
        assert step.out.e_dot[i] == pytest.approx(x(i, h)[1] - v[i], abs=1e-12)
    plain = plan(make(lead_time=lead), Clock())
    assert plain.p == step.p
    assert all(abs(plain.out.e[i] - step.out.e[i]) > 0.005 for i in range(2))
    alone = plan(make(reference_lead_time=list(preview), lead_time=lead), Clock(), ahead=(0,))
    for i in range(2):  # no point ahead: the rest of the last, within the stop distance
        assert abs(alone.out.e[i] + v[i] * lead) <= 0.03 + 1e-12
    still = plan(make(reference_lead_time=list(preview), reference_horizon=0.0), Clock(),
                 ahead=(0,), qd=(0.0, 0.0))
    assert still.out.e == pytest.approx([0.0, 0.0], abs=1e-12)  # nothing extrapolated


@pytest.mark.parametrize('value', [-0.01, 1.5, [0.1, 0.2, 0.3], 'x'])
def test_a_bad_reference_preview_is_refused_with_its_rule(value):
    from uwmanip_control.core.validation import ParameterError
    with pytest.raises(ParameterError) as err:
        make(reference_lead_time=value)
    assert 'reference_lead_time' in str(err.value)


def test_nothing_is_commanded_until_the_arm_side_says_torque_acts_and_no_stop_is_latched():
    """A controller that starts (or whose servos are disabled) integrates nothing: no
    command, TDE reset; the first command starts from the measured torque, and the
    reference joins from where the arm is."""
    sup, clock = make(arm_ready=False), Clock()
    reference(sup, clock, (0.8, 0.4), v=(0.5, 0.0))
    for _ in range(100):
        assert sample(sup, clock, q=(0.1, 0.1), effort=(0.0, 0.0), dt=0.02) is None
    assert 'emergency stop' in sup.state()[1]  # not yet known
    sup.set_estop(False, known=True)
    assert sample(sup, clock, q=(0.1, 0.1), effort=(0.0, 0.0)) is None
    sup.on_servo_modes({'joint1': 'DISABLED', 'joint2': 'DISABLED'}, False,
                       'the arm is not enabled on this link (~/enable)')
    assert sample(sup, clock, q=(0.1, 0.1), effort=(0.0, 0.0)) is None
    assert '~/enable' in sup.state()[1]
    sup.on_servo_modes({'joint1': 'HOLD', 'joint2': 'HOLD'}, True)
    assert sample(sup, clock, q=(0.1, 0.1)) is None  # no effort: not yet known what acts
    step = sup.retry(clock.now)  # the newest sample is answered once it acts
    assert step is None  # (still without effort)
    step = sample(sup, clock, q=(0.1, 0.1), effort=(7.0, 1.5), dt=0.02)
    assert step.out.tau == pytest.approx([7.0, 1.5], abs=0.01)  # the board's hold torque
    assert step.p == pytest.approx([0.1, 0.1]) and step.v == pytest.approx([0.0, 0.0])
    assert sup.counts()['joins'] == 1 and sup.counts()['torque_off_samples'] == 104
    for _ in range(500):  # then onto the stream at join_speed at most
        last = sample(sup, clock, q=(0.1, 0.1), effort=(7.0, 1.5), dt=0.02)
    assert abs(last.v[0]) <= 0.3 + 0.5 + 1e-9


def test_a_servo_that_leaves_torque_mode_restarts_the_law_from_the_arm():
    sup, clock = make(), Clock()
    reference(sup, clock, (0.3, 0.2))
    for _ in range(20):
        sample(sup, clock, q=(0.3, 0.2), effort=(5.0, 1.0), dt=0.02)
    joins = sup.counts()['joins']
    sup.on_servo_modes({'joint1': 'HOLD', 'joint2': 'TORQUE'}, True)  # the watchdog's HOLD
    step = sample(sup, clock, q=(0.25, 0.2), qd=(0.1, 0.0), effort=(4.0, 1.0), dt=0.02)
    assert sup.counts()['joins'] == joins + 1
    assert step.p[0] == pytest.approx(0.25) and step.v[0] == pytest.approx(0.1)
    assert step.out.tau[0] == pytest.approx(4.0, abs=0.5)


def test_a_sample_without_effort_from_a_source_that_sends_it_is_not_torque_applied():
    sup, clock = make(), Clock()
    reference(sup, clock, (0.3, 0.2))
    assert sample(sup, clock, q=(0.3, 0.2), effort=(5.0, 1.0)) is not None
    assert sample(sup, clock, q=(0.3, 0.2)) is None
    assert 'without effort' in sup.state()[1]
    step = sample(sup, clock, q=(0.3, 0.2), effort=(5.0, 1.0))
    assert step is not None and step.out.tau == pytest.approx([5.0, 1.0], abs=0.05)


def test_actuator_peaks_bind_to_joint_names_not_positions():
    """Reordering joints with the limits swapped to match is accepted; swapping the names
    alone (28 N m on the elbow's 11 N m actuator) is refused."""
    from uwmanip_control.core.validation import ParameterError
    values = dict(defaults(SPECS), joints=['joint2', 'joint1'], torque_limits=[11.0, 28.0])
    assert Settings(values).config.torque_limits == (11.0, 28.0)
    with pytest.raises(ParameterError, match='joint2 at most 11'):
        Settings(dict(defaults(SPECS), joints=['joint2', 'joint1']))


def test_gains_the_check_calls_unstable_are_refused_unless_allowed():
    """mbar [6.0, 0.5] on the 9600 bps link, a set the discrete-time check calls UNSTABLE
    (it made the arm oscillate 56 N m peak to peak): refused once the period is known
    (nine periods, 0.17 s), and as a runtime change; allow_unstable_gains runs it.  Judged
    once per gain set: the jitter of a loaded host does not stop a running loop."""
    from uwmanip_control.supervision.controller_params import from_yaml
    import os
    link = from_yaml(os.path.join(os.path.dirname(__file__), '..', 'config',
                                  'serial_link.yaml')).values
    for allow in (False, True):
        sup, clock = make(**dict(link, mbar=[6.0, 0.5], allow_unstable_gains=allow)), Clock()
        reference(sup, clock, (0.3, 0.2))
        steps = [sample(sup, clock, q=(0.3, 0.2), effort=(5.0, 1.0), dt=0.01875)
                 for _ in range(5)]
        steps += [sample(sup, clock, q=(0.3, 0.2), effort=(5.0, 1.0), dt=0.01875)
                  for _ in range(10)]
        if allow:
            assert all(s is not None for s in steps)
        else:  # judged once nine periods are known
            assert all(s is not None for s in steps[:9]) and steps[10:] == [None] * 5
            assert 'UNSTABLE' in sup.state()[1] and 'allow_unstable_gains' in sup.state()[1]
    sup, clock = make(**link), Clock()
    reference(sup, clock, (0.3, 0.2))
    for _ in range(15):
        assert sample(sup, clock, q=(0.3, 0.2), effort=(5.0, 1.0), dt=0.01875) is not None
    for _ in range(20):  # a stall: 30 ms periods, where the check would call it unstable
        assert sample(sup, clock, q=(0.3, 0.2), effort=(5.0, 1.0), dt=0.030) is not None
    assert sup.gain_refusal(Settings(dict(link, mbar=[6.0, 0.5]))).startswith(
        'the discrete-time check calls the gains UNSTABLE')
    assert sup.gain_refusal(Settings(dict(link))) == ''


def test_position_limits_outside_the_arm_sides_are_refused_once_known():
    """Limits of [-3, 3] against the driver's +-2.4: the elbow ran into the mock's hard stop
    at 2.56 rad.  Refused once the arm side has said its own (servo_modes)."""
    sup, clock = make(position_limits=[-1.7, 1.7, -3.0, 3.0]), Clock()
    reference(sup, clock, (0.3, 0.2))
    assert sample(sup, clock, q=(0.3, 0.2), effort=(5.0, 1.0)) is not None  # not known yet
    sup.on_servo_modes(TORQUE, True, '', {'joint1': (-1.9, 1.9), 'joint2': (-2.4, 2.4)})
    assert sample(sup, clock, q=(0.3, 0.2), effort=(5.0, 1.0)) is None
    assert "joint2 [-3, 3] are not inside the arm side's [-2.4, 2.4]" in sup.state()[1]
    inside = Settings(dict(defaults(SPECS), position_limits=[-1.7, 1.7, -2.2, 2.2]))
    assert sup.limits_refusal(inside) == ''
    sup.apply(inside)
    assert sample(sup, clock, q=(0.3, 0.2), effort=(5.0, 1.0)) is not None


def test_under_simulated_time_the_streams_silence_is_judged_on_the_ros_clock():
    """A lockstep simulation runs at its own pace: a host stall of 1 s of wall time between
    two 10 ms steps of simulated time is no silence of the stream; 1 s of simulated time
    without a point is (use_sim_time: ``sim_time``, the node's clock the ROS clock)."""
    sup, clock = make(reference_timeout=0.5), Clock()
    sup.sim_time = True
    t_sim = clock.stamp
    for k in range(50):  # a point and a sample every 10 ms of simulated time ...
        t_sim += 0.01
        clock.now += 1.0  # ... each after a second of wall time
        sup.on_reference(NAMES, [([0.3, 0.3], [0.0, 0.0], [0.0, 0.0], 0.0)], t_sim, clock.now,
                         t_sim)
        sup.on_joint_state(NAMES, [0.3, 0.3], [0.0, 0.0], [], t_sim, clock.now, t_sim)
    assert not sup.reference.timed_out and sup.reference.stops == 0
    for k in range(100):  # then 1 s of simulated time with no point
        t_sim += 0.01
        sup.on_joint_state(NAMES, [0.3, 0.3], [0.0, 0.0], [], t_sim, clock.now, t_sim)
    assert sup.reference.timed_out
