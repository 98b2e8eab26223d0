"""Launch-free closed loop: mock_hardware + controller + trajectory in lockstep, in process."""

import math

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ros_harness import DiagRecorder, FIVE_WAYPOINTS as FIVE_POINTS, Harness
from uwmanip_control.controller_node import ControllerNode
from uwmanip_control.core import kinematics
from uwmanip_control.core.arm_description import description
from uwmanip_control.core.hardware import ServoMode
from uwmanip_control.core.sliding_mode import Law
from uwmanip_control.ros import hot_path, joint_state_cdr
from uwmanip_control.ros.estop import ESTOP_QOS
from uwmanip_control.ros.qos import QOS, REFERENCE_QOS
from uwmanip_control.study import sim
from uwmanip_control.trajectory_node import TrajectoryNode
from uwmanip_driver.mock.mock_hardware_node import MockHardwareNode

DURATION = 6.0  # [s] simulated: the window compared with the study
# A subscriber in this process shares the GIL with the lockstep loop, which runs flat out on
# its hot-path threads: here it took 170-1000 messages a second, so it falls seconds behind
# the 1 kHz streams.  It is given a history that holds the whole run, the streams stop
# (publish_study_topics) once the window is published, and it catches up then.
DEEP = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)
CATCH_UP_S = 120.0  # [s] of wall time to catch up (returns as soon as it has)
# The ROS loop differs from the study only by the reference: the 100 Hz points, published
# STUDY_LOOKAHEAD ahead (from t = 0: start_time 0), with the quintic between them.  Ahead,
# the points are in the controller before their time however late the trajectory node's
# timer runs under load; published at their time they were not, and the reference rested
# between them (RMSE off by 5-110 % under load).  RMSE agrees within 5 %.
TOLERANCE = 0.05
STUDY_LOOKAHEAD = 0.5


def stack(h, law, namespace=None, extra=None, trajectory=None):
    # /clock is global: each simulated stack gets its own (README, Known limitations).
    remap = {'/clock': f'{namespace}/clock'} if namespace else None
    # A generous lockstep timeout: the loop steps on commands only, whatever the load.
    mock = h.add(MockHardwareNode, {'mode': 'lockstep', 'lockstep_timeout': 2.0},
                 namespace=namespace, remap=remap)
    # In one process the test's own threads share a GIL with three nodes: allow 1 s of
    # feedback silence so a stall of the test machine is not taken for a lost arm.
    # join_from_arm off: the study starts the law from the whole error (its reaching phase).
    ctrl = h.add(ControllerNode, dict({'use_sim_time': True, 'law': law, 'feedback_timeout': 1.0,
                                       'epsilon': 5.0, 'k3': 3.0 if 'smc' == law[-3:] else 0.0,
                                       'join_from_arm': False},
                                      **(extra or {})), namespace=namespace, remap=remap)
    # start_time 0: the profile from t = 0, as the study has it.  lookahead 0 unless given:
    # the jog and goal tests time the reference from its publication.
    traj = h.add(TrajectoryNode, {'use_sim_time': True, 'start_time': 0.0, 'lookahead': 0.0,
                                  **(trajectory or {})}, namespace=namespace, remap=remap)
    return mock, ctrl, traj


class ErrorRecorder:
    def __init__(self, node, topic):
        self.e = []
        self.t = []
        node.create_subscription(JointState, topic, self.on_message, DEEP)

    def on_message(self, msg):
        self.t.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        self.e.append(list(msg.position))

    def window(self, end: float):
        """Return the stamps [s] and errors [rad] recorded up to ``end`` [s]."""
        t = np.array(self.t)
        keep = t <= end + 1e-9
        return t[keep], np.array(self.e)[keep]


