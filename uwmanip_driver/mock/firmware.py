"""The servo controllers' firmware, as the mock arm plays it on the serial link.  Pure.

Speaks ``protocol.py``: streams STATE frames back to back, applies each COMMAND on receipt,
obeys ENABLE / HOLD / GRIPPER / CLEAR_FAULTS / VERSION_REQUEST, sends STATUS at 1 Hz and on
change, and enforces the same command timeout as the topic mock (hold position locally).
Time t [s] is always passed in.
"""

from typing import List

from uwmanip_control.core.hardware import ServoMode
from uwmanip_driver.link import protocol as p
from uwmanip_driver.mock.mock_arm import MockArm

FIRMWARE_VERSION = (1, 0)
GRIPPER_SPEED = 1.0  # [rad/s] worm-gear gripper travel speed
MODE_BYTE = {ServoMode.HOLD: p.StateMode.HOLD, ServoMode.DISABLED: p.StateMode.DISABLED,
             ServoMode.FAULT: p.StateMode.FAULT}


class ServoFirmware:
    """Firmware logic around a MockArm."""

    def __init__(self, arm: MockArm, host_timeout: float = 0.5,
                 status_period: float = 1.0) -> None:
        self.arm = arm
        self.host_timeout = host_timeout
        self.status_period = status_period
        self.decoder = p.StreamDecoder(accept=p.HOST_TO_SERVO)
        self.gripper_position = 0.0
        self.gripper_target = 0.0
        self.gripper_enabled = True
        self._tx_seq = dict.fromkeys(p.SERVO_TO_HOST, 0)
        self._queue: List[bytes] = []
        self._last_status = -1e9
        self._last_status_key = None
        self._last_host = None  # time of the last valid frame from the host
        self._cmd_seq = 0
        self._cmd_time = -1e9
        self._prev_sample = None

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
                if self.arm.mode in (ServoMode.TORQUE, ServoMode.HOLD):
                    self.arm.command(frame.payload.torques, t)
                    self._cmd_seq = frame.seq
                    self._cmd_time = t
            elif kind is p.FrameType.ENABLE:
                mask = frame.payload.mask
                self.arm.set_enabled(bool(mask & 0b011))
                self.gripper_enabled = bool(mask & 0b100)
            elif kind is p.FrameType.HOLD:
                self.arm.enter_hold()
            elif kind is p.FrameType.GRIPPER:
                self.gripper_target = frame.payload.position
            elif kind is p.FrameType.CLEAR_FAULTS:
                self.arm.faults = [0, 0]
                if self.arm.mode is ServoMode.FAULT:
                    self.arm.mode = ServoMode.HOLD
            elif kind is p.FrameType.VERSION_REQUEST:
                self._queue.append(self._send(p.FrameType.VERSION, p.Version(
                    p.PROTOCOL_VERSION, FIRMWARE_VERSION)))

    def step(self, t: float) -> None:
        """One plant step of the arm's dt from t [s]."""
        if self._last_host is not None and t - self._last_host > self.host_timeout:
            self.arm.enter_hold(reason_timeout=self.arm.mode is ServoMode.TORQUE)
        self.arm.step(t)
        if self.gripper_enabled:
            d = self.gripper_target - self.gripper_position
            move = GRIPPER_SPEED * self.arm.dt
            self.gripper_position += max(-move, min(move, d))

    def _status(self) -> p.Status:
        mode = int(self.arm.mode)
        grip = int(ServoMode.TORQUE if self.gripper_enabled else ServoMode.DISABLED)
        return p.Status((mode, mode, grip), (self.arm.faults[0], self.arm.faults[1], 0),
                        self.gripper_position, self.decoder.error_total)

    def next_frame(self, t: float) -> bytes:
        """Return the next frame to put on the wire when the line goes idle at t [s]."""
        if self._queue:
            return self._queue.pop(0)
        status = self._status()
        key = (status.modes, status.faults)
        if t - self._last_status >= self.status_period or key != self._last_status_key:
            self._last_status = t
            self._last_status_key = key
            return self._send(p.FrameType.STATUS, status)
        return self._send(p.FrameType.STATE, self.sample(t))

    def sample(self, t: float) -> p.State:
        """STATE at t: measured joints and which command ran over the last interval."""
        q, qd, _ = self.arm.measure()
        prev, self._prev_sample = self._prev_sample, t
        mode = MODE_BYTE.get(self.arm.mode)
        if mode is not None:
            fraction = 0.0
        elif prev is None or self._cmd_time <= prev:
            fraction = 1.0
        else:
            fraction = max(0.0, min(1.0, (t - self._cmd_time) / max(t - prev, 1e-9)))
        return p.State((q[0], q[1]), (qd[0], qd[1]), (self.arm.faults[0], self.arm.faults[1]),
                       self._cmd_seq, fraction, mode)
