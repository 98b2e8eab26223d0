"""The ``trajectory`` node: publishes the reference on ``reference``.

trajectory_msgs/JointTrajectory, stamped, with ``joint_names`` and one point holding
positions [rad], velocities [rad/s] and accelerations [rad/s^2] at its time: the stamp
plus the point's ``time_from_start``, which is ``lookahead``.  The node works at that
frontier: profile time t is the point being published, valid at clock time t0 + t (t0 =
``start_time``, or ``lookahead`` after the first tick, so the first point is the profile's
t = 0), and a profile change, a restart or a pause takes effect there, after the points
already sent.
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

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.time import Time
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from uwmanip_control.core.joint_limits import not_inside
from uwmanip_control.core.trajectory import (HoldProfile, Point, point_in_order, ProfileKind,
                                             ReferenceGenerator, setpoint_from, StartFrom)
from uwmanip_control.ros import diagnostics, parameters, process, servo_modes
from uwmanip_control.ros.estop import EstopFollower
from uwmanip_control.ros.qos import QOS, REFERENCE_QOS
from uwmanip_control.supervision.trajectory_params import NAMES, Settings, SPECS

__all__ = ['TrajectoryNode', 'main', 'NAMES', 'SPECS', 'Settings']

REFERENCE_SOURCE = 'controller/reference'  # the controller's held reference (remappable)


class TrajectoryNode(Node):
    def __init__(self, node_name: str = 'trajectory', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        parameters.declare(self, SPECS)
        self.settings = Settings(parameters.current_values(self, NAMES))
        self._ahead = Duration(seconds=self.settings.lookahead).to_msg()
        self._t0: Optional[float] = None if self.settings.start_time < 0.0 \
            else self.settings.start_time
        self.generator: Optional[ReferenceGenerator] = None
        self.pub = self.create_publisher(JointTrajectory, 'reference', REFERENCE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', QOS)
        self._timer = self.create_timer(1.0 / self.settings.rate_hz, self._tick)
        self._published = 0
        self._last_count = 0
        self.create_timer(1.0, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.arm_limits: Optional[Dict[str, Tuple[float, float]]] = None  # servo_modes'
        self.limits_refusal = ''  # why position_limits may not run against the arm side's
        servo_modes.subscribe(self, self._on_arm_state)
        parameters.install_parameter_handlers(self, NAMES, self._check, self._apply)
        self.create_service(Trigger, '~/restart', self._srv_restart)
        self.restarts = 0
        self.paused = False  # an emergency stop holds the reference
        self._pause_t: Optional[float] = None  # profile time [s] at the pause
        self.estop = EstopFollower(self, self._on_estop)
        self.started_from: Optional[StartFrom] = None  # set when the first point goes out
        self._start_point: Optional[Point] = None
        self._wait_until = time.monotonic() + self.settings.start_wait
        self._source = None
        self.get_logger().info(f'profile {self.settings.kind.value} on {self.settings.joints} '
                               f'at {self.settings.rate_hz:g} Hz')
        if self.settings.start_from is StartFrom.REFERENCE:
            self._source = self.create_subscription(JointTrajectory, REFERENCE_SOURCE,
                                                    self._on_source, QOS)
        self._tick()  # t = 0 goes out at once (latched), not one period late

    @property
    def waiting(self) -> bool:
        """True while start_from is reference and neither it nor start_wait has come."""
        return self._source is not None

    def _on_source(self, msg: JointTrajectory) -> None:
        if self._source is None or not msg.points:
            return
        pt = msg.points[0]
        point = point_in_order(msg.joint_names, pt.positions, pt.velocities,
                               pt.accelerations, self.settings.joints)
        if point is None:
            return  # not our joints (or malformed): keep waiting
        self._start_point = point
        self._stop_waiting()
        self.get_logger().info(f'starting from the held reference {point[0]} rad')
        self._tick()

    def _stop_waiting(self) -> None:
        if self._source is not None:
            self.destroy_subscription(self._source)
            self._source = None

    def _frontier(self, now: Optional[Time] = None) -> float:
        """Clock time [s] of the point published at ``now`` (the clock's): + ``lookahead``."""
        now = self.get_clock().now() if now is None else now
        return now.nanoseconds * 1e-9 + self.settings.lookahead

    def profile_time(self, now: Optional[Time] = None) -> float:
        """Profile time t [s] of the point published at ``now`` (``lookahead`` past it)."""
        frontier = self._frontier(now)
        if self._t0 is None:
            self._t0 = frontier
        return frontier - self._t0

    def _profile(self, s: Settings, t: float, current: Optional[List[float]]):
        if s.kind is ProfileKind.SINE:
            return s.sine
        start = current if current is not None else s.sine.sample(t)[0]
        if s.kind is ProfileKind.SETPOINT:
            return setpoint_from(start, list(s.setpoint.target), s.setpoint.duration, t)
        return HoldProfile(tuple(start))

    def _check(self, values: Dict[str, Any]) -> Settings:
        """Validate a change: the specs' rules, and position_limits inside the arm side's."""
        new = Settings(values)
        why = not_inside(new.joints, new.position_limits, self.arm_limits)
        if why:
            raise ValueError(why)
        return new

    def _on_arm_state(self, state: servo_modes.ArmState) -> None:
        """Take the arm side's limits: a reference outside them is not published."""
        self.arm_limits = state.limits
        self._judge_limits()

    def _judge_limits(self) -> None:
        why = not_inside(self.settings.joints, self.settings.position_limits, self.arm_limits)
        if why and not self.limits_refusal:
            self.get_logger().error(f'not publishing: {why}')
        elif self.limits_refusal and not why:
            self.get_logger().info("position_limits inside the arm side's: publishing")
        self.limits_refusal = why

    def _apply(self, values: Dict[str, Any]) -> None:
        new = Settings(values)
        old = self.settings
        self.settings = new
        self._judge_limits()
        if new.rate_hz != old.rate_hz:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / new.rate_hz, self._tick)
        if self.generator is None or new.joints != old.joints:
            self.generator = None
            return
        if self.paused:
            return  # the reference holds; the new profile starts when the stop ends
        t = self.profile_time()
        current = self.generator.sample(t)[0]
        self.generator.blend_time = new.blend_time
        self.generator.switch(t, self._profile(new, t, current))
        self.get_logger().info(f'profile {new.kind.value} from t = {t:.3f} s')

    def restart(self) -> None:
        """Begin the configured profile at t = 0 now, joining from the current reference.

        The reference keeps its position, velocity and acceleration at this instant and
        blends into the profile over ``blend_time``: repeated runs of one experiment start
        the same profile from its beginning with no step.
        """
        if self.generator is None:
            return  # not started yet: the first tick begins at t = 0 anyway
        t = self.profile_time()
        current = self.generator.sample(t)
        self._t0 = self._frontier()
        self._join(0.0, current)
        self.restarts += 1
        self.get_logger().info(f'profile {self.settings.kind.value} restarted at t = 0')
        self._tick()

    def _on_estop(self, stopped: bool) -> None:
        """Pause: the reference comes to rest where it is; resume: the profile goes on.

        Profile time stands still while paused, and the profile resumes from the held point
        with a blend over ``blend_time``.
        """
        if stopped and not self.paused:
            self.paused = True
            if self.generator is not None:
                t = self.profile_time()
                self._pause_t = t
                self.generator.switch(t, HoldProfile(tuple(self.generator.sample(t)[0])))
            self.get_logger().warning('emergency stop: the reference holds')
        elif not stopped and self.paused:
            self.paused = False
            if self.generator is not None and self._pause_t is not None:
                t_now = self.profile_time()
                current = self.generator.sample(t_now)
                self._t0 += t_now - self._pause_t  # the paused time does not count
                t = self._pause_t
                self._join(t, current)
            self._pause_t = None
            self.get_logger().info('emergency stop over: the profile resumes')

    def _join(self, t: float, point: Point) -> None:
        """Start the configured profile at time t [s] from ``point`` (p, v, a), blended.

        The difference fades out over ``blend_time`` (ReferenceGenerator.begin_from).
        """
        self.generator = ReferenceGenerator(self._profile(self.settings, t, point[0]),
                                            self.settings.blend_time)
        self.generator.begin_from(t, point)

    def _srv_restart(self, request, response):
        if self.paused:
            response.success, response.message = False, 'paused by the emergency stop'
            return response
        if self.waiting:
            response.success, response.message = False, f'waiting for {REFERENCE_SOURCE}'
            return response
        self.restart()
        response.success = True
        response.message = f'profile {self.settings.kind.value} restarted at t = 0'
        return response

    def _tick(self) -> None:
        if self._source is not None:
            if time.monotonic() < self._wait_until:
                return
            self._stop_waiting()
            self.get_logger().warning(f'no {REFERENCE_SOURCE} within start_wait '
                                      f'({self.settings.start_wait:g} s): starting from the '
                                      'profile')
        if self.limits_refusal:
            return  # (said once, and in the diagnostics)
        now = self.get_clock().now()
        t = self.profile_time(now)
        if self.generator is None:
            self.generator = ReferenceGenerator(self._profile(self.settings, t, None),
                                                self.settings.blend_time)
            self.started_from = StartFrom.PROFILE
            if self._start_point is not None:
                self.generator.begin_from(t, self._start_point)
                self._start_point = None
                self.started_from = StartFrom.REFERENCE
        p, v, a = self.generator.sample(t)
        msg = JointTrajectory(joint_names=self.settings.joints,
                              points=[JointTrajectoryPoint(positions=p, velocities=v,
                                                           accelerations=a,
                                                           time_from_start=self._ahead)])
        msg.header.stamp = now.to_msg()
        self.pub.publish(msg)
        self._published += 1

    def _publish_diagnostics(self) -> None:
        rate = float(self._published - self._last_count)
        self._last_count = self._published
        message = f'waiting for {REFERENCE_SOURCE}' if self.waiting \
            else f'profile {self.settings.kind.value}'
        if self.paused:
            message = 'paused: emergency stop'
        level = 'ok'
        if self.limits_refusal:
            level, message = 'error', f'not publishing: {self.limits_refusal}'
        started = self.started_from.value if self.started_from is not None else ''
        diagnostics.publish_status(self, self.diag_pub, 'trajectory', 'uwmanip', level, message,
                                   {'profile': self.settings.kind.value, 'publish_rate_hz': rate,
                                    'published': self._published, 'started_from': started,
                                    'emergency_stop': self.paused,
                                    'arm_limits_known': self.arm_limits is not None})


def main(args: Optional[List[str]] = None) -> int:
    return process.run(TrajectoryNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