@pytest.mark.parametrize('law', [Law.TDE_NRLSMC, Law.TDE_SMC])
def test_lockstep_closed_loop_reproduces_the_study(law, domain_id):
    h = Harness(domain_id)
    try:
        mock, ctrl, _ = stack(h, law.value, trajectory={'lookahead': STUDY_LOOKAHEAD})
        rec = ErrorRecorder(h.node('recorder'), '/controller/error')
        # A step past the window: its last error sample is out (published after the command
        # that advanced the mock).
        assert h.spin_until(lambda: mock.sim_time >= DURATION + 0.01, 120.0)
        ctrl.set_parameters([Parameter('publish_study_topics', value=False)])
        # What the loop met up to here (it runs on while the study is simulated).
        rejects, timeouts = dict(ctrl.rejects.counts), ctrl.counters['feedback_timeouts']
        mock_timeouts, steps = mock.arm.timeouts, mock.steps
        assert h.spin_until(lambda: rec.t and rec.t[-1] >= DURATION, CATCH_UP_S), (
            len(rec.t), rec.t[-1:])
        t, e = rec.window(DURATION)
        run = sim.simulate(sim.tracking_scenario(), law, duration=t[-1] + 0.001)
        ours = np.sqrt(np.mean(e ** 2, axis=0))
        study = [m['rmse_rad'] for m in sim.result_metrics(run)['joints']]
        for j in range(2):
            assert ours[j] == pytest.approx(study[j], rel=TOLERANCE)
        assert not rejects and timeouts == 0 and mock_timeouts == 0, (
            rejects, timeouts, mock_timeouts, steps)
        # Lockstep: one command per step, stamps 1 ms apart, from t = 0.
        assert t[0] == 0.0 and np.allclose(np.diff(t), 0.001, atol=1e-9)
    finally:
        h.close()


def test_two_namespaced_stacks_run_without_cross_talk(domain_id):
    h = Harness(domain_id)
    try:
        m1, c1, t1 = stack(h, 'tde_nrlsmc', namespace='/arm1')
        m2, c2, t2 = stack(h, 'tde_nrlsmc', namespace='/arm2')
        h.spin_until(lambda: m1.started and m2.started, 10.0)
        # Make arm2 different: a hold profile at another place.
        t2.set_parameters([t2.get_parameter('profile').__class__('profile', value='hold')])
        assert h.spin_until(lambda: m1.sim_time >= 1.0 and m2.sim_time >= 1.0, 60.0)
        assert c1.get_fully_qualified_name() == '/arm1/controller'
        # each arm's joint_states: its own controller and trajectory (the tool pose) only
        assert m1.count_subscribers('/arm1/joint_states') == 2
        assert m2.count_subscribers('/arm2/joint_states') == 2
        assert m1.count_publishers('/arm1/effort_controller/commands') == 1
        assert m1.count_publishers('/arm1/clock') == 1 and m1.count_publishers('/clock') == 0
        assert t1.get_clock().now().nanoseconds <= int(m1.sim_time * 1e9) + 1
        # Each mock steps only on its own controller's commands: one per step.
        assert abs(m1.arm.commands - m1.steps) <= 2 and abs(m2.arm.commands - m2.steps) <= 2
        q1 = m1.arm.state[0]
        q2 = m2.arm.state[0]
        assert not math.isclose(q1, q2, abs_tol=1e-3)
        assert c1.rejects.total == 0 and c2.rejects.total == 0
        # Each node's diagnostics name the device it drives or is: two arms told apart.
        diag = DiagRecorder(h.node('observer'))
        names = [f'/{ns}/{n}: {s}' for ns in ('arm1', 'arm2')
                 for n, s in (('mock_hardware', 'mock arm'), ('controller', 'controller'),
                              ('trajectory', 'trajectory'))]
        want = {n: f'uwmanip-mock /{n.split("/")[1]}/mock_hardware' for n in names}

        def ids():
            return {n: diag.find(n).hardware_id if diag.find(n) else None for n in names}
        # (a node's first status may come before it has heard the arm side's servo_modes)
        assert h.spin_until(lambda: ids() == want, 10.0), ids()
    finally:
        h.close()


