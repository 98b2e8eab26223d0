"""Faults: feedback loss and return, reference loss, mock command timeout, malformed input,
bumpless law switch mid-run, diagnostics."""

import math

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ros_harness import connect, DiagRecorder, FakeArm, set_params
from uwmanip_control.controller_node import ControllerNode
from uwmanip_control.core.hardware import ServoMode
from uwmanip_control.core.trajectory import SineProfile
from uwmanip_control.ros.qos import QOS
from uwmanip_control.trajectory_node import TrajectoryNode
from uwmanip_driver.mock.mock_hardware_node import MockHardwareNode


def test_feedback_loss_stops_commanding_and_resumes_without_a_kick(harness):
    # (the samples come about 9 ms apart, where the check would refuse the 1 kHz gains)
    ctrl = harness.add(ControllerNode, {'feedback_timeout': 0.05, 'allow_unstable_gains': True})
    arm = FakeArm(harness, q=(1.0, 0.5))
    diag = DiagRecorder(arm.node)
    connect(harness, arm, ctrl)
    arm.reference((1.0, 0.5))
    harness.spin_until(lambda: ctrl.has_reference, 5.0)
    for _ in range(50):
        arm.exchange(effort=(12.0, 2.0))
    n = len(arm.commands)
    harness.spin_for(0.3)  # silence
    assert ctrl.counters['feedback_timeouts'] == 1
    assert len(arm.commands) == n  # nothing commanded while feedback is gone
    assert harness.spin_until(lambda: diag.find('controller') is not None and
                              diag.find('controller').level == DiagnosticStatus.ERROR, 3.0)
    # Feedback returns with the servo's holding torque in `effort`: TDE restarts from it.
    cmd = arm.exchange(effort=(12.0, 2.0), dt=0.3)
    assert cmd == pytest.approx([12.0, 2.0], abs=1e-9)  # e = e_dot = 0: no kick at all
    assert ctrl.counters['restarts'] >= 2


def test_a_sample_older_than_max_sample_age_gets_no_command(harness):
    """Half a second old at receipt (a backlog after a stall): refused, counted, not
    answered; the next fresh sample is."""
    ctrl = harness.add(ControllerNode, {'max_sample_age': 0.1})
    arm = FakeArm(harness, q=(1.0, 0.5))
    connect(harness, arm, ctrl)
    arm.reference((1.0, 0.5))
    harness.spin_until(lambda: ctrl.has_reference, 5.0)
    arm.state(stamp=arm.node.get_clock().now().nanoseconds * 1e-9 - 0.5, effort=(12.0, 2.0))
    assert harness.spin_until(lambda: ctrl.counters.get('rejected_late_sample') == 1, 5.0)
    harness.spin_for(0.1)
    assert arm.commands == []
    assert arm.exchange(effort=(12.0, 2.0)) == pytest.approx([12.0, 2.0], abs=1e-9)
    assert ctrl.counters['rejected_late_sample'] == 1 and ctrl.counters['commands'] == 1


def test_reference_loss_comes_to_rest_smoothly_and_is_reported(harness):
    # No join from the arm: the reference the law uses is the point's rest.
    ctrl = harness.add(ControllerNode, {'reference_timeout': 0.1, 'reference_horizon': 0.05,
                                        'join_from_arm': False})
    arm = FakeArm(harness)
    used = []
    arm.node.create_subscription(JointTrajectory, '/controller/reference',
                                 lambda m: used.append(m.points[0]), QOS)
    connect(harness, arm, ctrl)
    assert harness.spin_until(lambda: ctrl.count_subscribers('~/reference') > 0, 5.0)
    arm.reference((0.4, 0.3), v=(0.5, -0.5), a=(0.0, 0.0))
    harness.spin_until(lambda: ctrl.has_reference, 5.0)
    arm.exchange(dt=0.01)
    assert harness.spin_until(lambda: used, 2.0)
    assert used[-1].velocities[0] != 0.0  # extrapolated while fresh
    harness.spin_for(0.3)
    arm.exchange(dt=0.5)  # half a second of silence in the samples' stamps too
    assert harness.spin_until(lambda: len(used) >= 2, 2.0)
    pt = used[-1]
    # At rest 2 |v| tau = reference_stop_distance (0.03 rad) from the point, no further
    # (tau = 0.03 s, the horizon's 0.05 s shortened).
    assert max(abs(x) for x in pt.velocities) < 2e-3
    assert list(pt.positions) == pytest.approx([0.43, 0.27], abs=1e-3)
    assert ctrl.counters['reference_timeouts'] == 1


