"""The ``mock_hardware`` node: the paper's arm under water, standing in for the real one.

Topic mode (``serial_port`` empty, the default):
  publishes ``joint_states`` (sensor_msgs/JointState: position [rad], velocity [rad/s], effort
  = applied torque [N m], stamped), subscribes ``effort_controller/commands``
  (std_msgs/Float64MultiArray in ``joints`` order).  ``mode``:
  * ``realtime``: the plant steps at ``rate_hz`` on a steady clock, stamps in ROS time;
  * ``lockstep``: simulated time; publishes ``/clock`` and advances one step per command
    received, or after ``lockstep_timeout`` of wall time without one.
Serial mode (``serial_port`` set): plays the servo firmware on a pseudo-terminal linked at
that path, speaking the protocol of ``protocol.py`` at ``baud`` (see ``firmware.py``); no
joint topics.

Both modes do what the servo controllers do when commands stop for ``command_timeout``:
hold position locally (``servo_hold.py``), reported on /diagnostics.  ``~/reset``
(std_srvs/Trigger) puts the arm back to its initial state.
"""

import math
import sys
import threading
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from uwmanip_control.core.validation import distinct_names, in_range, ParameterError
from uwmanip_control.ros import diagnostics, hot_path, parameters, process, realtime
from uwmanip_control.ros.parameters import ParamSpec
from uwmanip_control.ros.qos import QOS
from uwmanip_driver.mock.mock_arm import MockArm, MockSettings, ServoMode, wave_parameters
from uwmanip_driver.mock.periodic import run_periodic
from uwmanip_driver.mock.plant import Uncertainty
from uwmanip_driver.mock.pty_link import FirmwareHost, LinkFaults
from uwmanip_driver.mock.servo_hold import HoldGains

MODES = ('realtime', 'lockstep')
REALTIME_SWITCH_INTERVAL = 0.0001  # [s]

SPECS = [
    ParamSpec('joints', ['joint1', 'joint2'], 'joint names (shoulder, elbow)', read_only=True),
    ParamSpec('mode', 'realtime', 'realtime | lockstep (simulated time, publishes /clock)',
              read_only=True),
    ParamSpec('rate_hz', 1000.0, 'plant step and joint_states rate', 'Hz', 1.0, 10000.0,
              read_only=True),
    ParamSpec('lockstep_timeout', 0.05, 'lockstep: wall time to wait for a command before '
              'stepping anyway', 's', 0.001, 10.0),
    ParamSpec('command_timeout', 0.1, 'command silence after which the servos hold position',
              's', 0.001, 10.0),
    ParamSpec('initial_positions', [0.01, 0.01], 'initial joint angles, 0 = hanging down',
              'rad'),
    ParamSpec('torque_limits', [28.0, 11.0], 'actuator saturation (FHA-14C/11C-100 peaks)',
              'N m'),
    ParamSpec('waves_enabled', True, 'simulate irregular waves'),
    ParamSpec('wave_height', 0.2, 'significant wave height Hs (sea state 2: 0.1-0.5)', 'm',
              0.0, 20.0),
    ParamSpec('wave_period', 3.0, 'peak period Tp', 's', 0.1, 30.0),
    ParamSpec('wave_depth', 1.0, 'depth of the arm base below the surface', 'm', 0.0, 1000.0),
    ParamSpec('wave_bands', 50, 'number of frequency bands', '-', 1, 10000),
    ParamSpec('wave_seed', 1, 'seed of the random wave phases', '-', 0, 2 ** 31 - 1),
    ParamSpec('wave_spectrum', 'jonswap', 'jonswap | pm'),
    ParamSpec('uncertainty', [0.1, 0.1, -0.1, 0.2], 'true-plant errors [dM, dC, dD, dG] '
              '(Section 4.3), each in [-0.9, 1]', '-'),
    ParamSpec('position_noise', 0.0, 'std of position noise', 'rad', 0.0, 1.0),
    ParamSpec('velocity_noise', 0.0, 'std of velocity noise', 'rad/s', 0.0, 10.0),
    ParamSpec('quantise_encoder', False, 'round positions to 800,000 counts/rev'),
    ParamSpec('noise_seed', 0, 'seed of the sensor noise', '-', 0, 2 ** 31 - 1),
    ParamSpec('hold_kp', 300.0, 'servo hold stiffness', 'N m/rad', 0.0, 1e5),
    ParamSpec('hold_kd', 20.0, 'servo hold damping', 'N m s/rad', 0.0, 1e4),
    ParamSpec('hold_ki', 600.0, 'servo hold integral gain', 'N m/(rad s)', 0.0, 1e6),
    ParamSpec('rt_priority', 50, 'real time: SCHED_FIFO priority of the 1 kHz thread, as '
              'ros2_control uses; 0 = normal scheduling; needs CAP_SYS_NICE (or rtprio limits), '
              'else it warns and runs normally', '-', 0, 99, read_only=True),
    ParamSpec('serial_port', '', 'serial mode: path of the pty link to create; empty = topics',
              read_only=True),
    ParamSpec('baud', 9600, 'serial mode: bit rate the firmware paces its bytes at', 'bit/s',
              300, 4000000, read_only=True),
    ParamSpec('fault_garbage_prob', 0.0, 'serial mode: chance per frame of 1-20 garbage '
              'bytes before it', '-', 0.0, 1.0),
    ParamSpec('fault_bitflip_prob', 0.0, 'serial mode: chance per frame of one flipped bit',
              '-', 0.0, 1.0),
    ParamSpec('fault_drop_prob', 0.0, 'serial mode: chance per frame that it is not sent',
              '-', 0.0, 0.99),
    ParamSpec('fault_stall', False, 'serial mode: stop sending and reading (a stalled link)'),
    ParamSpec('fault_disconnect_s', 1.0, 'serial mode: how long ~/disconnect unplugs the '
              'device', 's', 0.0, 60.0),
]
NAMES = [s.name for s in SPECS]


