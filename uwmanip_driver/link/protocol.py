"""The uwmanip servo-link protocol (RS232, 8N1, 9600 bps by default).  Pure codec.

The full specification, with the link budget, is in ``uwmanip_driver/PROTOCOL.md``.
Summary: every frame is

    SYNC 0xA5 | TYPE | SEQ | PAYLOAD (length fixed by TYPE) | CRC16 (little-endian)

CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR; check value
0x29B1 over ASCII "123456789", ``binascii.crc_hqx(data, 0xFFFF)``) over SYNC..PAYLOAD.
All multi-byte fields are little-endian two's complement.  The decoder is a stream
decoder: bytes in, frames out; it resynchronises after garbage, truncation and bit flips by
dropping one byte and rescanning for SYNC, counts every error by kind and never raises.
"""

import binascii
from dataclasses import dataclass
import enum
import struct
from typing import Dict, List, Optional, Sequence, Tuple, Union

from uwmanip_control.core import hardware

SYNC = 0xA5
HEADER = 3  # SYNC, TYPE, SEQ
BITS_PER_BYTE = 10  # 8N1 on the wire: start bit, 8 data bits, stop bit
CRC_BYTES = 2
PROTOCOL_VERSION = (2, 1)  # a host refuses a servo of another major version

# Fixed-point scaling (positions in output encoder counts, hardware.COUNTS_PER_REV).
RAD_PER_COUNT = hardware.RAD_PER_COUNT  # 7.854e-6 rad
VEL_LSB = 0.0002  # [rad/s] per LSB, int16: +-6.5534 rad/s (58 r/min = 6.07 rad/s)
TORQUE_LSB = 0.001  # [N m] per LSB, int16: +-32.767 N m (28 N m peak)
GRIPPER_LSB = 0.001  # [rad] per LSB, int16: +-32.767 rad

# Ranges a valid frame must respect (values outside are rejected as corrupt).
MAX_POSITION = hardware.MAX_POSITION_RAD  # [rad] the arm's cables allow +-2 turns
MAX_VELOCITY = 6.5  # [rad/s]
MAX_TORQUE = 30.0  # [N m]
MAX_GRIPPER = 10.0  # [rad]
N_JOINTS = hardware.N_JOINTS


class FrameType(enum.IntEnum):
    """TYPE byte: codewords of the extended Hamming (8, 4) code, pairwise >= 4 bits apart.

    TYPE fixes the frame's length, so a TYPE turned into another valid TYPE would make the
    CRC cover a different span; with 4 bits between any two codes no error of up to 3 bits
    can do that, and within the span CRC-16/CCITT detects every error of up to 3 bits.
    0x00 and 0xFF (a stuck line) are not used; 0xE1 is spare.
    """

    STATE = 0x1E
    STATUS = 0x2D
    VERSION = 0x33
    HOLD_TORQUE = 0xD2  # protocol 2.1
    COMMAND = 0x4B
    ENABLE = 0x55
    HOLD = 0x66
    GRIPPER = 0x78
    HEARTBEAT = 0x87
    VERSION_REQUEST = 0x99
    CLEAR_FAULTS = 0xAA
    ESTOP = 0xB4
    RELEASE = 0xCC


class Fault(enum.IntFlag):
    """Per-actuator status bits (4 bits each in STATE, a byte each in STATUS)."""

    SERVO_ALARM = 0x1
    OVER_TEMPERATURE = 0x2
    ENCODER_ERROR = 0x4
    LIMIT_HIT = 0x8


class EstopAction(enum.IntEnum):
    """ESTOP payload: what every channel does while the stop is latched."""

    HOLD = 0  # hold position with the drive's own loop
    DISABLE = 1  # no torque (the brake, if any, engages)


FRACTION_STEPS = 250  # fraction byte 0..250 = applied fraction in steps of 1/250
NO_ACK = 255  # fraction byte: no COMMAND applied since power-up (ack means nothing)

