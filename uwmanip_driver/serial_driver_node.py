"""The ``serial_driver`` node: the arm's servo controllers over RS232 (``protocol.py``).

Replaces ``mock_hardware`` behind the same topics: publishes ``joint_states``
(sensor_msgs/JointState, stamped at frame receipt; effort = the torque applied over the
last state interval, reconstructed from the firmware's ack, empty while the servos hold),
subscribes ``effort_controller/commands`` (std_msgs/Float64MultiArray, ``joints`` order)
and ``gripper/command`` (std_msgs/Float64, gripper position [rad]).  Services ``~/enable``
(std_srvs/SetBool), ``~/gripper`` (std_srvs/SetBool: true = open, false = close) and
``~/clear_faults`` (std_srvs/Trigger).  Layers: codec (``protocol.py``), transport with
reconnect (``serial_transport.py``), this node.  Safety: README, "Safety behaviour".
"""

from collections import deque, OrderedDict
import math
import sys
import threading
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from uwmanip_control.core.metrics import percentile
from uwmanip_control.core.validation import distinct_names, in_range, ParameterError
from uwmanip_control.ros import diagnostics, hot_path, parameters, process, realtime
from uwmanip_control.ros.parameters import ParamSpec
from uwmanip_control.ros.qos import QOS
from uwmanip_driver.link import protocol as p
from uwmanip_driver.link.serial_transport import Backoff, SerialTransport
from uwmanip_driver.mock.firmware import applied_torque

SPECS = [
    ParamSpec('port', '/dev/ttyUSB0', 'serial device; prefer a stable /dev/serial/by-id/ path',
              read_only=True),
    ParamSpec('baud', 9600, 'bit rate, 8N1', 'bit/s', 300, 4000000, read_only=True),
    ParamSpec('joints', ['joint1', 'joint2'], 'joint names, in command order'),
    ParamSpec('servo_ids', [0, 1], 'protocol channel of each joint (0 shoulder, 1 elbow)'),
    ParamSpec('torque_limits', [28.0, 11.0], 'commands are clamped to these (FHA-14C/11C)',
              'N m'),
    ParamSpec('command_timeout', 0.1, 'command silence after which the driver sends HOLD',
              's', 0.01, 10.0),
    ParamSpec('state_timeout', 0.25, 'STATE silence reported as a link fault', 's', 0.01,
              10.0),
    ParamSpec('heartbeat_period', 0.1, 'a HEARTBEAT goes out when nothing else did', 's',
              0.01, 1.0),
    ParamSpec('reconnect_initial', 0.1, 'first reconnect delay', 's', 0.01, 10.0),
    ParamSpec('reconnect_max', 5.0, 'reconnect delay cap (doubling backoff)', 's', 0.01, 60.0),
    ParamSpec('enable_on_start', True, 'send ENABLE when the link comes up'),
    ParamSpec('rt_priority', 50, 'SCHED_FIFO priority of the serial reader thread; 0 = normal '
              'scheduling; needs CAP_SYS_NICE (or rtprio limits), else it warns', '-', 0, 99,
              read_only=True),
    ParamSpec('gripper_open', 0.0, 'gripper position for open', 'rad', -10.0, 10.0),
    ParamSpec('gripper_closed', 1.5, 'gripper position for closed', 'rad', -10.0, 10.0),
]
NAMES = [s.name for s in SPECS]
READER_SWITCH_INTERVAL = 0.0001  # [s]
LATENCY_HISTORY = 3000  # frames (about a minute at 53 Hz) behind latency_p99_ms_recent


