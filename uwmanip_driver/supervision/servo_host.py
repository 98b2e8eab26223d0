"""The host side of the servo protocol (PROTOCOL.md), the counterpart of the firmware.

Pure: bytes and times in, frames and joint readings out.

``ServoHost`` keeps one sequence counter per frame type, remembers the COMMANDs it sent so a
STATE's ack gives the torque applied over its interval, sends HOLD once when commands stop
for ``command_timeout``, a HEARTBEAT when nothing else went out for ``heartbeat_period``,
and flags a state timeout when no STATE arrived for ``state_timeout``.  The link-up
sequence is VERSION_REQUEST then ENABLE; a servo of another protocol major version is
refused (never enabled or commanded).  ``write(frame) -> bool`` is the transport's write,
passed in; times ``now`` [s] are the caller's steady clock.
"""

from collections import OrderedDict
import math
from typing import Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple

from uwmanip_control.core import hardware
from uwmanip_control.core.hardware import ServoMode
from uwmanip_control.core.joint_limits import pushes_outward
from uwmanip_control.core.rejects import Rejected, RejectLog
from uwmanip_driver.link import protocol as p
from uwmanip_driver.supervision.driver_params import Settings

SENT_HISTORY = 64  # COMMANDs remembered for pairing acks (the 8-bit SEQ wraps at 256)
ENABLE_ALL = 0b111  # shoulder, elbow, gripper


class JointReading(NamedTuple):
    """One STATE in joint order.

    q [rad], qd [rad/s], effort [N m] (None until a command is acknowledged, while a servo
    is not in torque mode, or when the acknowledged command is unknown), faults per joint
    (the latest STATUS bits), limits: joint past its position limit (the STATE's LIMIT).
    """

    q: List[float]
    qd: List[float]
    effort: Optional[List[float]]
    faults: Tuple[int, int]
    limits: Tuple[bool, bool] = (False, False)
    age: float = 0.0  # [s] from the sample instant to the reading (wire time and after)


