"""The host side of the servo protocol (PROTOCOL.md), the counterpart of the firmware.

Pure: bytes and times in, frames and joint readings out.

``ServoHost`` keeps one sequence counter per frame type, remembers the COMMANDs it sent so a
STATE's ack gives the torque applied over its interval, sends HOLD once when commands stop
for ``command_timeout``, a HEARTBEAT when nothing else went out for ``heartbeat_period``,
and flags a state timeout when no STATE arrived for ``state_timeout``.

The board's word over the host's: what the servos report decides what the host says and
sends.  ``enabled`` is what STATE shows (every joint channel in torque or hold), never what
was asked; a COMMAND goes out only to a board whose VERSION of this driver's major has
arrived, whose latest STATE shows every joint channel enabled and no E-STOP, and that the
operator enabled on this link (the lifecycle's activate, or ``~/enable``): a link that
comes back (an unplug, a board power cycle, a driver restart) never re-enables or commands
on its own.  The link-up
sequence is VERSION_REQUEST (again every ``VERSION_RETRY_S`` until answered), and ESTOP
again when a stop is latched.  A STATE whose position jumped further than the actuators can
move since the last one is refused and counted.  ``write(frame) -> bool`` is the
transport's write, passed in; times ``now`` [s] are the caller's steady clock.
"""

from collections import OrderedDict
import math
from typing import Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple

from uwmanip_control.core import hardware
from uwmanip_control.core.gripper import GripperWatch
from uwmanip_control.core.hardware import ServoMode
from uwmanip_control.core.joint_limits import pushes_outward
from uwmanip_control.core.rejects import Rejected, RejectLog
from uwmanip_driver.link import protocol as p
from uwmanip_driver.supervision.driver_params import Settings

SENT_HISTORY = 64  # COMMANDs remembered for pairing acks (the 8-bit SEQ wraps at 256)
ENABLE_ALL = 0b111  # shoulder, elbow, gripper
ENABLED_MODES = hardware.COMMAND_ACTS  # a COMMAND acts on these (PROTOCOL.md)
VERSION_RETRY_S = 0.5  # [s] VERSION_REQUEST again while no VERSION has arrived
MIN_MINOR = 1  # 2.1: HOLD_TORQUE, without which torque control cannot start from a hold
# A STATE is implausible when a joint moved further since the last accepted one than the
# actuators can (MAX_SPEED_RAD_S over the sampling interval, with this factor and margin).
JUMP_SPEED_FACTOR = 1.5
JUMP_MARGIN_RAD = 0.005
JUMP_RUN = 3  # consecutive implausible STATEs taken as a real jump: accepted, fault latched
# STATE frames sampled before a frame the host sent arrived may still show the old state:
# the grace [s] is this many STATE frame times (at least ESTOP_GRACE_MIN_S).
ESTOP_GRACE_FRAMES = 6
ESTOP_GRACE_MIN_S = 0.1
# Calibration, and what maps joints to channels: changed only with the arm at rest.
CALIBRATION = ('position_offsets', 'directions', 'servo_ids', 'joints', 'gripper_offset',
               'gripper_direction')
AT_REST_SPEED = 0.05  # [rad/s] slower stands still (a held arm in waves: 0.015 rad/s measured)
# Torque control takes over a hold only once it has settled: this many STATE frames in a
# row with every joint still (the drives' loops have caught the arm and their torque,
# HOLD_TORQUE, is what holds it), or after HOLD_SETTLE_MAX_S of holding in any case.
HOLD_SETTLE_FRAMES = 10
HOLD_SETTLE_MAX_S = 2.0


def confirm_deadline(baud: float) -> float:
    """How long [s] STATE may take to show what the host asked (ENABLE, ESTOP, RELEASE)."""
    return max(ESTOP_GRACE_MIN_S, ESTOP_GRACE_FRAMES * p.frame_time(p.FrameType.STATE, baud))