def test_malformed_messages_are_rejected_counted_and_harmless(harness):
    ctrl = harness.add(ControllerNode)
    mock = harness.add(MockHardwareNode, {'mode': 'lockstep'}, namespace='/other')
    arm = FakeArm(harness)
    connect(harness, arm, ctrl)
    arm.reference((0.4, 0.3))
    harness.spin_until(lambda: ctrl.has_reference, 5.0)
    arm.exchange()
    bad = [{'names': ('joint1',)}, {'names': ('joint1', 'gripper')},
           {'names': ('joint1', 'joint1')}, {'q': (0.1,)}, {'qd': (0.0, 0.0, 0.0)},
           {'effort': (1.0,)}, {'q': (math.nan, 0.0)}, {'qd': (0.0, math.inf)},
           {'stamp': 0.5}]
    for kw in bad:
        arm.state(**kw)
    harness.spin_for(0.3)
    c = ctrl.rejects.counts
    assert c['unknown_joint_names'] == 3 and c['wrong_length'] == 3
    assert c['non_finite'] == 2 and c['stale_stamp'] == 1
    # Extra joints are fine: the controller picks its own by name, in any order.
    cmd = arm.exchange(names=('gripper', 'joint2', 'joint1'), q=(0.0, 0.3, 0.2),
                       qd=(0.0, 0.0, 0.0))
    assert all(math.isfinite(x) for x in cmd)
    ref = arm.node.create_publisher(JointTrajectory, 'reference', QOS)
    for msg in (JointTrajectory(joint_names=['a', 'b']), JointTrajectory(joint_names=['joint1',
                                                                                      'joint2'])):
        ref.publish(msg)
    arm.reference((math.nan, 0.0))
    arm.reference((0.1, 0.2), v=(0.0,))
    harness.spin_for(0.3)
    assert c['reference_joint_names'] == 1 and c['reference_empty'] == 1
    assert c['reference_non_finite'] == 1 and c['reference_length'] == 1
    # The mock rejects bad commands too.
    cmd_pub = arm.node.create_publisher(Float64MultiArray, '/other/effort_controller/commands',
                                        QOS)
    harness.spin_until(lambda: mock.count_publishers('effort_controller/commands') >= 1, 3.0)
    for data in ([1.0], [1.0, 2.0, 3.0], [math.nan, 0.0], [0.0, -math.inf]):
        cmd_pub.publish(Float64MultiArray(data=data))
    harness.spin_for(0.3)
    assert mock.rejects.counts == {'wrong_length': 2, 'non_finite': 2}
    assert all(all(math.isfinite(x) for x in cmd) for cmd in arm.commands)


def test_mock_holds_position_when_commands_time_out(harness):
    mock = harness.add(MockHardwareNode, {'mode': 'realtime', 'command_timeout': 0.05,
                                          'waves_enabled': False,
                                          'initial_positions': [1.0, 0.5]})
    probe = harness.node('probe')
    diag = DiagRecorder(probe)
    pub = probe.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
    assert harness.spin_until(lambda: mock.count_publishers('effort_controller/commands'), 5.0)
    hold = list(mock.arm.arm.holding_torque((1.0, 0.5)))
    for _ in range(20):
        pub.publish(Float64MultiArray(data=hold))
        harness.spin_for(0.005)
    assert mock.arm.mode is ServoMode.TORQUE
    # (a stall of this shared host between two of those commands is a timeout of its own)
    before = mock.arm.timeouts
    harness.spin_for(0.5)
    assert mock.arm.mode is ServoMode.HOLD and mock.arm.timeouts == before + 1
    q_hold = list(mock.arm.hold.targets)
    harness.spin_for(1.0)
    assert mock.arm.state[0] == pytest.approx(q_hold[0], abs=2e-3)
    assert mock.arm.state[1] == pytest.approx(q_hold[1], abs=2e-3)
    assert harness.spin_until(lambda: diag.find('mock arm') is not None and
                              diag.find('mock arm').level == DiagnosticStatus.WARN, 3.0)
    values = {kv.key: kv.value for kv in diag.find('mock arm').values}
    assert values['command_timeouts'] == str(before + 1) and values['servo_mode'] == 'HOLD'
    # Commands resume torque mode; ~/reset puts the arm back.
    pub.publish(Float64MultiArray(data=hold))
    harness.spin_until(lambda: mock.arm.mode is ServoMode.TORQUE, 2.0)
    client = probe.create_client(Trigger, '/mock_hardware/reset')
    res = harness.call(client, Trigger.Request())
    assert res.success and mock.arm.state[:2] == pytest.approx((1.0, 0.5), abs=1e-3)