class ServoHost:
    """The protocol state of the host: call it for every input and tick, write what it says."""

    def __init__(self, settings: Settings, write: Callable[[bytes], bool]) -> None:
        self.settings = settings
        self._write = write
        self.decoder = p.StreamDecoder(accept=p.SERVO_TO_HOST)
        self.rejects = RejectLog()
        self._seq = dict.fromkeys(p.HOST_TO_SERVO, 0)
        self._sent: 'OrderedDict[int, List[float]]' = OrderedDict()  # COMMAND seq -> torques
        self._last_cmd = -math.inf
        self._last_tx = -math.inf
        self._wire_free = -math.inf  # [s] when the last frame sent has left the port
        self._pending: Optional[Tuple[float, ...]] = None  # the one-slot COMMAND mailbox
        self._last_state = -math.inf
        self._hold_sent = False
        self.enabled = settings.enable_on_start
        self.status: Optional[p.Status] = None
        self.last_state: Optional[p.State] = None
        self._last_state_seq: Optional[int] = None
        self.version: Optional[p.Version] = None
        self.incompatible: Optional[str] = None  # why the servo's protocol is refused
        self.reading: Optional[JointReading] = None  # the latest STATE, joint convention
        self.overspeed: Optional[str] = None  # latched until clear_faults
        self._enable_pending = False  # enable_on_start: at the first STATE, if in limits
        self.state_timed_out = False
        self.counters: Dict[str, int] = {'state_frames': 0, 'commands_sent': 0,
                                         'commands_clamped': 0, 'holds_sent': 0,
                                         'state_timeouts': 0, 'faults_seen': 0,
                                         'overspeeds': 0, 'commands_conflated': 0}

    def drain_log(self) -> List[Tuple[str, str]]:
        """(level, text) lines to log since the last call; level: info | warn | error."""
        return self.rejects.drain()

    # ------------------------------------------------------------------ output
    def _send(self, kind: p.FrameType, now: float, payload: p.Payload = p.Empty()) -> bool:
        seq = self._seq[kind]
        self._seq[kind] = (seq + 1) & 0xFF
        ok = self._write(p.encode(kind, seq, payload))
        if ok:
            self._last_tx = now
            self._wire_free = max(now, self._wire_free) + self.frame_time(kind)
            if kind is p.FrameType.COMMAND:
                self._sent[seq] = list(payload.torques)
                while len(self._sent) > SENT_HISTORY:
                    self._sent.popitem(last=False)
        return ok

    def frame_time(self, kind: p.FrameType) -> float:
        """Time [s] a frame of ``kind`` takes on the wire at the configured baud."""
        return p.frame_time(kind, self.settings.baud)

    def flush(self, now: float) -> bool:
        """Send the mailbox's COMMAND once the wire is free; True when one went out."""
        if self._pending is None or now < self._wire_free:
            return False
        channel, self._pending = self._pending, None
        if not self._send(p.FrameType.COMMAND, now, p.Command(channel)):
            return False
        self.counters['commands_sent'] += 1
        return True

    def link_up(self, now: float) -> None:
        """Start the link after the port (re)opened.

        Forget the sequence history, ask the version, send ENABLE.
        """
        self.decoder.reset_sequence()
        self._send(p.FrameType.VERSION_REQUEST, now)
        if self.enabled:
            self.enabled = False
            self._enable_pending = True  # once a STATE shows the joints inside the limits
        else:
            self._send(p.FrameType.ENABLE, now, p.Enable(0))

    def command(self, torques: Sequence[float], now: float) -> bool:
        """Joint torques [N m] in ``joints`` order: checked, clamped, sent as one COMMAND.

        The link never queues: while the previous frame is still on the wire the command
        waits in a one-slot mailbox, a newer one replacing it (counted as
        ``commands_conflated``), and ``flush`` sends it when the wire is free.  Raises
        Rejected (wrong length, NaN/Inf, ...); returns False when the write failed.
        """
        s = self.settings
        outward = self._outward(torques)
        if self.incompatible is not None:
            err = Rejected('incompatible_servo', self.incompatible)
        elif self.overspeed is not None:
            err = Rejected('overspeed', f'{self.overspeed}; ~/clear_faults to resume')
        elif outward:
            self.hold(now)
            err = Rejected('beyond_limit', f'{outward}: HOLD sent instead')
        elif len(torques) != p.N_JOINTS:
            err = Rejected('wrong_length', f'{len(torques)} values, expected {p.N_JOINTS} '
                           f'({s.joints})')
        elif not all(math.isfinite(x) for x in torques):
            err = Rejected('non_finite', 'NaN or Inf in the command: not sent')
        else:
            err = None
        if err is not None:
            raise self.rejects.refuse(err, now)
        clamped = [max(-lim, min(lim, x)) for x, lim in zip(torques, s.torque_limits)]
        if clamped != list(torques):
            self.counters['commands_clamped'] += 1
        channel = [0.0] * p.N_JOINTS
        for j, ch in enumerate(s.servo_ids):
            channel[ch] = s.directions[j] * clamped[j]  # servo sign convention
        self._last_cmd = now
        self._hold_sent = False
        if self._pending is not None:
            self.counters['commands_conflated'] += 1
        self._pending = tuple(channel)
        if now < self._wire_free:
            return True  # waits for the wire; the newest wins
        return self.flush(now)

    def gripper(self, position: float, now: float) -> bool:
        """Gripper target [rad], within [gripper_open, gripper_closed]; raises Rejected."""
        lo = min(self.settings.gripper_open, self.settings.gripper_closed)
        hi = max(self.settings.gripper_open, self.settings.gripper_closed)
        if not (math.isfinite(position) and lo <= position <= hi):
            err = Rejected('gripper_range', f'{position} outside [{lo}, {hi}] rad')
            raise self.rejects.refuse(err, now)
        s = self.settings
        raw = s.gripper_direction * position + s.gripper_offset
        return self._send(p.FrameType.GRIPPER, now, p.Gripper(raw))

    def _outward(self, torques: Sequence[float]) -> str:
        """Why ``torques`` push a joint further past its limit ('' when they do not)."""
        r = self.reading
        if r is None or len(torques) != p.N_JOINTS:
            return ''
        for j, ((lo, hi), q, tau) in enumerate(zip(self.settings.position_limits, r.q,
                                                   torques)):
            if pushes_outward(q, tau, lo, hi):
                return (f'{self.settings.joints[j]} at {q:.4f} rad is past its limit '
                        f'[{lo:g}, {hi:g}] and the command pushes it further')
        return ''

    def outside_limits(self) -> str:
        """Why the arm may not be enabled now ('' when every joint is inside its limits)."""
        r = self.reading
        if r is None:
            return 'no STATE from the servos yet'
        for name, (lo, hi), q in zip(self.settings.joints, self.settings.position_limits, r.q):
            if not lo < q < hi:
                return f'{name} at {q:.4f} rad is outside its limits [{lo:g}, {hi:g}]'
        return ''

    def enable_refusal(self, on: bool) -> str:
        """Return why ENABLE(on) is refused now ('' when it is not).

        A refused servo, or a joint outside its limits; disabling is never refused.
        """
        return (self.incompatible or self.outside_limits()) if on else ''

    def enable(self, on: bool, now: float) -> bool:
        """ENABLE every actuator (they start holding) or none.

        Never a refused servo, and never with a joint outside its limits (the reason is
        logged; move the arm inside by hand, servos disabled).
        """
        why = self.enable_refusal(on)
        if why:
            self.rejects.note('error', f'not enabling the arm: {why}')
            return False  # nothing sent: the servos stay as they are
        self.enabled = bool(on)
        return self._send(p.FrameType.ENABLE, now, p.Enable(ENABLE_ALL if self.enabled else 0))

    def estop(self, action: p.EstopAction, now: float) -> bool:
        """Send ESTOP: the servos hold (or disable) and ignore COMMAND until RELEASE."""
        self._pending = None
        return self._send(p.FrameType.ESTOP, now, p.Estop(action))

    def release(self, now: float) -> bool:
        """Send RELEASE: the latched stop ends; the servos hold until the next COMMAND."""
        return self._send(p.FrameType.RELEASE, now)

    def clear_faults(self, now: float) -> bool:
        """Clear the servos' latched faults and the driver's overspeed latch."""
        self.overspeed = None
        return self._send(p.FrameType.CLEAR_FAULTS, now)

    def hold(self, now: float) -> bool:
        """Tell the servos to hold position (the safe stop); a waiting command is dropped."""
        self._pending = None
        return self._send(p.FrameType.HOLD, now)

    # ------------------------------------------------------------------ input
    def feed(self, data: bytes, now: float) -> List[JointReading]:
        """Bytes read at ``now`` [s]; the joint readings of the STATE frames among them."""
        out = []
        self.flush(now)
        byte_time = p.byte_time(self.settings.baud)
        for frame in self.decoder.feed(data):
            if frame.kind is p.FrameType.STATE:
                # The sample was taken as the frame started out (PROTOCOL.md): a frame's
                # wire time, and the bytes that came after it in this read, ago.
                age = (p.frame_bytes(p.FrameType.STATE) + frame.after) * byte_time
                out.append(self._on_state(frame.payload, frame.seq, now, age))
            elif frame.kind is p.FrameType.STATUS:
                self._on_status(frame.payload)
            elif frame.kind is p.FrameType.VERSION:
                self._on_version(frame.payload, now)
        return out

    def _on_version(self, version: p.Version, now: float) -> None:
        self.version = version
        if version.protocol[0] != p.PROTOCOL_VERSION[0]:
            self.incompatible = (f'the servo speaks protocol {version.protocol[0]}.'
                                 f'{version.protocol[1]}, this driver '
                                 f'{p.PROTOCOL_VERSION[0]}.x: refusing to enable or command '
                                 'it (update the firmware or the driver)')
            self.rejects.note('error', self.incompatible)
            self.enable(False, now)
            return
        self.rejects.note('info', f'servo firmware {version.firmware}, protocol '
                          f'{version.protocol}')

    def _on_state(self, st: p.State, seq: int, now: float, age: float) -> JointReading:
        ids = self.settings.servo_ids
        consecutive = self._last_state_seq is not None and \
            seq == (self._last_state_seq + 1) & 0xFF
        eff = p.applied_torque(st, self._sent, self.last_state if consecutive else None)
        self.last_state, self._last_state_seq = st, seq
        self._last_state = now
        self.counters['state_frames'] += 1
        if st.fault:
            self.counters['faults_seen'] += 1
        faults = self.status.faults if self.status is not None else (0, 0, 0)
        d, off = self.settings.directions, self.settings.position_offsets
        reading = JointReading(
            [d[j] * (st.positions[i] - off[j]) for j, i in enumerate(ids)],
            [d[j] * st.velocities[i] for j, i in enumerate(ids)],
            [d[j] * eff[i] for j, i in enumerate(ids)] if eff is not None else None,
            (faults[ids[0]], faults[ids[1]]), (st.limits[ids[0]], st.limits[ids[1]]), age)
        self.reading = reading
        self._check_speed(reading, now)
        if self._enable_pending:
            self._enable_pending = False
            self.enable(True, now)
        return reading

    def _check_speed(self, reading: JointReading, now: float) -> None:
        if self.overspeed is not None:
            return
        for name, qd, vmax in zip(self.settings.joints, reading.qd,
                                  self.settings.velocity_limits):
            if abs(qd) > vmax + p.VEL_LSB:  # one LSB of the STATE field: its rounding
                self.overspeed = f'{name} at {qd:.3f} rad/s beyond {vmax:g} rad/s'
                self.hold(now)
                self.counters['overspeeds'] += 1
                self.rejects.note('error', f'overspeed: {self.overspeed}; sent HOLD, commands '
                                  'refused until ~/clear_faults')
                return

    def gripper_position(self) -> Optional[float]:
        """Return the gripper position [rad] in the joint convention (latest STATUS), or None."""
        if self.status is None:
            return None
        s = self.settings
        return s.gripper_direction * (self.status.gripper_position - s.gripper_offset)

    def commanding(self, now: float) -> bool:
        """Torque is being commanded: a COMMAND within command_timeout or a servo in torque."""
        recent = now - self._last_cmd <= self.settings.command_timeout
        st = self.last_state
        return recent or (st is not None and any(m == ServoMode.TORQUE for m in st.modes))

    def zero(self, now: float) -> Dict[str, object]:
        """Calibration values that make the current pose zero; raises Rejected.

        {'position_offsets': [rad per joint], 'gripper_offset': rad}, the servo angles now
        (to put in the params file).  Refused while torque is commanded or with no STATE.
        """
        if self.commanding(now):
            raise self.rejects.refuse(Rejected('zero_while_commanding', 'set_zero refused: '
                                               'torque is being commanded; stop the '
                                               'controller and let the servos hold'), now)
        st = self.last_state
        if st is None or self.status is None:
            raise self.rejects.refuse(Rejected('zero_without_state', 'set_zero refused: no '
                                               'STATE and STATUS from the servos yet'), now)
        return {'position_offsets': [st.positions[i] for i in self.settings.servo_ids],
                'gripper_offset': self.status.gripper_position}

    def _on_status(self, status: p.Status) -> None:
        old, self.status = self.status, status
        if any(status.faults) and (old is None or old.faults != status.faults):
            names = [f'{n}: {p.Fault(f)!r}' for n, f in
                     zip(self.settings.joints + ['gripper'], status.faults) if f]
            self.rejects.note('error', f'servo fault {", ".join(names)}; clear with '
                              '~/clear_faults after fixing the cause')

    # ------------------------------------------------------------------ time
    def tick(self, now: float) -> None:
        """Run the watchdogs at ``now`` [s]; call while the link is up."""
        self.flush(now)
        s = self.settings
        if self._last_cmd > -math.inf and now - self._last_cmd > s.command_timeout and \
                not self._hold_sent:
            if self.hold(now):
                self._hold_sent = True
                self.counters['holds_sent'] += 1
                self.rejects.note('warn', f'no commands for > {s.command_timeout} s: told '
                                  'the servos to hold position')
        if now - self._last_tx > s.heartbeat_period:
            self._send(p.FrameType.HEARTBEAT, now)
        if self._last_state > -math.inf and now - self._last_state > s.state_timeout:
            if not self.state_timed_out:
                self.state_timed_out = True
                self.counters['state_timeouts'] += 1
                self.rejects.note('error', f'no STATE frame for > {s.state_timeout} s')
        else:
            self.state_timed_out = False

    # ------------------------------------------------------------------ diagnostics
    @staticmethod
    def link_degraded(rate_hz: Optional[float], wire_hz: float,
                      latency_p99_ms: Optional[float]) -> Optional[str]:
        """Say why the link is degraded (a WARN), or None: too few STATE frames, or late.

        rate_hz: achieved STATE rate [Hz] (None: not measured yet); wire_hz: the wire's
        limit [Hz]; latency_p99_ms: the driver's recent p99 [ms] (None: too few frames).
        """
        if rate_hz is not None and rate_hz < hardware.MIN_STATE_RATE_SHARE * wire_hz:
            return (f'state rate {rate_hz:.1f} Hz is below {hardware.MIN_STATE_RATE_SHARE:.0%}'
                    f' of the wire limit, {wire_hz:.1f} Hz')
        if latency_p99_ms is not None and latency_p99_ms > hardware.MAX_DRIVER_LATENCY_P99_MS:
            return (f'driver latency p99 {latency_p99_ms:.2f} ms is above '
                    f'{hardware.MAX_DRIVER_LATENCY_P99_MS} ms (a loaded computer?)')
        return None

    def state(self) -> Tuple[str, str, Dict[str, object]]:
        """(level, message, values) from the servos' own STATUS and the state timeout."""
        values: Dict[str, object] = {}
        level, message = 'ok', 'streaming'
        if self.status is not None:
            st = self.status
            for n, mode, fault in zip(self.settings.joints + ['gripper'], st.modes, st.faults):
                values[f'{n}_mode'] = ServoMode(mode).name
                values[f'{n}_faults'] = repr(p.Fault(fault)) if fault else 'none'
            values['gripper_position_rad'] = self.gripper_position()
            values['servo_rx_errors'] = st.rx_errors
            if any(st.faults):
                level, message = 'error', 'servo fault'
            elif any(m == ServoMode.HOLD for m in st.modes[:2]):
                level, message = 'warn', 'servos holding position'
        st = self.last_state
        if st is not None:
            for n, i in zip(self.settings.joints, self.settings.servo_ids):
                values[f'{n}_limit'] = st.limits[i]
            values['estop_latched'] = st.estop
            if st.estop and level != 'error':
                level, message = 'warn', 'emergency stop latched in the servos'
            elif any(st.limits) and level == 'ok':
                level, message = 'warn', 'a joint is at its position limit'
        if self.overspeed is not None:
            level, message = 'error', f'overspeed: {self.overspeed}'
        if self.state_timed_out:
            level, message = 'error', 'no STATE frames'
        if self.incompatible is not None:
            level, message = 'error', self.incompatible
        return level, message, values