def test_an_emergency_stop_mid_motion_holds_and_release_resumes_without_a_torque_step(
        domain_id):
    """Stop at 2 s of Eq. 21: the arm holds (0.0004 rad moved in 1 s here); after the
    release the torque goes on as smoothly as in motion (steps 0.013 / 0.004 N m here,
    0.021 / 0.006 N m per sample in motion)."""
    h = Harness(domain_id)
    try:
        mock = h.add(MockHardwareNode, {'mode': 'lockstep', 'lockstep_timeout': 0.005})
        ctrl = h.add(ControllerNode, {'use_sim_time': True, 'feedback_timeout': 1.0,
                                      'epsilon': 5.0})
        traj = h.add(TrajectoryNode, {'use_sim_time': True, 'start_time': 0.0})
        probe = h.node('operator')
        states = []
        deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        probe.create_subscription(JointState, 'joint_states', lambda m: states.append(
            (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, list(m.position)[:2],
             list(m.effort)[:2])), deep)  # the arm's joints (then gripper_joint)
        stop = probe.create_publisher(Bool, 'emergency_stop', ESTOP_QOS)
        release = probe.create_client(Trigger, '/mock_hardware/release')
        assert h.spin_until(lambda: mock.sim_time >= 2.0, 60.0)
        stop.publish(Bool(data=True))
        assert h.spin_until(lambda: mock.estop.active and ctrl.supervisor.estopped and
                            traj.supervisor.paused, 5.0)
        assert mock.arm.mode is ServoMode.HOLD
        t_stop = mock.sim_time
        q_stop = np.array(mock.arm.state[:2])
        assert h.spin_until(lambda: mock.sim_time >= t_stop + 1.0, 60.0)
        moved = np.abs(np.array(mock.arm.state[:2]) - q_stop)
        assert np.all(moved < 0.01), moved  # README: holds within 0.01 rad
        r = h.call(release, Trigger.Request())
        assert not r.success and 'still true' in r.message
        stop.publish(Bool(data=False))
        assert h.spin_until(lambda: not mock.estop.latch.demand, 5.0)
        h.spin_for(0.2)
        assert mock.estop.active and ctrl.supervisor.estopped  # latched until released
        t_release = mock.sim_time
        assert h.call(release, Trigger.Request()).success
        assert h.spin_until(lambda: mock.arm.mode is ServoMode.TORQUE
                            and not traj.supervisor.paused, 5.0)
        assert h.spin_until(lambda: mock.sim_time >= t_release + 1.0, 60.0)
        tau = np.array([e for t, _, e in states if t_release - 0.2 <= t <= t_release + 0.5])
        steps = np.max(np.abs(np.diff(tau, axis=0)), axis=0)
        moving = np.array([e for t, _, e in states if 1.0 <= t <= 2.0])
        typical = np.max(np.abs(np.diff(moving, axis=0)), axis=0)
        assert np.all(steps < np.maximum(2.0 * typical, 0.5)), (steps, typical)
    finally:
        h.close()


# (the stiff set's coupled TDE loop is one the check calls unstable: allowed explicitly)
@pytest.mark.parametrize('gains', [{}, {'k1': 30.0, 'k2': 60.0, 'c': 20.0,
                                        'allow_unstable_gains': True}])
def test_a_reference_beyond_the_limit_ends_inside_the_soft_band(domain_id, gains):
    """An elbow reference at 2.8 rad (beyond its 2.4 rad limit), with the Table 3 gains and
    with a stiff set: the arm ends inside the soft band (2.228 rad here, gravity holding it
    just inside 2.25), never past the limit or at the hard stop."""
    h = Harness(domain_id)
    try:
        mock = h.add(MockHardwareNode, {'mode': 'lockstep', 'lockstep_timeout': 2.0,
                                        'waves_enabled': False,
                                        'initial_positions': [0.0, 1.5]})
        # The join from the arm at the actuators' speed, so the reference reaches the
        # limit within the run.
        ctrl = h.add(ControllerNode, dict({'use_sim_time': True, 'feedback_timeout': 1.0,
                                           'join_speed': 6.0, 'join_acceleration': 100.0},
                                          **gains))
        probe = h.node('bad_reference')
        pub = probe.create_publisher(JointTrajectory, 'reference', QOS)
        peak = [0.0]

        def send():
            msg = JointTrajectory(joint_names=['joint1', 'joint2'], points=[
                JointTrajectoryPoint(positions=[0.0, 2.8], velocities=[0.0, 0.0],
                                     accelerations=[0.0, 0.0])])
            msg.header.stamp = ctrl.get_clock().now().to_msg()
            pub.publish(msg)
            peak[0] = max(peak[0], mock.arm.state[1])
        probe.create_timer(0.01, send)
        assert h.spin_until(lambda: mock.sim_time >= 4.0, 120.0)
        soft_hi = description().soft_limits[3]
        hard_hi = description().position_limits[3]
        assert ctrl.supervisor.counts()["reference_clamped"] > 0
        assert peak[0] < hard_hi and mock.arm.stop_contacts == 0, peak
        assert soft_hi - 0.15 < mock.arm.state[1] <= soft_hi + 0.02, mock.arm.state
    finally:
        h.close()


