"""The ``controller`` node: TDE-NRLSMC (or a baseline) on every JointState.

Subscribes ``joint_states`` (sensor_msgs/JointState) and ``reference``
(trajectory_msgs/JointTrajectory); publishes ``effort_controller/commands``
(std_msgs/Float64MultiArray, in the order of ``joints``, the convention of ros2_control's
JointGroupEffortController) and, for bags, what the law used and computed:

  ~/reference        trajectory_msgs/JointTrajectory  one point: q_r [rad], qd_r, qdd_r
  ~/error            sensor_msgs/JointState  position = e [rad], velocity = e_dot [rad/s]
  ~/sliding_surface  sensor_msgs/JointState  velocity = s = c e + e_dot [rad/s]
  ~/tde_estimate     sensor_msgs/JointState  effort = H_hat [N m]
  ~/torque_command   sensor_msgs/JointState  effort = unsaturated law output [N m]
  ~/torque_applied   sensor_msgs/JointState  effort = saturated, commanded torque [N m]

All are stamped with the JointState's stamp and carry the joint names.  dt comes from the
stamps, so simulated time works.  Safety: see README, "Safety behaviour".
"""

from collections import deque
import math
import threading
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from uwmanip_control.core import stability
from uwmanip_control.core.sliding_mode import (ControllerConfig, Law, SampleRejected,
                                               SlidingModeController)
from uwmanip_control.core.validation import distinct_names, in_range, ParameterError
from uwmanip_control.ros import diagnostics, hot_path, parameters, process
from uwmanip_control.ros.parameters import ParamSpec
from uwmanip_control.ros.qos import QOS, REFERENCE_QOS

GAINS = ('c', 'k1', 'k2', 'k3', 'alpha', 'delta', 'epsilon', 'mbar', 'torque_limits')

SPECS = [
    ParamSpec('joints', ['joint1', 'joint2'], 'joint names, in command order; changing them '
              'restarts the controller'),
    ParamSpec('law', 'tde_nrlsmc', 'control law: smc | nrlsmc | tde_smc | tde_nrlsmc'),
    ParamSpec('c', 5.0, 'sliding-surface slope c, > 0', '1/s', scalar_or_array=True),
    ParamSpec('k1', 3.0, 'NRL power-term gain k1, > 0', 'rad/s^2', scalar_or_array=True),
    ParamSpec('k2', 6.0, 'NRL tanh-term gain k2, > 0', 'rad/s^2', scalar_or_array=True),
    ParamSpec('k3', 0.0, 'linear reaching gain k3 (k in the paper), >= 0', '1/s^2',
              scalar_or_array=True),
    ParamSpec('alpha', 0.5, 'exponent of fin, > 0', '-', scalar_or_array=True),
    ParamSpec('delta', 0.01, 'boundary layer of fin, in (0, 1)', 'rad/s', scalar_or_array=True),
    ParamSpec('epsilon', 5.0, 'sign-law gain (smc, tde_smc), >= 0', 'rad/s^2',
              scalar_or_array=True),
    ParamSpec('mbar', [0.1, 0.1], 'TDE inertia Mbar (diagonal), > 0', 'kg m^2',
              scalar_or_array=True),
    ParamSpec('torque_limits', [28.0, 11.0], 'saturation per joint, > 0 (FHA-14C/11C peaks)',
              'N m', scalar_or_array=True),
    ParamSpec('delay_samples', 1, 'TDE delay lambda', 'samples', 1, 1000),
    ParamSpec('accel_cutoff_hz', 0.0, 'low-pass cutoff of the TDE acceleration, 0 = off', 'Hz',
              0.0, 10000.0),
    ParamSpec('tde_torque_source', 'effort', 'torque that TDE pairs with each measured '
              'acceleration: effort (JointState.effort, the torque the arm applied; falls back '
              'to command when absent) | command (own past saturated commands)'),
    ParamSpec('feedback_timeout', 0.1, 'joint_states silence that stops commanding and '
              'restarts TDE', 's', 0.001, 10.0),
    ParamSpec('reference_timeout', 0.5, 'reference silence after which the last point is held '
              'with zero velocity and acceleration', 's', 0.001, 3600.0),
    ParamSpec('blend_time', 0.2, 'time constant of the bumpless transfer on law/gain changes',
              's', 0.0, 10.0),
    ParamSpec('inertia_bounds', [0.74, 2.5, 0.17, 0.22], 'effective joint inertia range '
              '[min1, max1, min2, max2, ...] for the discrete-time check; empty = unknown',
              'kg m^2'),
    ParamSpec('check_latency', 0.0, 'sample-to-torque latency assumed by the discrete-time '
              'check in the diagnostics (0.0286 on the 9600 bps link)', 's', 0.0, 1.0),
    ParamSpec('publish_study_topics', True, 'publish ~/reference, ~/error, ~/sliding_surface, '
              '~/tde_estimate, ~/torque_command and ~/torque_applied'),
]
NAMES = [s.name for s in SPECS]


