"""The ``mock_hardware`` node: the paper's arm under water, standing in for the real one.

Topic mode (``serial_port`` empty, the default):
  publishes ``joint_states`` (sensor_msgs/JointState: position [rad], velocity [rad/s], effort
  = applied torque [N m], stamped) and ``servo_modes`` (``uwmanip_control/ros/servo_modes.py``:
  the simulated servos' modes), subscribes ``effort_controller/commands``
  (std_msgs/Float64MultiArray in ``joints`` order).  ``mode``:
  * ``realtime``: the plant steps at ``rate_hz`` on a steady clock, stamps in ROS time;
  * ``lockstep``: simulated time; publishes ``/clock`` and advances one step per command
    received, or after ``lockstep_timeout`` of wall time without one.
Serial mode (``serial_port`` set): plays the servo firmware on a pseudo-terminal linked at
that path, speaking PROTOCOL.md at ``baud`` (``pty_link.py``, ``firmware.py``); no joint
topics.

All three modes step the same ``MockRuntime`` (the arm and its simulated clock); the node
only decides when.  Every mode does what the servo controllers do when commands stop for
``command_timeout``: hold position locally (``servo_hold.py``), reported on /diagnostics.
``~/reset`` (std_srvs/Trigger) puts the arm back to its initial state.
"""

import math
import threading
import time
import traceback
from typing import List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from uwmanip_control.core import hardware
from uwmanip_control.core.arm_description import description
from uwmanip_control.core.commanders import CommanderGuard
from uwmanip_control.core.gripper import DEFAULT_STALL_TIME, DEFAULT_TOLERANCE, GripperWatch
from uwmanip_control.core.hardware import ServoMode
from uwmanip_control.core.rejects import Rejected
from uwmanip_control.ros import (diagnostics, gripper, hot_path, parameters, process,
                                 realtime)
from uwmanip_control.ros.commanders import CommanderWatch
from uwmanip_control.ros.estop import ArmEstop
from uwmanip_control.ros.qos import QOS
from uwmanip_control.ros.servo_modes import ServoModesPublisher
from uwmanip_driver.mock.mock_arm import MockArm
from uwmanip_driver.mock.mock_params import NAMES, Settings, SPECS
from uwmanip_driver.mock.periodic import RESYNC_S, run_periodic
from uwmanip_driver.mock.pty_link import PtyLink
from uwmanip_driver.mock.runtime import MockRuntime

__all__ = ['MockHardwareNode', 'main', 'NAMES', 'SPECS', 'Settings']

RESYNC_NS = int(RESYNC_S * 1e9)  # real time: a stamp this far from the clock re-anchors
MODES_PERIOD_S = 0.02  # [s] topic mode: servo_modes is checked for a change this often