class Settings:
    def __init__(self, values: Dict[str, Any]) -> None:
        if values['mode'] not in MODES:
            raise ParameterError('mode', values['mode'], 'realtime or lockstep')
        self.mode = values['mode']
        self.joints = distinct_names('joints', values['joints'], 2)
        self.rate_hz = in_range('rate_hz', values['rate_hz'], 1.0, 10000.0)
        self.lockstep_timeout = in_range('lockstep_timeout', values['lockstep_timeout'], 0.0,
                                         10.0, low_open=True)
        unc = values['uncertainty']
        if len(unc) != 4:
            raise ParameterError('uncertainty', unc, '4 numbers [dM, dC, dD, dG]')
        for name, key in (('initial_positions', 2), ('torque_limits', 2)):
            if len(values[name]) != key:
                raise ParameterError(name, values[name], f'{key} numbers')
        if any(not (math.isfinite(x) and x > 0.0) for x in values['torque_limits']):
            raise ParameterError('torque_limits', values['torque_limits'], 'positive numbers')
        waves = wave_parameters(values['waves_enabled'], values['wave_height'],
                                values['wave_period'], values['wave_depth'],
                                values['wave_bands'], values['wave_seed'],
                                values['wave_spectrum'])
        self.arm = MockSettings(
            initial_positions=tuple(float(x) for x in values['initial_positions']),
            torque_limits=tuple(float(x) for x in values['torque_limits']),
            waves=waves, uncertainty=Uncertainty(*[float(x) for x in unc]),
            command_timeout=float(values['command_timeout']),
            position_noise=float(values['position_noise']),
            velocity_noise=float(values['velocity_noise']),
            quantise_encoder=bool(values['quantise_encoder']),
            noise_seed=int(values['noise_seed']),
            hold=HoldGains(float(values['hold_kp']), float(values['hold_kd']),
                           float(values['hold_ki'])))
        self.arm.validate()
        self.rt_priority = int(values['rt_priority'])
        self.serial_port = values['serial_port']
        self.faults = LinkFaults(float(values['fault_garbage_prob']),
                                 float(values['fault_bitflip_prob']),
                                 float(values['fault_drop_prob']), bool(values['fault_stall']))
        self.disconnect_s = float(values['fault_disconnect_s'])
        self.baud = int(values['baud'])


