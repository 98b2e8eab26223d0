"""Jogging: the jogged reference (pure) and the trajectory supervisor's jog on a fake clock."""

import math

import numpy as np
import pytest

from uwmanip_control.core import jog as jogging, kinematics
from uwmanip_control.core.jog import JogProfile
from uwmanip_control.core.rejects import Rejected
from uwmanip_control.supervision.trajectory_params import Settings, SPECS
from uwmanip_control.supervision.trajectory_supervisor import TrajectorySupervisor

LIMITS = [(-1.75, 1.75), (-2.25, 2.25)]
REST = ([0.0, 0.3], [0.0, 0.0], [0.0, 0.0])
DT = 0.01  # [s] the node's 100 Hz


def profile(point=REST, speeds=(0.2, 0.2), accelerations=(1.0, 1.0)) -> JogProfile:
    return JogProfile(0.0, point, LIMITS, speeds, accelerations)


def drive(jog, t1, command=None, every=0.05, until=math.inf, t0=0.0):
    """Advance ``jog`` from t0 to t1 at DT, calling ``command(jog, t)`` every ``every``
    seconds while t < ``until``; the points [(t, p, v, a)]."""
    out = []
    for k in range(1, int(round((t1 - t0) / DT)) + 1):
        t = t0 + k * DT
        if command is not None and t < until and k % round(every / DT) == 0:
            command(jog, t)
        jog.advance(t)
        out.append((t, *jog.sample(t)))
    return out


def test_a_joint_jog_moves_at_the_commanded_speed_clamped_to_the_jog_speed():
    jog = profile()
    run = drive(jog, 3.0, lambda j, t: j.command_joints([0.1, -0.5], t, 0.2))
    _, _, v, _ = run[-1]
    assert v == pytest.approx([0.1, -0.2], abs=1e-6)  # joint2 clamped to 0.2 rad/s
    accel = np.array([a for *_, a in run])
    assert np.max(np.abs(accel)) <= 1.0  # within the acceleration limit


def test_the_deadman_brings_the_reference_to_rest_within_timeout_plus_stopping():
    """Messages stop at 1 s: the command holds 0.2 s more, then the velocity decays,
    critically damped, over 2 v / w rad and comes to rest exactly."""
    jog = profile()
    run = drive(jog, 4.0, lambda j, t: j.command_joints([0.2, 0.0], t, 0.2), until=1.0)
    last_msg = max(t for t, *_ in run if t < 1.0 and round(t / DT) % 5 == 0)
    deadline = last_msg + 0.2
    p_deadline = next(p for t, p, *_ in run if t >= deadline - 1e-9)
    stopping = 2.0 * 0.2 / jog.omega  # [rad] the filter's carry-on from 0.2 rad/s
    final = run[-1]
    assert final[2] == [0.0, 0.0] and final[3] == [0.0, 0.0]  # at rest, exactly
    assert final[1][0] - p_deadline[0] <= stopping * 1.01
    speeds = [(t, v[0]) for t, _, v, _ in run]
    assert max(v for t, v in speeds if t > deadline + 7.5 / jog.omega) < 0.001
    assert jog.deadline == pytest.approx(deadline)


def test_velocity_and_acceleration_are_continuous_through_start_reversal_and_stop():
    jog = profile()
    run = drive(jog, 2.0, lambda j, t: j.command_joints([0.2, 0.0], t, 0.2))
    run += drive(jog, 4.0, lambda j, t: j.command_joints([-0.2, 0.0], t, 0.2), t0=2.0)
    run += drive(jog, 6.0, t0=4.0)
    v = np.array([x[2][0] for x in run])
    a = np.array([x[3][0] for x in run])
    assert np.max(np.abs(np.diff(v))) <= 1.0 * DT * 1.01  # |a| <= 1 rad/s^2
    assert np.max(np.abs(np.diff(a))) < 0.5  # no step in a: jerk bounded (w^2 dv dt)


def test_a_jog_comes_to_rest_at_a_position_limit_without_touching_the_guard():
    jog = profile(point=([1.5, 0.0], [0.0, 0.0], [0.0, 0.0]))
    run = drive(jog, 8.0, lambda j, t: j.command_joints([0.2, 0.0], t, 0.2))
    top = max(p[0] for _, p, *_ in run)
    assert LIMITS[0][1] - 0.01 < top <= LIMITS[0][1]
    assert jog.guard_hits == 0  # slowed to rest, never clamped
    assert abs(run[-1][2][0]) < 1e-6


@pytest.mark.parametrize('elbow', [0.6, -0.6])
def test_a_tool_jog_towards_the_stretched_arm_stops_before_the_singular_pose(elbow):
    jog = profile(point=([0.3, elbow], [0.0, 0.0], [0.0, 0.0]))

    def outwards(j, t):  # the tool straight away from the shoulder
        tool = kinematics.forward(j.sample(t)[0])
        r = math.hypot(tool.x, tool.z)
        j.command_tool(0.05 * tool.x / r, 0.05 * tool.z / r, (0, 1), t, 0.2)
    run = drive(jog, 15.0, outwards)
    sines = [abs(math.sin(p[1])) for _, p, *_ in run]
    assert min(sines) >= jogging.SINGULAR_SIN - 1e-5
    assert run[-1][2] == pytest.approx([0.0, 0.0], abs=1e-6)  # at rest there
    assert math.copysign(1.0, run[-1][1][1]) == math.copysign(1.0, elbow)  # not through it