def test_law_switch_mid_run_is_bumpless(harness):
    mock = harness.add(MockHardwareNode, {'mode': 'lockstep', 'lockstep_timeout': 2.0})
    # The watchdogs run on wall time: on a loaded host a stall of this one process would
    # trip them and restart TDE (a step of Mbar u, about 1 N m) inside the windows below.
    # They are tested elsewhere; here they are widened, and the end asserts none fired.
    ctrl = harness.add(ControllerNode, {'use_sim_time': True, 'feedback_timeout': 5.0,
                                        'reference_timeout': 5.0})
    harness.add(TrajectoryNode, {'use_sim_time': True, 'start_time': 0.0})
    probe = harness.node('probe')
    taus = []
    # The probe shares the GIL with the lockstep loop, which runs flat out: it falls seconds
    # behind, so its history holds the whole run and it catches up once the stream stops.
    deep = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)
    probe.create_subscription(JointState, '/controller/torque_applied',
                              lambda m: taus.append((m.header.stamp.sec +
                                                     m.header.stamp.nanosec * 1e-9,
                                                     list(m.effort))), deep)
    assert harness.spin_until(lambda: mock.sim_time >= 2.0, 60.0)
    client = AsyncParameterClient(probe, 'controller')
    switches = []
    for law in ('tde_smc', 'smc', 'tde_nrlsmc'):
        before = ctrl.core.switch_time
        (r,) = set_params(harness, client, [Parameter('law', value=law)])
        assert r.successful
        assert harness.spin_until(lambda: ctrl.core.switch_time != before, 10.0)
        switches.append(ctrl.core.switch_time)
        t_next = mock.sim_time + 1.0
        assert harness.spin_until(lambda: mock.sim_time >= t_next, 60.0)
    end = mock.sim_time - 0.002
    ctrl.set_parameters([Parameter('publish_study_topics', value=False)])
    counts = dict(ctrl.counters)  # what the loop met up to here (it runs on)
    assert harness.spin_until(lambda: taus and taus[-1][0] >= end, 120.0)  # probe caught up
    t = np.array([x[0] for x in taus])
    tau = np.array([x[1] for x in taus])
    assert np.allclose(np.diff(t), 0.001)  # every sample recorded
    steps = np.abs(np.diff(tau, axis=0))
    for ts in switches:
        k = int(np.searchsorted(t, ts - 1e-6))
        assert abs(t[k] - ts) < 1e-6
        # At the switch sample the new law starts from the last applied torque exactly.
        assert np.max(steps[k - 1]) < 1e-9, steps[k - 3:k + 2]
        # No bump afterwards: right after the switch, sample-to-sample changes are no larger
        # than the new law's own (its chattering, measured 0.5-1 s later), far from the
        # ~20 N m a switch into plain SMC would drop without the transfer.
        after = np.max(steps[k:k + 500], axis=0)
        own = np.max(steps[k + 500:k + 1000], axis=0)
        assert np.all(after <= 1.2 * own + 0.5), (ts, after, own)
    assert ctrl.core.config.law.value == 'tde_nrlsmc'
    assert counts['feedback_timeouts'] == counts['reference_timeouts'] == 0, counts
    assert counts['restarts'] == 1, counts  # the start-up's only


def test_a_second_commander_makes_the_mock_hold_until_one_remains(harness):
    mock = harness.add(MockHardwareNode, {'mode': 'realtime', 'waves_enabled': False,
                                          'initial_positions': [1.0, 0.5]})
    diag = DiagRecorder(harness.node('probe'))
    first = harness.node('commander_a')
    second = harness.node('commander_b')
    pub_a = first.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
    hold = list(mock.arm.arm.holding_torque((1.0, 0.5)))
    assert harness.spin_until(lambda: mock.commanders.publishers == 1, 5.0)
    pub_a.publish(Float64MultiArray(data=hold))
    assert harness.spin_until(lambda: mock.arm.mode is ServoMode.TORQUE, 2.0)
    pub_b = second.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
    assert harness.spin_until(lambda: mock.commanders.conflict, 5.0)
    for _ in range(20):
        pub_a.publish(Float64MultiArray(data=hold))
        pub_b.publish(Float64MultiArray(data=[-x for x in hold]))
        harness.spin_for(0.005)
    assert mock.arm.mode is ServoMode.HOLD  # neither commander reaches the actuators
    assert harness.spin_until(lambda: diag.find('mock arm') is not None and
                              diag.find('mock arm').level == DiagnosticStatus.ERROR, 3.0)
    second.destroy_publisher(pub_b)
    assert harness.spin_until(lambda: not mock.commanders.conflict, 5.0)
    pub_a.publish(Float64MultiArray(data=hold))
    assert harness.spin_until(lambda: mock.arm.mode is ServoMode.TORQUE, 2.0)
    assert mock.commanders.conflicts == 1


