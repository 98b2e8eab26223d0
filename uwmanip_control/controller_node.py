"""The ``controller`` node: TDE-NRLSMC (or a baseline) on every JointState.

Subscribes ``joint_states`` (sensor_msgs/JointState) and ``reference``
(trajectory_msgs/JointTrajectory); publishes ``effort_controller/commands``
(std_msgs/Float64MultiArray, in the order of ``joints``, the convention of ros2_control's
JointGroupEffortController) and, for bags, what the law used and computed:

  ~/reference        trajectory_msgs/JointTrajectory  one point: q_r [rad], qd_r, qdd_r
  ~/reference_joint_states  sensor_msgs/JointState  position = q_r [rad], velocity = qd_r
                     (a robot_state_publisher on it shows the reference arm in RViz)
  ~/error            sensor_msgs/JointState  position = e = q_r - q at the sample [rad],
                                             velocity = e_dot [rad/s]
  ~/sliding_surface  sensor_msgs/JointState  velocity = s = c e + e_dot [rad/s], the law's
                     (on the state predicted lead_time ahead and the previewed reference)
  ~/tde_estimate     sensor_msgs/JointState  effort = H_hat [N m] (as the law used it,
                                             extrapolated with tde_lead_time)
  ~/torque_command   sensor_msgs/JointState  effort = unsaturated law output [N m]
  ~/torque_applied   sensor_msgs/JointState  effort = saturated, commanded torque [N m]

All are stamped with the JointState's stamp and carry the joint names.  dt comes from the
stamps, so simulated time works.  Every decision is made by
``supervision.controller_supervisor``; this node unpacks messages, holds the lock, calls it
and publishes.  Safety: doc/safety.md.
"""

import statistics
import threading
import time
from typing import Any, Dict, List, Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from uwmanip_control.core import hardware, stability
from uwmanip_control.ros import (diagnostics, hot_path, joint_state_cdr, parameters, process,
                                 servo_modes)
from uwmanip_control.ros.estop import EstopFollower
from uwmanip_control.ros.qos import QOS, REFERENCE_QOS
from uwmanip_control.supervision.controller_params import NAMES, Settings, SPECS
from uwmanip_control.supervision.controller_supervisor import ControllerSupervisor, Step
from uwmanip_control.supervision.samples import ahead_of_clock

__all__ = ['ControllerNode', 'main', 'NAMES', 'SPECS', 'Settings']


