"""Waypoint trajectories: the spline's continuity, limits and refusals (pure), and the
trajectory supervisor's handling of them on a fake clock (no rclpy, no sleeps)."""

import math

from hypothesis import given, settings as hsettings, strategies as st
import numpy as np
import pytest

from uwmanip_control.core import waypoints
from uwmanip_control.core.rejects import Rejected
from uwmanip_control.core.trajectory import HoldProfile, ReferenceGenerator, SineProfile
from uwmanip_control.core.waypoints import Interpolation, plan, Waypoint
from uwmanip_control.supervision.trajectory_params import Settings, SPECS
from uwmanip_control.supervision.trajectory_supervisor import (MAX_START_AHEAD_S,
                                                               TrajectorySupervisor)

DEFAULTS = {spec.name: spec.default for spec in SPECS}
ARM = {'joint1': (-3.0, 3.0), 'joint2': (-3.0, 3.0)}
JOIN = ([0.1, -0.2], [0.3, -0.1], [0.5, 0.2])  # p [rad], v [rad/s], a [rad/s^2]
FIVE = [Waypoint(1.0, (0.4, 0.0)), Waypoint(2.0, (0.7, 0.3)), Waypoint(3.0, (0.5, 0.4)),
        Waypoint(4.0, (0.2, 0.1)), Waypoint(5.5, (0.0, 0.0))]
EPS = 1e-7  # [s] either side of a knot


def with_fields(points, velocities=False, accelerations=False):
    out = []
    for k, wp in enumerate(points):
        last = k == len(points) - 1
        v = (0.0, 0.0) if last else (0.1 * (k + 1), -0.05 * k)
        a = (0.0, 0.0) if last else (0.2, -0.1 * k)
        out.append(wp._replace(velocities=v if velocities else None,
                               accelerations=a if accelerations else None))
    return out


def jumps(spline, t):
    """|left - right| of (p, v, a) at time t."""
    left, right = spline.sample(t - EPS), spline.sample(t + EPS)
    return [max(abs(a - b) for a, b in zip(left[k], right[k])) for k in range(3)]


@pytest.mark.parametrize('fields,kind', [((False, False), Interpolation.SPLINE),
                                         ((True, False), Interpolation.CUBIC),
                                         ((True, True), Interpolation.QUINTIC)])
def test_the_spline_passes_every_point_at_its_time_and_joins_the_reference(fields, kind):
    points = with_fields(FIVE, *fields)
    spline = plan(JOIN, 10.0, points)
    assert spline.interpolation is kind
    for got, want in zip(spline.sample(10.0), JOIN):  # the join: p, v and a
        assert got == pytest.approx(want, abs=1e-12)
    for wp in points:
        p, v, a = spline.sample(10.0 + wp.time)
        assert p == pytest.approx(wp.positions, abs=1e-9)
        if wp.velocities is not None:
            assert v == pytest.approx(wp.velocities, abs=1e-9)
        if wp.accelerations is not None:
            assert a == pytest.approx(wp.accelerations, abs=1e-9)
    for t in spline.knots:
        dp, dv, da = jumps(spline, t)
        assert dp < 1e-5 and dv < 1e-5  # position and velocity continuous everywhere
        if kind is not Interpolation.CUBIC or t in spline.knots[:2]:
            assert da < 1e-4  # and the acceleration, but between a cubic's segments
    assert spline.sample(100.0) == ([0.0, 0.0], [0.0, 0.0], [0.0, 0.0])  # holds the end


def test_a_cubic_trajectory_steps_its_acceleration_at_the_waypoints_as_documented():
    spline = plan(JOIN, 0.0, with_fields(FIVE, velocities=True))
    assert max(jumps(spline, t)[2] for t in spline.knots[2:-1]) > 0.1


@hsettings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.05, 2.0), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)),
                min_size=1, max_size=12),
       st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-2, 2), st.floats(-2, 2)))
def test_a_positions_only_spline_is_continuous_in_p_v_a_at_every_knot(steps, join):
    t, points = 0.0, []
    for dt, q1, q2 in steps:
        t += dt
        points.append(Waypoint(t, (q1, q2)))
    spline = plan(([0.0, 0.0], list(join[:2]), list(join[2:])), 3.0, points)
    scale = 1.0 + max(np.max(np.abs(x)) for x in spline.dense()[1:])
    for knot in spline.knots:
        assert max(jumps(spline, knot)) < 1e-4 * scale
    for wp in points:
        assert spline.sample(3.0 + wp.time)[0] == pytest.approx(wp.positions, abs=1e-8)


