"""The trajectory node's decisions, on a fake clock: no rclpy, no sleeps."""

import math

import numpy as np
import pytest

from uwmanip_control.core.trajectory import SineProfile, StartFrom
from uwmanip_control.supervision.trajectory_params import NAMES, Settings, SPECS
from uwmanip_control.supervision.trajectory_supervisor import TrajectorySupervisor

DEFAULTS = {spec.name: spec.default for spec in SPECS}
JOINTS = ['joint1', 'joint2']
ARM = {'joint1': (-3.0, 3.0), 'joint2': (-3.0, 3.0)}


def settings(**values) -> Settings:
    return Settings({**DEFAULTS, **values})


def supervisor(wall: float = 0.0, **values) -> TrajectorySupervisor:
    sup = TrajectorySupervisor(settings(**values), wall, 'controller/reference')
    sup.on_arm_limits(ARM)
    return sup


def ticks(sup, t0, t1, dt=0.01, wall=100.0):
    """The points of a run of ticks from clock time t0 to t1 [s]."""
    out = []
    for k in range(int(round((t1 - t0) / dt)) + 1):
        now = t0 + k * dt
        out.append((now, sup.tick(now, wall)))
    return out


def test_the_first_point_is_the_profile_at_zero_lookahead_ahead():
    sup = supervisor(lookahead=0.5)
    point = sup.tick(10.0, 0.0)
    assert point == SineProfile().sample(0.0)
    assert sup.profile_time(10.2) == pytest.approx(0.2)  # valid at 10.5 + t
    assert sup.started_from is StartFrom.PROFILE and sup.published == 1


def test_a_start_time_within_the_lookahead_is_followed_from_t_zero():
    # start_time 0, first tick at 0 with 0.5 s lookahead: the first message also carries the
    # profile's points at 0, 0.01, ... 0.49 s; then one point a tick, from 0.5 s on.
    sup = supervisor(lookahead=0.5, start_time=0.0, rate_hz=100.0)
    point = sup.tick(0.0, 0.0)
    assert point == SineProfile().sample(0.5)
    lead_in = sup.lead_in()
    assert [at for at, _ in lead_in] == pytest.approx([k * 0.01 for k in range(50)])
    for at, p in lead_in:
        assert np.allclose(p, SineProfile().sample(at), atol=1e-12)
    assert sup.lead_in() == [] and sup.published == 51  # given once
    assert np.allclose(sup.tick(0.01, 0.0), SineProfile().sample(0.51), atol=1e-12)
    assert sup.lead_in() == []


def test_a_start_time_that_has_passed_is_followed_from_now():
    sup = supervisor(lookahead=0.3, start_time=2.0, rate_hz=50.0)
    assert sup.tick(2.25, 0.0) == SineProfile().sample(0.55)
    assert [at for at, _ in sup.lead_in()] == pytest.approx([2.25 + k * 0.02
                                                             for k in range(15)])


def test_no_lead_in_without_a_start_time_or_when_starting_from_the_reference():
    sup = supervisor(lookahead=0.5)  # start_time unset: t = 0 is the first frontier
    sup.tick(0.0, 1.0)
    assert sup.lead_in() == [] and sup.published == 1
    sup = supervisor(lookahead=0.5, start_time=0.0, start_from='reference')
    assert sup.on_held_reference(JOINTS, [0.1, 0.2], [0.0, 0.0], [0.0, 0.0])
    sup.tick(0.0, 1.0)  # joined from the held point: nothing of the profile before it
    assert sup.started_from is StartFrom.REFERENCE
    assert sup.lead_in() == [] and sup.published == 1


