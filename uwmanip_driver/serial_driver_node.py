"""The ``serial_driver`` node: the arm's servo controllers over RS232 (PROTOCOL.md).

A managed node (``rclpy.lifecycle``; what each state means: ``supervision/driver_lifecycle``):
configure opens the port and checks the board's VERSION, activate enables the servos
(refused outside the limits or during an emergency stop), deactivate makes them hold,
cleanup closes the port, shutdown disables them, and a fault this link cannot recover from
takes the error transition (the port closed, ``unconfigured``).  ``autostart`` takes it to
a state at start.  It replaces ``mock_hardware`` behind the same topics: publishes ``joint_states``
(sensor_msgs/JointState, stamped at the sample instant; effort = the torque applied over the
last state interval, reconstructed from the firmware's ack, empty while the servos hold),
subscribes ``effort_controller/commands`` (std_msgs/Float64MultiArray, ``joints`` order)
and ``gripper/command`` (std_msgs/Float64, gripper position [rad]).  Services ``~/enable``
(std_srvs/SetBool, the shortcut for activate, and for deactivate with the servos disabled;
answers success only once STATE shows the servos enabled or disabled),
``~/gripper`` (std_srvs/SetBool: true = open, false = close) and ``~/clear_faults``
(std_srvs/Trigger).  Publishes ``servo_modes`` (``uwmanip_control/ros/servo_modes.py``)
from every STATE: the board's mode per joint and whether commands go on to it.  Layers:
codec (``link/protocol.py``), transport with reconnect (``link/serial_transport.py``), the
host side of the protocol (``supervision/servo_host.py``), this node.  Safety: doc/safety.md.
"""

from collections import deque
import math
import threading
import time
import traceback
from typing import Any, Deque, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from uwmanip_control.core import hardware
from uwmanip_control.core.hardware import ServoMode
from uwmanip_control.core.metrics import percentile
from uwmanip_control.core.rejects import Rejected
from uwmanip_control.ros import diagnostics, gripper, hot_path, parameters, process, realtime
from uwmanip_control.ros.commanders import CommanderWatch
from uwmanip_control.ros.estop import ArmEstop
from uwmanip_control.ros.qos import QOS
from uwmanip_control.ros.servo_modes import ServoModesPublisher
from uwmanip_driver.link import protocol as p
from uwmanip_driver.link.serial_transport import SerialTransport, stable_name
from uwmanip_driver.supervision.driver_lifecycle import Lifecycle, StartPolicy, Transition
from uwmanip_driver.supervision.driver_params import NAMES, Settings, SPECS
from uwmanip_driver.supervision.servo_host import confirm_deadline, ENABLED_MODES, ServoHost

__all__ = ['SerialDriverNode', 'main', 'NAMES', 'SPECS', 'Settings']

LATENCY_HISTORY = 3000  # frames (about a minute at 53 Hz) behind latency_p99_ms_recent
VERSION_WAIT_S = 1.5  # [s] configure waits this long for VERSION and a STATE (3 requests)
CLOCK_PAIR_TRIES = 3  # readings of the ROS and steady clocks together, the closest kept
CLOCK_PAIR_TIGHT_S = 10e-6  # [s] a pair read this close together is kept at once
SUCCESS, FAILURE, ERROR = (TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE,
                           TransitionCallbackReturn.ERROR)


