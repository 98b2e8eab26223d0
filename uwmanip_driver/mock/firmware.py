"""The servo controllers' firmware, as the mock arm plays it on the serial link.  Pure.

Speaks ``protocol.py`` version 2 (PROTOCOL.md): powers up with every channel disabled and
no command acknowledged, streams STATE frames back to back, applies each COMMAND on receipt
to the channels that are enabled, obeys ENABLE per channel, HOLD, GRIPPER, CLEAR_FAULTS,
VERSION_REQUEST, and ESTOP (latched: COMMAND and ENABLE are ignored until RELEASE), sends
STATUS at 1 Hz and on change, holds on its own command timeout and on host silence, and
refuses torque that pushes a joint further past its position limit (that channel holds and
reports LIMIT), and reports its hold loops' torque (HOLD_TORQUE, protocol 2.1) after every
``HOLD_TORQUE_EVERY``-th STATE in which a joint channel holds.  Time t [s] is always passed
in.
"""

from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

from uwmanip_control.core.hardware import COMMAND_ACTS, ServoMode
from uwmanip_control.core.joint_limits import pushes_outward
from uwmanip_driver.link import protocol as p
from uwmanip_driver.mock.gripper_plant import GripperPlant
from uwmanip_driver.mock.mock_arm import MockArm

FIRMWARE_VERSION = (2, 1)
HOLD_TORQUE_EVERY = 5  # STATE frames per HOLD_TORQUE while a channel holds (PROTOCOL.md)
NO_LIMITS = ((-p.MAX_POSITION, p.MAX_POSITION),) * p.N_JOINTS


@dataclass
class BoardFaults:
    """A board that misbehaves as real ones do (set by tests and drills; none by default).

    ignore_enable: ENABLE has no effect; version: the protocol (major, minor) it answers
    VERSION_REQUEST with, None = it never answers; version_delay: STATE frames it sends
    before the answer.
    """

    ignore_enable: bool = False
    version: Optional[Tuple[int, int]] = p.PROTOCOL_VERSION
    version_delay: int = 0