class ControllerNode(Node):
    """Event-driven sliding-mode controller; importable, see ``main`` for the executable."""

    def __init__(self, node_name: str = 'controller', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        parameters.declare(self, SPECS)
        self.supervisor = ControllerSupervisor(Settings(parameters.current_values(self, NAMES)))
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._latency = diagnostics.WindowStats()
        self.cmd_pub = self.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
        self._pub_ref = self.create_publisher(JointTrajectory, '~/reference', QOS)
        self._pub_ref_js = self.create_publisher(JointState, '~/reference_joint_states', QOS)
        self._pub_err = self.create_publisher(JointState, '~/error', QOS)
        self._pub_s = self.create_publisher(JointState, '~/sliding_surface', QOS)
        self._pub_h = self.create_publisher(JointState, '~/tde_estimate', QOS)
        self._pub_cmd = self.create_publisher(JointState, '~/torque_command', QOS)
        self._pub_tau = self.create_publisher(JointState, '~/torque_applied', QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', QOS)
        self._study_joints: List[str] = []
        self._clock_cache = 0.0
        self._wall_clock = True  # the node's clock is the wall clock (no use_sim_time)
        self._clock_now()
        self._other_commanders = 0
        # joint_states is served by its own thread (hot_path.HotPath); ``_lock`` serialises
        # it with the reference, parameter changes and the watchdog.
        self._lock = threading.Lock()
        self._arm: Optional[servo_modes.ArmState] = None  # the latest servo_modes
        self._hot: Optional[hot_path.HotPath] = None  # started last, once the node is built
        # Two subscriptions on `reference`: the latched one gets a latched publisher's current
        # point at start-up, the volatile one hears every publisher (a volatile publisher
        # cannot serve a latched subscription).  The supervisor drops the second copy.
        self.create_subscription(JointTrajectory, 'reference', self._on_reference,
                                 REFERENCE_QOS)
        self.create_subscription(JointTrajectory, 'reference', self._on_reference, QOS)
        self._watchdog = self.create_timer(self._watchdog_period(), self._tick,
                                           clock=self._steady)
        self.estop = EstopFollower(self, self._on_estop)
        servo_modes.subscribe(self, self._on_servo_modes)
        self.create_timer(hardware.DIAGNOSTICS_PERIOD_S, self._publish_diagnostics,
                          clock=self._steady)
        parameters.install_parameter_handlers(self, NAMES, self._check, self._apply)
        self._hot = hot_path.HotPath(
            self, [(JointState, 'joint_states', self._on_joint_state_raw, QOS, True)])
        s = self.settings
        self.get_logger().info(f'{s.config.law.value} on {s.joints}, '
                               f'feedback_timeout {s.feedback_timeout} s')

    # ------------------------------------------------------------------ state
    @property
    def settings(self) -> Settings:
        """The validated parameters in force."""
        return self.supervisor.settings

    @property
    def core(self):
        """The running law (uwmanip_control.core.sliding_mode.SlidingModeController)."""
        return self.supervisor.core

    @property
    def has_reference(self) -> bool:
        """True once a reference point (or the hold at the arm) is in force."""
        return self.supervisor.has_reference

    @property
    def rejects(self):
        """Rejected inputs by reason (``counts``, ``total``)."""
        return self.supervisor.rejects

    @property
    def counters(self) -> Dict[str, int]:
        """Every diagnostics counter: timeouts, commands, restarts, rejections by reason."""
        with self._lock:
            return self.supervisor.counts()

    # ------------------------------------------------------------------ plumbing
    def _watchdog_period(self) -> float:
        return min(0.05, self.settings.feedback_timeout / 4.0)

    def _flush_log(self) -> None:
        for level, text in self.supervisor.drain_log():
            diagnostics.log(self.get_logger(), level, text)

    def _check(self, values: Dict[str, Any]) -> Settings:
        """Validate a change (raises ValueError): specs, allowed gains, limits inside the arm's."""
        new = Settings(values)
        with self._lock:
            why = self.supervisor.gain_refusal(new) or self.supervisor.limits_refusal(new)
        if why:
            raise ValueError(why)
        return new

    def _apply(self, new: Settings) -> None:
        with self._lock:
            old = self.settings
            self.supervisor.apply(new)
        if new.feedback_timeout != old.feedback_timeout:
            self._watchdog.cancel()
            self.destroy_timer(self._watchdog)
            self._watchdog = self.create_timer(self._watchdog_period(), self._tick,
                                               clock=self._steady)
        self.get_logger().info(f'parameters applied: law {new.config.law.value}')

    # ------------------------------------------------------------------ inputs
    def _on_reference(self, msg: JointTrajectory) -> None:
        st = msg.header.stamp
        points = [(pt.positions, pt.velocities, pt.accelerations,
                   pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9)
                  for pt in msg.points]
        with self._lock:
            self.supervisor.on_reference(msg.joint_names, points, st.sec + st.nanosec * 1e-9,
                                         time.monotonic(),
                                         self.get_clock().now().nanoseconds * 1e-9)
            self._flush_log()

    def _clock_now(self) -> float:
        """Read the node's clock [s] (ROS time: simulated under use_sim_time) into the cache.

        Also notes whether that clock is the wall clock (no simulated time in force).
        """
        clock = self.get_clock()
        self._clock_cache = clock.now().nanoseconds * 1e-9
        self._wall_clock = not clock.ros_time_is_active
        self.supervisor.sim_time = not self._wall_clock
        return self._clock_cache

    def _on_joint_state_raw(self, raw: bytes) -> None:
        """Take joint_states serialised: one too long to be a real arm's is not decoded."""
        t_recv = time.perf_counter()
        if len(raw) > hardware.MAX_JOINT_STATE_BYTES:
            with self._lock:
                self.supervisor.refuse_oversize(len(raw), time.monotonic())
                self._flush_log()
            return
        js = joint_state_cdr.decode(raw)
        if js is None:  # not little-endian CDR as written here: the middleware's decoder
            js = joint_state_cdr.from_message(deserialize_message(raw, JointState))
        self._on_joint_state(js, t_recv)

    def _on_joint_state(self, js: joint_state_cdr.JointStateFields, t_recv: float) -> None:
        stamp = js.sec + js.nanosec * 1e-9
        # The future-stamp check needs the clock only for a stamp ahead of the cached reading
        # (refreshed by the watchdog): a clock read costs 5 us, a tenth of the law's step.
        clock_now = self._clock_cache
        if ahead_of_clock(stamp, clock_now):
            clock_now = self._clock_now()
        # The sample's age: ROS time is the wall clock unless simulated time is in force
        # (then not checked: simulated time may run ahead of the /clock messages).
        wall_now = time.time() if self._wall_clock else None
        with self._lock:
            step = self.supervisor.on_joint_state(
                js.name, js.position, js.velocity, js.effort, stamp, time.monotonic(),
                clock_now, wall_now)
            self._flush_log()
            if step is not None:
                self._command(step, js.sec, js.nanosec, t_recv)

    def _command(self, step: Step, sec: int, nanosec: int, t_recv: float) -> None:
        """Publish a step's command, and the study topics stamped sec.nanosec (lock held)."""
        self.cmd_pub.publish(Float64MultiArray(data=step.out.tau))
        self._latency.add(time.perf_counter() - t_recv)
        if self.settings.publish_study:
            self._publish_study(Time(sec=sec, nanosec=nanosec), step)

    def _retry(self) -> None:
        """Answer the newest sample held back, now the arm side's word changed (lock held)."""
        t_recv = time.perf_counter()
        step = self.supervisor.retry(time.monotonic(), time.time() if self._wall_clock else None)
        self._flush_log()
        if step is not None:
            ns = round(step.stamp * 1e9)
            self._command(step, ns // 1_000_000_000, ns % 1_000_000_000, t_recv)

    def _study_messages(self) -> None:
        """Preallocated study messages (reused every sample; fields are overwritten)."""
        names = self.settings.joints
        self._m_ref = JointTrajectory(joint_names=names, points=[JointTrajectoryPoint()])
        self._m_ref_js = JointState(name=names)
        self._m_err = JointState(name=names)
        self._m_s = JointState(name=names)
        self._m_h = JointState(name=names)
        self._m_cmd = JointState(name=names)
        self._m_tau = JointState(name=names)
        self._study_joints = list(names)

    def _publish_study(self, stamp, step: Step) -> None:
        if self._study_joints != self.settings.joints:
            self._study_messages()
        out = step.out
        ref = self._m_ref
        pt = ref.points[0]
        pt.positions, pt.velocities, pt.accelerations = step.p, step.v, step.a
        ref.header.stamp = stamp
        self._pub_ref.publish(ref)
        m = self._m_ref_js
        m.header.stamp, m.position, m.velocity = stamp, step.p, step.v
        self._pub_ref_js.publish(m)
        m = self._m_err
        m.header.stamp, m.position, m.velocity = stamp, step.e, step.e_dot
        self._pub_err.publish(m)
        m = self._m_s
        m.header.stamp, m.velocity = stamp, out.s
        self._pub_s.publish(m)
        m = self._m_h
        m.header.stamp, m.effort = stamp, out.h_hat
        self._pub_h.publish(m)
        m = self._m_cmd
        m.header.stamp, m.effort = stamp, out.tau_command
        self._pub_cmd.publish(m)
        m = self._m_tau
        m.header.stamp, m.effort = stamp, out.tau
        self._pub_tau.publish(m)

    # ------------------------------------------------------------------ safety
    def _tick(self) -> None:
        self._clock_now()
        others = self.count_publishers('effort_controller/commands') - 1
        if others > 0 and not self._other_commanders:
            self.get_logger().warning(f'{others} other publisher(s) on '
                                      'effort_controller/commands: the arm refuses commands '
                                      'and holds until one commander remains')
        self._other_commanders = max(others, 0)
        with self._lock:
            self.supervisor.tick(time.monotonic())
            self._flush_log()

    def _on_estop(self, stopped: bool) -> None:
        with self._lock:
            self.supervisor.set_estop(stopped, self.estop.known)
            self._retry()

    def _on_servo_modes(self, arm: servo_modes.ArmState) -> None:
        self._arm = arm
        with self._lock:
            self.supervisor.on_servo_modes(arm.modes, arm.accepting, arm.why, arm.limits)
            self._retry()

    def safe_stop(self) -> None:
        """Stop commanding: the servos hold position when their command timeout expires."""
        with self._lock:
            self.supervisor.stop()
        if self._hot is not None:
            self._hot.close()
            self._hot = None
        self.get_logger().info('controller stopping: no further commands')

    def destroy_node(self) -> None:
        if self._hot is not None:
            self._hot.close()
            self._hot = None
        super().destroy_node()

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        lat = self._latency.roll()
        with self._lock:
            level, message = self.supervisor.state()
            values: Dict[str, Any] = {'law': self.settings.config.law.value,
                                      'loop_rate_hz': lat['rate_hz']}
            if 'median' in lat:
                values['latency_median_ms'] = lat['median'] * 1e3
                values['latency_p99_ms'] = lat['p99'] * 1e3
                values['latency_max_ms'] = lat['max'] * 1e3
            values.update(self.supervisor.counts())
            values['other_commanders'] = self._other_commanders
            values['emergency_stop'] = self.supervisor.estopped
            periods = self.supervisor.drain_sample_periods()
            settings = self.settings
        if self._other_commanders and level == 'ok':
            level, message = 'warn', 'another publisher on effort_controller/commands'
        if periods:
            dt = statistics.median(periods)
            if dt > 0.0:
                values['sample_period_ms'] = dt * 1e3
                with self._lock:
                    findings = self.supervisor.discrete_check(settings, dt)
                values['discrete_check'] = stability.worst(findings).value
                bad = [str(f) for f in findings
                       if f.severity in (stability.Severity.WARN, stability.Severity.UNSTABLE)]
                if bad and level == 'ok':
                    level, message = 'warn', '; '.join(bad)
        diagnostics.publish_status(self, self.diag_pub, 'controller',
                                   servo_modes.arm_hardware_id(self._arm), level,
                                   message, values)


def main(args: Optional[List[str]] = None) -> int:
    return process.run(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