def test_a_tool_goal_ends_with_the_gripper_within_5_mm_of_the_target(domain_id):
    """``ros2 topic pub -1 /trajectory/tool_goal geometry_msgs/msg/PointStamped`` on the
    lockstep stack: the inverse kinematics, a rest-to-rest move within the goal's speed and
    acceleration, the law tracking it, and ``~/goal_status`` saying arrived; the gripper's
    point (the arm's own joint angles through the URDF's chain) within 5 mm of the target."""
    h = Harness(domain_id)
    try:
        mock, ctrl, traj = stack(h, 'tde_nrlsmc')
        traj.set_parameters([Parameter('profile', value='hold')])
        assert h.spin_until(lambda: mock.sim_time >= 1.0, 60.0)
        operator = h.node('operator')
        goal = operator.create_publisher(PointStamped, '/trajectory/tool_goal', QOS)
        said = []
        operator.create_subscription(DiagnosticStatus, '/trajectory/goal_status',
                                     said.append, REFERENCE_QOS)
        assert h.spin_until(lambda: goal.get_subscription_count() > 0, 10.0)
        target = kinematics.forward((0.5, 0.8))
        msg = PointStamped()
        msg.header.frame_id = 'arm_base_link'
        msg.point.x, msg.point.z = target.x, target.z
        goal.publish(msg)

        def state():
            return said[-1].values[0].value if said else ''
        assert h.spin_until(lambda: state() == 'arrived', 120.0), [s.message for s in said]
        assert [s.values[0].value for s in said][0] == 'moving'
        assert traj.get_parameter('profile').value == 'setpoint'  # the goal, as parameters
        tool = kinematics.forward(mock.arm.state[:2])
        assert math.hypot(tool.x - target.x, tool.z - target.z) < 0.005, (tool, target)
        # an unreachable point is refused, saying why, and the arm stays where it is
        msg.point.x, msg.point.z = 0.0, -0.7
        goal.publish(msg)
        assert h.spin_until(lambda: state() == 'refused', 10.0), [s.message for s in said]
        assert 'out of reach' in said[-1].message
        assert said[-1].level == DiagnosticStatus.ERROR
        h.spin_for(0.5)
        assert state() == 'refused'  # the arrived goal is not said again over it
    finally:
        h.close()


class RawJointStates:
    """A JointState topic taken serialised on a hot-path thread, decoded when read.

    Served by the harness's executor, a recorder of a lockstep stack's 1 kHz topics lags
    the loop (the controller's own hot path) by more than the publishers keep (100), and a
    lagging reliable reader loses samples.  ``close`` before the harness.
    """

    def __init__(self, node, topic: str, *fields: str) -> None:
        self.fields = fields
        self._raw, self._rows = [], []
        deep = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)
        self._hot = hot_path.HotPath(node, [(JointState, topic, self._raw.append, deep, True)],
                                     suffix=f'rec{id(self) % 10000}')

    def close(self) -> None:
        self._hot.close()

    def rows(self):
        """[(stamp [s], *fields)] of every message taken so far, the arm's joints only
        (the mock's joint_states carry gripper_joint too)."""
        for data in self._raw[len(self._rows):]:
            m = joint_state_cdr.decode(data)
            idx = [list(m.name).index(j) for j in ('joint1', 'joint2')]
            self._rows.append((m.sec + m.nanosec * 1e-9,
                               *([getattr(m, f)[i] for i in idx] for f in self.fields)))
        return self._rows

    def newest(self) -> float:
        rows = self.rows()
        return rows[-1][0] if rows else float('-inf')