class MockHardwareNode(Node):
    """The mock arm; importable, see ``main`` for the executable."""

    def __init__(self, node_name: str = 'mock_hardware', extra_specs=(), **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._specs = list(SPECS) + list(extra_specs)
        parameters.declare(self, self._specs)
        self.settings = Settings(parameters.current_values(self, NAMES))
        self.dt = 1.0 / self.settings.rate_hz
        self.arm = MockArm(self.settings.arm, self.dt)
        self.lock = threading.Lock()
        self._advance_lock = threading.RLock()
        self.rejects = diagnostics.RejectCounter(self)
        self.sim_time = 0.0
        self.steps = 0
        self.late = 0
        self._stopping = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._started = False
        self._last_step_wall = time.monotonic()
        self._steps_at_diag = 0
        self._firmware = None
        self._hot: Optional[hot_path.HotPath] = None
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_service(Trigger, '~/reset', self._on_reset)
        parameters.install_parameter_handlers(self, NAMES, Settings, self._apply)
        if self.settings.serial_port:
            self._firmware = FirmwareHost(self, self.settings.serial_port, self.settings.baud)
            self._firmware.faults = self.settings.faults
            self.create_service(Trigger, '~/disconnect', self._on_disconnect)
        else:
            self.js_pub = self.create_publisher(JointState, 'joint_states', QOS)
            if self.settings.mode == 'lockstep':
                self.clock_pub = self.create_publisher(ClockMsg, '/clock', QOS)
                self._hot = hot_path.HotPath(self, [(
                    Float64MultiArray, 'effort_controller/commands', self._on_command, QOS,
                    False)])
                self.create_timer(min(0.01, self.settings.lockstep_timeout / 2.0),
                                  self._lockstep_watch, clock=steady)
            else:
                # Real time: the 1 kHz thread takes commands itself at each tick, so command
                # traffic never makes it wait for an executor.  The executor thread must
                # also hand over the GIL within a fraction of a period, not after Python's
                # default 5 ms switch interval.
                self._hot = hot_path.HotPath(self, [(
                    Float64MultiArray, 'effort_controller/commands', self._on_command, QOS,
                    False)], spin=False)
                sys.setswitchinterval(REALTIME_SWITCH_INTERVAL)
                self._thread = threading.Thread(target=self._realtime_loop, daemon=True,
                                                name='mock_hardware_rt')
                self._thread.start()
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        where = f'serial {self.settings.serial_port}' if self.settings.serial_port \
            else self.settings.mode
        self.get_logger().info(f'mock arm: {where} at {self.settings.rate_hz:g} Hz, waves '
                               f'{"on" if self.settings.arm.waves else "off"}')

    # ------------------------------------------------------------------ parameters
    def _apply(self, values: Dict[str, Any]) -> None:
        new = Settings(values)
        with self.lock:
            self.settings = new
            self.arm.reconfigure(new.arm)
        if self._firmware is not None:
            self._firmware.faults = new.faults

    def _on_disconnect(self, request, response):
        self._firmware.disconnect(self.settings.disconnect_s)
        response.success = True
        response.message = f'device unplugged for {self.settings.disconnect_s} s'
        return response

    def _on_reset(self, request, response):
        with self.lock:
            self.arm.reset()
        response.success = True
        response.message = 'arm back at its initial state'
        return response

    # ------------------------------------------------------------------ commands
    def _on_command(self, msg: Float64MultiArray) -> None:
        data = list(msg.data)
        if len(data) != 2:
            self.rejects.reject('wrong_length', f'{len(data)} values, expected 2 '
                                f'({self.settings.joints})')
            return
        if not all(math.isfinite(x) for x in data):
            self.rejects.reject('non_finite', 'NaN or Inf in the command')
            return
        with self.lock:
            self.arm.command(data, self.sim_time)
        if self.settings.mode == 'lockstep' and self._started:
            self._advance()

    # ------------------------------------------------------------------ time
    def _publish_state(self, stamp_ns: int) -> None:
        with self.lock:
            q, qd, eff = self.arm.measure()
        msg = JointState(name=self.settings.joints, position=q, velocity=qd, effort=eff)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        self.js_pub.publish(msg)

    def _advance(self) -> None:
        """Lockstep: one plant step, then /clock and joint_states at the new time.

        Called from the hot-path thread (a command arrived) and from the watch timer (none
        did in time); the advance lock makes each call one whole step.
        """
        with self._advance_lock:
            with self.lock:
                self.arm.step(self.sim_time)
                self.steps += 1
                self.sim_time = self.steps * self.dt
            self._last_step_wall = time.monotonic()
            self._publish_clock_and_state()

    def _publish_clock_and_state(self) -> None:
        ns = int(round(self.sim_time * 1e9))
        c = ClockMsg()
        c.clock.sec, c.clock.nanosec = divmod(ns, 1_000_000_000)
        self.clock_pub.publish(c)
        self._publish_state(ns)

    def _lockstep_watch(self) -> None:
        with self._advance_lock:
            self._lockstep_watch_locked()

    def _lockstep_watch_locked(self) -> None:
        if not self._started:
            # Start the simulated clock once somebody listens and somebody commands.
            if self.count_subscribers('joint_states') and \
                    self.count_publishers('effort_controller/commands'):
                self._started = True
                self._last_step_wall = time.monotonic()
                self._publish_clock_and_state()
            return
        if time.monotonic() - self._last_step_wall > self.settings.lockstep_timeout:
            self._advance()

    def _realtime_loop(self) -> None:
        realtime.raise_thread_priority(self, self.settings.rt_priority, 'the 1 kHz loop')
        run_periodic(self.dt, self._stopping, self._realtime_tick)

    def _realtime_tick(self, now: float, late: bool) -> None:
        self.late += late
        self._hot.take()
        with self.lock:
            self.arm.step(self.sim_time)
            self.steps += 1
            self.sim_time = self.steps * self.dt
        # safe_stop() joins this thread before the node is destroyed, so the context is
        # alive for every publish.
        self._publish_state(self.get_clock().now().nanoseconds)

    def safe_stop(self) -> None:
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._hot is not None:
            self._hot.close()
            self._hot = None
        if self._firmware is not None:
            self._firmware.stop()

    def destroy_node(self) -> None:
        self.safe_stop()
        super().destroy_node()

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        with self.lock:
            arm = self.arm
            values = {'mode': self.settings.mode, 'servo_mode': arm.mode.name,
                      'steps': self.steps, 'step_rate_hz': float(self.steps -
                                                                 self._steps_at_diag),
                      'late_periods': self.late, 'command_timeouts': arm.timeouts,
                      'commands': arm.commands, 'saturations': arm.saturations,
                      'rejected': self.rejects.total, 'sim_time_s': self.sim_time}
        self._steps_at_diag = self.steps
        for reason, count in sorted(self.rejects.counts.items()):
            values[f'rejected_{reason}'] = count
        if self._firmware is not None:
            values.update(self._firmware.diagnostics())
        level, message = 'ok', 'torque mode'
        if arm.mode is ServoMode.HOLD:
            level, message = 'warn', 'commands timed out: holding position'
        elif arm.mode is ServoMode.DISABLED:
            level, message = 'warn', 'servos disabled'
        elif arm.mode is ServoMode.FAULT:
            level, message = 'error', 'servo fault'
        diagnostics.publish_status(self, self.diag_pub, 'mock arm', 'uwmanip-mock', level,
                                   message, values)


def main(args: Optional[List[str]] = None) -> int:
    return process.run(MockHardwareNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
