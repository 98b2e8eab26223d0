"""The servo controllers' safe state: hold position locally.  Pure Python.

When torque commands stop for longer than the command timeout (or the host asks for it),
each servo drive latches its current position and holds it with its own position loop, a
PID with a clamped integrator, as an HA-800-class drive does in position mode.  The
integrator starts at the torque being applied at the switch, so entering the hold does not
kick the arm.
"""

from dataclasses import dataclass
from typing import List, Sequence


@dataclass(frozen=True)
class HoldGains:
    """Per-joint hold loop: kp [N m/rad], kd [N m s/rad], ki [N m/(rad s)]."""

    kp: float = 300.0
    kd: float = 20.0
    ki: float = 600.0


class PositionHold:
    """Position hold for n joints; torques saturate at ``limits`` [N m]."""

    def __init__(self, limits: Sequence[float], gains: HoldGains = HoldGains()) -> None:
        self.limits = list(limits)
        self.gains = gains
        self.target: List[float] = []
        self._integral: List[float] = []

    @property
    def active(self) -> bool:
        return bool(self.target)

    def engage(self, q: Sequence[float], tau_now: Sequence[float]) -> None:
        """Latch position q [rad]; start the integrator at the applied torque [N m]."""
        self.target = list(q)
        self._integral = list(tau_now)

    def release(self) -> None:
        self.target = []
        self._integral = []

    def torque(self, q: Sequence[float], qd: Sequence[float], dt: float) -> List[float]:
        """Hold torque [N m] for the next dt [s]."""
        g = self.gains
        out = []
        for i, lim in enumerate(self.limits):
            err = self.target[i] - q[i]
            integ = min(max(self._integral[i] + g.ki * err * dt, -lim), lim)
            self._integral[i] = integ
            out.append(min(max(g.kp * err - g.kd * qd[i] + integ, -lim), lim))
        return out