def _trajectory(points, start: float = 0.0) -> JointTrajectory:
    msg = JointTrajectory(joint_names=['joint1', 'joint2'])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(round(start * 1e9), 1_000_000_000)
    for t, q in points:
        pt = JointTrajectoryPoint(positions=list(q))
        pt.time_from_start.sec, pt.time_from_start.nanosec = divmod(round(t * 1e9),
                                                                    1_000_000_000)
        msg.points.append(pt)
    return msg


def test_a_waypoint_trajectory_passes_each_point_in_time_and_a_replacement_joins_smoothly(
        domain_id):
    """``ros2 topic pub -1 /trajectory/joint_trajectory trajectory_msgs/msg/JointTrajectory``
    on the lockstep stack, the sea running: five points, stamped 1 s ahead, each passed
    within ``goal_tolerance`` at its time, ``~/goal_status`` counting them and saying
    arrived; then a trajectory replaced mid-motion by another joins it with no step in the
    reference, the arm's q and q-dot or the applied torque beyond the motion's own."""
    h = Harness(domain_id)
    recorders = []
    try:
        # The node's own lookahead: points go out 0.5 s ahead, so the controller has each
        # at its time however late this process hands the node its /clock.
        mock, ctrl, traj = stack(h, 'tde_nrlsmc', trajectory={'lookahead': 0.5})
        traj.set_parameters([Parameter('profile', value='hold')])
        operator = h.node('operator')
        said = []
        states = RawJointStates(operator, 'joint_states', 'position', 'velocity')
        torques = RawJointStates(operator, '/controller/torque_applied', 'effort')
        refs = RawJointStates(operator, '/controller/reference_joint_states', 'position',
                              'velocity')
        recorders.extend((states, torques, refs))
        operator.create_subscription(DiagnosticStatus, '/trajectory/goal_status',
                                     said.append, REFERENCE_QOS)
        pub = operator.create_publisher(JointTrajectory, '/trajectory/joint_trajectory', QOS)
        assert h.spin_until(lambda: mock.sim_time >= 1.0 and pub.get_subscription_count(),
                            60.0)
        start = mock.sim_time + 1.0
        pub.publish(_trajectory(FIVE_POINTS, start))

        def state():
            return said[-1].values[0].value if said else ''
        assert h.spin_until(lambda: state() == 'arrived', 180.0), [s.message for s in said]
        assert traj.get_parameter('profile').value == 'trajectory'
        seen = [(s.values[0].value, {kv.key: kv.value for kv in s.values}.get(
            'points_passed', '')) for s in said]
        assert seen[0] == ('scheduled', '') and ('moving', '2/5') in seen, seen
        tolerance = traj.settings.goal_tolerance  # per joint

        def caught_up(t):  # the recorders take 3 kHz in this process: they lag the loop
            return lambda: all(x.newest() >= t for x in (states, refs, torques))
        assert h.spin_until(caught_up(start + FIVE_POINTS[-1][0]), 120.0)
        for t, q in FIVE_POINTS:
            at = min(states.rows(), key=lambda s: abs(s[0] - (start + t)))
            assert abs(at[0] - (start + t)) < 0.002, at  # none lost
            assert np.all(np.abs(np.array(at[1]) - q) <= tolerance), (t, at, q)

        # A replacement mid-motion: the second trajectory starts from the reference then.
        t_first = mock.sim_time
        pub.publish(_trajectory([(3.0, (0.8, 0.6)), (6.0, (0.2, 0.3))]))
        assert h.spin_until(lambda: mock.sim_time >= t_first + 1.5, 60.0)
        t_swap = mock.sim_time
        pub.publish(_trajectory([(2.0, (0.3, 0.9)), (4.0, (0.4, 0.4))]))
        assert h.spin_until(lambda: mock.sim_time >= t_swap + 2.0, 60.0)
        assert h.spin_until(caught_up(t_swap + 1.0), 120.0)

        def steps(series, k, t0, t1):
            rows = [s for s in series.rows() if t0 <= s[0] < t1]
            d = np.abs(np.diff(np.array([s[k] for s in rows]), axis=0))
            return np.max(d, axis=0), rows[int(np.argmax(np.max(d, axis=1)))][0]
        # Each starts at the node's frontier, lookahead (0.5 s) after it was sent.
        ahead = traj.get_parameter('lookahead').value
        for name, series, parts in (('reference', refs, (1, 2)), ('arm', states, (1, 2)),
                                    ('torque', torques, (1,))):
            for k in parts:
                across, when = steps(series, k, t_swap + ahead - 0.2, t_swap + ahead + 0.3)
                own, _ = steps(series, k, t_first + ahead + 0.2, t_swap + ahead - 0.2)
                assert np.all(across <= 1.5 * own + 1e-4), (name, k, across, own, when)
    finally:
        for r in recorders:
            r.close()
        h.close()