@pytest.mark.parametrize('points,reason', [
    ([], 'trajectory_empty'),
    ([Waypoint(1.0, (0.0, 0.0))] * (waypoints.MAX_WAYPOINTS + 1), 'trajectory_too_long'),
    ([Waypoint(1.0, (0.0, 0.0)), Waypoint(1.0, (0.1, 0.0))], 'trajectory_times'),
    ([Waypoint(2.0, (0.0, 0.0)), Waypoint(1.0, (0.1, 0.0))], 'trajectory_times'),
    ([Waypoint(0.0, (0.0, 0.0))], 'trajectory_times'),
    ([Waypoint(1.0, (0.0,))], 'trajectory_malformed'),
    ([Waypoint(1.0, (math.nan, 0.0))], 'trajectory_not_finite'),
    ([Waypoint(math.inf, (0.0, 0.0))], 'trajectory_not_finite'),
    ([Waypoint(1.0, (0.0, 0.0), (0.1, 0.0))], 'trajectory_end_moving'),
    ([Waypoint(1.0, (0.0, 0.0), (0.0, 0.0)), Waypoint(2.0, (0.0, 0.0))],
     'trajectory_malformed'),
    ([Waypoint(1.0, (0.0, 0.0), None, (0.0, 0.0))], 'trajectory_malformed'),
])
def test_a_malformed_trajectory_is_refused_with_its_reason(points, reason):
    with pytest.raises(Rejected) as err:
        plan(JOIN, 0.0, points)
    assert err.value.reason == reason


