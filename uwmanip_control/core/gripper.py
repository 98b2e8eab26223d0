"""The gripper's move, as the board reports it: moving, arrived, or stalled.  Pure.

The board reports the gripper's position in STATUS (PROTOCOL.md: at 1 Hz, and at once on a
change of mode or faults), not in STATE, so the host knows it at that rate.  A position
command starts a move; the move has **arrived** once a reported position is within
``tolerance`` of the target, and has **stalled** when the positions reported over
``stall_time`` moved less than ``tolerance`` without arriving (the jaws closed on an
object, or the gripper is blocked).  Each call takes the time ``now`` [s] of a steady
clock; nothing here reads one.
"""

import enum
import math
from typing import Optional, Tuple

DEFAULT_TOLERANCE = 0.02  # [rad] the driver's gripper_tolerance, and the mock's on topics
DEFAULT_STALL_TIME = 2.5  # [s] the driver's gripper_stall_time, and the mock's on topics


class GripperMove(str, enum.Enum):
    """Where the latest gripper command stands, by the ``state`` value reported."""

    NONE = ''  # no command yet
    MOVING = 'moving'
    ARRIVED = 'arrived'
    STALLED = 'stalled'


class GripperWatch:
    """Follows one gripper command at a time, from the positions [rad] the board reports."""

    def __init__(self, tolerance: float, stall_time: float) -> None:
        """``tolerance`` [rad]; ``stall_time`` [s], longer than the reports' period."""
        self.tolerance = tolerance
        self.stall_time = stall_time
        self.state = GripperMove.NONE
        self.target: Optional[float] = None
        self.position: Optional[float] = None  # [rad] the latest reported
        self._since: Tuple[float, Optional[float]] = (0.0, None)  # (time, position) of progress
        self.moves = 0  # commands so far: a new one is a new move even to the same state

    def command(self, target: float, now: float) -> None:
        """Start a new move to ``target`` [rad], sent at ``now``, judged from here."""
        self.target = target
        self.state = GripperMove.MOVING
        self.moves += 1
        self._since = (now, self.position)
        self._judge(now)

    def report(self, position: float, now: float) -> bool:
        """Take the ``position`` [rad] the board reported at ``now``; True if the state changed."""
        if not math.isfinite(position):
            return False
        before = self.state
        self.position = position
        if self.state is GripperMove.MOVING:
            t0, p0 = self._since
            if p0 is None or abs(position - p0) >= self.tolerance:
                self._since = (now, position)  # it is getting somewhere
        self._judge(now)
        return self.state is not before

    def tick(self, now: float) -> bool:
        """Let time pass without a report; True when the state changed (a stall)."""
        before = self.state
        self._judge(now)
        return self.state is not before

    def _judge(self, now: float) -> None:
        if self.state is not GripperMove.MOVING or self.position is None:
            return
        if abs(self.position - self.target) <= self.tolerance:
            self.state = GripperMove.ARRIVED
        elif now - self._since[0] >= self.stall_time:
            self.state = GripperMove.STALLED

    def text(self) -> str:
        """Return what the state means, with the numbers."""
        if self.state is GripperMove.NONE:
            return 'no gripper command yet'
        where = 'unknown' if self.position is None else f'{self.position:.3f} rad'
        if self.state is GripperMove.MOVING:
            return f'moving to {self.target:.3f} rad, at {where}'
        if self.state is GripperMove.ARRIVED:
            return f'arrived at {self.target:.3f} rad (at {where})'
        return (f'stalled at {where} short of {self.target:.3f} rad: moved less than '
                f'{self.tolerance:g} rad in {self.stall_time:g} s (an object in the jaws?)')
