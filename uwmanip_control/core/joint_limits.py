"""Joint position limits: the reference clamp and the soft-limit band.  Pure.

The soft-limit band follows ros2_control's ``joint_limits`` soft limits (the URDF
``safety_controller``): for each joint with soft limits [l, u] [rad], position gain k_p
[1/s], velocity gain k_v [N m s/rad], speed limit v_max [rad/s] and torque limit
tau_max [N m],

    v_lo = clamp(-k_p (q - l), -v_max, v_max)        v_hi = clamp(-k_p (q - u), -v_max, v_max)
    tau_lo = clamp(-k_v (qd - v_lo), -tau_max, tau_max)
    tau_hi = clamp(-k_v (qd - v_hi), -tau_max, tau_max)

and the torque is clamped into [tau_lo, tau_hi].  Far inside the limits the bounds are the
torque limits and change nothing; approaching u the outward bound shrinks to zero at u
(less when moving outward: a velocity-dependent brake), beyond u it turns into a push back
in.  Against a load (gravity) the joint settles inside u by load / (k_p k_v).
"""

from dataclasses import dataclass
from typing import List, Mapping, Optional, Sequence, Tuple

from uwmanip_control.core.trajectory import Point


def pairs(flat: Sequence[float]) -> List[Tuple[float, float]]:
    """[(lower, upper), ...] [rad] from a flat [lower1, upper1, lower2, upper2, ...]."""
    return [(float(flat[2 * i]), float(flat[2 * i + 1])) for i in range(len(flat) // 2)]


def not_inside(joints: Sequence[str], limits: Sequence[Tuple[float, float]],
               arm: Optional[Mapping[str, Tuple[float, float]]]) -> str:
    """Say why ``limits`` [rad] of ``joints`` are not inside the arm side's ``arm``.

    '' when they are, or while the arm side's are unknown.  A node's position limits must
    lie inside the limits the arm side enforces (the driver's, from ``servo_modes``).
    """
    if not arm:
        return ''
    for joint, (lo, hi) in zip(joints, limits):
        if joint in arm and not (arm[joint][0] <= lo and hi <= arm[joint][1]):
            return (f'position_limits of {joint} [{lo:g}, {hi:g}] are not inside the arm '
                    f"side's [{arm[joint][0]:g}, {arm[joint][1]:g}] rad")
    return ''


def pushes_outward(q: float, tau: float, lower: float, upper: float) -> bool:
    """Return True when torque tau [N m] pushes a joint at q [rad] further past a limit."""
    return (q >= upper and tau > 0.0) or (q <= lower and tau < 0.0)


def clamp_reference(point: Point, limits: Sequence[Tuple[float, float]]) -> Tuple[Point, bool]:
    """Return the reference (p, v, a) with each position inside its limits, and if clamped.

    A clamped joint's velocity and acceleration are zero: the reference stands at the limit.
    """
    p, v, a = (list(x) for x in point)
    clamped = False
    for i, (lo, hi) in enumerate(limits):
        if p[i] < lo or p[i] > hi:
            p[i] = min(max(p[i], lo), hi)
            v[i] = a[i] = 0.0
            clamped = True
    return (p, v, a), clamped


@dataclass(frozen=True)
class SoftLimits:
    """Per joint: soft limits [rad], k_position [1/s], k_velocity [N m s/rad], v_max [rad/s]."""

    limits: Tuple[Tuple[float, float], ...]
    k_position: float
    k_velocity: float
    max_velocity: float

    def effort_bounds(self, q: Sequence[float], qd: Sequence[float],
                      torque_limits: Sequence[float]) -> List[Tuple[float, float]]:
        """(tau_lo, tau_hi) [N m] per joint at position q [rad] and velocity qd [rad/s]."""
        kp, kv, vmax = self.k_position, self.k_velocity, self.max_velocity
        out = []
        for (lo, hi), qi, qdi, tmax in zip(self.limits, q, qd, torque_limits):
            v_lo = min(max(-kp * (qi - lo), -vmax), vmax)
            v_hi = min(max(-kp * (qi - hi), -vmax), vmax)
            t_lo = min(max(-kv * (qdi - v_lo), -tmax), tmax)
            t_hi = min(max(-kv * (qdi - v_hi), -tmax), tmax)
            out.append((t_lo, t_hi))
        return out
