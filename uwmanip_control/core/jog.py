"""Jogging: the reference moved at a commanded velocity, smoothly.  Pure.

``JogProfile`` is a reference profile (``sample(t)`` gives position [rad], velocity
[rad/s] and acceleration [rad/s^2] per joint at profile time t [s]) whose velocity follows
a target through a critically damped filter: jerk = w^2 (v* - v) - 2 w a, so velocity and
acceleration are continuous and the velocity never overshoots.  w is chosen so that a
reversal at full jog speed accelerates no joint beyond its acceleration limit (the peak of
that response is w dv / e).

* A joint jog filters the joint velocities towards the command, each within its jog speed.
* A tool jog filters the tool point's velocity (vx, vz) [m/s] towards the command, and the
  joints move at J^-1 of it (``core.kinematics``), so the tool goes in a straight line.
  The command is scaled as a whole so that no joint exceeds its jog speed or runs into its
  limit, and, driven towards a singular pose (sin q2 = 0, the arm stretched or folded),
  so that the elbow comes to rest at |sin q2| = ``SINGULAR_SIN``.
* A joint slows near a position limit so that it comes to rest at it.
* Each command holds until its deadline (the deadman), then the target is zero.

Integrated in steps of at most ``SUBSTEP_S``.  ``advance`` commits the state up to a time
(the profile time published); ``sample`` at a later time extrapolates from the committed
state without changing it, so a look ahead does not spend a command.
"""

import math
from typing import List, Optional, Sequence, Tuple

from uwmanip_control.core import kinematics
from uwmanip_control.core.trajectory import Point

SUBSTEP_S = 0.002  # [s] integration step
MAX_SUBSTEPS = 5000  # per sample: a look far ahead takes longer steps
MAX_OMEGA = 30.0  # [rad/s] the velocity filter's bandwidth at most (SUBSTEP_S * w << 1)
SINGULAR_SIN = 0.05  # |sin q2| at which a tool jog towards a singular pose has stopped
SINGULAR_BAND = 0.15  # the tool jog slows to that stop over this much more |sin q2|
LIMIT_MARGIN_RAD = 0.002  # [rad] a jog comes to rest this far inside a position limit
REST_SPEED = 1e-5  # [rad/s] with no command, slower than this is at rest (exactly)
REST_ACCELERATION = 1e-4  # [rad/s^2]


def stopping_speed(room: float, deceleration: float) -> float:
    """Return the speed that comes to rest within ``room`` at ``deceleration``: v^2 = 2 a d."""
    return math.sqrt(2.0 * deceleration * room) if room > 0.0 else 0.0