class Settings:
    def __init__(self, values: Dict[str, Any]) -> None:
        self.joints = distinct_names('joints', values['joints'], p.N_JOINTS)
        ids = list(values['servo_ids'])
        if sorted(ids) != list(range(p.N_JOINTS)):
            raise ParameterError('servo_ids', ids, 'a permutation of [0, 1]')
        self.servo_ids = ids
        lim = [float(x) for x in values['torque_limits']]
        if len(lim) != p.N_JOINTS or any(not (0.0 < x <= p.MAX_TORQUE) for x in lim):
            raise ParameterError('torque_limits', lim, f'{p.N_JOINTS} values in (0, '
                                 f'{p.MAX_TORQUE}] N m')
        self.torque_limits = lim
        self.command_timeout = in_range('command_timeout', values['command_timeout'],
                                        0.0, 10.0, low_open=True)
        self.state_timeout = float(values['state_timeout'])
        self.heartbeat_period = float(values['heartbeat_period'])
        self.backoff = Backoff(float(values['reconnect_initial']),
                               float(values['reconnect_max']))
        self.enable_on_start = bool(values['enable_on_start'])
        self.rt_priority = int(values['rt_priority'])
        self.gripper_open = float(values['gripper_open'])
        self.gripper_closed = float(values['gripper_closed'])
        self.port = values['port']
        self.baud = int(values['baud'])