def test_a_tool_jog_moves_the_tool_point_in_a_straight_line_at_its_speed():
    jog = profile(point=([0.6, 0.9], [0.0, 0.0], [0.0, 0.0]), speeds=(0.3, 0.3))
    start = kinematics.forward(jog.sample(0.0)[0])
    run = drive(jog, 2.0, lambda j, t: j.command_tool(-0.03, 0.0, (0, 1), t, 0.2))
    tool = [kinematics.forward(p) for _, p, *_ in run]
    assert max(abs(x.z - start.z) for x in tool) < 1e-4  # the filter is in the tool's space
    late = [x.x for x in tool[-50:]]
    assert (late[-1] - late[0]) / (49 * DT) == pytest.approx(-0.03, rel=0.02)


def test_a_sample_ahead_does_not_spend_the_command():
    jog = profile()
    jog.command_joints([0.2, 0.0], 0.0, 0.2)
    ahead = jog.sample(5.0)  # a look ahead: the deadline passes in it
    jog.command_joints([0.2, 0.0], 0.1, 0.2)
    jog.advance(0.3)
    assert jog.sample(0.3)[1][0] > 0.0 and ahead[1][0] == 0.0


# ---------------------------------------------------------------- the supervisor

def supervisor(**values) -> TrajectorySupervisor:
    defaults = {spec.name: spec.default for spec in SPECS}
    sup = TrajectorySupervisor(Settings({**defaults, 'lookahead': 0.5, 'profile': 'hold',
                                         **values}), 0.0, 'controller/reference')
    sup.on_arm_limits({'joint1': (-3.0, 3.0), 'joint2': (-3.0, 3.0)})
    return sup


def apply(sup, values, now):
    if values:
        sup.apply(sup.check({**sup.settings.values, **values}), now)


def test_the_first_jog_makes_the_profile_jog_and_the_next_only_command_it():
    sup = supervisor()
    sup.tick(0.0, 100.0)
    values = sup.jog(['joint1'], [0.1], 0.0)
    assert values == {'profile': 'jog'}
    apply(sup, values, 0.0)
    for k in range(1, 200):
        now = k * DT
        if k % 5 == 0:
            assert sup.jog(['joint1'], [0.1], now) == {}
        point = sup.tick(now, 100.0)
    assert point[1][0] == pytest.approx(0.1, abs=1e-4) and point[1][1] == 0.0
    for k in range(200, 400):  # the messages stop: at rest
        point = sup.tick(k * DT, 100.0)
    assert point[1] == [0.0, 0.0]


@pytest.mark.parametrize('names,velocities,reason', [
    (['joint9'], [0.1], 'jog_unknown_joint'),
    (['joint1'], [0.1, 0.2], 'jog_malformed'),
    (['joint1', 'joint1'], [0.1, 0.2], 'jog_malformed'),
    (['joint1'], [math.nan], 'jog_not_finite'),
])
def test_a_bad_jog_is_refused_and_changes_nothing(names, velocities, reason):
    sup = supervisor()
    sup.tick(0.0, 100.0)
    with pytest.raises(Rejected) as err:
        sup.jog(names, velocities, 0.0)
    assert err.value.reason == reason
    assert sup.settings.kind.value == 'hold'


def test_a_jog_is_refused_in_an_emergency_stop_and_a_stop_ends_one():
    sup = supervisor()
    sup.tick(0.0, 100.0)
    apply(sup, sup.jog(['joint1'], [0.2], 0.0), 0.0)
    for k in range(1, 100):
        sup.jog(['joint1'], [0.2], k * DT)
        sup.tick(k * DT, 100.0)
    sup.on_estop(True, 1.0)
    with pytest.raises(Rejected, match='jog_paused'):
        sup.jog(['joint1'], [0.2], 1.0)
    with pytest.raises(Rejected, match='jog_paused'):
        sup.jog_tool(0.01, 0.0, 1.0)
    for k in range(100, 400):
        point = sup.tick(k * DT, 100.0)
    assert point[1] == pytest.approx([0.0, 0.0], abs=1e-9)


def test_a_tool_jog_is_clamped_to_the_tool_speed():
    sup = supervisor(jog_speed=0.5, speed_limits=1.0, elbow='positive')
    sup.tick(0.0, 100.0)
    # Give the arm a bent pose first (a jog from hanging straight starts at a singular).
    apply(sup, sup.goal(['joint1', 'joint2'], [0.6, 0.9], 0.0), 0.0)
    for k in range(1, 800):
        sup.tick(k * DT, 100.0)
    apply(sup, sup.jog_tool(-1.0, 0.0, 8.0), 8.0)
    tools = []
    for k in range(800, 1100):
        now = k * DT
        sup.jog_tool(-1.0, 0.0, now)
        tools.append(kinematics.forward(sup.tick(now, 100.0)[0]))
    # Back at the tool speed, not the 1 m/s asked.
    speeds = [math.hypot(b.x - a.x, b.z - a.z) / DT for a, b in zip(tools, tools[1:])]
    assert max(speeds) == pytest.approx(sup.settings.jog_tool_speed, rel=0.01)
    assert tools[-1].x < tools[0].x


def test_a_tool_jog_at_the_stretched_arm_is_refused():
    sup = supervisor()  # the reference hangs straight: q2 = 0
    sup.tick(0.0, 100.0)
    apply(sup, sup.goal(['joint1', 'joint2'], [0.2, 0.0], 0.0), 0.0)
    for k in range(1, 300):
        sup.tick(k * DT, 100.0)
    with pytest.raises(Rejected, match='jog_singular'):
        sup.jog_tool(0.01, 0.0, 3.0)
    assert sup.jog(['joint2'], [0.1], 3.0) == {'profile': 'jog'}  # the elbow first