class MockHardwareNode(Node):
    """The mock arm; importable, see ``main`` for the executable."""

    def __init__(self, node_name: str = 'mock_hardware', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        parameters.declare(self, SPECS)
        self.settings = Settings(parameters.current_values(self, NAMES))
        self.dt = 1.0 / self.settings.rate_hz
        self.runtime = MockRuntime(MockArm(self.settings.arm, self.dt))
        self.runtime.gripper.object_at = self.settings.gripper_object_at
        self._advance_lock = threading.RLock()  # lockstep: one whole step per advance
        self._stopping = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._started = False
        self.failure: Optional[str] = None  # why a worker thread died
        self._last_step_wall = time.monotonic()
        self._anchor_ns: Optional[int] = None  # real time: ROS time [ns] of sim time 0
        self._steps_at_diag = 0
        # (joint_states messages published, stamp [ns] of the newest): one tuple, so the
        # diagnostics thread reads the pair consistently
        self.published: Tuple[int, int] = (0, 0)
        self.link: Optional[PtyLink] = None
        # The device it stands for, in diagnostics and servo_modes: the mock by its node's
        # name (and its pty, in serial mode), so two simulated arms are told apart.
        self.hardware_id = f'uwmanip-mock {self.get_fully_qualified_name()}' + (
            f' on {self.settings.serial_port}' if self.settings.serial_port else '')
        self._hot: Optional[hot_path.HotPath] = None
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_service(Trigger, '~/reset', self._on_reset)
        parameters.install_parameter_handlers(self, NAMES, Settings, self._apply)
        # The arm's side of the command topic (in serial mode the driver is).
        self._commander_watch: Optional[CommanderWatch] = None
        self.commanders: Optional[CommanderGuard] = None
        self.estop: Optional[ArmEstop] = None  # serial mode: the driver owns the stop
        self._modes_pub: Optional[ServoModesPublisher] = None
        if not self.settings.serial_port:
            self.estop = ArmEstop(self, self._estop_engage, lambda: None)
            self._commander_watch = CommanderWatch(self, self._hold, 'holding position')
            self.commanders = self._commander_watch.guard
            self._modes_pub = ServoModesPublisher(self, self.hardware_id)
            self._publish_modes()
            self.create_timer(MODES_PERIOD_S, self._publish_modes, clock=steady)
        if self.settings.serial_port:
            self.link = PtyLink(self.runtime, self.settings.serial_port, self.settings.baud,
                                on_failure=self._worker_failed)
            self.link.faults = self.settings.faults
            self.create_service(Trigger, '~/disconnect', self._on_disconnect)
            self.create_service(Trigger, '~/servo_alarm', self._on_servo_alarm)
        else:
            self.js_pub = self.create_publisher(JointState, 'joint_states', QOS)
            # The gripper on topics, as the driver offers it: a position command, its
            # joint in joint_states and its move on gripper/status (judged on sim time).
            self.runtime.gripper.enabled = True
            self.gripper_move = GripperWatch(DEFAULT_TOLERANCE, DEFAULT_STALL_TIME)
            self.gripper_status = gripper.StatusPublisher(self, self.hardware_id)
            self.create_subscription(Float64, 'gripper/command', self._on_gripper, QOS)
            topic = [(Float64MultiArray, 'effort_controller/commands', self._on_command, QOS,
                      False, True)]
            if self.settings.mode == 'lockstep':
                self.clock_pub = self.create_publisher(ClockMsg, '/clock', QOS)
                self._hot = hot_path.HotPath(self, topic)
                self.create_timer(min(0.01, self.settings.lockstep_timeout / 2.0),
                                  self._lockstep_watch, clock=steady)
            else:
                # Real time: the 1 kHz thread takes commands itself at each tick, so command
                # traffic never makes it wait for an executor.  main() shortens the GIL
                # switch interval so the executor thread hands the GIL over in time.
                self._hot = hot_path.HotPath(self, topic, spin=False)
                self._thread = threading.Thread(target=self._realtime_loop, daemon=True,
                                                name='mock_hardware_rt')
                self._thread.start()
        self.create_timer(hardware.DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=steady)
        where = f'serial {self.settings.serial_port}' if self.settings.serial_port \
            else self.settings.mode
        self.get_logger().info(f'mock arm: {where} at {self.settings.rate_hz:g} Hz, waves '
                               f'{"on" if self.settings.arm.waves else "off"}, sway '
                               f'{"on" if self.settings.arm.sway else "off"}')

    # ------------------------------------------------------------------ state
    @property
    def arm(self) -> MockArm:
        """Return the simulated arm; hold ``lock`` to touch it."""
        return self.runtime.arm

    @property
    def lock(self) -> threading.RLock:
        return self.runtime.lock

    @property
    def sim_time(self) -> float:
        """Simulated time [s]."""
        return self.runtime.sim_time

    @property
    def steps(self) -> int:
        return self.runtime.steps

    @property
    def rejects(self):
        """Rejected commands by reason (``counts``, ``total``)."""
        return self.runtime.rejects

    @property
    def started(self) -> bool:
        """Lockstep: the simulated clock runs (somebody listens and somebody commands)."""
        return self._started

    # ------------------------------------------------------------------ parameters
    def _apply(self, new: Settings) -> None:
        with self.lock:
            self.settings = new
            self.runtime.reconfigure(new.arm)
            self.runtime.gripper.object_at = new.gripper_object_at
        if self.link is not None:
            self.link.faults = new.faults

    def _on_disconnect(self, request, response):
        self.link.disconnect(self.settings.disconnect_s)
        response.success = True
        response.message = f'device unplugged for {self.settings.disconnect_s} s'
        return response

    def _on_servo_alarm(self, request, response):
        """Raise a drive alarm on the shoulder (serial mode, for drills): FAULT, holding."""
        with self.lock:
            self.link.firmware.servo_alarm(0)
        response.success = True
        response.message = 'servo alarm on the shoulder: it holds until ~/clear_faults'
        return response

    def _on_reset(self, request, response):
        self.runtime.reset()
        response.success = True
        response.message = 'arm back at its initial state'
        return response

    # ------------------------------------------------------------------ commands
    def _hold(self) -> None:
        with self.lock:
            self.arm.enter_hold()

    def _publish_modes(self) -> None:
        """Topic mode: the simulated servos' modes on ``servo_modes`` (changed, or repeated)."""
        with self.lock:
            modes = [m.name for m in self.arm.modes]
        stopped = self.estop.active
        now = time.monotonic()
        self._modes_pub.update(self.settings.joints, modes, not stopped,
                               'an emergency stop is latched' if stopped else '', now=now)
        self._modes_pub.repeat(now)

    def _estop_engage(self) -> None:
        with self.lock:
            if self.settings.estop_action == 'disable':
                self.arm.set_enabled(False)
            else:
                self.arm.enter_hold()

    def _on_command(self, msg: Float64MultiArray, info: dict) -> None:
        if not self.commanders.on_command(info.get('publication_sequence_number')):
            return  # a second commander: the servos hold
        if self.estop.active:
            if self.settings.mode == 'lockstep' and self._started:
                self._advance()  # simulated time goes on while the arm holds
            return
        try:
            self.runtime.command(msg.data, time.monotonic())
        except Rejected:
            for level, text in self.runtime.drain_log():
                diagnostics.log(self.get_logger(), level, text)
            return
        if self.settings.mode == 'lockstep' and self._started:
            self._advance()

    # ------------------------------------------------------------------ time
    def _on_gripper(self, msg: Float64) -> None:
        """Take a gripper position [rad] within the URDF's limits; refuse others, warned."""
        lo, hi = description().gripper.lower, description().gripper.upper
        x = msg.data
        if not (math.isfinite(x) and lo <= x <= hi):
            self.get_logger().warn(f'gripper command {x} refused: outside [{lo:g}, {hi:g}] '
                                   'rad', throttle_duration_sec=2.0)
            return
        with self.runtime.lock:
            self.runtime.gripper.target = x
            self.gripper_move.command(x, self.runtime.sim_time)

    def _publish_state(self, stamp_ns: int) -> None:
        t, q, qd, eff = self.runtime.measure()
        msg = JointState(name=self.settings.joints, position=q, velocity=qd, effort=eff)
        with self.runtime.lock:
            position = self.runtime.gripper.position
            self.gripper_move.report(position, t)
        gripper.add_to(msg, position)
        self.gripper_status.update(self.gripper_move)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        self.js_pub.publish(msg)
        self.published = (self.published[0] + 1, stamp_ns)
        self.commanders.on_state()

    def _advance(self) -> None:
        """Lockstep: one plant step, then /clock and joint_states at the new time.

        Called from the hot-path thread (a command arrived) and from the watch timer (none
        did in time); the advance lock makes each call one whole step.
        """
        with self._advance_lock:
            self.runtime.step()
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
        try:
            run_periodic(self.dt, self._stopping, self._realtime_tick)
        except (ArithmeticError, ValueError, RuntimeError) as err:
            self._worker_failed(f'{type(err).__name__}: {err}\n{traceback.format_exc()}')

    def _worker_failed(self, why: str) -> None:
        """Report a dead worker thread and end the process (run() exits non-zero).

        Better than a node that looks alive and steps nothing.
        """
        self.failure = why.split('\n', 1)[0]
        self.get_logger().fatal(f'a worker thread failed, shutting down:\n{why}')
        self.context.try_shutdown()

    def _realtime_tick(self, now: float, late: bool) -> None:
        self.runtime.late += late
        self._hot.take()
        sim_ns = int(round(self.runtime.step() * 1e9))
        # Stamp each sample at the instant it represents: a fixed anchor plus simulated time,
        # so consecutive stamps are exactly one step apart even when a late tick is caught up
        # (a stamp of "now" would squeeze two 1 ms steps into a few microseconds and hand the
        # controller's TDE a 20x acceleration).  The anchor moves only when the loop falls
        # more than RESYNC_S behind the clock (suspended), which the controller then sees as
        # a gap.
        wall_ns = self.get_clock().now().nanoseconds
        if self._anchor_ns is None or abs(wall_ns - (self._anchor_ns + sim_ns)) > RESYNC_NS:
            self._anchor_ns = wall_ns - sim_ns
        # safe_stop() joins this thread before the node is destroyed, so the context is
        # alive for every publish.
        self._publish_state(self._anchor_ns + sim_ns)

    def safe_stop(self) -> None:
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._hot is not None:
            self._hot.close()
            self._hot = None
        if self.link is not None:
            self.link.stop()

    def destroy_node(self) -> None:
        self.safe_stop()
        super().destroy_node()

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        rt = self.runtime
        with self.lock:
            arm = rt.arm
            mode = arm.mode
            steps = rt.steps
            values = {'mode': self.settings.mode, 'servo_mode': mode.name,
                      'steps': steps, 'step_rate_hz': float(steps - self._steps_at_diag),
                      'late_periods': rt.late, 'command_timeouts': arm.timeouts,
                      'commands': arm.commands, 'saturations': arm.saturations,
                      'rejected': self.rejects.total, 'sim_time_s': rt.sim_time}
            if self.link is None:  # serial mode publishes no joint_states (the driver does)
                values['joint_states_published'] = self.published[0]
                values['joint_states_published_last_stamp_ns'] = self.published[1]
        self._steps_at_diag = steps
        for reason, count in sorted(self.rejects.counts.items()):
            values[f'rejected_{reason}'] = count
        if self.link is not None:
            values.update(self.link.diagnostics())
        level, message = 'ok', 'torque mode'
        if mode is ServoMode.HOLD:
            level, message = 'warn', 'commands timed out: holding position'
        elif mode is ServoMode.DISABLED:
            level, message = 'warn', 'servos disabled'
        elif mode is ServoMode.FAULT:
            level, message = 'error', 'servo fault'
        if self._commander_watch is not None:
            level, message = self._commander_watch.report(values, level, message)
        if self.estop is not None:
            level, message = self.estop.report(values, level, message)

        if self.failure is not None:
            level, message = 'error', f'a worker thread died: {self.failure}'
        diagnostics.publish_status(self, self.diag_pub, 'mock arm', self.hardware_id, level,
                                   message, values)


def main(args: Optional[List[str]] = None) -> int:
    return process.run(MockHardwareNode, args, switch_interval=process.HOT_SWITCH_INTERVAL)


if __name__ == '__main__':
    raise SystemExit(main())