class ServoFirmware:
    """Firmware logic around a MockArm.

    ``position_limits``: (lower, upper) [rad] per channel; past one, torque pushing further
    out is refused: the channel holds where it is and STATE reports LIMIT until a command
    pushes it back in.
    """

    def __init__(self, arm: MockArm, host_timeout: float = 0.5, status_period: float = 1.0,
                 position_limits: Sequence[Tuple[float, float]] = NO_LIMITS,
                 host_grace: float = 0.05, gripper: Optional[GripperPlant] = None) -> None:
        self.arm = arm
        self.gripper = gripper if gripper is not None else GripperPlant()
        self.host_grace = host_grace  # [s] two STATE frames and a COMMAND on the wire
        self.host_timeout = host_timeout
        self.status_period = status_period
        self.position_limits = [tuple(x) for x in position_limits]
        self.decoder = p.StreamDecoder(accept=p.HOST_TO_SERVO)
        self.board_faults = BoardFaults()
        self._version_due: Optional[Tuple[int, bytes]] = None  # (STATEs to wait, frame)
        self.estop: Optional[p.EstopAction] = None  # latched until RELEASE
        self.limit_hit = [False] * p.N_JOINTS
        self._tx_seq = dict.fromkeys(p.SERVO_TO_HOST, 0)
        self._queue: List[bytes] = []
        self._last_status = -1e9
        self._last_status_key = None
        self._last_host = None  # time of the last valid frame from the host
        self._cmd_seq: Optional[int] = None  # None: no COMMAND applied since power-up
        self._cmd_time = -1e9
        self._prev_sample = None
        self._holding_states = 0  # STATE frames sent while a joint channel holds
        # COMMAND frames that arrived where nothing applies them, later than a host that
        # reads STATE could have known (``host_grace`` after the change): a host that sends
        # these believes itself, not the board (the procedures' safety envelope counts
        # them).  Those within the grace were on their way: ``in_flight_commands``.
        self.ignored_commands = {'estop': 0, 'disabled': 0}
        self.in_flight_commands = 0
        self._applies_since: Optional[float] = None  # None: commands apply now
        self._refusing_since = 0.0  # [s] when commands stopped applying (power-up: 0)
        arm.mode = ServoMode.DISABLED  # power-up: every channel disabled, no torque

    def _send(self, kind: p.FrameType, payload) -> bytes:
        seq = self._tx_seq[kind]
        self._tx_seq[kind] = (seq + 1) & 0xFF
        return p.encode(kind, seq, payload)

    def receive(self, data: bytes, t: float) -> None:
        """Bytes that finished arriving by time t [s]."""
        for frame in self.decoder.feed(data):
            self._last_host = t
            kind = frame.kind
            if kind is p.FrameType.COMMAND:
                self._command(frame.payload.torques, frame.seq, t)
            elif kind is p.FrameType.ENABLE:
                if self.estop is None and not self.board_faults.ignore_enable:
                    mask = frame.payload.mask
                    self.arm.set_channels([bool(mask & (1 << i)) for i in range(p.N_JOINTS)])
                    self.gripper.enabled = bool(mask & 0b100)
            elif kind is p.FrameType.HOLD:
                self.arm.enter_hold()
            elif kind is p.FrameType.ESTOP:
                self.estop = frame.payload.action
                if self.estop is p.EstopAction.DISABLE:
                    self.arm.set_enabled(False)
                else:
                    self.arm.enter_hold()
            elif kind is p.FrameType.RELEASE:
                self.estop = None  # channels stay holding (or disabled) until commanded
            elif kind is p.FrameType.GRIPPER:
                self.gripper.target = frame.payload.position
            elif kind is p.FrameType.CLEAR_FAULTS:
                self.arm.faults = [0, 0]
                self.arm.modes = [ServoMode.HOLD if m is ServoMode.FAULT else m
                                  for m in self.arm.modes]
            elif kind is p.FrameType.VERSION_REQUEST:
                bf = self.board_faults
                if bf.version is not None:
                    frame = self._send(p.FrameType.VERSION, p.Version(bf.version,
                                                                      FIRMWARE_VERSION))
                    if bf.version_delay > 0:
                        self._version_due = (bf.version_delay, frame)
                    else:
                        self._queue.append(frame)

    def press_estop(self) -> None:
        """Press the board's own stop button: latch an E-STOP (hold) until RELEASE."""
        self.estop = p.EstopAction.HOLD
        self.arm.enter_hold()

    def servo_alarm(self, channel: int = 0) -> None:
        """Raise a drive alarm on ``channel``: the bit latched, the channel holds (FAULT).

        Until CLEAR_FAULTS.
        """
        self.arm.enter_hold(channels=[channel])
        self.arm.faults[channel] |= int(p.Fault.SERVO_ALARM)
        self.arm.modes[channel] = ServoMode.FAULT

    def power_cycle(self) -> None:
        """Power off and on: every channel disabled, no stop, no command, counters anew."""
        self.estop = None
        self.arm.set_enabled(False)
        self.gripper.enabled = False
        self._tx_seq = dict.fromkeys(p.SERVO_TO_HOST, 0)
        self._queue.clear()
        self._version_due = None
        self._last_host = None
        self._cmd_seq = None
        self._cmd_time = -1e9
        self._prev_sample = None
        self._holding_states = 0
        self.decoder = p.StreamDecoder(accept=p.HOST_TO_SERVO)

    def _outward(self, i: int, tau: float) -> bool:
        return pushes_outward(self.arm.state[i], tau, *self.position_limits[i])

    def _applies(self) -> bool:
        return self.estop is None and all(m in COMMAND_ACTS for m in self.arm.modes)

    def _track(self, t: float) -> None:
        """Note when commands stop applying (an e-stop, a disabled or faulted channel)."""
        if self._applies():
            self._applies_since = t if self._applies_since is None else self._applies_since
        elif self._applies_since is not None:
            self._applies_since = None
            self._refusing_since = t

    def _count_ignored(self, why: str, t: float) -> None:
        self._track(t)
        if t - self._refusing_since > self.host_grace:
            self.ignored_commands[why] += 1
        else:
            self.in_flight_commands += 1

    def _command(self, torques: Sequence[float], seq: int, t: float) -> None:
        if self.estop is not None:
            self._count_ignored('estop', t)
            return  # latched: only RELEASE ends it
        if not all(m in COMMAND_ACTS for m in self.arm.modes):
            self._count_ignored('disabled', t)
            if not any(m in COMMAND_ACTS for m in self.arm.modes):
                return
        # A channel past its limit that would be pushed further out keeps holding where it
        # was latched (releasing it for each command would let the arm creep outward).
        out = [i for i in range(p.N_JOINTS) if self._outward(i, torques[i])]
        self.arm.command(torques, t, keep_hold=out)
        self._cmd_seq = seq
        self._cmd_time = t
        self._check_limits()

    def _check_limits(self) -> None:
        """Hold a channel past its limit whose torque pushes further out."""
        tau = self.arm.command_tau
        for i in range(p.N_JOINTS):
            outward = tau is not None and self._outward(i, tau[i])
            if outward and self.arm.modes[i] is ServoMode.TORQUE:
                self.arm.enter_hold(channels=[i])
            lo, hi = self.position_limits[i]
            self.limit_hit[i] = not (lo < self.arm.state[i] < hi)

    def step(self, t: float) -> None:
        """One plant step of the arm's dt from t [s]."""
        self._track(t)
        if self._last_host is not None and t - self._last_host > self.host_timeout:
            self.arm.enter_hold(reason_timeout=self.arm.mode is ServoMode.TORQUE)
        self._check_limits()
        self.arm.step(t)
        self.gripper.step(self.arm.dt)

    def _status(self) -> p.Status:
        grip = int(ServoMode.TORQUE if self.gripper.enabled else ServoMode.DISABLED)
        faults = [f | (int(p.Fault.LIMIT_HIT) if hit else 0)
                  for f, hit in zip(self.arm.faults, self.limit_hit)]
        return p.Status((int(self.arm.modes[0]), int(self.arm.modes[1]), grip),
                        (faults[0], faults[1], 0), self.gripper.position,
                        self.decoder.error_total)

    def next_frame(self, t: float) -> bytes:
        """Return the next frame to put on the wire when the line goes idle at t [s]."""
        if self._version_due is not None:
            left, frame = self._version_due
            self._version_due = (left - 1, frame) if left > 1 else None
            if left <= 1:
                self._queue.append(frame)
        if self._queue:
            return self._queue.pop(0)
        status = self._status()
        key = (status.modes, status.faults)
        if t - self._last_status >= self.status_period or key != self._last_status_key:
            self._last_status = t
            self._last_status_key = key
            return self._send(p.FrameType.STATUS, status)
        state = self.sample(t)
        if any(m in (ServoMode.HOLD, ServoMode.FAULT) for m in self.arm.modes):
            self._holding_states += 1
            if (self._holding_states - 1) % HOLD_TORQUE_EVERY == 0:  # the first, then every n-th
                self._queue.append(self._send(p.FrameType.HOLD_TORQUE, p.HoldTorque(
                    (self.arm.applied[0], self.arm.applied[1]))))
        else:
            self._holding_states = 0
        return self._send(p.FrameType.STATE, state)

    def sample(self, t: float) -> p.State:
        """STATE at t: measured joints, modes, and which command ran over the last interval.

        The fraction is the share of [previous sample, t] since the newest COMMAND arrived
        (1 when it arrived before the previous sample); None before any COMMAND.
        """
        q, qd, _ = self.arm.measure()
        prev, self._prev_sample = self._prev_sample, t
        if self._cmd_seq is None:
            fraction = None
        elif prev is None or self._cmd_time <= prev:
            fraction = 1.0
        else:
            fraction = max(0.0, min(1.0, (t - self._cmd_time) / max(t - prev, 1e-9)))
        return p.State((q[0], q[1]), (qd[0], qd[1]),
                       (int(self.arm.modes[0]), int(self.arm.modes[1])),
                       (self.limit_hit[0], self.limit_hit[1]), self.estop is not None,
                       any(self.arm.faults), self._cmd_seq or 0, fraction)
