"""The ``trajectory`` node: publishes the reference on ``reference``.

The decisions are ``supervision.trajectory_supervisor``'s; this node wires it to the clock,
the topics, the parameters and the ``~/restart`` service.

It also publishes the gripper's pose, ``~/tool_pose`` (geometry_msgs/PoseStamped in the
URDF's root frame, ``arm_base_link``; the tool point at the end of link 2, pitched about
-y, ``core.kinematics``), from ``joint_states`` at most at ``rate_hz``, stamped as the
sample.  The 1 kHz samples are taken by a hot-path thread on the helper node
``trajectory_io`` (``ros/hot_path.py``), and only a sample a pose is due for is decoded.

trajectory_msgs/JointTrajectory, stamped, with ``joint_names`` and one point holding
positions [rad], velocities [rad/s] and accelerations [rad/s^2] at its time: the stamp
plus the point's ``time_from_start``, which is ``lookahead``.  The node works at that
frontier: profile time t is the point being published, valid at clock time t0 + t (t0 =
``start_time``, or ``lookahead`` after the first tick, so the first point is the profile's
t = 0), and a profile change, a restart or a pause takes effect there, after the points
already sent.  When ``start_time`` lies before the first frontier, the first message also
carries the profile's points from then (or from now, if it has passed) at ``rate_hz``, so
the profile is followed from its start whatever the lookahead.
Profiles: ``sine`` (Eq. 21 by default), ``setpoint`` (a quintic rest-to-rest move to
``target`` in ``move_duration``, from wherever the reference is) and ``hold``.  Changing the
profile or any of its values at runtime blends the reference over ``blend_time`` with no jump
in position, velocity or acceleration.  With ``start_from: reference`` the node first waits
(``start_wait``) for the point the controller holds on ``controller/reference`` and begins
there, blending into the profile over ``blend_time``: a restarted node joins the running
reference with no step.
"""

import time
from typing import Any, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped, Twist, TwistStamped
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from uwmanip_control.core import kinematics, waypoints
from uwmanip_control.core.rejects import Rejected
from uwmanip_control.core.trajectory import StartFrom
from uwmanip_control.ros import (diagnostics, hot_path, joint_state_cdr, parameters, process,
                                 servo_modes)
from uwmanip_control.ros.estop import EstopFollower
from uwmanip_control.ros.qos import QOS, REFERENCE_QOS
from uwmanip_control.supervision.trajectory_params import NAMES, Settings, SPECS
from uwmanip_control.supervision.trajectory_supervisor import TrajectorySupervisor

__all__ = ['TrajectoryNode', 'main', 'NAMES', 'SPECS', 'Settings']

REFERENCE_SOURCE = 'controller/reference'  # the controller's held reference (remappable)