class JogProfile:
    """The jogged reference of n joints, from ``point`` (p, v, a) at profile time ``t``."""

    def __init__(self, t: float, point: Point, position_limits: Sequence[Tuple[float, float]],
                 speeds: Sequence[float], accelerations: Sequence[float]) -> None:
        """``speeds`` [rad/s]: the jog speed per joint; ``accelerations`` [rad/s^2]."""
        self._t = float(t)
        self._state = tuple([float(x) for x in part] for part in point)
        self.limits = [tuple(lim) for lim in position_limits]
        self.speeds = [float(v) for v in speeds]
        self.omega = min(MAX_OMEGA, min(math.e * a / (2.0 * v)
                                        for a, v in zip(accelerations, self.speeds)))
        n = len(self.speeds)
        self._joints: List[float] = [0.0] * n  # [rad/s] the joint command
        self._tool: Optional[Tuple[float, float, Sequence[int]]] = None  # vx, vz, (i1, i2)
        self._until = -math.inf  # profile time [s] the command holds till
        # A tool jog's filter in the tool's velocity: ((ux, uz) [m/s], its derivative).
        self._tool_state: Optional[Tuple[Tuple[float, float], Tuple[float, float]]] = None
        l1, l2 = kinematics.lengths()
        c = math.sqrt(1.0 - SINGULAR_SIN ** 2)  # cos q2 where a tool jog stops
        # [m] the tool's distance from the shoulder at those poses: folded, stretched
        self._reach = (math.sqrt(l1 * l1 + l2 * l2 - 2.0 * l1 * l2 * c),
                       math.sqrt(l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * c))
        self.guard_hits = 0  # steps a limit had to be enforced by clamping (0 when smooth)

    @property
    def deadline(self) -> float:
        """Profile time [s] at which the latest command stops holding."""
        return self._until

    def command_joints(self, velocities: Sequence[float], t: float, hold: float) -> None:
        """Move at ``velocities`` [rad/s] from profile time ``t`` [s] for ``hold`` [s].

        One velocity per joint, each clamped to its jog speed.
        """
        self._joints = [max(-s, min(s, float(v))) for v, s in zip(velocities, self.speeds)]
        self._tool = None  # the joints' filter goes on from their velocity and acceleration
        self._until = t + hold

    def command_tool(self, vx: float, vz: float, arm: Sequence[int], t: float,
                     hold: float) -> None:
        """Move the tool point at (vx, vz) [m/s] from ``t`` for ``hold`` [s].

        In the arm's plane; ``arm``: the indices of the shoulder and the elbow among the
        joints.
        """
        self._tool = (float(vx), float(vz), tuple(arm))
        self._joints = [0.0] * len(self.speeds)
        self._until = t + hold

    def stop(self, t: float) -> None:
        """End the command at profile time ``t``: the reference comes to rest smoothly."""
        self._until = min(self._until, t)

    def at_rest(self) -> bool:
        _, v, a = self._state
        return not any(v) and not any(a)

    def advance(self, t: float) -> None:
        """Commit the state up to profile time ``t`` [s] (the point published)."""
        if t > self._t:
            self._state = self._integrate(t, count=True)
            self._t = t

    def sample(self, t: float) -> Point:
        if t <= self._t:
            return tuple(list(part) for part in self._state)
        return self._integrate(t, count=False)

    # ------------------------------------------------------------------ the dynamics
    def _joint_target(self, p: Sequence[float], v: Sequence[float], t: float) -> List[float]:
        target = list(self._joints) if t < self._until else [0.0] * len(p)
        for i in range(len(p)):
            allowed = stopping_speed(self._room(p, v, i, target[i]), self._brake(i))
            target[i] = math.copysign(min(abs(target[i]), allowed), target[i])
        return target

    def _room(self, p: Sequence[float], v: Sequence[float], i: int, direction: float) -> float:
        """[rad] left before joint i's limit in ``direction``, less what the filter carries."""
        lo, hi = self.limits[i]
        lag = 2.0 * abs(v[i]) / self.omega
        return (hi - p[i] if direction > 0.0 else p[i] - lo) - LIMIT_MARGIN_RAD - lag

    def _brake(self, i: int) -> float:
        return 0.25 * self.omega * self.speeds[i]  # [rad/s^2] well within the filter

    def _tool_target(self, p: Sequence[float], v: Sequence[float], u: Sequence[float],
                     t: float) -> Tuple[float, float]:
        """Return the tool velocity [m/s] to filter towards.

        The command, scaled as a whole so no joint exceeds its jog speed or runs into its
        limit, and so that the tool comes to rest on the circle where |sin q2| =
        SINGULAR_SIN (``u``: the filtered velocity).
        """
        vx, vz, (i1, i2) = self._tool
        if t >= self._until:
            return 0.0, 0.0
        q = (p[i1], p[i2])
        try:
            qd = kinematics.joint_velocity(q, vx, vz)
        except ValueError:
            return 0.0, 0.0
        scale = 1.0
        tool = kinematics.forward(q)
        r = math.hypot(tool.x, tool.z)
        radial = (vx * tool.x + vz * tool.z) / r  # [m/s] outwards
        if radial != 0.0:  # the reach's singular circles, in the tool's own space
            now_radial = (u[0] * tool.x + u[1] * tool.z) / r
            lag = 2.0 * abs(now_radial) / self.omega
            room = (self._reach[1] - r if radial > 0.0 else r - self._reach[0]) - lag
            allowed = stopping_speed(room, 0.25 * self.omega * math.hypot(vx, vz))
            scale = min(scale, allowed / abs(radial))
        for i, x in ((i1, qd[0]), (i2, qd[1])):
            if x == 0.0:
                continue
            scale = min(scale, self.speeds[i] / abs(x))
            allowed = stopping_speed(self._room(p, v, i, x), self._brake(i))
            scale = min(scale, allowed / abs(x))
        return vx * scale, vz * scale

    def _integrate(self, t: float, count: bool) -> Point:
        p, v, a = (list(part) for part in self._state)
        tool = None if self._tool_state is None else [list(x) for x in self._tool_state]
        span = t - self._t
        steps = min(MAX_SUBSTEPS, max(1, math.ceil(span / SUBSTEP_S - 1e-9)))
        dt = span / steps
        w = self.omega
        n = len(p)
        for k in range(steps):
            now = self._t + k * dt
            if self._tool is not None:
                (i1, i2) = self._tool[2]
                q = (p[i1], p[i2])
                if tool is None:  # from the joints' motion: u = J qd, du = J qdd
                    (j11, j12), (j21, j22) = kinematics.jacobian(q)
                    tool = [[j11 * v[i1] + j12 * v[i2], j21 * v[i1] + j22 * v[i2]],
                            [j11 * a[i1] + j12 * a[i2], j21 * a[i1] + j22 * a[i2]]]
                u, du = tool
                target = self._tool_target(p, v, u, now)
                for c in range(2):
                    du[c] += (w * w * (target[c] - u[c]) - 2.0 * w * du[c]) * dt
                    u[c] += du[c] * dt
                try:
                    qd = kinematics.joint_velocity(q, u[0], u[1])
                except ValueError:
                    qd = (0.0, 0.0)
                # J^-1 grows towards a singular pose faster than the filter slows the tool:
                # a joint at its jog speed is held there (the tool slows with it).
                over = max(abs(qd[0]) / self.speeds[i1], abs(qd[1]) / self.speeds[i2], 1.0)
                if over > 1.0:
                    qd = (qd[0] / over, qd[1] / over)
                    u[0], u[1] = u[0] / over, u[1] / over
                new_v = [0.0] * n
                new_v[i1], new_v[i2] = qd
                a = [(x - y) / dt for x, y in zip(new_v, v)]
                v = new_v
                for i in range(n):
                    p[i] += v[i] * dt
            else:
                tool = None
                target = self._joint_target(p, v, now)
                for i in range(n):
                    a[i] += (w * w * (target[i] - v[i]) - 2.0 * w * a[i]) * dt
                    v[i] += a[i] * dt
                    p[i] += v[i] * dt
            for i in range(n):
                lo, hi = self.limits[i]
                if not lo <= p[i] <= hi:  # the last resort: never past a limit
                    p[i] = min(hi, max(lo, p[i]))
                    v[i] = a[i] = 0.0
                    self.guard_hits += count
            if now >= self._until and all(abs(x) < REST_SPEED for x in v) and \
                    all(abs(x) < REST_ACCELERATION for x in a):
                v, a = [0.0] * n, [0.0] * n
                tool = None if tool is None else [[0.0, 0.0], [0.0, 0.0]]
        if count:
            self._tool_state = None if tool is None else tuple(tuple(x) for x in tool)
        return p, v, a