def test_one_commander_faster_than_the_state_rate_is_accepted(harness):
    """One publisher answering every sample twice (a fixed-rate commander faster than the
    states, as ros2_control's manager): its sequence numbers only increase, so it is one
    commander; the mock applies it and never holds."""
    mock = harness.add(MockHardwareNode, {'mode': 'realtime', 'waves_enabled': False,
                                          'initial_positions': [1.0, 0.5]})
    relay = harness.node('relay')
    pub = relay.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
    hold = list(mock.arm.arm.holding_torque((1.0, 0.5)))

    def answer(_msg):
        for _ in range(2):
            pub.publish(Float64MultiArray(data=hold))
    relay.create_subscription(JointState, 'joint_states', answer, QOS)
    harness.spin_for(2.5)  # more than two windows
    assert mock.commanders.conflicts == 0 and mock.arm.mode is ServoMode.TORQUE
    assert mock.commanders.command_rate_hz > 1.5 * mock.commanders.state_rate_hz


def _reference_recorder(node):
    got = []
    node.create_subscription(
        JointTrajectory, 'reference',
        lambda m: got.append((list(m.points[0].positions), list(m.points[0].velocities),
                              m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)), QOS)
    return got


def _largest_jump(got) -> float:
    """Largest gap [rad] between a point and its predecessor moved on by its velocity.

    Zero for a continuous reference whatever the spacing of the messages (a loaded host
    may space them unevenly); a step shows as its size.
    """
    p = np.array([g[0] for g in got])
    v = np.array([g[1] for g in got])
    t = np.array([g[2] for g in got])
    dt = np.diff(t)[:, None]
    predicted = p[:-1] + 0.5 * (v[:-1] + v[1:]) * dt
    return float(np.max(np.abs(p[1:] - predicted)))


def test_a_trajectory_started_from_the_reference_joins_the_held_point(harness):
    """start_from reference: the first point is the controller's, then a smooth blend."""
    probe = harness.node('held_reference')
    held = probe.create_publisher(JointTrajectory, 'controller/reference', QOS)

    def publish_held():
        held.publish(JointTrajectory(
            joint_names=['joint2', 'joint1'],  # taken by name
            points=[JointTrajectoryPoint(positions=[-0.5, 1.0], velocities=[0.0, 0.3],
                                         accelerations=[0.0, 0.0])]))
    probe.create_timer(0.01, publish_held)
    got = _reference_recorder(probe)
    traj = harness.add(TrajectoryNode, {'start_from': 'reference', 'blend_time': 1.0})
    assert harness.spin_until(lambda: len(got) > 150, 10.0)
    assert traj.supervisor.started_from.value == 'reference' and not traj.supervisor.waiting
    p0, v0, _ = got[0]
    assert p0 == pytest.approx([1.0, -0.5], abs=0.01) and v0 == pytest.approx([0.3, 0.0],
                                                                              abs=0.01)
    assert _largest_jump(got) < 0.01  # no step (Eq. 21 at t = 0 is 0.33 rad from here)
    # After the blend it is the profile (Eq. 21).
    t = traj.profile_time()
    assert traj.supervisor.generator.sample(t)[0] == pytest.approx(SineProfile().sample(t)[0])


def test_a_trajectory_with_no_reference_to_join_starts_from_the_profile(harness):
    got = _reference_recorder(harness.node('observer'))
    traj = harness.add(TrajectoryNode, {'start_from': 'reference', 'start_wait': 0.5})
    harness.spin_for(0.3)
    assert got == [] and traj.supervisor.waiting
    assert harness.spin_until(lambda: len(got) > 0, 5.0)
    assert got[0][0] == pytest.approx(SineProfile().sample(0.0)[0], abs=0.01)
    assert traj.supervisor.started_from.value == 'profile'


def test_restart_begins_the_profile_again_with_no_step(harness):
    """~/restart: t = 0 again, joined from the current reference over blend_time."""
    got = _reference_recorder(harness.node('observer'))
    traj = harness.add(TrajectoryNode, {'blend_time': 0.5})
    harness.spin_for(1.5)
    client = harness.nodes[0].create_client(Trigger, '/trajectory/restart')
    n_before = len(got)
    assert harness.call(client, Trigger.Request()).success
    assert traj.supervisor.restarts == 1 and traj.profile_time() < 0.1
    assert harness.spin_until(lambda: len(got) > n_before + 80, 5.0)
    assert _largest_jump(got) < 0.01  # no step at the restart
    t = traj.profile_time()
    assert t < 1.5
    assert traj.supervisor.generator.sample(t)[0] == pytest.approx(SineProfile().sample(t)[0])