# STATE flags byte: bits 0-1 mode ch 0, bits 2-3 mode ch 1 (ServoMode values), then these.
FLAG_LIMIT = (0x10, 0x20)  # channel 0, 1 past its position limit (outward torque refused)
FLAG_ESTOP = 0x40  # an emergency stop is latched (until RELEASE)
FLAG_FAULT = 0x80  # a fault bit is set on some channel (the bits are in STATUS)

PAYLOAD_BYTES = {
    FrameType.STATE: 13, FrameType.STATUS: 10, FrameType.VERSION: 4, FrameType.HOLD_TORQUE: 4,
    FrameType.COMMAND: 4, FrameType.ENABLE: 1, FrameType.HOLD: 0, FrameType.GRIPPER: 2,
    FrameType.HEARTBEAT: 0, FrameType.VERSION_REQUEST: 0, FrameType.CLEAR_FAULTS: 0,
    FrameType.ESTOP: 1, FrameType.RELEASE: 0,
}


def frame_bytes(kind: FrameType) -> int:
    """Bytes on the wire for one frame of this type."""
    return HEADER + PAYLOAD_BYTES[kind] + CRC_BYTES


def byte_time(baud: float) -> float:
    """Time [s] one byte takes on the wire at ``baud`` (8N1: BITS_PER_BYTE bits)."""
    return BITS_PER_BYTE / baud