class TrajectoryNode(Node):
    def __init__(self, node_name: str = 'trajectory', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        parameters.declare(self, SPECS)
        settings = Settings(parameters.current_values(self, NAMES))
        self.supervisor = TrajectorySupervisor(settings, time.monotonic(), REFERENCE_SOURCE)
        self._ahead = Duration(seconds=settings.lookahead).to_msg()
        self.pub = self.create_publisher(JointTrajectory, 'reference', REFERENCE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', QOS)
        self._timer = self.create_timer(1.0 / settings.rate_hz, self._tick)
        self._last_count = 0
        self._arm: Optional[servo_modes.ArmState] = None  # the latest servo_modes
        self.create_timer(1.0, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        servo_modes.subscribe(self, self._on_arm_state)
        parameters.install_parameter_handlers(self, NAMES, self._check, self._apply)
        self.create_service(Trigger, '~/restart', self._srv_restart)
        self.tool_pub = self.create_publisher(PoseStamped, '~/tool_pose', QOS)
        self._tool_frame = kinematics.base_frame()
        self._tool_due = 0.0  # [s] steady: joint_states before then are not even decoded
        self._hot: Optional[hot_path.HotPath] = None  # started last, once the node is built
        # Goals: a joint goal, a tool goal, and the goal's state (latched).
        self._measured: Optional[Tuple[float, ...]] = None  # q [rad], joints order (hot path)
        self._goal_said = ('', '')  # the goal's (state, progress) last published
        self.goal_pub = self.create_publisher(DiagnosticStatus, '~/goal_status', REFERENCE_QOS)
        self.create_subscription(JointState, '~/goal', self._on_goal, QOS)
        self.create_subscription(PointStamped, '~/tool_goal', self._on_tool_goal, QOS)
        self.create_subscription(JointTrajectory, '~/joint_trajectory', self._on_trajectory,
                                 QOS)
        # Jogging: joint velocities, or the tool's (a joystick's Twist, teleop_twist_joy).
        self.create_subscription(JointState, '~/jog', self._on_jog, QOS)
        if settings.jog_tool_stamped:
            self.create_subscription(TwistStamped, '~/jog_tool',
                                     lambda m: self._on_jog_tool(m.twist), QOS)
        else:
            self.create_subscription(Twist, '~/jog_tool', self._on_jog_tool, QOS)
        self.estop = EstopFollower(self, self._on_estop)
        self._source = None
        self.get_logger().info(f'profile {settings.kind.value} on {settings.joints} '
                               f'at {settings.rate_hz:g} Hz')
        if settings.start_from is StartFrom.REFERENCE:
            self._source = self.create_subscription(JointTrajectory, REFERENCE_SOURCE,
                                                    self._on_source, QOS)
        self._tick()  # t = 0 goes out at once (latched), not one period late
        # Last, once the node is built: the 1 kHz joint_states off the executor.
        self._hot = hot_path.HotPath(
            self, [(JointState, 'joint_states', self._on_joint_state_raw, QOS, True)])

    @property
    def settings(self) -> Settings:
        return self.supervisor.settings

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def profile_time(self) -> float:
        """Profile time t [s] of the point published now (``lookahead`` past it)."""
        return self.supervisor.profile_time(self._now())

    def _say(self) -> None:
        for level, message in self.supervisor.drain_log():
            diagnostics.log(self.get_logger(), level, message)

    def _on_source(self, msg: JointTrajectory) -> None:
        if not msg.points:
            return
        pt = msg.points[0]
        if self.supervisor.on_held_reference(msg.joint_names, pt.positions, pt.velocities,
                                             pt.accelerations):
            self._stop_listening()
            self._say()
            self._tick()

    def _stop_listening(self) -> None:
        if self._source is not None:
            self.destroy_subscription(self._source)
            self._source = None

    def _check(self, values: Dict[str, Any]) -> Settings:
        return self.supervisor.check(values)

    def _on_arm_state(self, state: servo_modes.ArmState) -> None:
        self._arm = state
        self.supervisor.on_arm_limits(state.limits)
        self._say()

    def _apply(self, new: Settings) -> None:
        old_rate = self.settings.rate_hz
        self.supervisor.apply(new, self._now())
        if new.rate_hz != old_rate:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / new.rate_hz, self._tick)
        self._say()

    def restart(self) -> Tuple[bool, str]:
        """Begin the configured profile at t = 0 now, joining from the current reference.

        Returns (done, what was done or why not), as ``~/restart`` answers.
        """
        done = self.supervisor.restart(self._now())
        self._say()
        if done[0]:
            self._tick()
        return done

    def _on_estop(self, stopped: bool) -> None:
        self.supervisor.on_estop(stopped, self._now())
        self._say()

    def _srv_restart(self, request, response):
        response.success, response.message = self.restart()
        return response

    # ------------------------------------------------------------------ goals
    def _on_goal(self, msg: JointState) -> None:
        now = self._now()
        try:
            values = self.supervisor.goal(list(msg.name), list(msg.position), now)
        except Rejected as err:
            self._goal_refused(f'goal refused: {err.detail}')
            return
        self._start_goal(values, now, f'joint goal {dict(zip(msg.name, msg.position))}')

    def _on_tool_goal(self, msg: PointStamped) -> None:
        now = self._now()
        p = msg.point
        try:
            values = self.supervisor.tool_goal(msg.header.frame_id, p.x, p.y, p.z, now)
        except Rejected as err:
            self._goal_refused(f'tool goal refused: {err.detail}')
            return
        self._start_goal(values, now, f'tool goal ({p.x:.4f}, {p.z:.4f}) m')

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        """Take a waypoint trajectory; one point at time 0 is a joint goal (planned here)."""
        now = self._now()
        points = msg.points
        if len(points) == 1 and _seconds(points[0].time_from_start) == 0.0:
            self._on_goal(JointState(name=list(msg.joint_names),
                                     position=list(points[0].positions)))
            return
        # One point past the most a trajectory may have is enough to refuse it for its count.
        wps = [waypoints.Waypoint(_seconds(p.time_from_start), tuple(p.positions),
                                  tuple(p.velocities) if len(p.velocities) else None,
                                  tuple(p.accelerations) if len(p.accelerations) else None)
               for p in points[:waypoints.MAX_WAYPOINTS + 1]]
        try:
            spline = self.supervisor.trajectory(list(msg.joint_names), wps,
                                                _seconds(msg.header.stamp), now)
        except Rejected as err:
            self._goal_refused(f'trajectory refused: {err.detail}')
            return
        self._say()
        if spline is None:  # scheduled for its stamp
            self._goal_said = ('', '')
            self._say_goal()
            return
        self._begin_trajectory(spline)

    def _on_jog(self, msg: JointState) -> None:
        try:
            values = self.supervisor.jog(list(msg.name), list(msg.velocity), self._now())
        except Rejected as err:
            self._jog_refused(err.detail)
            return
        self._jog_refused(self._apply_values(values))

    def _on_jog_tool(self, msg: Twist) -> None:
        """Jog the tool by linear.x and linear.z [m/s] in the arm's plane.

        The rest cannot be done (no y, and the tool's pitch follows the joints) and is not
        used.
        """
        try:
            values = self.supervisor.jog_tool(msg.linear.x, msg.linear.z, self._now())
        except Rejected as err:
            self._jog_refused(err.detail)
            return
        self._jog_refused(self._apply_values(values))

    def _jog_refused(self, why: str) -> None:
        # A joystick sends 10-50 messages a second: one line every 2 s says it.
        if why:
            self.get_logger().warn(f'jog refused: {why}', throttle_duration_sec=2.0)

    def _apply_values(self, values: Dict[str, Any]) -> str:
        """Apply the supervisor's parameter values (if any) at once; '' or why refused.

        Through the node's own parameters: validated once, recorded on ``~/parameters``.
        """
        if not values:
            return ''
        result = self.set_parameters_atomically(
            [Parameter(name, value=value) for name, value in values.items()])
        if not result.successful:
            self.supervisor.unstage()
            return result.reason
        self._say()
        return ''

    def _begin_trajectory(self, spline: waypoints.WaypointSpline) -> None:
        """Make ``spline`` the profile.

        ``profile: trajectory`` is set through the parameters when it is another: one
        validation, one record.
        """
        why = self._apply_values(self.supervisor.start_trajectory(spline, self._now()))
        if why:
            self._goal_refused(f'trajectory refused: {why}')
            return
        self.supervisor.trajectory_started(spline)
        self._goal_said = ('', '')
        self._say()
        self._say_goal()

    def _start_goal(self, values: Dict[str, Any], now: float, what: str) -> None:
        """Make the goal the profile through the parameters (one validation, one record)."""
        why = self._apply_values(values)
        if why:
            self._goal_refused(f'{what} refused: {why}')
            return
        self.supervisor.goal_started(values, now)
        self._goal_said = ('', '')
        self.get_logger().info(f'{what}: moving to {list(values["target"])} rad in '
                               f'{values["move_duration"]:.2f} s')
        self._say_goal()

    def _goal_refused(self, why: str) -> None:
        """Say a goal was refused; the goal followed before goes on.

        Its state is not said again until it changes, so the refusal stays the last word.
        """
        self.get_logger().error(why)
        state, _, progress = self.supervisor.goal_state(self._now(), self._measured)
        self._goal_said = (state, progress)
        self._publish_goal('refused', why, DiagnosticStatus.ERROR, '')

    def _say_goal(self) -> None:
        state, text, progress = self.supervisor.goal_state(self._now(), self._measured)
        if state and (state, progress) != self._goal_said:
            self._goal_said = (state, progress)
            level = DiagnosticStatus.WARN if state in ('settling', 'aborted') \
                else DiagnosticStatus.OK
            self._publish_goal(state, text, level, progress)

    def _publish_goal(self, state: str, text: str, level: bytes, progress: str) -> None:
        values = [KeyValue(key='state', value=state)]
        if progress:
            values.append(KeyValue(key='points_passed', value=progress))
        self.goal_pub.publish(DiagnosticStatus(
            level=level, name='goal', message=text,
            hardware_id=servo_modes.arm_hardware_id(self._arm), values=values))

    def _tick(self) -> None:
        try:
            due = self.supervisor.due_trajectory(self._now())
        except Rejected as err:
            self._goal_refused(f'scheduled trajectory refused at its start: {err.detail}')
            due = None
        if due is not None:
            self._begin_trajectory(due)
        now = self.get_clock().now()
        seconds = now.nanoseconds * 1e-9
        point = self.supervisor.tick(seconds, time.monotonic())
        if not self.supervisor.waiting:
            self._stop_listening()
        self._say()
        self._say_goal()
        if point is None:
            return
        p, v, a = point
        points = [JointTrajectoryPoint(positions=lp, velocities=lv, accelerations=la,
                                       time_from_start=Duration(
                                           seconds=max(0.0, at - seconds)).to_msg())
                  for at, (lp, lv, la) in self.supervisor.lead_in()]
        points.append(JointTrajectoryPoint(positions=p, velocities=v, accelerations=a,
                                           time_from_start=self._ahead))
        msg = JointTrajectory(joint_names=self.settings.joints, points=points)
        msg.header.stamp = now.to_msg()
        self.pub.publish(msg)

    def _on_joint_state_raw(self, raw: bytes) -> None:
        """Publish the tool's pose from a JointState, at most at ``rate_hz`` (hot path)."""
        now = time.monotonic()
        if now < self._tool_due:
            return
        js = joint_state_cdr.decode(raw)
        if js is None:  # not little-endian CDR as written here: the middleware's decoder
            js = joint_state_cdr.from_message(deserialize_message(raw, JointState))
        tool = self.supervisor.tool(js.name, js.position)
        if tool is None:
            return  # not the arm's joints (a gripper's own message, say)
        self._tool_due = now + 1.0 / self.settings.rate_hz
        joints = self.settings.joints
        if all(j in js.name for j in joints):
            self._measured = tuple(float(js.position[js.name.index(j)]) for j in joints)
        msg = PoseStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = js.sec, js.nanosec
        msg.header.frame_id = self._tool_frame
        msg.pose.position.x, msg.pose.position.z = tool.x, tool.z
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = kinematics.quaternion(tool.pitch)
        self.tool_pub.publish(msg)

    def destroy_node(self) -> None:
        if self._hot is not None:
            self._hot.close()
            self._hot = None
        super().destroy_node()

    def _publish_diagnostics(self) -> None:
        level, message, values = self.supervisor.status()
        rate = float(values['published'] - self._last_count)
        self._last_count = values['published']
        diagnostics.publish_status(self, self.diag_pub, 'trajectory',
                                   servo_modes.arm_hardware_id(self._arm), level, message,
                                   {'profile': values['profile'], 'publish_rate_hz': rate,
                                    **{k: v for k, v in values.items() if k != 'profile'}})


def _seconds(t) -> float:
    """Return a builtin_interfaces Time or Duration in seconds."""
    return t.sec + t.nanosec * 1e-9


def main(args: Optional[List[str]] = None) -> int:
    return process.run(TrajectoryNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