def test_the_limits_are_judged_along_the_whole_spline():
    limits, names = [(-1.0, 1.0), (-1.0, 1.0)], ['joint1', 'joint2']
    fast = plan(JOIN, 0.0, [Waypoint(0.5, (0.9, 0.0)), Waypoint(1.0, (0.0, 0.0))])
    why = waypoints.beyond_limits(fast, limits, [0.5, 0.5], [50.0, 50.0], names)
    assert why.startswith('joint1 reaches') and 'speed_limits 0.5' in why
    why = waypoints.beyond_limits(fast, limits, [10.0, 10.0], [1.0, 1.0], names)
    assert 'acceleration_limits 1' in why
    # Every point inside, but the spline overshoots between them.
    over = plan(([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), 0.0,
                [Waypoint(0.5, (0.97, 0.0)), Waypoint(0.7, (0.97, 0.0)),
                 Waypoint(3.0, (0.0, 0.0))])  # 1.009 rad between the first two
    why = waypoints.beyond_limits(over, limits, [10.0, 10.0], [50.0, 50.0], names)
    assert 'position_limits [-1, 1]' in why
    slow = plan(([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), 0.0,
                [Waypoint(4.0, (0.5, 0.2)), Waypoint(8.0, (0.0, 0.0))])
    assert waypoints.beyond_limits(slow, limits, [0.5, 0.5], [1.0, 1.0], names) == ''


def test_the_first_segment_may_be_as_fast_as_the_reference_it_joins():
    moving = ([0.0, 0.0], [0.8, 0.0], [0.0, 0.0])  # the sine at speed, say
    spline = plan(moving, 0.0, [Waypoint(3.0, (0.6, 0.0)), Waypoint(6.0, (0.0, 0.0))])
    limits = [(-2.0, 2.0)] * 2
    assert waypoints.beyond_limits(spline, limits, [0.5, 0.5], [2.0, 2.0], ['a', 'b']) == ''
    later = plan(moving, 0.0, [Waypoint(3.0, (0.6, 0.0)), Waypoint(3.6, (0.0, 0.0))])
    why = waypoints.beyond_limits(later, limits, [0.5, 0.5], [20.0, 20.0], ['a', 'b'])
    assert 'speed_limits 0.5' in why  # the second segment is the trajectory's own


# ---------------------------------------------------------------- the supervisor

def supervisor(**values) -> TrajectorySupervisor:
    sup = TrajectorySupervisor(Settings({**DEFAULTS, 'lookahead': 0.5, 'blend_time': 0.5,
                                         'speed_limits': 3.0, 'acceleration_limits': 10.0,
                                         **values}), 0.0, 'controller/reference')
    sup.on_arm_limits(ARM)
    return sup


def run(sup, t0, t1, dt=0.01):
    """Tick from clock time t0 to t1 [s]: [(the point's clock time, (p, v, a))]."""
    out = []
    for k in range(int(round((t1 - t0) / dt))):
        now = t0 + k * dt
        due = sup.due_trajectory(now)
        if due is not None:
            begin(sup, due, now)
        out.append((now + sup.settings.lookahead, sup.tick(now, 100.0)))
    return out


def begin(sup, spline, now):
    """What the node does with a spline to start: the values through check and apply."""
    values = sup.start_trajectory(spline, now)
    if values:
        sup.apply(sup.check({**sup.settings.values, **values}), now)
    sup.trajectory_started(spline)


def send(sup, points, now, names=('joint1', 'joint2'), stamp=0.0):
    spline = sup.trajectory(list(names), points, stamp, now)
    if spline is not None:
        begin(sup, spline, now)
    return spline


def max_step(points):
    """The largest change of p, v and a between consecutive 10 ms points."""
    arr = [np.array(p) for _, p in points]
    return np.max(np.abs(np.diff(np.array(arr), axis=0)), axis=(0, 2))


def assert_joined(before, after):
    """No step in p, v or a where ``after`` follows ``before``: the change across the join
    is no more than the motions' own change from one 10 ms point to the next."""
    across = max_step(before[-2:] + after[:2])
    own = np.maximum(max_step(before[-30:]), max_step(after[:30]))
    assert np.all(across <= own * 1.01 + 1e-12), (across, own)
    assert across[0] < 0.02 and across[1] < 0.05, across  # [rad], [rad/s] in 10 ms


def test_a_trajectory_replaces_the_sine_with_no_step_and_holds_its_last_point():
    sup = supervisor()
    before = run(sup, 0.0, 2.0)
    send(sup, FIVE, 2.0)
    assert sup.settings.kind.value == 'trajectory'  # recorded on the parameters
    after = run(sup, 2.0, 9.0)
    assert_joined(before, after)
    start = 2.5  # the frontier at 2.0
    for wp in FIVE:
        t, (p, _, _) = min(after, key=lambda x: abs(x[0] - (start + wp.time)))
        assert p == pytest.approx(wp.positions, abs=0.01)
    assert after[-1][1][0] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert after[-1][1][1] == [0.0, 0.0]


def test_a_new_trajectory_joins_the_running_one_continuously():
    sup = supervisor(profile='hold')
    run(sup, 0.0, 0.5)
    send(sup, FIVE, 0.5)
    first = run(sup, 0.5, 2.0)
    send(sup, [Waypoint(1.5, (-0.3, 0.5)), Waypoint(3.0, (0.0, 0.0))], 2.0)
    second = run(sup, 2.0, 6.0)
    assert_joined(first, second)
    assert second[-1][1][0] == pytest.approx([0.0, 0.0], abs=1e-9)


def test_a_subset_of_joints_keeps_the_others_where_the_reference_is():
    sup = supervisor(profile='hold')
    run(sup, 0.0, 0.5)
    held = sup.tick(0.5, 100.0)[0]
    send(sup, [Waypoint(1.0, (0.4,)), Waypoint(2.0, (0.2,))], 0.5, names=['joint2'])
    out = run(sup, 0.5, 4.0)
    assert max(abs(p[0] - held[0]) for _, (p, _, _) in out) < 1e-12
    assert out[-1][1][0][1] == pytest.approx(0.2)


@pytest.mark.parametrize('names,points,reason', [
    (['joint3'], [Waypoint(1.0, (0.1,))], 'trajectory_unknown_joint'),
    (['joint1', 'joint1'], [Waypoint(1.0, (0.1, 0.1))], 'trajectory_malformed'),
    ([], [Waypoint(1.0, ())], 'trajectory_malformed'),
    (['joint1'], [Waypoint(1.0, (0.1, 0.2))], 'trajectory_malformed'),
    (['joint1'], [Waypoint(1.0, (2.0,)), Waypoint(9.0, (0.0,))], 'trajectory_beyond_limits'),
    (['joint1'], [Waypoint(0.4, (1.0,))], 'trajectory_beyond_limits'),  # too fast
    (['joint1'], [Waypoint(0.0, (1.0,)), Waypoint(5.0, (0.0,))], 'trajectory_times'),
])
def test_a_refused_trajectory_says_why_and_changes_nothing(names, points, reason):
    sup = supervisor(profile='hold')
    run(sup, 0.0, 0.5)
    before = sup.tick(0.5, 100.0)
    with pytest.raises(Rejected) as err:
        sup.trajectory(names, points, 0.0, 0.5)
    assert err.value.reason == reason, err.value.detail
    assert sup.settings.kind.value == 'hold' and sup.tick(0.5, 100.0) == before
    assert sup.goal_state(0.5, None) == ('', '', '')


def test_a_trajectory_is_refused_before_the_first_point_and_in_an_emergency_stop():
    sup = supervisor(start_from='reference')
    with pytest.raises(Rejected, match='trajectory_not_started'):
        sup.trajectory(['joint1'], [Waypoint(1.0, (0.1,))], 0.0, 0.0)
    sup = supervisor()
    run(sup, 0.0, 0.5)
    sup.on_estop(True, 0.5)
    with pytest.raises(Rejected, match='trajectory_paused'):
        sup.trajectory(['joint1'], [Waypoint(1.0, (0.1,))], 0.0, 0.5)


def test_a_first_point_at_time_zero_where_the_reference_is_is_dropped():
    sup = supervisor(profile='hold')
    run(sup, 0.0, 0.5)
    here = sup.tick(0.5, 100.0)[0]
    spline = send(sup, [Waypoint(0.0, tuple(here)), Waypoint(2.0, (0.3, 0.3))], 0.5)
    # The frontier at 0.5 s is profile time 0.5 (t = 0 was the first tick's, at 0.5 s).
    assert spline.waypoint_times == [pytest.approx(0.5 + 2.0)]


def test_a_future_stamp_starts_it_then_and_the_status_says_so():
    sup = supervisor(profile='hold')
    run(sup, 0.0, 1.0)
    assert send(sup, FIVE, 1.0, stamp=3.0) is None  # scheduled: the frontier is 1.5
    state, text, _ = sup.goal_state(1.0, None)
    assert state == 'scheduled' and 'starts in 2.00 s' in text
    out = run(sup, 1.0, 12.0)
    assert sup.settings.kind.value == 'trajectory'
    held = [p for t, (p, _, _) in out if t < 3.0]
    assert max(abs(a - b) for p in held for a, b in zip(p, held[0])) < 1e-12  # until then
    for wp in FIVE:
        t, (p, _, _) = min(out, key=lambda x: abs(x[0] - (3.0 + wp.time)))
        assert p == pytest.approx(wp.positions, abs=0.01)
    state, _, progress = sup.goal_state(3.0 + 2.5, None)
    assert state == 'moving' and progress == '2/5'
    assert sup.goal_state(3.0 + 5.6, (0.0, 0.0))[:1] == ('arrived',)
    with pytest.raises(Rejected, match='trajectory_too_late'):
        sup.trajectory(['joint1'], [Waypoint(1.0, (0.1,))], 12.0 + 0.5 + MAX_START_AHEAD_S
                       + 1.0, 12.0)


def test_an_emergency_stop_aborts_the_trajectory_and_it_holds_where_it_stopped():
    sup = supervisor(profile='hold')
    run(sup, 0.0, 0.5)
    send(sup, FIVE, 0.5)
    run(sup, 0.5, 2.0)
    sup.on_estop(True, 2.0)
    assert sup.goal_state(2.0, None)[0] == 'aborted'
    paused = run(sup, 2.0, 4.0)
    sup.on_estop(False, 4.0)
    resumed = run(sup, 4.0, 8.0)
    assert resumed[-1][1][1] == pytest.approx([0.0, 0.0], abs=1e-12)  # at rest, not going on
    assert resumed[-1][1][0] == pytest.approx(paused[-1][1][0], abs=1e-9)


def test_another_parameter_changed_keeps_the_trajectory_a_profile_change_ends_it():
    sup = supervisor(profile='hold')
    run(sup, 0.0, 0.5)
    send(sup, FIVE, 0.5)
    run(sup, 0.5, 1.0)
    sup.apply(sup.check({**sup.settings.values, 'blend_time': 0.2}), 1.0)
    assert sup.goal_state(1.0, None)[0] == 'moving'
    out = run(sup, 1.0, 8.0)
    assert out[-1][1][0] == pytest.approx([0.0, 0.0], abs=1e-9)
    send(sup, FIVE, 8.0)
    sup.apply(sup.check({**sup.settings.values, 'profile': 'sine'}), 8.5)
    assert sup.goal_state(8.5, None) == ('', '', '')
    assert sup.generator.profile == SineProfile()


def test_a_look_ahead_at_the_reference_does_not_end_its_blend():
    """A scheduled trajectory's join is predicted by sampling ahead; before, a sample past
    the blend's end dropped the blend, and the next point jumped by what was left of it."""
    gen = ReferenceGenerator(HoldProfile((0.0,)), blend_time=1.0)
    gen.switch(0.0, HoldProfile((1.0,)))
    mid = gen.sample(0.5)
    gen.sample(5.0)
    assert gen.sample(0.5) == mid and mid[0][0] == pytest.approx(0.5)