def frame_time(kind: FrameType, baud: float) -> float:
    """Time [s] one frame of this type takes on the wire at ``baud``."""
    return frame_bytes(kind) * byte_time(baud)


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE."""
    return binascii.crc_hqx(data, 0xFFFF)


TORQUE_MODES = (hardware.ServoMode.TORQUE, hardware.ServoMode.TORQUE)


@dataclass(frozen=True)
class State:
    """Servo to host, streamed back to back; the sample is taken when the frame starts.

    positions [rad] (0 = hanging down), velocities [rad/s]; modes: the ServoMode of channel
    0 and 1 at the sample; limits: channel past its position limit; estop: a stop latched;
    fault: some fault bit set (which, in STATUS); ack: SEQ of the newest COMMAND in force;
    applied_fraction: the share [0, 1] of the interval since the previous STATE during which
    ``ack`` was in force, or None before any COMMAND was applied (power-up).
    """

    positions: Tuple[float, float]
    velocities: Tuple[float, float]
    modes: Tuple[int, int] = TORQUE_MODES
    limits: Tuple[bool, bool] = (False, False)
    estop: bool = False
    fault: bool = False
    ack: int = 0
    applied_fraction: Optional[float] = 1.0

    @property
    def in_torque(self) -> bool:
        """Both channels follow torque commands."""
        return all(m == hardware.ServoMode.TORQUE for m in self.modes)


@dataclass(frozen=True)
class Status:
    """Servo to host at 1 Hz and on any change: modes, faults, gripper, receive errors."""

    modes: Tuple[int, int, int]
    faults: Tuple[int, int, int]
    gripper_position: float  # [rad]
    rx_errors: int  # frames the firmware dropped (CRC, framing, range), mod 65536


@dataclass(frozen=True)
class Version:
    protocol: Tuple[int, int]
    firmware: Tuple[int, int]


@dataclass(frozen=True)
class HoldTorque:
    """Servo to host (2.1): the torque [N m] each joint channel applies by its own loop.

    At the sample of the STATE just before, while the channel holds (0 when disabled).
    """

    torques: Tuple[float, float]


@dataclass(frozen=True)
class Command:
    """Host to servo: joint torques [N m], applied on receipt until the next one."""

    torques: Tuple[float, float]


@dataclass(frozen=True)
class Enable:
    """Host to servo: bit i set = actuator i enabled (0 shoulder, 1 elbow, 2 gripper)."""

    mask: int


@dataclass(frozen=True)
class Gripper:
    """Host to servo: gripper position target [rad]."""

    position: float


@dataclass(frozen=True)
class Estop:
    """Host to servo: stop every channel now and latch it until RELEASE."""

    action: EstopAction = EstopAction.HOLD


@dataclass(frozen=True)
class Empty:
    """HOLD, HEARTBEAT, VERSION_REQUEST, CLEAR_FAULTS and RELEASE carry no payload."""


Payload = Union[State, Status, Version, HoldTorque, Command, Enable, Gripper, Estop, Empty]


def state_flags(st: State) -> int:
    """Return the STATE flags byte of ``st``."""
    flags = (int(st.modes[0]) & 0x3) | ((int(st.modes[1]) & 0x3) << 2)
    for i in range(N_JOINTS):
        if st.limits[i]:
            flags |= FLAG_LIMIT[i]
    if st.estop:
        flags |= FLAG_ESTOP
    if st.fault:
        flags |= FLAG_FAULT
    return flags


def _i24(v: int) -> bytes:
    return (v & 0xFFFFFF).to_bytes(3, 'little')


def _from_i24(b: bytes) -> int:
    v = int.from_bytes(b, 'little')
    return v - (1 << 24) if v & 0x800000 else v


def _q(value: float, lsb: float, lo: int, hi: int) -> int:
    return max(lo, min(hi, int(round(value / lsb))))


def encode(kind: FrameType, seq: int, payload: Payload = Empty()) -> bytes:
    """One frame on the wire.  Values are clamped to their field ranges."""
    if kind is FrameType.STATE:
        p = payload
        body = b''.join(_i24(_q(p.positions[i], RAD_PER_COUNT, -(1 << 23), (1 << 23) - 1)) +
                        struct.pack('<h', _q(p.velocities[i], VEL_LSB, -32768, 32767))
                        for i in range(N_JOINTS))
        frac = NO_ACK if p.applied_fraction is None else \
            _q(p.applied_fraction, 1.0 / FRACTION_STEPS, 0, FRACTION_STEPS)
        body += bytes([state_flags(p), p.ack & 0xFF, frac])
    elif kind is FrameType.STATUS:
        p = payload
        body = bytes(list(p.modes) + list(p.faults)) + struct.pack(
            '<hH', _q(p.gripper_position, GRIPPER_LSB, -32768, 32767), p.rx_errors & 0xFFFF)
    elif kind is FrameType.VERSION:
        body = bytes(list(payload.protocol) + list(payload.firmware))
    elif kind in (FrameType.COMMAND, FrameType.HOLD_TORQUE):
        body = struct.pack('<hh', *(_q(t, TORQUE_LSB, -32768, 32767) for t in payload.torques))
    elif kind is FrameType.ENABLE:
        body = bytes([payload.mask & 0x07])
    elif kind is FrameType.GRIPPER:
        body = struct.pack('<h', _q(payload.position, GRIPPER_LSB, -32768, 32767))
    elif kind is FrameType.ESTOP:
        body = bytes([int(payload.action)])
    else:
        body = b''
    frame = bytes([SYNC, int(kind), seq & 0xFF]) + body
    return frame + crc16(frame).to_bytes(2, 'little')


class Invalid(ValueError):
    """A frame whose CRC is good but whose values are out of range."""


def decode_payload(kind: FrameType, body: bytes) -> Payload:
    """Parse and range-check a payload; raises Invalid."""
    if kind is FrameType.STATE:
        pos, vel = [], []
        for i in range(N_JOINTS):
            off = 5 * i
            pos.append(_from_i24(body[off:off + 3]) * RAD_PER_COUNT)
            vel.append(struct.unpack_from('<h', body, off + 3)[0] * VEL_LSB)
        if any(abs(x) > MAX_POSITION for x in pos):
            raise Invalid(f'position {pos} beyond +-{MAX_POSITION:.3f} rad')
        if any(abs(x) > MAX_VELOCITY for x in vel):
            raise Invalid(f'velocity {vel} beyond +-{MAX_VELOCITY} rad/s')
        frac = body[12]
        if FRACTION_STEPS < frac < NO_ACK:
            raise Invalid(f'fraction byte {frac} is neither a fraction nor NO_ACK')
        flags = body[10]
        return State((pos[0], pos[1]), (vel[0], vel[1]),
                     (hardware.ServoMode(flags & 0x3), hardware.ServoMode((flags >> 2) & 0x3)),
                     (bool(flags & FLAG_LIMIT[0]), bool(flags & FLAG_LIMIT[1])),
                     bool(flags & FLAG_ESTOP), bool(flags & FLAG_FAULT), body[11],
                     None if frac == NO_ACK else frac / FRACTION_STEPS)
    if kind is FrameType.STATUS:
        modes = tuple(body[0:3])
        if any(m > hardware.ServoMode.FAULT for m in modes):
            raise Invalid(f'mode {modes} unknown')
        faults = tuple(body[3:6])
        if any(f > 0xF for f in faults):
            raise Invalid(f'fault bits {faults} unknown')
        grip, errors = struct.unpack_from('<hH', body, 6)
        return Status(modes, faults, grip * GRIPPER_LSB, errors)
    if kind is FrameType.VERSION:
        return Version((body[0], body[1]), (body[2], body[3]))
    if kind in (FrameType.COMMAND, FrameType.HOLD_TORQUE):
        tau = struct.unpack('<hh', body)
        torques = (tau[0] * TORQUE_LSB, tau[1] * TORQUE_LSB)
        if any(abs(t) > MAX_TORQUE for t in torques):
            raise Invalid(f'torque {torques} beyond +-{MAX_TORQUE} N m')
        return Command(torques) if kind is FrameType.COMMAND else HoldTorque(torques)
    if kind is FrameType.ENABLE:
        if body[0] > 0x07:
            raise Invalid(f'enable mask {body[0]:#x} names no actuator')
        return Enable(body[0])
    if kind is FrameType.GRIPPER:
        pos = struct.unpack('<h', body)[0] * GRIPPER_LSB
        if abs(pos) > MAX_GRIPPER:
            raise Invalid(f'gripper target {pos} beyond +-{MAX_GRIPPER} rad')
        return Gripper(pos)
    if kind is FrameType.ESTOP:
        try:
            return Estop(EstopAction(body[0]))
        except ValueError:
            raise Invalid(f'estop action {body[0]} unknown') from None
    return Empty()


@dataclass(frozen=True)
class Frame:
    """A decoded frame; ``after``: bytes of the chunk it came in that followed its last byte.

    A receiver that timestamps each chunk at its arrival dates the frame's last byte
    ``after`` byte times earlier (``StreamDecoder.feed``).
    """

    kind: FrameType
    seq: int
    payload: Payload
    after: int = 0


class ErrorKind(str, enum.Enum):
    """What the decoder counts."""

    CRC = 'crc_errors'
    UNKNOWN_TYPE = 'unknown_type'
    OUT_OF_RANGE = 'out_of_range'
    GARBAGE_BYTES = 'garbage_bytes'


class StreamDecoder:
    """Bytes in, frames out.  Never raises on input; see the module docstring."""

    def __init__(self, accept: Optional[set] = None) -> None:
        self._buf = bytearray()
        self.accept = accept  # frame types this end expects; others count as unknown
        self.frames = 0
        self.errors: Dict[str, int] = {k.value: 0 for k in ErrorKind}
        self.lost: Dict[FrameType, int] = {}
        self._last_seq: Dict[FrameType, int] = {}

    def reset_sequence(self) -> None:
        """Forget sequence history (after a reconnect)."""
        self._last_seq.clear()

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self.errors[ErrorKind.GARBAGE_BYTES.value] += n

    def feed(self, data: bytes) -> List[Frame]:
        """Frames completed by ``data``, each with the count of its bytes that followed it."""
        self._buf.extend(data)
        out: List[Frame] = []
        buf = self._buf
        # The buffer's end is the chunk's end: a frame ending at buffer index e (exclusive)
        # is followed by len(buf) - e bytes of this chunk.
        while buf:
            start = buf.find(SYNC)
            if start < 0:
                self._drop(len(buf))
                break
            if start:
                self._drop(start)
            if len(buf) < HEADER:
                break
            try:
                kind = FrameType(buf[1])
            except ValueError:
                kind = None
            if kind is None or (self.accept is not None and kind not in self.accept):
                self.errors[ErrorKind.UNKNOWN_TYPE.value] += 1
                self._drop(1)
                continue
            total = HEADER + PAYLOAD_BYTES[kind] + CRC_BYTES
            if len(buf) < total:
                break
            frame = bytes(buf[:total])
            if crc16(frame[:-CRC_BYTES]) != int.from_bytes(frame[-CRC_BYTES:], 'little'):
                self.errors[ErrorKind.CRC.value] += 1
                self._drop(1)
                continue
            seq = frame[2]
            try:
                payload = decode_payload(kind, frame[HEADER:-CRC_BYTES])
            except Invalid:
                self.errors[ErrorKind.OUT_OF_RANGE.value] += 1
                del buf[:total]
                continue
            after = len(buf) - total
            del buf[:total]
            last = self._last_seq.get(kind)
            if last is not None:
                gap = (seq - last - 1) & 0xFF
                if gap:
                    self.lost[kind] = self.lost.get(kind, 0) + gap
            self._last_seq[kind] = seq
            self.frames += 1
            out.append(Frame(kind, seq, payload, after))
        return out

    @property
    def error_total(self) -> int:
        return sum(v for k, v in self.errors.items() if k != ErrorKind.GARBAGE_BYTES.value)


def applied_torque(state: State, commands: dict, previous: Optional[State] = None,
                   hold: Optional[Sequence[float]] = None) -> Optional[List[float]]:
    """Host side: the mean torque [N m] per channel over the interval a STATE reports.

    A channel in torque mode: from the commands this host sent (seq -> torques),
    f tau(ack) + (1 - f) tau(older), the older being the command the previous STATE
    acknowledged (``ack - 1`` when that STATE was lost), or ``hold`` when the interval began
    under the drive's own loop.  A channel that holds (or is faulted, which holds): ``hold``,
    the torques the latest HOLD_TORQUE reported.  A disabled channel: 0.  None when a
    needed value is unknown: no command applied yet, a command not remembered, no
    HOLD_TORQUE since the hold began (``hold`` None).
    """
    out = []
    for i in range(N_JOINTS):
        mode = state.modes[i]
        if mode == hardware.ServoMode.DISABLED:
            out.append(0.0)
            continue
        if mode != hardware.ServoMode.TORQUE:
            if hold is None:
                return None
            out.append(float(hold[i]))
            continue
        f = state.applied_fraction
        newest = commands.get(state.ack) if f is not None else None
        if newest is None:
            return None
        if f >= 1.0:
            out.append(newest[i])
            continue
        if previous is not None and (previous.applied_fraction is None or
                                     previous.modes[i] != hardware.ServoMode.TORQUE):
            # the rest of the interval ran under the drive's own loop (or disabled)
            older = 0.0 if previous.modes[i] == hardware.ServoMode.DISABLED else \
                (None if hold is None else float(hold[i]))
        else:
            older_cmd = commands.get(previous.ack if previous is not None
                                     else (state.ack - 1) & 0xFF)
            older = None if older_cmd is None else older_cmd[i]
        if older is None:
            return None
        out.append(f * newest[i] + (1.0 - f) * older)
    return out


SERVO_TO_HOST = {FrameType.STATE, FrameType.STATUS, FrameType.VERSION, FrameType.HOLD_TORQUE}
HOST_TO_SERVO = {FrameType.COMMAND, FrameType.ENABLE, FrameType.HOLD, FrameType.GRIPPER,
                 FrameType.HEARTBEAT, FrameType.VERSION_REQUEST, FrameType.CLEAR_FAULTS,
                 FrameType.ESTOP, FrameType.RELEASE}


def link_budget(bauds=(9600, 19200, 57600, 115200)) -> List[Dict]:
    """Maximum frame rates per direction at 8N1 (10 bits per byte)."""
    rows = []
    for baud in bauds:
        bps = 1.0 / byte_time(baud)
        rows.append({'baud': baud, 'bytes_per_s': bps,
                     'state_hz': bps / frame_bytes(FrameType.STATE),
                     'command_hz': bps / frame_bytes(FrameType.COMMAND)})
    return rows