def test_an_emergency_stop_holds_the_reference_and_profile_time_stands_still():
    sup = supervisor(lookahead=0.0, blend_time=0.5)
    ticks(sup, 0.0, 2.0)
    sup.on_estop(True, 2.0)
    held = [p for _, p in ticks(sup, 2.0, 6.0)]
    assert held[-1][1] == pytest.approx([0.0, 0.0], abs=1e-9)  # at rest
    positions = [p[0] for p in held]
    spread = max(abs(a - b) for p, q in zip(positions, positions[1:]) for a, b in zip(p, q))
    assert spread < 0.01  # it comes to rest smoothly, no jump
    assert sup.status()[1] == 'paused: emergency stop'
    sup.on_estop(False, 6.0)
    # Four seconds paused do not count: the profile goes on from t = 2, blended.
    assert sup.profile_time(6.0) == pytest.approx(2.0)
    late = ticks(sup, 6.0, 9.0)
    assert late[-1][1][0] == pytest.approx(SineProfile().sample(5.0)[0], abs=1e-6)
    assert sup.drain_log() == [('warn', 'emergency stop: the reference holds'),
                               ('info', 'emergency stop over: the profile resumes')]


def test_restart_joins_the_current_reference_and_begins_at_zero():
    sup = supervisor(lookahead=0.0, blend_time=0.5)
    run = ticks(sup, 0.0, 3.0)
    before = run[-1][1]
    ok, message = sup.restart(3.0)
    assert ok and message == 'profile sine restarted at t = 0' and sup.restarts == 1
    assert sup.profile_time(3.0) == pytest.approx(0.0)
    after = sup.tick(3.0, 100.0)
    for part in range(3):  # position, velocity and acceleration continuous
        assert after[part] == pytest.approx(before[part], abs=1e-9)
    late = sup.tick(4.0, 100.0)
    assert late[0] == pytest.approx(SineProfile().sample(1.0)[0], abs=1e-9)


def test_restart_is_refused_while_paused_or_waiting():
    sup = supervisor()
    sup.tick(0.0, 0.0)
    sup.on_estop(True, 0.1)
    assert sup.restart(0.2) == (False, 'paused by the emergency stop')
    waiting = supervisor(start_from='reference')
    assert waiting.restart(0.0) == (False, 'waiting for controller/reference')


def test_a_profile_change_blends_with_no_step():
    sup = supervisor(lookahead=0.0, blend_time=1.0)
    ticks(sup, 0.0, 1.0)
    before = sup.tick(1.0, 100.0)
    sup.apply(settings(profile='setpoint', target=[0.3, 0.3], move_duration=2.0,
                       blend_time=1.0, lookahead=0.0), 1.0)
    after = sup.tick(1.0, 100.0)
    for part in range(3):
        assert after[part] == pytest.approx(before[part], abs=1e-9)
    end = sup.tick(5.0, 100.0)
    assert end[0] == pytest.approx([0.3, 0.3], abs=1e-9)
    assert ('info', 'profile setpoint from t = 1.000 s') in sup.drain_log()


def test_it_waits_for_the_held_reference_then_starts_from_it():
    sup = supervisor(wall=50.0, start_from='reference', start_wait=2.0, lookahead=0.0,
                     blend_time=1.0)
    assert sup.tick(0.0, 50.5) is None and sup.waiting
    # Named in another order, velocities given, accelerations left out: taken by name.
    assert sup.on_held_reference(['joint2', 'joint1'], [0.2, 0.1], [0.02, 0.01], [])
    first = sup.tick(0.1, 50.6)
    assert first[0] == pytest.approx([0.1, 0.2]) and first[1] == pytest.approx([0.01, 0.02])
    assert sup.started_from is StartFrom.REFERENCE and not sup.waiting
    assert not sup.on_held_reference(['joint1', 'joint2'], [1.0, 1.0], [], [])  # too late


@pytest.mark.parametrize('names, positions, velocities', [
    (['joint1'], [1.0], []),  # a joint missing
    (['joint1', 'joint2'], [1.0], []),  # lengths differ
    (['joint1', 'joint2'], [1.0, 2.0], [0.0]),
    (['joint1', 'joint2'], [1.0, math.nan], []),
    (['joint1', 'joint1'], [1.0, 2.0], []),  # a name repeats
])
def test_a_held_reference_that_is_not_ours_leaves_it_waiting(names, positions, velocities):
    sup = supervisor(start_from='reference')
    assert not sup.on_held_reference(names, positions, velocities, [])
    assert sup.waiting