class Settings:
    """Validated node settings built from parameter values."""

    def __init__(self, values: Dict[str, Any]) -> None:
        self.joints: List[str] = distinct_names('joints', values['joints'])
        n = len(self.joints)
        law = Law.parse(values['law'])
        gains = {g: values[g] for g in GAINS}
        for g, v in gains.items():
            if isinstance(v, list) and len(v) == 1:
                gains[g] = v[0]
        delay = values['delay_samples']
        self.feedback_timeout = in_range('feedback_timeout', values['feedback_timeout'], 0.0,
                                         10.0, low_open=True)
        self.reference_timeout = in_range('reference_timeout', values['reference_timeout'],
                                          0.0, 3600.0, low_open=True)
        self.config = ControllerConfig.create(
            n, law=law, delay_samples=delay, accel_cutoff_hz=values['accel_cutoff_hz'],
            max_gap=self.feedback_timeout, blend_time=values['blend_time'], **gains)
        bounds = [float(x) for x in values['inertia_bounds']]
        if bounds and (len(bounds) != 2 * n or any(not (math.isfinite(b) and b > 0.0)
                                                   for b in bounds)
                       or any(bounds[2 * i] > bounds[2 * i + 1] for i in range(n))):
            raise ParameterError('inertia_bounds', bounds, f'empty or {2 * n} positive numbers '
                                 '[min1, max1, ...] with min <= max')
        self.inertia_bounds = [(bounds[2 * i], bounds[2 * i + 1]) for i in range(n)] \
            if bounds else None
        self.publish_study = bool(values['publish_study_topics'])
        self.check_latency = in_range('check_latency', values['check_latency'], 0.0, 1.0)
        if values['tde_torque_source'] not in ('effort', 'command'):
            raise ParameterError('tde_torque_source', values['tde_torque_source'],
                                 'effort or command')
        self.use_effort = values['tde_torque_source'] == 'effort'


class Reference:
    """The latest reference point, mapped to our joint order."""

    def __init__(self, p: Sequence[float], v: Sequence[float], a: Sequence[float],
                 stamp: float, received: float) -> None:
        self.p, self.v, self.a = list(p), list(v), list(a)
        self.stamp = stamp
        self.received = received  # steady clock [s]