def test_a_jog_stops_within_the_deadman_timeout_plus_its_stopping_distance(domain_id):
    """A joystick's 20 Hz ``~/jog`` at 0.2 rad/s for joint1 on the lockstep stack, then
    silence: the reference keeps the jog speed for ``jog_timeout`` after the last message,
    comes to rest within the filter's stopping distance (2 v / w), and the arm stops
    there."""
    h = Harness(domain_id)
    recorders = []
    try:
        mock, ctrl, traj = stack(h, 'tde_nrlsmc')
        traj.set_parameters([Parameter('profile', value='hold')])
        operator = h.node('operator')
        states = RawJointStates(operator, 'joint_states', 'position')
        refs = RawJointStates(operator, '/controller/reference_joint_states', 'position',
                              'velocity')
        recorders.extend((states, refs))
        pub = operator.create_publisher(JointState, '/trajectory/jog', QOS)
        assert h.spin_until(lambda: mock.sim_time >= 1.0 and pub.get_subscription_count(),
                            60.0)
        t_last = None
        for k in range(40):  # 2 s of sim time at 20 Hz
            assert h.spin_until(lambda: mock.sim_time >= 1.0 + 0.05 * k, 30.0)
            pub.publish(JointState(name=['joint1'], velocity=[0.2]))
            t_last = mock.sim_time
        assert traj.get_parameter('profile').value == 'jog'
        timeout = traj.get_parameter('jog_timeout').value
        omega = traj.supervisor.generator.profile.omega
        rest_by = t_last + timeout + 8.5 / omega  # the velocity below 0.2 % by then
        assert h.spin_until(lambda: mock.sim_time >= rest_by + 1.0, 120.0)
        assert h.spin_until(lambda: min(states.newest(), refs.newest()) >= rest_by + 1.0,
                            120.0)
        moving = [v[0] for t, _, v in refs.rows() if t_last - 0.5 < t < t_last]
        assert min(moving) == pytest.approx(0.2, abs=1e-3)  # at the jog speed
        # The deadman: the reference slows from the last message's timeout on (within the
        # 0.05 s the node's /clock may lag or the message take, in this one process) ...
        t_slow, at_slow = next((t, p[0]) for t, p, v in refs.rows()
                               if t > t_last - 0.5 and v[0] < 0.2 - 1e-3)
        assert abs(t_slow - (t_last + timeout)) < 0.05, (t_slow, t_last)
        # ... and comes to rest within the filter's stopping distance, 2 v / w.
        rest = [(p[0], v[0]) for t, p, v in refs.rows() if t >= rest_by]
        assert max(abs(v) for _, v in rest) < 0.001
        assert rest[-1][0] - at_slow <= 2.0 * 0.2 / omega * 1.01
        arm = [q[0] for t, q in states.rows() if t >= rest_by + 0.5]
        assert max(abs(q - rest[-1][0]) for q in arm) < traj.settings.goal_tolerance[0]
    finally:
        for r in recorders:
            r.close()
        h.close()