class SerialDriverNode(Node):
    def __init__(self, node_name: str = 'serial_driver', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        parameters.declare(self, SPECS)
        self.settings = Settings(parameters.current_values(self, NAMES))
        s = self.settings
        self.rejects = diagnostics.RejectCounter(self)
        self.decoder = p.StreamDecoder(accept=p.SERVO_TO_HOST)
        self.transport = SerialTransport(s.port, s.baud, backoff=s.backoff,
                                         on_state=self._on_link)
        self._tx_lock = threading.Lock()
        self._seq = dict.fromkeys(p.HOST_TO_SERVO, 0)
        self._sent: 'OrderedDict[int, List[float]]' = OrderedDict()  # COMMAND seq -> torques
        self._last_cmd = -math.inf
        self._last_tx = -math.inf
        self._hold_sent = False
        self._enabled = s.enable_on_start
        self._last_state = -math.inf
        self.status: Optional[p.Status] = None
        self.version: Optional[p.Version] = None
        self.counters = {'state_frames': 0, 'commands_sent': 0, 'commands_clamped': 0,
                         'holds_sent': 0, 'state_timeouts': 0, 'faults_seen': 0}
        self._latency = diagnostics.WindowStats()
        self._latency_recent: deque = deque(maxlen=LATENCY_HISTORY)
        self._state_timed_out = False
        self._stop = threading.Event()
        self.js_pub = self.create_publisher(JointState, 'joint_states', QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', QOS)
        self._hot = hot_path.HotPath(
            self, [(Float64MultiArray, 'effort_controller/commands', self._on_command, QOS,
                    False)])
        self.create_subscription(Float64, 'gripper/command', self._on_gripper, QOS)
        self.create_service(SetBool, '~/enable', self._srv_enable)
        self.create_service(SetBool, '~/gripper', self._srv_gripper)
        self.create_service(Trigger, '~/clear_faults', self._srv_clear)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self._watchdog, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        parameters.install_parameter_handlers(self, NAMES, Settings, self._apply)
        # The reader thread must get the GIL back within a fraction of a millisecond when a
        # frame completes, not after Python's default 5 ms switch interval.
        sys.setswitchinterval(READER_SWITCH_INTERVAL)
        self._reader = threading.Thread(target=self._read_loop, daemon=True,
                                        name='serial_reader')
        self._reader.start()
        self.get_logger().info(f'serial driver on {s.port} at {s.baud} bit/s')

    # ------------------------------------------------------------------ link
    def _on_link(self, up: bool, text: str) -> None:
        if up:
            self.get_logger().info(text)
        else:
            self.get_logger().error(text + '; reconnecting with backoff')

    def _send(self, kind: p.FrameType, payload=p.Empty()) -> bool:
        with self._tx_lock:
            seq = self._seq[kind]
            self._seq[kind] = (seq + 1) & 0xFF
            ok = self.transport.write(p.encode(kind, seq, payload))
            if ok:
                self._last_tx = time.monotonic()
            return ok

    def _link_up(self) -> None:
        self.decoder.reset_sequence()
        self._send(p.FrameType.VERSION_REQUEST)
        self._send(p.FrameType.ENABLE, p.Enable(0b111 if self._enabled else 0))

    def _read_loop(self) -> None:
        realtime.raise_thread_priority(self, self.settings.rt_priority, 'the serial reader')
        t = self.transport
        while not self._stop.is_set():
            if not t.connected:
                if t.reconnect_wait(self._stop):
                    self._link_up()
                continue
            data = t.read()
            if not data:
                continue
            t_recv = time.perf_counter()
            for frame in self.decoder.feed(data):
                if frame.kind is p.FrameType.STATE:
                    self._on_state(frame.payload, t_recv)
                elif frame.kind is p.FrameType.STATUS:
                    self._on_status(frame.payload)
                elif frame.kind is p.FrameType.VERSION:
                    self.version = frame.payload
                    self.get_logger().info(f'servo firmware {frame.payload.firmware}, '
                                           f'protocol {frame.payload.protocol}')

    def _on_state(self, st: p.State, t_recv: float) -> None:
        s = self.settings
        ids = s.servo_ids
        msg = JointState(name=s.joints, position=[st.positions[i] for i in ids],
                         velocity=[st.velocities[i] for i in ids])
        with self._tx_lock:
            eff = applied_torque(st, self._sent)
        if eff is not None:
            msg.effort = [eff[i] for i in ids]
        msg.header.stamp = self.get_clock().now().to_msg()
        self.js_pub.publish(msg)
        lat = time.perf_counter() - t_recv
        self._latency.add(lat)
        self._latency_recent.append(lat)
        self._last_state = time.monotonic()
        self.counters['state_frames'] += 1
        if any(st.faults):
            self.counters['faults_seen'] += 1

    def _on_status(self, status: p.Status) -> None:
        old = self.status
        self.status = status
        if any(status.faults) and (old is None or old.faults != status.faults):
            names = [f'{n}: {p.Fault(f)!r}' for n, f in
                     zip(self.settings.joints + ['gripper'], status.faults) if f]
            self.get_logger().error(f'servo fault {", ".join(names)}; clear with '
                                    '~/clear_faults after fixing the cause')

    # ------------------------------------------------------------------ commands
    def _on_command(self, msg: Float64MultiArray) -> None:
        data = list(msg.data)
        s = self.settings
        if len(data) != p.N_JOINTS:
            self.rejects.reject('wrong_length', f'{len(data)} values, expected '
                                f'{p.N_JOINTS} ({s.joints})')
            return
        if not all(math.isfinite(x) for x in data):
            self.rejects.reject('non_finite', 'NaN or Inf in the command: not sent')
            return
        clamped = [max(-lim, min(lim, x)) for x, lim in zip(data, s.torque_limits)]
        if clamped != data:
            self.counters['commands_clamped'] += 1
        channel = [0.0] * p.N_JOINTS
        for j, ch in enumerate(s.servo_ids):
            channel[ch] = clamped[j]
        with self._tx_lock:
            seq = self._seq[p.FrameType.COMMAND]
            self._seq[p.FrameType.COMMAND] = (seq + 1) & 0xFF
            ok = self.transport.write(p.encode(p.FrameType.COMMAND, seq,
                                               p.Command(tuple(channel))))
            if ok:
                self._last_tx = time.monotonic()
                self._sent[seq] = channel
                while len(self._sent) > 8:
                    self._sent.popitem(last=False)
        if ok:
            self._last_cmd = time.monotonic()
            self._hold_sent = False
            self.counters['commands_sent'] += 1

    def _on_gripper(self, msg: Float64) -> None:
        lo = min(self.settings.gripper_open, self.settings.gripper_closed)
        hi = max(self.settings.gripper_open, self.settings.gripper_closed)
        if not (math.isfinite(msg.data) and lo <= msg.data <= hi):
            self.rejects.reject('gripper_range', f'{msg.data} outside [{lo}, {hi}] rad')
            return
        self._send(p.FrameType.GRIPPER, p.Gripper(msg.data))

    def _srv_enable(self, request, response):
        self._enabled = bool(request.data)
        ok = self._send(p.FrameType.ENABLE, p.Enable(0b111 if self._enabled else 0))
        response.success = ok
        response.message = ('enabled' if self._enabled else 'disabled') if ok else \
            f'link down: {self.transport.last_error}'
        return response

    def _srv_gripper(self, request, response):
        target = self.settings.gripper_open if request.data else self.settings.gripper_closed
        response.success = self._send(p.FrameType.GRIPPER, p.Gripper(target))
        response.message = f'gripper to {target} rad' if response.success else 'link down'
        return response

    def _srv_clear(self, request, response):
        response.success = self._send(p.FrameType.CLEAR_FAULTS)
        response.message = 'faults cleared' if response.success else 'link down'
        return response

    # ------------------------------------------------------------------ safety
    def _watchdog(self) -> None:
        now = time.monotonic()
        s = self.settings
        if not self.transport.connected:
            return
        if self._last_cmd > -math.inf and now - self._last_cmd > s.command_timeout and \
                not self._hold_sent:
            if self._send(p.FrameType.HOLD):
                self._hold_sent = True
                self.counters['holds_sent'] += 1
                self.get_logger().warning(f'no commands for > {s.command_timeout} s: told the '
                                          'servos to hold position')
        if now - self._last_tx > s.heartbeat_period:
            self._send(p.FrameType.HEARTBEAT)
        if self._last_state > -math.inf and now - self._last_state > s.state_timeout:
            if not self._state_timed_out:
                self._state_timed_out = True
                self.counters['state_timeouts'] += 1
                self.get_logger().error(f'no STATE frame for > {s.state_timeout} s')
        else:
            self._state_timed_out = False

    def _apply(self, values: Dict[str, Any]) -> None:
        self.settings = Settings(values)

    def safe_stop(self) -> None:
        """Tell the servos to hold position, then close the port."""
        if self.transport.connected:
            self._send(p.FrameType.HOLD)
            self.get_logger().info('sent HOLD before closing the port')
        self._stop.set()
        if self._hot is not None:
            self._hot.close()
            self._hot = None
        self._reader.join(timeout=2.0)
        self.transport.close()

    def destroy_node(self) -> None:
        if not self._stop.is_set():
            self.safe_stop()
        super().destroy_node()

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        lat = self._latency.roll()
        t = self.transport
        dec = self.decoder
        values: Dict[str, Any] = {
            'port': self.settings.port, 'baud': self.settings.baud, 'connected': t.connected,
            'state_rate_hz': lat['rate_hz'],
            'wire_limit_state_hz': self.settings.baud / 10.0 / p.frame_bytes(p.FrameType.STATE),
            'reconnects': t.reconnects, 'link_failures': t.failures,
            'lost_state_frames': dec.lost.get(p.FrameType.STATE, 0),
            'rejected': self.rejects.total}
        values.update(dec.errors)
        if 'median' in lat:
            values['latency_median_ms'] = lat['median'] * 1e3
            values['latency_p99_ms'] = lat['p99'] * 1e3
        recent = list(self._latency_recent)
        if len(recent) >= 100:
            values['latency_p99_ms_recent'] = percentile(recent, 99.0) * 1e3
            values['latency_recent_frames'] = len(recent)
        values.update(self.counters)
        level, message = 'ok', 'streaming'
        if self.status is not None:
            st = self.status
            names = self.settings.joints + ['gripper']
            for n, mode, fault in zip(names, st.modes, st.faults):
                values[f'{n}_mode'] = p.Mode(mode).name
                values[f'{n}_faults'] = repr(p.Fault(fault)) if fault else 'none'
            values['gripper_position_rad'] = st.gripper_position
            values['servo_rx_errors'] = st.rx_errors
            if any(st.faults):
                level, message = 'error', 'servo fault'
            elif any(m == p.Mode.HOLD for m in st.modes[:2]):
                level, message = 'warn', 'servos holding position'
        if not t.connected:
            level, message = 'error', f'link down: {t.last_error}'
        elif self._state_timed_out:
            level, message = 'error', 'no STATE frames'
        diagnostics.publish_status(self, self.diag_pub, 'servo link', 'uwmanip-rs232', level,
                                   message, values)


def main(args: Optional[List[str]] = None) -> int:
    return process.run(SerialDriverNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