def sample_instant(read_at: float, previous: float, frames: int, baud: float) -> float:
    """When a STATE's sample was taken [s], in the clock of ``read_at`` and ``previous``.

    ``read_at`` is its receipt less its own wire time and that of the bytes read after it
    (PROTOCOL.md), ``previous`` the instant of the STATE before it and ``frames`` how many
    STATE frames later this one is (its SEQ's step).  A read the host made late dates its
    frames late, and the next frame read on time would be dated closer to them than the
    wire can carry frames: a velocity difference over a millisecond is an acceleration many
    times the arm's, and the time-delay estimate makes it a torque step (12 N m on the serial
    chain).  So the instant is at least ``frames`` STATE frame times after ``previous``, the
    UART up to ``UART_BAUD_TOLERANCE`` fast: a late date comes back to the receipt's by that
    share of a frame per frame, and an early one is impossible (the wire time is the least).
    """
    shortest = frames * p.frame_time(p.FrameType.STATE, baud) * (
        1.0 - hardware.UART_BAUD_TOLERANCE)
    return max(read_at, previous + shortest)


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
    age: float = 0.0  # [s] from the sample instant (``sample_instant``) to the reading


class ServoHost:
    """The protocol state of the host: call it for every input and tick, write what it says."""

    def __init__(self, settings: Settings, write: Callable[[bytes], bool]) -> None:
        # The latest gripper command's move, judged from the positions STATUS reports.
        self.gripper_move = GripperWatch(settings.gripper_tolerance,
                                         settings.gripper_stall_time)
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
        self.armed = False  # the operator enabled the arm on this link (commands may go out)
        self._enable_asked: Optional[float] = None  # [s] ENABLE sent, STATE to confirm it
        self.enable_ignored: Optional[str] = None  # the board did not enable when asked
        self._version_asked = -math.inf
        self.stop_latched = False  # the host's e-stop: ESTOP sent, RELEASE not yet
        self._estop_sent = -math.inf
        self._released = -math.inf
        self.board_estop_event = False  # the board latched its own E-STOP: take it (node)
        self.hold_torque: Optional[Tuple[float, float]] = None  # channel order, HOLD_TORQUE
        self._accepted: Optional[Tuple[float, Tuple[float, float]]] = None  # t [s], q [rad]
        self._implausible_run = 0
        self._hold_since: Optional[float] = None  # [s] every joint channel holds since
        self._hold_still = 0  # STATE frames in a row of that hold with every joint still
        self.position_jump: Optional[str] = None  # latched until clear_faults
        self.status: Optional[p.Status] = None
        self.last_state: Optional[p.State] = None
        self._last_state_seq: Optional[int] = None
        self._sampled = -math.inf  # [s] the latest STATE's sample instant
        self.version: Optional[p.Version] = None
        self.incompatible: Optional[str] = None  # why the servo's protocol is refused
        self.reading: Optional[JointReading] = None  # the latest STATE, joint convention
        self.overspeed: Optional[str] = None  # latched until clear_faults
        self.state_timed_out = False
        self.counters: Dict[str, int] = {'state_frames': 0, 'commands_sent': 0,
                                         'commands_clamped': 0, 'holds_sent': 0,
                                         'state_timeouts': 0, 'faults_seen': 0,
                                         'overspeeds': 0, 'commands_conflated': 0,
                                         'implausible_states': 0, 'estops_resent': 0,
                                         'version_requests': 0}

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

        Forget what the board said (``link_down``), ask its version, and send ESTOP again
        when a stop is latched.  Nothing enables the arm: the operator does (the driver's
        activate transition, or ``~/enable``).
        """
        self.link_down()
        self._ask_version(now)
        if self.stop_latched:
            self._send_estop(now)

    def link_down(self) -> None:
        """Forget the sequence history and the board's word; the operator's enable ends.

        The board may be power-cycled or replaced while the port is closed.  A latched stop
        and the driver's fault latches stay.
        """
        self.decoder.reset_sequence()
        self.armed = False
        self._enable_asked = None
        self._pending = None
        self.version = None
        self.incompatible = None
        self.last_state = None
        self._last_state_seq = None
        self.reading = None
        self.hold_torque = None
        self._accepted = None
        self._implausible_run = 0

    def _ask_version(self, now: float) -> None:
        self._version_asked = now
        self.counters['version_requests'] += 1
        self._send(p.FrameType.VERSION_REQUEST, now)

    @property
    def version_ok(self) -> bool:
        """A VERSION of this driver's protocol major has arrived on this link."""
        return self.version is not None and self.incompatible is None

    @property
    def enabled(self) -> bool:
        """The board's word: the latest STATE shows every joint channel in torque or hold."""
        st = self.last_state
        return st is not None and all(m in ENABLED_MODES for m in st.modes)

    @property
    def board_estop(self) -> bool:
        """The latest STATE shows an E-STOP latched in the board."""
        return self.last_state is not None and self.last_state.estop

    def command_refusal(self) -> str:
        """Why no COMMAND may go out now ('' when one may), the board's word first."""
        if self.incompatible is not None:
            return self.incompatible
        if self.version is None:
            return 'no VERSION from the servo board yet'
        st = self.last_state
        if st is None:
            return 'no STATE from the servo board yet'
        if st.estop or self.stop_latched:
            return 'an emergency stop is latched'
        if not self.armed:
            return 'the arm is not enabled on this link (activate the driver, or ~/enable)'
        if not self.enabled:
            modes = self.modes_text()
            return f'the servos are not enabled ({modes})'
        if self.settling:
            return 'the servos hold and the arm is not still yet (the hold is settling)'
        if self.overspeed is not None:
            return f'overspeed: {self.overspeed}; ~/clear_faults to resume'
        if self.position_jump is not None:
            return f'{self.position_jump}; ~/clear_faults to resume'
        return ''

    @property
    def settling(self) -> bool:
        """Every joint channel holds and the hold has not settled (``HOLD_SETTLE_FRAMES``)."""
        return (self._hold_since is not None and self._hold_still < HOLD_SETTLE_FRAMES and
                self._last_state - self._hold_since < HOLD_SETTLE_MAX_S)

    def channel_modes(self) -> List[int]:
        """Return the ServoMode of each joint (``joints`` order) from the latest STATE."""
        st = self.last_state
        if st is None:
            return [ServoMode.DISABLED] * p.N_JOINTS
        return [st.modes[i] for i in self.settings.servo_ids]

    def modes_text(self) -> str:
        """Each joint's mode as the latest STATE shows it, for messages: 'joint1 HOLD, ...'."""
        return ', '.join(f'{n} {ServoMode(m).name}' for n, m in
                         zip(self.settings.joints, self.channel_modes()))

    def accepts_commands(self) -> bool:
        """Say whether a COMMAND would go out and act now (``command_refusal`` empty)."""
        return not self.command_refusal()

    def command(self, torques: Sequence[float], now: float) -> bool:
        """Joint torques [N m] in ``joints`` order: checked, clamped, sent as one COMMAND.

        The link never queues: while the previous frame is still on the wire the command
        waits in a one-slot mailbox, a newer one replacing it (counted as
        ``commands_conflated``), and ``flush`` sends it when the wire is free.  Raises
        Rejected (``command_refusal``, wrong length, NaN/Inf, ...); returns False when the
        write failed.
        """
        s = self.settings
        outward = self._outward(torques)
        refusal = self.command_refusal()
        if refusal:
            err = Rejected('not_accepting', f'{refusal}: COMMAND not sent')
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

    @property
    def settings(self) -> Settings:
        return self._settings

    @settings.setter
    def settings(self, new: Settings) -> None:
        """Make ``new`` (validated) current; the gripper's move is judged by it from now."""
        self._settings = new
        self.gripper_move.tolerance = new.gripper_tolerance
        self.gripper_move.stall_time = new.gripper_stall_time

    def gripper(self, position: float, now: float) -> bool:
        """Gripper target [rad], within [gripper_open, gripper_closed]; raises Rejected."""
        lo = min(self.settings.gripper_open, self.settings.gripper_closed)
        hi = max(self.settings.gripper_open, self.settings.gripper_closed)
        if not (math.isfinite(position) and lo <= position <= hi):
            err = Rejected('gripper_range', f'{position} outside [{lo}, {hi}] rad')
            raise self.rejects.refuse(err, now)
        s = self.settings
        raw = s.gripper_direction * position + s.gripper_offset
        sent = self._send(p.FrameType.GRIPPER, now, p.Gripper(raw))
        if sent:
            self.gripper_move.command(position, now)
        return sent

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

        A refused servo, no VERSION yet, an emergency stop latched (in the host or the
        board), a joint outside its limits; disabling is never refused.
        """
        if not on:
            return ''
        if self.incompatible is not None:
            return self.incompatible
        if self.version is None:
            return 'no VERSION from the servo board yet'
        if self.stop_latched or self.board_estop:
            return 'an emergency stop is latched: ~/release first'
        return self.outside_limits()

    def enable(self, on: bool, now: float) -> bool:
        """Send ENABLE for every actuator (they start holding) or none; True when sent.

        Never a refused servo, never before its VERSION, never during an emergency stop and
        never with a joint outside its limits (the reason is logged; move the arm inside by
        hand, servos disabled).  Sending is not being enabled: ``enabled`` says what STATE
        shows, and ``enable_confirmed`` whether the board did what was asked.
        """
        why = self.enable_refusal(on)
        if why:
            self.rejects.note('error', f'not enabling the arm: {why}')
            return False  # nothing sent: the servos stay as they are
        self.armed = bool(on)
        self._enable_asked = now if on else None
        self.enable_ignored = None
        return self._send(p.FrameType.ENABLE, now, p.Enable(ENABLE_ALL if on else 0))

    def enable_confirmed(self, now: float) -> Optional[bool]:
        """After ``enable(True)``: True once STATE shows it, False past the deadline, else None.

        Past the deadline the operator's enable is withdrawn (``armed`` false) and the
        diagnostics say the board ignored it.
        """
        if self.enabled and self.armed:
            self._enable_asked = None
            return True
        if self._enable_asked is None:
            return False
        if now - self._enable_asked <= confirm_deadline(self.settings.baud):
            return None
        modes = self.modes_text()
        self.enable_ignored = f'the servo board did not enable when asked (STATE: {modes})'
        self.rejects.note('error', self.enable_ignored)
        self.armed = False
        self._enable_asked = None
        return False

    def estop(self, now: float) -> bool:
        """Latch the host's stop and send ESTOP (``estop_action``).

        The servos hold (or disable) and ignore COMMAND until RELEASE.  Sent again on
        link-up and whenever a STATE shows that the board lost it (a power cycle).
        """
        self.stop_latched = True
        self._pending = None
        return self._send_estop(now)

    def _send_estop(self, now: float) -> bool:
        self._estop_sent = now
        return self._send(p.FrameType.ESTOP, now, p.Estop(self.settings.estop_action))

    def release(self, now: float) -> bool:
        """Send RELEASE: the latched stop ends; the servos hold until the next COMMAND.

        STATE frames sampled before it arrived still show the board's E-STOP; one that
        shows it after ``confirm_deadline`` is the board's own stop (``board_estop_event``).
        """
        self.stop_latched = False
        self._released = now
        return self._send(p.FrameType.RELEASE, now)

    def clear_faults(self, now: float) -> bool:
        """Clear the servos' latched faults and the driver's overspeed and jump latches."""
        self.overspeed = None
        self.position_jump = None
        return self._send(p.FrameType.CLEAR_FAULTS, now)

    def hold(self, now: float) -> bool:
        """Tell the servos to hold position (the safe stop); a waiting command is dropped."""
        self._pending = None
        return self._send(p.FrameType.HOLD, now)

    def deactivate(self, now: float) -> bool:
        """End the operator's enable on this link and tell the servos to hold.

        They stay enabled, holding position, and no COMMAND goes out until enabled again.
        """
        self.armed = False
        self._enable_asked = None
        return self.hold(now)

    def active_lost(self) -> str:
        """Why the operator's enable no longer holds on the board's word ('' while it does).

        The enable ended on this link (a link that came back, a board that ignored ENABLE),
        or STATE shows a joint channel disabled (an emergency stop with ``estop_action``
        disable, a board power-cycled).  A servo holding in FAULT or on an emergency stop
        is still enabled: ``~/clear_faults`` or ``~/release`` resumes it.
        """
        if not self.armed:
            return 'the enable ended on this link'
        st = self.last_state
        if st is not None and any(m == ServoMode.DISABLED for m in self.channel_modes()):
            modes = self.modes_text()
            return f'the servos report {modes}'
        return ''

    def needs_person(self) -> str:
        """Return the fault this link cannot recover from ('' when there is none).

        It takes the lifecycle's error transition: a board whose protocol this driver does
        not speak (one replaced while the port was open).
        """
        return self.incompatible or ''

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
                reading = self._on_state(frame.payload, frame.seq, now, age)
                if reading is not None:
                    out.append(reading)
            elif frame.kind is p.FrameType.HOLD_TORQUE:
                self.hold_torque = frame.payload.torques
            elif frame.kind is p.FrameType.STATUS:
                self._on_status(frame.payload)
                self.gripper_move.report(self.gripper_position(), now)  # not None now
            elif frame.kind is p.FrameType.VERSION:
                self._on_version(frame.payload, now)
        return out

    def _on_version(self, version: p.Version, now: float) -> None:
        self.version = version
        major, minor = version.protocol
        if major != p.PROTOCOL_VERSION[0] or minor < MIN_MINOR:
            why = '' if major != p.PROTOCOL_VERSION[0] else (
                f' (before {major}.{MIN_MINOR} no HOLD_TORQUE: torque control could not '
                'start from the torque the arm is held with)')
            self.incompatible = (f'the servo speaks protocol {major}.{minor}, this driver '
                                 f'{p.PROTOCOL_VERSION[0]}.{MIN_MINOR} or later{why}: '
                                 'refusing to enable or command it (update the firmware or '
                                 'the driver)')
            self.rejects.note('error', self.incompatible)
            self.armed = False
            return
        self.incompatible = None
        self.rejects.note('info', f'servo firmware {version.firmware}, protocol '
                          f'{version.protocol}')

    def _on_state(self, st: p.State, seq: int, now: float,
                  age: float) -> Optional[JointReading]:
        ids = self.settings.servo_ids
        consecutive = self._last_state_seq is not None and \
            seq == (self._last_state_seq + 1) & 0xFF
        previous = self.last_state if consecutive else None
        self.counters['state_frames'] += 1
        self._last_state = now
        gap = 1 if self._last_state_seq is None else max((seq - self._last_state_seq) & 0xFF, 1)
        self._last_state_seq = seq
        self._sampled = sample_instant(now - age, self._sampled, gap, self.settings.baud)
        age = now - self._sampled
        if not self._plausible(st, self._sampled, now):
            return None
        eff = p.applied_torque(st, self._sent, previous, self.hold_torque)
        if all(m == ServoMode.HOLD for m in st.modes):
            if self._hold_since is None:
                self._hold_since, self._hold_still = now, 0
            still = all(abs(v) < AT_REST_SPEED for v in st.velocities)
            self._hold_still = self._hold_still + 1 if still else 0
        else:
            self._hold_since = None
        if all(m == ServoMode.TORQUE for m in st.modes):
            self.hold_torque = None  # no channel holds: the next hold reports anew
        self.last_state = st
        if st.fault:
            self.counters['faults_seen'] += 1
        self._on_board_estop(st.estop, now)
        faults = self.status.faults if self.status is not None else (0, 0, 0)
        d, off = self.settings.directions, self.settings.position_offsets
        reading = JointReading(
            [d[j] * (st.positions[i] - off[j]) for j, i in enumerate(ids)],
            [d[j] * st.velocities[i] for j, i in enumerate(ids)],
            [d[j] * eff[i] for j, i in enumerate(ids)] if eff is not None else None,
            (faults[ids[0]], faults[ids[1]]), (st.limits[ids[0]], st.limits[ids[1]]), age)
        self.reading = reading
        self._check_speed(reading, now)
        return reading

    def _plausible(self, st: p.State, t_sample: float, now: float) -> bool:
        """Refuse a STATE whose joints jumped further than the actuators can move.

        Against the last accepted STATE, over the sample instants' difference (at least the
        wire time of the STATE frames between, ``sample_instant``).  ``JUMP_RUN`` in a row
        are a real jump (an encoder fault, a board re-homed): the STATE is taken, HOLD sent
        and a fault latched.
        """
        prev = self._accepted
        q = (st.positions[0], st.positions[1])
        if prev is not None:
            t0, q0 = prev
            dt = t_sample - t0
            bound = JUMP_SPEED_FACTOR * hardware.MAX_SPEED_RAD_S * dt + JUMP_MARGIN_RAD
            worst = max(range(p.N_JOINTS), key=lambda i: abs(q[i] - q0[i]))
            jump = abs(q[worst] - q0[worst])
            if jump > bound:
                self._implausible_run += 1
                self.counters['implausible_states'] += 1
                if self._implausible_run < JUMP_RUN:
                    self.rejects.refuse(Rejected('implausible_state', (
                        f'channel {worst} moved {jump:.4f} rad in {dt * 1e3:.1f} ms (at most '
                        f'{bound:.4f}): STATE not published')), now)
                    return False
                self.position_jump = (f'channel {worst} position jumped {jump:.4f} rad and '
                                      'stayed (encoder fault, or the board re-homed?)')
                self.hold(now)
                self.rejects.note('error', f'{self.position_jump}: sent HOLD, commands '
                                  'refused until ~/clear_faults')
        self._implausible_run = 0
        self._accepted = (t_sample, q)
        return True

    def _on_board_estop(self, latched: bool, now: float) -> None:
        """Take the board's E-STOP bit: its own stop is the system's; a lost one goes again."""
        grace = confirm_deadline(self.settings.baud)
        if latched and not self.stop_latched and now - self._released > grace:
            self.board_estop_event = True  # the node latches the system's stop
            self.stop_latched = True
        elif not latched and self.stop_latched and now - self._estop_sent > grace:
            self.counters['estops_resent'] += 1
            self.rejects.note('error', 'the servo board shows no E-STOP while one is latched '
                              '(power-cycled?): ESTOP sent again')
            self._send_estop(now)

    def take_board_estop(self) -> bool:
        """Return True once for each E-STOP the board latched on its own (for the node)."""
        event, self.board_estop_event = self.board_estop_event, False
        return event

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

    def moving(self) -> str:
        """Which joint moves now ('' when every one is slower than AT_REST_SPEED)."""
        r = self.reading
        if r is None:
            return ''
        for name, qd in zip(self.settings.joints, r.qd):
            if abs(qd) >= AT_REST_SPEED:
                return f'{name} moves at {qd:.3f} rad/s'
        return ''

    def change_refusal(self, new: Settings, now: float) -> str:
        """Why ``new`` settings may not apply now ('' when they may).

        Calibration (CALIBRATION) changes only at rest: with no torque commanded and every
        joint still; a change under a running loop would move the arm by the change.
        """
        changed = [n for n in CALIBRATION if new.values[n] != self.settings.values[n]]
        if not changed:
            return ''
        why = 'torque is being commanded' if self.commanding(now) else self.moving()
        if why:
            return (f'{", ".join(changed)} changes only with the arm at rest (no torque '
                    f'commanded, every joint still): {why}')
        return ''

    def zero(self, now: float) -> Dict[str, object]:
        """Calibration values that make the current pose zero; raises Rejected.

        {'position_offsets': [rad per joint], 'gripper_offset': rad}, the servo angles now
        (to put in the params file).  Refused while torque is commanded, while a joint moves
        (a zero taken in motion), or with no STATE.
        """
        if self.commanding(now):
            raise self.rejects.refuse(Rejected('zero_while_commanding', 'set_zero refused: '
                                               'torque is being commanded; stop the '
                                               'controller and let the servos hold'), now)
        moving = self.moving()
        if moving:
            raise self.rejects.refuse(Rejected('zero_while_moving', f'set_zero refused: '
                                               f'{moving}; wait until the arm is still'), now)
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
        self.gripper_move.tick(now)
        s = self.settings
        if self._last_cmd > -math.inf and now - self._last_cmd > s.command_timeout and \
                not self._hold_sent:
            if self.hold(now):
                self._hold_sent = True
                self.counters['holds_sent'] += 1
                self.rejects.note('warn', f'no commands for > {s.command_timeout} s: told '
                                  'the servos to hold position')
        if self.version is None and now - self._version_asked > VERSION_RETRY_S:
            self._ask_version(now)
        if self._enable_asked is not None:
            self.enable_confirmed(now)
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
        A rate the wire cannot carry is ``rate_impossible``'s (an ERROR).
        """
        if rate_hz is not None and rate_hz < hardware.MIN_STATE_RATE_SHARE * wire_hz:
            return (f'state rate {rate_hz:.1f} Hz is below {hardware.MIN_STATE_RATE_SHARE:.0%}'
                    f' of the wire limit, {wire_hz:.1f} Hz')
        if latency_p99_ms is not None and latency_p99_ms > hardware.MAX_DRIVER_LATENCY_P99_MS:
            return (f'driver latency p99 {latency_p99_ms:.2f} ms is above '
                    f'{hardware.MAX_DRIVER_LATENCY_P99_MS} ms (a loaded computer?)')
        return None

    @staticmethod
    def rate_impossible(rate_hz: Optional[float], wire_hz: float, baud: int) -> Optional[str]:
        """Say why a STATE rate [Hz] above what ``baud`` can carry is an error, or None."""
        if rate_hz is not None and rate_hz > hardware.MAX_STATE_RATE_SHARE * wire_hz:
            return (f'state rate {rate_hz:.0f} Hz is above what {baud} bit/s can carry '
                    f'({wire_hz:.1f} Hz): the baud parameter does not match the servo board, '
                    'so the samples are misdated')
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
        values['armed'] = self.armed
        values['enabled'] = self.enabled
        values['servo_protocol'] = '' if self.version is None else \
            '.'.join(map(str, self.version.protocol))
        values['hold_torque_nm'] = '' if self.hold_torque is None else \
            repr([round(x, 3) for x in self.hold_torque])
        if self.version is None and level == 'ok':
            level, message = 'warn', 'no VERSION from the servo board yet'
        if self.enable_ignored is not None:
            level, message = 'error', self.enable_ignored
        if self.overspeed is not None:
            level, message = 'error', f'overspeed: {self.overspeed}'
        if self.position_jump is not None:
            level, message = 'error', self.position_jump
        if self.state_timed_out:
            level, message = 'error', 'no STATE frames'
        if self.incompatible is not None:
            level, message = 'error', self.incompatible
        return level, message, values