def test_without_the_held_reference_it_starts_from_the_profile_after_start_wait():
    sup = supervisor(wall=10.0, start_from='reference', start_wait=2.0)
    assert sup.tick(0.0, 11.9) is None
    assert sup.tick(0.1, 12.0) == SineProfile().sample(0.0)
    assert sup.started_from is StartFrom.PROFILE
    assert sup.drain_log()[-1] == ('warn', 'no controller/reference within start_wait '
                                           '(2 s): starting from the profile')


def test_nothing_is_published_until_its_limits_are_inside_the_arm_sides():
    sup = TrajectorySupervisor(settings(), 0.0, 'controller/reference')
    sup.on_arm_limits({'joint1': (-0.1, 0.1), 'joint2': (-3.0, 3.0)})
    assert sup.tick(0.0, 0.0) is None
    level, message, values = sup.status()
    assert level == 'error' and message.startswith('not publishing: ')
    assert values['arm_limits_known']
    with pytest.raises(ValueError):
        sup.check({**DEFAULTS, 'amplitude': [0.05, 0.2]})  # still outside the arm's
    sup.on_arm_limits(ARM)
    assert sup.tick(0.0, 0.0) is not None and sup.status()[0] == 'ok'
    assert [level for level, _ in sup.drain_log()] == ['error', 'info']


def test_names_cover_every_spec():
    assert set(NAMES) == set(DEFAULTS) and JOINTS == DEFAULTS['joints']


# ---------------------------------------------------------------------- goals
def _apply_goal(sup, values, now):
    """What the node does with a goal: the parameters, then the goal followed."""
    sup.apply(sup.check({**sup.settings.values, **values}), now)
    sup.goal_started(values, now)


def test_a_joint_goal_is_the_shortest_move_the_speed_and_acceleration_allow():
    from uwmanip_control.core.trajectory import smoothstep
    sup = supervisor(lookahead=0.0, blend_time=0.0, profile='hold', speed_limits=[0.5, 0.2],
                     acceleration_limits=[1.0, 1.0])
    ticks(sup, 0.0, 0.1)
    start = sup.tick(0.1, 100.0)[0]
    values = sup.goal(['joint1'], [0.8], 0.1)  # a subset: joint2 stays where it is
    assert values['profile'] == 'setpoint' and values['target'][1] == pytest.approx(start[1])
    d = abs(0.8 - start[0])
    speed_bound, accel_bound = 15.0 / 8.0 * d / 0.5, math.sqrt(10.0 / math.sqrt(3.0) * d)
    assert values['move_duration'] == pytest.approx(max(speed_bound, accel_bound))
    _apply_goal(sup, values, 0.1)
    points = ticks(sup, 0.1, 0.1 + values['move_duration'] + 0.5, dt=0.005)
    v = [p[1][0] for _, p in points]
    a = [p[2][0] for _, p in points]
    assert max(abs(x) for x in v) <= 0.5 * 1.001 and max(abs(x) for x in a) <= 1.0 * 1.001
    assert points[-1][1][0] == pytest.approx([0.8, start[1]], abs=1e-9)
    assert smoothstep(1.0)[0] == 1.0