class ControllerNode(Node):
    """Event-driven sliding-mode controller; importable, see ``main`` for the executable."""

    def __init__(self, node_name: str = 'controller', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        parameters.declare(self, SPECS)
        self.settings = Settings(parameters.current_values(self, NAMES))
        self.core = SlidingModeController(self.settings.config)
        self.rejects = diagnostics.RejectCounter(self)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._ref: Optional[Reference] = None
        self._ref_timed_out = False
        self._recent_refs: deque = deque(maxlen=8)
        self._last_feedback: Optional[float] = None
        self._feedback_lost = False
        self._stopped = False
        self._name_map: Dict[Tuple[str, ...], Optional[List[int]]] = {}
        self._ref_map: Dict[Tuple[str, ...], Optional[List[int]]] = {}
        self.counters = {'feedback_timeouts': 0, 'reference_timeouts': 0, 'saturated': 0,
                         'commands': 0, 'restarts': 0}
        self._stats = diagnostics.WindowStats()
        self._dts = diagnostics.WindowStats()
        self._last_stamp: Optional[float] = None
        self.cmd_pub = self.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
        self._pub_ref = self.create_publisher(JointTrajectory, '~/reference', QOS)
        self._pub_err = self.create_publisher(JointState, '~/error', QOS)
        self._pub_s = self.create_publisher(JointState, '~/sliding_surface', QOS)
        self._pub_h = self.create_publisher(JointState, '~/tde_estimate', QOS)
        self._pub_cmd = self.create_publisher(JointState, '~/torque_command', QOS)
        self._pub_tau = self.create_publisher(JointState, '~/torque_applied', QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', QOS)
        self._study_joints: List[str] = []
        # joint_states is served by its own thread (hot_path.HotPath); ``_core_lock``
        # serialises it with parameter changes and the watchdog.
        self._core_lock = threading.Lock()
        self._hot = hot_path.HotPath(
            self, [(JointState, 'joint_states', self._on_joint_state, QOS, False)])
        # Two subscriptions on `reference`: the latched one gets a latched publisher's current
        # point at start-up, the volatile one hears every publisher (a volatile publisher
        # cannot serve a latched subscription).  A point heard twice is applied twice: same.
        self.create_subscription(JointTrajectory, 'reference', self._on_reference,
                                 REFERENCE_QOS)
        self.create_subscription(JointTrajectory, 'reference', self._on_reference, QOS)
        self._watchdog = self.create_timer(self._watchdog_period(), self._check_feedback,
                                           clock=self._steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)
        parameters.install_parameter_handlers(self, NAMES, Settings, self._apply)
        self.get_logger().info(
            f'{self.settings.config.law.value} on {self.settings.joints}, '
            f'feedback_timeout {self.settings.feedback_timeout} s')

    # ------------------------------------------------------------------ parameters
    def _watchdog_period(self) -> float:
        return min(0.05, self.settings.feedback_timeout / 4.0)

    def _apply(self, values: Dict[str, Any]) -> None:
        new = Settings(values)
        with self._core_lock:
            old = self.settings
            self.settings = new
            if new.joints != old.joints:
                self.core = SlidingModeController(new.config)
                self._name_map.clear()
                self._ref_map.clear()
                self._ref = None
            else:
                self.core.set_config(new.config)
        if new.feedback_timeout != old.feedback_timeout:
            self._watchdog.cancel()
            self.destroy_timer(self._watchdog)
            self._watchdog = self.create_timer(self._watchdog_period(), self._check_feedback,
                                               clock=self._steady)
        self.get_logger().info(f'parameters applied: law {new.config.law.value}')

    # ------------------------------------------------------------------ inputs
    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _steady_s(self) -> float:
        return time.monotonic()

    def _index(self, cache: Dict, names: Sequence[str]) -> Optional[List[int]]:
        key = tuple(names)
        idx = cache.get(key, False)
        if idx is False:
            pos = {}
            for i, n in enumerate(names):
                if n in pos:
                    pos = None
                    break
                pos[n] = i
            idx = None if pos is None or any(j not in pos for j in self.settings.joints) \
                else [pos[j] for j in self.settings.joints]
            if len(cache) > 64:
                cache.clear()
            cache[key] = idx
        return idx

    def _on_reference(self, msg: JointTrajectory) -> None:
        st = msg.header.stamp
        key = (st.sec, st.nanosec, tuple(msg.joint_names),
               tuple(msg.points[0].positions) if msg.points else ())
        if (st.sec or st.nanosec) and key in self._recent_refs:
            return  # the same point through the other subscription
        self._recent_refs.append(key)
        idx = self._index(self._ref_map, msg.joint_names)
        if idx is None:
            self.rejects.reject('reference_joint_names',
                                f'names {list(msg.joint_names)} lack {self.settings.joints}')
            return
        if not msg.points:
            self.rejects.reject('reference_empty', 'JointTrajectory without points')
            return
        pt = msg.points[0]
        n = len(msg.joint_names)
        if len(pt.positions) != n or len(pt.velocities) not in (0, n) or \
                len(pt.accelerations) not in (0, n):
            self.rejects.reject('reference_length', f'{n} names, {len(pt.positions)} '
                                f'positions, {len(pt.velocities)} velocities, '
                                f'{len(pt.accelerations)} accelerations')
            return
        p = [pt.positions[i] for i in idx]
        v = [pt.velocities[i] for i in idx] if len(pt.velocities) else [0.0] * len(idx)
        a = [pt.accelerations[i] for i in idx] if len(pt.accelerations) else [0.0] * len(idx)
        if not all(math.isfinite(x) for x in p + v + a):
            self.rejects.reject('reference_non_finite', 'NaN or Inf in the reference')
            return
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if stamp == 0.0:
            stamp = self._now_s()
        self._ref = Reference(p, v, a, stamp, self._steady_s())
        if self._ref_timed_out:
            self._ref_timed_out = False
            self.get_logger().info('reference is back')

    def _reference_at(self, t: float, q: Sequence[float]):
        """Reference for time t: extrapolated from the last point, or held when stale."""
        ref = self._ref
        if ref is None:  # nothing received yet: hold where the arm is
            ref = Reference(q, [0.0] * len(q), [0.0] * len(q), t, self._steady_s())
            self._ref = ref
            return ref.p, ref.v, ref.a
        if self._steady_s() - ref.received > self.settings.reference_timeout:
            if not self._ref_timed_out:
                self._ref_timed_out = True
                self.counters['reference_timeouts'] += 1
                self.get_logger().warning(
                    f'reference silent for > {self.settings.reference_timeout} s: holding '
                    'the last point with zero velocity and acceleration')
            n = len(ref.p)
            return ref.p, [0.0] * n, [0.0] * n
        h = min(max(t - ref.stamp, 0.0), self.settings.reference_timeout)
        p = [ref.p[i] + h * (ref.v[i] + 0.5 * h * ref.a[i]) for i in range(len(ref.p))]
        v = [ref.v[i] + h * ref.a[i] for i in range(len(ref.p))]
        return p, v, ref.a

    def _on_joint_state(self, msg: JointState) -> None:
        with self._core_lock:
            self._joint_state_locked(msg)

    def _joint_state_locked(self, msg: JointState) -> None:
        t_recv = time.perf_counter()
        idx = self._index(self._name_map, msg.name)
        if idx is None:
            self.rejects.reject('unknown_joint_names',
                                f'names {list(msg.name)} lack {self.settings.joints}')
            return
        n = len(msg.name)
        if len(msg.position) != n or len(msg.velocity) != n or len(msg.effort) not in (0, n):
            self.rejects.reject('wrong_length', f'{n} names, {len(msg.position)} positions, '
                                f'{len(msg.velocity)} velocities, {len(msg.effort)} efforts')
            return
        pos, vel = msg.position, msg.velocity
        q = [pos[i] for i in idx]
        qd = [vel[i] for i in idx]
        if not all(math.isfinite(x) for x in q + qd):
            self.rejects.reject('non_finite', 'NaN or Inf in position or velocity')
            return
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if self._last_stamp is not None and stamp <= self._last_stamp:
            self.rejects.reject('stale_stamp', f'stamp {stamp:.6f} s does not follow '
                                f'{self._last_stamp:.6f} s')
            return
        eff = [msg.effort[i] for i in idx] if len(msg.effort) else None
        if eff is not None and not all(math.isfinite(x) for x in eff):
            eff = None
        if self._stopped:
            return
        if self._feedback_lost:
            self._feedback_lost = False
            tau0 = eff
            self.core.reset(tau0)
            self.get_logger().info('joint_states are back: TDE restarted from '
                                   f'{"the measured" if tau0 else "the last"} torque')
        self._last_feedback = self._steady_s()
        if self._last_stamp is not None:
            self._dts.add(stamp - self._last_stamp)
        self._last_stamp = stamp
        p, v, a = self._reference_at(stamp, q)
        try:
            out = self.core.step(stamp, q, qd, p, v, a,
                                 eff if self.settings.use_effort else None)
        except SampleRejected as err:
            self.rejects.reject('rejected_sample', str(err))
            return
        if not all(math.isfinite(x) for x in out.tau):
            self.rejects.reject('non_finite_output', 'the law produced NaN/Inf; restarting')
            self.core.reset([0.0] * len(q))
            return
        self.cmd_pub.publish(Float64MultiArray(data=out.tau))
        self.counters['commands'] += 1
        self._stats.add(time.perf_counter() - t_recv)
        if out.restarted:
            self.counters['restarts'] += 1
        self.counters['saturated'] += sum(out.saturated)
        if self.settings.publish_study:
            self._publish_study(msg.header.stamp, p, v, a, out)

    def _study_messages(self) -> None:
        """Preallocated study messages (reused every sample; fields are overwritten)."""
        names = self.settings.joints
        self._m_ref = JointTrajectory(joint_names=names, points=[JointTrajectoryPoint()])
        self._m_err = JointState(name=names)
        self._m_s = JointState(name=names)
        self._m_h = JointState(name=names)
        self._m_cmd = JointState(name=names)
        self._m_tau = JointState(name=names)
        self._study_joints = list(names)

    def _publish_study(self, stamp, p, v, a, out) -> None:
        if self._study_joints != self.settings.joints:
            self._study_messages()
        ref = self._m_ref
        pt = ref.points[0]
        pt.positions, pt.velocities, pt.accelerations = p, v, a
        ref.header.stamp = stamp
        self._pub_ref.publish(ref)
        m = self._m_err
        m.header.stamp, m.position, m.velocity = stamp, out.e, out.e_dot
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
    def _check_feedback(self) -> None:
        with self._core_lock:
            self._check_feedback_locked()

    def _check_feedback_locked(self) -> None:
        if self._last_feedback is None or self._feedback_lost:
            return
        if self._steady_s() - self._last_feedback > self.settings.feedback_timeout:
            self._feedback_lost = True
            self.counters['feedback_timeouts'] += 1
            self._last_stamp = None
            self.core.reset()
            self.get_logger().error(
                f'joint_states silent for > {self.settings.feedback_timeout} s: stopped '
                'commanding (the servos hold position on their command timeout); TDE reset')

    def safe_stop(self) -> None:
        """Stop commanding: the servos hold position when their command timeout expires."""
        with self._core_lock:
            self._feedback_lost = True
            self._stopped = True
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
        lat = self._stats.roll()
        dts = self._dts.roll()
        values: Dict[str, Any] = {'law': self.settings.config.law.value,
                                  'loop_rate_hz': lat['rate_hz']}
        if 'median' in lat:
            values['latency_median_ms'] = lat['median'] * 1e3
            values['latency_p99_ms'] = lat['p99'] * 1e3
            values['latency_max_ms'] = lat['max'] * 1e3
        values.update(self.counters)
        values['rejected'] = self.rejects.total
        for reason, count in sorted(self.rejects.counts.items()):
            values[f'rejected_{reason}'] = count
        level, message = 'ok', 'running'
        if 'median' in dts and dts['median'] > 0.0:
            dt = dts['median']
            values['sample_period_ms'] = dt * 1e3
            findings = stability.check(self.settings.config, dt, self.settings.inertia_bounds,
                                       self.settings.check_latency)
            worst = stability.worst(findings)
            values['discrete_check'] = worst.value
            bad = [str(f) for f in findings
                   if f.severity in (stability.Severity.WARN, stability.Severity.UNSTABLE)]
            if bad:
                level, message = 'warn', '; '.join(bad)
        if self._feedback_lost:
            level, message = 'error', 'no joint_states: not commanding'
        elif self._last_feedback is None:
            level, message = 'warn', 'waiting for joint_states'
        elif self._ref_timed_out:
            level, message = 'warn', 'reference timed out: holding the last point'
        diagnostics.publish_status(self, self.diag_pub, 'controller', 'uwmanip', level,
                                   message, values)


def main(args: Optional[List[str]] = None) -> int:
    return process.run(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