class SerialDriverNode(LifecycleNode):
    """The servo board behind joint_states and effort_controller/commands."""

    def __init__(self, node_name: str = 'serial_driver', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        parameters.declare(self, SPECS)
        s = Settings(parameters.current_values(self, NAMES))
        self.transport = SerialTransport(s.port, s.baud, backoff=s.backoff,
                                         on_state=self._on_link)
        self.lifecycle = Lifecycle.UNCONFIGURED  # the primary state, set by the callbacks
        self._start = StartPolicy(s.autostart.value, s.backoff)
        self._why = ''  # the reason the last transition failed, for ~/enable's answer
        self._reader: Optional[threading.Thread] = None
        self._stopped = False  # safe_stop ran
        # ``_lock`` serialises every call into the host (reader, commands, services, timer).
        self._lock = threading.Lock()
        self._state_seen = threading.Condition(self._lock)  # notified on every STATE
        self.host = ServoHost(s, self.transport.write)
        self._latency = diagnostics.WindowStats()
        self._latency_recent: Deque[float] = deque(maxlen=LATENCY_HISTORY)
        self._stop = threading.Event()
        self._stop.set()  # no reader until configure
        self.failure: Optional[str] = None  # why the reader thread died
        # (joint_states messages published, stamp [ns] of the newest): one tuple, so the
        # diagnostics thread reads the pair consistently
        self.published: Tuple[int, int] = (0, 0)
        self.js_pub = self.create_publisher(JointState, 'joint_states', QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', QOS)
        self.hardware_id = stable_name(s.port)  # the device, in diagnostics and servo_modes
        self.modes_pub = ServoModesPublisher(self, self.hardware_id)
        self.gripper_status = gripper.StatusPublisher(self, self.hardware_id)
        self._hot: Optional[hot_path.HotPath] = None  # started last, once the node is built
        self.create_subscription(Float64, 'gripper/command', self._on_gripper, QOS)
        self.create_service(SetBool, '~/enable', self._srv_enable)
        self.create_service(SetBool, '~/gripper', self._srv_gripper)
        self.create_service(Trigger, '~/clear_faults', self._srv_clear)
        self.create_service(Trigger, '~/set_zero', self._srv_set_zero)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.estop = ArmEstop(self, self._estop_engage, self._estop_release)
        self._commander_watch = CommanderWatch(self, self._hold, 'sent HOLD')
        self.commanders = self._commander_watch.guard
        self.create_timer(0.02, self._watchdog, clock=steady)
        self.create_timer(hardware.DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=steady)
        parameters.install_parameter_handlers(self, NAMES, self._check, self._apply)
        # Only now, with every attribute in place, may commands and frames arrive.
        self._hot = hot_path.HotPath(
            self, [(Float64MultiArray, 'effort_controller/commands', self._on_command, QOS,
                    False, True)])
        self.get_logger().info(f'serial driver on {s.port} at {s.baud} bit/s, unconfigured; '
                               f'autostart to {s.autostart.value}')

    # ------------------------------------------------------------------ state
    @property
    def settings(self) -> Settings:
        return self.host.settings

    @property
    def decoder(self) -> p.StreamDecoder:
        """Return the decoder of the servo stream, with frame and error counts."""
        return self.host.decoder

    @property
    def counters(self) -> Dict[str, int]:
        return dict(self.host.counters)

    @property
    def rejects(self):
        return self.host.rejects

    @property
    def status(self) -> Optional[p.Status]:
        """The servos' last STATUS frame (None before the first)."""
        return self.host.status

    @property
    def version(self) -> Optional[p.Version]:
        return self.host.version

    def _flush_log(self) -> None:
        for level, text in self.host.drain_log():
            diagnostics.log(self.get_logger(), level, text)

    # ------------------------------------------------------------------ link
    def _on_link(self, up: bool, text: str) -> None:
        if up:
            self.get_logger().info(text)
        else:
            self.get_logger().error(text + '; reconnecting with backoff')

    def _read_loop(self) -> None:
        try:
            self._read_frames()
        except (ArithmeticError, OSError, ValueError, RuntimeError) as err:
            # Say so; the watchdog takes the error transition (the port closed): the servos
            # hold on their own command timeout, and a driver that looks alive but reads
            # nothing is worse.
            self.failure = f'{type(err).__name__}: {err}'
            self.get_logger().fatal(f'the serial reader failed:\n{traceback.format_exc()}')

    def _read_frames(self) -> None:
        realtime.raise_thread_priority(self, self.settings.rt_priority, 'the serial reader')
        t = self.transport
        while not self._stop.is_set():
            if not t.connected:
                if t.reconnect_wait(self._stop):
                    with self._lock:
                        self.host.link_up(time.monotonic())
                continue
            data = t.read()
            if not data:
                continue
            t_recv = time.perf_counter()
            read_ns, read_at = self._clocks_now()  # the samples' ages are from this instant
            with self._lock:
                readings = self.host.feed(data, read_at)
                self.commanders.on_state(len(readings))
                self._flush_log()
                joints = self.settings.joints
                board_stop = self.host.take_board_estop()
                board_estop = self.host.board_estop
                modes = [ServoMode(m).name for m in self.host.channel_modes()]
                refusal = self.host.command_refusal()
                limits = self.settings.position_limits
                grip = self.host.gripper_position()
                self.gripper_status.update(self.host.gripper_move)
                self._state_seen.notify_all()
            if board_stop:
                self.estop.board_latched()
            self.estop.set_board(board_estop)
            self.modes_pub.update(joints, modes, not refusal, refusal, now=read_at, limits=limits)
            for r in readings:
                msg = JointState(name=joints, position=r.q, velocity=r.qd)
                if r.effort is not None:
                    msg.effort = r.effort
                gripper.add_to(msg, grip)  # as of the latest STATUS
                # Stamped at the sample, not at receipt: a STATE is a frame time (18.75 ms
                # at 9600 bps) old when its last byte arrives (PROTOCOL.md).
                # The host keeps samples a frame's wire time apart (sample_instant); should
                # the ROS clock step back, stamps still only ever increase.
                ns = max(read_ns - round(r.age * 1e9), self.published[1] + 1000)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
                self.js_pub.publish(msg)
                self.published = (self.published[0] + 1, ns)
                lat = time.perf_counter() - t_recv
                self._latency.add(lat)
                self._latency_recent.append(lat)
            self.modes_pub.repeat(read_at)

    def _clocks_now(self) -> Tuple[int, float]:
        """Read the ROS clock [ns] and the steady one [s] at one instant (the host's ``now``).

        Read steady, ROS, steady, and the ROS reading dated at the middle; of up to three
        tries the closest pair (phc2sys's way): a thread switch between two readings would
        move every stamp of this read by its length.
        """
        best = (math.inf, 0, 0.0)
        for _ in range(CLOCK_PAIR_TRIES):
            before = time.monotonic()
            ns = self.get_clock().now().nanoseconds
            after = time.monotonic()
            if after - before < best[0]:
                best = (after - before, ns, 0.5 * (before + after))
            if best[0] <= CLOCK_PAIR_TIGHT_S:
                break
        return best[1], best[2]

    # ------------------------------------------------------------------ lifecycle
    def _open(self) -> str:
        """Open the port, start the reader, and wait for the board's VERSION; '' on success."""
        t = self.transport
        if not t.connect():
            return f'cannot open {t.port}: {t.last_error}'
        self.failure = None
        with self._lock:
            self.host.link_up(time.monotonic())
        self._stop.clear()
        self._reader = threading.Thread(target=self._read_loop, daemon=True,
                                        name='serial_reader')
        self._reader.start()
        deadline = time.monotonic() + VERSION_WAIT_S
        with self._lock:
            host = self.host
            while (host.version is None or (host.reading is None and not host.incompatible)) \
                    and time.monotonic() < deadline:
                host.tick(time.monotonic())  # VERSION_REQUEST again while unanswered
                self._state_seen.wait(timeout=min(0.05, max(deadline - time.monotonic(), 0)))
            self._flush_log()
            if host.version is None or host.reading is None:
                missing = 'VERSION' if host.version is None else 'STATE'
                return (f'no {missing} from the servo board on {t.port} within '
                        f'{VERSION_WAIT_S} s (is it powered, and at {t.baud} bit/s?)')
            return host.incompatible or ''

    def _close(self) -> None:
        """Stop the reader and close the port; the board's word is forgotten."""
        self._stop.set()
        if self._reader is not None:
            self._reader.join(timeout=2.0)
            self._reader = None
        self.transport.close()
        with self._lock:
            self.host.link_down()

    def _became(self, state: Lifecycle, why: str = '') -> TransitionCallbackReturn:
        """Record the outcome of a transition: SUCCESS into ``state``, or FAILURE with why."""
        self._why = why
        if why:
            self.get_logger().error(why)
            return FAILURE
        self.lifecycle = state
        self.get_logger().info(f'lifecycle: {state.value}')
        return SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        why = self._open()
        if why:
            self._close()
            return self._became(Lifecycle.UNCONFIGURED, f'configure failed: {why}')
        return self._became(Lifecycle.INACTIVE)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """ENABLE the servos; success only once STATE shows every joint channel enabled."""
        with self._lock:
            refused = self._enable_refusal()
            sent = not refused and self.host.enable(True, time.monotonic())
            done = sent and self._wait_for_board(True)
            self._flush_log()
            modes = self.host.modes_text()
        if refused:
            return self._became(Lifecycle.INACTIVE, f'not enabled: {refused}')
        if not sent:
            return self._became(Lifecycle.INACTIVE, f'link down: {self.transport.last_error}')
        if not done:
            return self._became(Lifecycle.INACTIVE, f'the servo board did not enable when '
                                f'asked: it reports {modes}')
        return self._became(Lifecycle.ACTIVE)

    def _enable_refusal(self) -> str:
        """Why the servos may not be enabled now ('' when they may); the lock held."""
        if self.estop.active:
            return 'an emergency stop is latched: ~/release first'
        return self.host.enable_refusal(True)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            self.host.deactivate(time.monotonic())
        return ERROR if self._person_fault() else self._became(Lifecycle.INACTIVE)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self._person_fault():
            return ERROR
        self._hold_and_close()
        return self._became(Lifecycle.UNCONFIGURED)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Disable the servos (their state is confirmed, or the port is closed anyway)."""
        if self.transport.connected:
            with self._lock:
                if self.host.enable(False, time.monotonic()):
                    self._wait_for_board(False)
                self._flush_log()
        self._close()
        return self._became(Lifecycle.FINALIZED)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Take a fault this link cannot recover from: HOLD, close the port, wait for a person."""
        why = self._person_fault() or 'a transition failed'
        self.get_logger().error(f'error transition: {why}; the servos hold, the port is '
                                'closed; configure again once the cause is fixed')
        self._hold_and_close()
        self._became(Lifecycle.UNCONFIGURED)
        self._why = f'error: {why}'
        return SUCCESS

    def _person_fault(self) -> str:
        """Return the fault that takes the error transition ('' when there is none)."""
        if self.failure is not None:
            return f'the serial reader died: {self.failure}'
        with self._lock:
            return self.host.needs_person()

    def _hold_and_close(self) -> None:
        if self.transport.connected:
            with self._lock:
                self.host.hold(time.monotonic())
        self._close()

    def _wait_for_board(self, on: bool) -> bool:
        """Wait (lock held) up to ``confirm_deadline`` for STATE to show ENABLE(on) done."""
        deadline = time.monotonic() + confirm_deadline(self.settings.baud)
        while True:
            done = self.host.enable_confirmed(time.monotonic()) if on else \
                not any(m in ENABLED_MODES for m in self.host.channel_modes())
            if done or time.monotonic() > deadline:
                return bool(done)
            self._state_seen.wait(timeout=max(deadline - time.monotonic(), 0.0))

    def _supervise_lifecycle(self, now: float) -> None:
        """On the executor (as the lifecycle services): autostart, and what ends active."""
        if self._person_fault() and self.lifecycle in (Lifecycle.ACTIVE, Lifecycle.INACTIVE):
            if self.lifecycle is Lifecycle.ACTIVE:
                self.trigger_deactivate()  # on_deactivate answers ERROR: on_error
            else:
                self.trigger_cleanup()
            return
        if self.lifecycle is Lifecycle.ACTIVE:
            with self._lock:
                lost = self.host.active_lost() if self.transport.connected else 'link down'
            if lost:
                self.get_logger().warn(f'deactivating: {lost}; activate again (or ~/enable) '
                                       'once the arm is checked')
                self.trigger_deactivate()
            return
        step = self._start.step(self.lifecycle, now)
        if step is Transition.CONFIGURE:
            self.trigger_configure()
        elif step is Transition.ACTIVATE:
            self.trigger_activate()

    # ------------------------------------------------------------------ commands
    def _hold(self) -> None:
        with self._lock:
            self.host.hold(time.monotonic())

    def _estop_engage(self) -> None:
        with self._lock:
            self.host.estop(time.monotonic())

    def _estop_release(self) -> None:
        with self._lock:
            self.host.release(time.monotonic())

    def _on_command(self, msg: Float64MultiArray, info: dict) -> None:
        if not self.commanders.on_command(info.get('publication_sequence_number')) or \
                self.estop.active:
            return
        with self._lock:
            try:
                self.host.command(list(msg.data), time.monotonic())
            except Rejected:
                pass  # counted by the host
            self._flush_log()

    def _on_gripper(self, msg: Float64) -> None:
        with self._lock:
            try:
                self.host.gripper(msg.data, time.monotonic())
            except Rejected:
                pass
            self._flush_log()

    def _srv_enable(self, request, response):
        """Shortcut the lifecycle: true activates, false deactivates and disables the servos.

        Success only once STATE shows it (the board's word): refused during an emergency
        stop, before the board's VERSION (configure first), outside the limits.
        """
        if self.lifecycle is not Lifecycle.INACTIVE and self.lifecycle is not Lifecycle.ACTIVE:
            response.success = False
            response.message = (f'not {"enabled" if request.data else "disabled"}: the driver '
                                f'is {self.lifecycle.value} (configure it first)')
            return response
        if request.data:
            if self.lifecycle is Lifecycle.ACTIVE:
                with self._lock:
                    refused = self._enable_refusal()
                    lost = self.host.active_lost()
                if refused or not lost:  # already enabled: said again, or refused again
                    response.success = not refused
                    response.message = f'not enabled: {refused}' if refused else \
                        f'enabled: the servos report {self.host.modes_text()}'
                    return response
                self.trigger_deactivate()
            ok = self.trigger_activate() == SUCCESS
            response.success = ok
            response.message = (f'enabled: the servos report {self.host.modes_text()}' if ok
                                else self._why)
            return response
        if self.lifecycle is Lifecycle.ACTIVE:
            self.trigger_deactivate()
        with self._lock:
            sent = self.host.enable(False, time.monotonic())
            done = sent and self._wait_for_board(False)
            self._flush_log()
            modes = self.host.modes_text()
        response.success = bool(done)
        if not sent:
            response.message = f'link down: {self.transport.last_error}'
        elif done:
            response.message = f'disabled: the servos report {modes}'
        else:
            response.message = f'the servo board did not disable when asked: it reports {modes}'
        return response

    def _srv_gripper(self, request, response):
        target = self.settings.gripper_open if request.data else self.settings.gripper_closed
        with self._lock:
            response.success = self.host.gripper(target, time.monotonic())
        response.message = f'gripper to {target} rad' if response.success else 'link down'
        return response

    def _srv_clear(self, request, response):
        with self._lock:
            response.success = self.host.clear_faults(time.monotonic())
        response.message = 'faults cleared' if response.success else 'link down'
        return response

    def _srv_set_zero(self, request, response):
        """Make the current pose zero: offsets measured, applied, and reported for the YAML."""
        with self._lock:
            try:
                zero = self.host.zero(time.monotonic())
            except Rejected as err:
                response.success, response.message = False, err.detail
                self._flush_log()
                return response
        offsets = [float(x) for x in zero['position_offsets']]
        results = self.set_parameters([
            Parameter('position_offsets', value=offsets),
            Parameter('gripper_offset', value=float(zero['gripper_offset']))])
        refused = [r.reason for r in results if not r.successful]
        if refused:
            response.success, response.message = False, '; '.join(refused)
            return response
        response.success = True
        response.message = (f'zero set; put in serial_driver.yaml: position_offsets: '
                            f'[{offsets[0]:.6f}, {offsets[1]:.6f}], gripper_offset: '
                            f'{zero["gripper_offset"]:.4f}')
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------ safety
    def _watchdog(self) -> None:
        now = time.monotonic()
        if self.transport.connected:
            with self._lock:
                self.host.tick(now)
                self.gripper_status.update(self.host.gripper_move)  # a stall: time passed
                self._flush_log()
        self._supervise_lifecycle(now)

    def _check(self, values: Dict[str, Any]) -> Settings:
        """Validate a change (raises ValueError): the specs, then calibration only at rest."""
        new = Settings(values)
        with self._lock:
            why = self.host.change_refusal(new, time.monotonic())
        if why:
            raise ValueError(why)
        return new

    def _apply(self, new: Settings) -> None:
        with self._lock:
            self.host.settings = new

    def safe_stop(self) -> None:
        """Tell the servos to hold position, then close the port (the process ends)."""
        if self.transport.connected:
            self.get_logger().info('sending HOLD before closing the port')
        if self._hot is not None:
            self._hot.close()
            self._hot = None
        self._hold_and_close()
        self._stopped = True

    def destroy_node(self) -> None:
        if not self._stopped:
            self.safe_stop()
        super().destroy_node()

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        lat = self._latency.roll()
        t = self.transport
        s = self.settings
        with self._lock:
            dec = self.host.decoder
            values: Dict[str, Any] = {
                'port': s.port, 'baud': s.baud, 'connected': t.connected,
                'state_rate_hz': lat['rate_hz'],
                'wire_limit_state_hz': 1.0 / p.frame_time(p.FrameType.STATE, s.baud),
                'reconnects': t.reconnects, 'link_failures': t.failures,
                'lost_state_frames': dec.lost.get(p.FrameType.STATE, 0),
                'rejected': self.host.rejects.total, 'joint_states_published': self.published[0],
                'joint_states_published_last_stamp_ns': self.published[1]}
            values.update(dec.errors)
            level, message, servo = self.host.state()
            counters = dict(self.host.counters)
        if 'median' in lat:
            values['latency_median_ms'] = lat['median'] * 1e3
            values['latency_p99_ms'] = lat['p99'] * 1e3
        recent = list(self._latency_recent)
        if len(recent) >= 100:
            values['latency_p99_ms_recent'] = percentile(recent, 99.0) * 1e3
            values['latency_recent_frames'] = len(recent)
        values.update(counters)
        values.update(servo)
        level, message = self._commander_watch.report(values, level, message)
        level, message = self.estop.report(values, level, message)
        degraded = ServoHost.link_degraded(
            values['state_rate_hz'] if len(recent) >= 100 else None,
            values['wire_limit_state_hz'], values.get('latency_p99_ms_recent'))
        values['link_degraded'] = degraded or ''
        if degraded and level == 'ok':
            level, message = 'warn', degraded
        impossible = ServoHost.rate_impossible(values['state_rate_hz'],
                                               values['wire_limit_state_hz'], s.baud)
        if impossible:
            level, message = 'error', impossible
        values['lifecycle_state'] = self.lifecycle.value
        if not t.connected:
            level, message = 'error', f'link down: {t.last_error}'
            if self.lifecycle is Lifecycle.UNCONFIGURED and not self._why:
                level, message = 'warn', 'unconfigured: the port is closed (configure it)'
            elif self.lifecycle is Lifecycle.UNCONFIGURED:
                message = f'unconfigured: {self._why}'
        if self.failure is not None:
            level, message = 'error', f'the serial reader died: {self.failure}'
        diagnostics.publish_status(self, self.diag_pub, 'servo link', self.hardware_id, level,
                                   message, values)


def main(args: Optional[List[str]] = None) -> int:
    return process.run(SerialDriverNode, args, switch_interval=process.HOT_SWITCH_INTERVAL)


if __name__ == '__main__':
    raise SystemExit(main())