def test_a_goal_is_refused_with_the_reason_and_nothing_applied():
    from uwmanip_control.core.rejects import Rejected
    sup = supervisor(lookahead=0.0, profile='hold')
    with pytest.raises(Rejected, match='goal_not_started'):
        sup.goal(['joint1'], [0.1], 0.0)
    ticks(sup, 0.0, 0.1)
    for names, positions, reason in ((['joint1'], [2.0], 'goal_beyond_limits'),
                                     (['joint1'], [math.nan], 'goal_not_finite'),
                                     (['wrist'], [0.1], 'goal_unknown_joint'),
                                     (['joint1', 'joint1'], [0.1, 0.2], 'goal_malformed'),
                                     (['joint1'], [0.1, 0.2], 'goal_malformed')):
        with pytest.raises(Rejected, match=reason):
            sup.goal(names, positions, 0.1)
    assert sup.settings.kind.value == 'hold'
    sup.on_estop(True, 0.2)
    with pytest.raises(Rejected, match='goal_paused'):
        sup.goal(['joint1'], [0.1], 0.3)


def test_a_tool_goal_is_the_inverse_kinematics_then_a_joint_goal():
    from uwmanip_control.core import kinematics
    from uwmanip_control.core.rejects import Rejected
    sup = supervisor(lookahead=0.0, profile='hold', elbow='positive')
    ticks(sup, 0.0, 0.1)
    tool = kinematics.forward((0.4, 0.6))
    values = sup.tool_goal('arm_base_link', tool.x, 0.001, tool.z, 0.1)
    assert values['target'] == pytest.approx([0.4, 0.6], abs=1e-9)
    assert sup.tool_goal('', tool.x, 0.0, tool.z, 0.1)['target'] == pytest.approx([0.4, 0.6])
    negative = supervisor(lookahead=0.0, profile='hold', elbow='negative')
    ticks(negative, 0.0, 0.1)
    q = negative.tool_goal('', tool.x, 0.0, tool.z, 0.1)['target']
    assert kinematics.forward(q)[:2] == pytest.approx(tool[:2], abs=1e-12) and q[1] < 0
    for frame, xyz, reason in (('base_link', (tool.x, 0.0, tool.z), 'tool_goal_frame'),
                               ('', (tool.x, 0.02, tool.z), 'tool_goal_off_plane'),
                               ('', (0.0, 0.0, -0.7), 'tool_goal_unreachable'),
                               ('', (math.inf, 0.0, 0.0), 'goal_not_finite')):
        with pytest.raises(Rejected, match=reason):
            sup.tool_goal(frame, *xyz, 0.1)
    other = supervisor(lookahead=0.0, profile='hold', joints=['wrist', 'elbow'])
    ticks(other, 0.0, 0.1)
    with pytest.raises(Rejected, match="tool_goal_joints.*lack the URDF's"):
        other.tool_goal('', tool.x, 0.0, tool.z, 0.1)
    # a point whose only solutions leave the soft limits (the elbow folded back)
    with pytest.raises(Rejected, match='outside its limits'):
        sup.tool_goal('', 0.0, 0.0, -0.07, 0.1)


def test_a_goal_is_moving_then_settling_until_the_arm_is_within_tolerance_then_arrived():
    sup = supervisor(lookahead=0.5, blend_time=0.2, profile='hold', goal_tolerance=0.01)
    ticks(sup, 0.0, 0.1)
    values = sup.goal(['joint1', 'joint2'], [0.3, 0.2], 0.1)
    _apply_goal(sup, values, 0.1)
    arrive = 0.1 + 0.5 + values['move_duration']
    assert sup.goal_state(arrive - 0.01, None)[0] == 'moving'
    assert sup.goal_state(arrive + 0.01, None)[0] == 'settling'  # no joint_states
    assert sup.goal_state(arrive + 0.01, (0.25, 0.2))[0] == 'settling'
    state, text, _ = sup.goal_state(arrive + 0.5, (0.305, 0.195))
    assert state == 'arrived' and '[0.3000, 0.2000]' in text
    assert sup.goal_state(arrive + 0.6, (0.2, 0.2))[0] == 'arrived'  # arrival is latched
    sup.apply(sup.check({**sup.settings.values, 'profile': 'sine'}), arrive + 1.0)
    assert sup.goal_state(arrive + 1.0, None) == ('', '', '')  # superseded
