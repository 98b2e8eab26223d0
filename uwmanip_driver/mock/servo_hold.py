"""The servo controllers' safe state: hold position locally.  Pure Python.

When torque commands stop for longer than the command timeout (or the host asks for it),
each servo drive latches its current position and holds it with its own position loop, a
PID with a clamped integrator, as an HA-800-class drive does in position mode.  The
integrator starts at the torque being applied at the switch, so entering the hold does not
kick the arm.
"""

from dataclasses import dataclass
from typing import Iterable, List, Optional, Sequence


@dataclass(frozen=True)
class HoldGains:
    """Per-joint hold loop: kp [N m/rad], kd [N m s/rad], ki [N m/(rad s)]."""

    kp: float = 300.0
    kd: float = 20.0
    ki: float = 600.0


class PositionHold:
    """Position hold per joint (each engaged on its own); torques saturate at ``limits``."""

    def __init__(self, limits: Sequence[float], gains: HoldGains = HoldGains()) -> None:
        self.limits = list(limits)
        self.gains = gains
        n = len(self.limits)
        self.targets: List[Optional[float]] = [None] * n  # [rad] per joint, None = released
        self.integrals: List[float] = [0.0] * n  # [N m]

    @property
    def active(self) -> bool:
        """Some joint is held."""
        return any(t is not None for t in self.targets)

    def holds(self, i: int) -> bool:
        return self.targets[i] is not None

    def engage(self, q: Sequence[float], tau_now: Sequence[float],
               joints: Optional[Iterable[int]] = None) -> None:
        """Latch position q [rad] of ``joints`` (all by default) not held yet.

        The integrator starts at the applied torque [N m], so the switch does not kick.
        """
        for i in range(len(self.limits)) if joints is None else joints:
            if self.targets[i] is None:
                self.targets[i] = float(q[i])
                self.integrals[i] = float(tau_now[i])

    def release(self, joints: Optional[Iterable[int]] = None) -> None:
        for i in range(len(self.limits)) if joints is None else joints:
            self.targets[i] = None
            self.integrals[i] = 0.0

    def torque(self, q: Sequence[float], qd: Sequence[float], dt: float) -> List[float]:
        """Hold torque [N m] of each joint for the next dt [s]; 0 where released."""
        g = self.gains
        out = []
        for i, lim in enumerate(self.limits):
            target = self.targets[i]
            if target is None:
                out.append(0.0)
                continue
            err = target - q[i]
            integ = min(max(self.integrals[i] + g.ki * err * dt, -lim), lim)
            self.integrals[i] = integ
            out.append(min(max(g.kp * err - g.kd * qd[i] + integ, -lim), lim))
        return out
