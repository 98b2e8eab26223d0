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
from typing import Dict, List, Optional, Tuple, Union

from uwmanip_control.core import hardware

SYNC = 0xA5
HEADER = 3  # SYNC, TYPE, SEQ
CRC_BYTES = 2
PROTOCOL_VERSION = (1, 0)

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
    """TYPE byte.  0x1_: servo to host; 0x2_: host to servo."""

    STATE = 0x10
    STATUS = 0x11
    VERSION = 0x12
    COMMAND = 0x20
    ENABLE = 0x21
    HOLD = 0x22
    GRIPPER = 0x23
    HEARTBEAT = 0x24
    VERSION_REQUEST = 0x25
    CLEAR_FAULTS = 0x26


class Fault(enum.IntFlag):
    """Per-actuator status bits (4 bits each in STATE, a byte each in STATUS)."""

    SERVO_ALARM = 0x1
    OVER_TEMPERATURE = 0x2
    ENCODER_ERROR = 0x4
    LIMIT_HIT = 0x8


class StateMode(enum.IntEnum):
    """Values of the STATE fraction byte above FRACTION_STEPS.

    The servos are not following torque commands, so no command was applied over the
    interval.
    """

    HOLD = 251
    DISABLED = 252
    FAULT = 253


FRACTION_STEPS = 250  # fraction byte 0..250 = applied fraction in steps of 1/250

PAYLOAD_BYTES = {
    FrameType.STATE: 13, FrameType.STATUS: 10, FrameType.VERSION: 4,
    FrameType.COMMAND: 4, FrameType.ENABLE: 1, FrameType.HOLD: 0, FrameType.GRIPPER: 2,
    FrameType.HEARTBEAT: 0, FrameType.VERSION_REQUEST: 0, FrameType.CLEAR_FAULTS: 0,
}


def frame_bytes(kind: FrameType) -> int:
    """Bytes on the wire for one frame of this type."""
    return HEADER + PAYLOAD_BYTES[kind] + CRC_BYTES


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE."""
    return binascii.crc_hqx(data, 0xFFFF)


@dataclass(frozen=True)
class State:
    """Servo to host, streamed back to back.

    positions [rad] (0 = hanging down), velocities [rad/s], faults per joint (Fault bits),
    ack: SEQ of the newest COMMAND in force at the end of the interval, applied_fraction:
    the share [0, 1] of the interval since the previous STATE during which that command was
    in force (the rest ran on the command before it); mode: None in torque mode, else the
    StateMode (hold, disabled, fault) and no command was applied.  The sample is taken when
    the frame starts to go out.
    """

    positions: Tuple[float, float]
    velocities: Tuple[float, float]
    faults: Tuple[int, int] = (0, 0)
    ack: int = 0
    applied_fraction: float = 1.0
    mode: Optional[StateMode] = None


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
class Empty:
    """HOLD, HEARTBEAT, VERSION_REQUEST and CLEAR_FAULTS carry no payload."""


Payload = Union[State, Status, Version, Command, Enable, Gripper, Empty]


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
        frac = int(p.mode) if p.mode is not None else \
            _q(p.applied_fraction, 1.0 / FRACTION_STEPS, 0, FRACTION_STEPS)
        body += bytes([(p.faults[0] & 0xF) | ((p.faults[1] & 0xF) << 4), p.ack & 0xFF, frac])
    elif kind is FrameType.STATUS:
        p = payload
        body = bytes(list(p.modes) + list(p.faults)) + struct.pack(
            '<hH', _q(p.gripper_position, GRIPPER_LSB, -32768, 32767), p.rx_errors & 0xFFFF)
    elif kind is FrameType.VERSION:
        body = bytes(list(payload.protocol) + list(payload.firmware))
    elif kind is FrameType.COMMAND:
        body = struct.pack('<hh', *(_q(t, TORQUE_LSB, -32768, 32767) for t in payload.torques))
    elif kind is FrameType.ENABLE:
        body = bytes([payload.mask & 0x07])
    elif kind is FrameType.GRIPPER:
        body = struct.pack('<h', _q(payload.position, GRIPPER_LSB, -32768, 32767))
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
        if frac > FRACTION_STEPS:
            try:
                mode = StateMode(frac)
            except ValueError:
                raise Invalid(f'fraction byte {frac} is neither a fraction nor a mode') \
                    from None
            return State((pos[0], pos[1]), (vel[0], vel[1]), (body[10] & 0xF, body[10] >> 4),
                         body[11], 0.0, mode)
        return State((pos[0], pos[1]), (vel[0], vel[1]), (body[10] & 0xF, body[10] >> 4),
                     body[11], frac / FRACTION_STEPS)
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
    if kind is FrameType.COMMAND:
        tau = struct.unpack('<hh', body)
        torques = (tau[0] * TORQUE_LSB, tau[1] * TORQUE_LSB)
        if any(abs(t) > MAX_TORQUE for t in torques):
            raise Invalid(f'torque {torques} beyond +-{MAX_TORQUE} N m')
        return Command(torques)
    if kind is FrameType.ENABLE:
        if body[0] > 0x07:
            raise Invalid(f'enable mask {body[0]:#x} names no actuator')
        return Enable(body[0])
    if kind is FrameType.GRIPPER:
        pos = struct.unpack('<h', body)[0] * GRIPPER_LSB
        if abs(pos) > MAX_GRIPPER:
            raise Invalid(f'gripper target {pos} beyond +-{MAX_GRIPPER} rad')
        return Gripper(pos)
    return Empty()


@dataclass(frozen=True)
class Frame:
    kind: FrameType
    seq: int
    payload: Payload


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
        self._buf.extend(data)
        out: List[Frame] = []
        buf = self._buf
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
            del buf[:total]
            last = self._last_seq.get(kind)
            if last is not None:
                gap = (seq - last - 1) & 0xFF
                if gap:
                    self.lost[kind] = self.lost.get(kind, 0) + gap
            self._last_seq[kind] = seq
            self.frames += 1
            out.append(Frame(kind, seq, payload))
        return out

    @property
    def error_total(self) -> int:
        return sum(v for k, v in self.errors.items() if k != ErrorKind.GARBAGE_BYTES.value)


def applied_torque(state: State, commands: dict) -> Optional[List[float]]:
    """Host side: the mean torque [N m] over the interval a STATE reports.

    From the commands this host sent (seq -> torques); None when the servos were not in
    torque mode or the commands are not known.
    """
    if state.mode is not None:
        return None
    newest = commands.get(state.ack)
    if newest is None:
        return None
    f = state.applied_fraction
    if f >= 1.0:
        return list(newest)
    older = commands.get((state.ack - 1) & 0xFF)
    if older is None:
        return None
    return [f * newest[i] + (1.0 - f) * older[i] for i in range(len(newest))]


SERVO_TO_HOST = {FrameType.STATE, FrameType.STATUS, FrameType.VERSION}
HOST_TO_SERVO = {FrameType.COMMAND, FrameType.ENABLE, FrameType.HOLD, FrameType.GRIPPER,
                 FrameType.HEARTBEAT, FrameType.VERSION_REQUEST, FrameType.CLEAR_FAULTS}


def link_budget(bauds=(9600, 19200, 57600, 115200)) -> List[Dict]:
    """Maximum frame rates per direction at 8N1 (10 bits per byte)."""
    rows = []
    for baud in bauds:
        bps = baud / 10.0
        rows.append({'baud': baud, 'bytes_per_s': bps,
                     'state_hz': bps / frame_bytes(FrameType.STATE),
                     'command_hz': bps / frame_bytes(FrameType.COMMAND)})
    return rows
