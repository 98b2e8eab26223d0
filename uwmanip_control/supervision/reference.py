"""The reference the law follows between reference messages.  Pure.

Between points the reference moves on from the last one, and can never run away or snap:

* for ``horizon`` [s] past the point's stamp it is extrapolated second order:
  p + v h + a h^2 / 2, v + a h, a (h may be negative, down to -horizon, for a point
  stamped after the sample: a sample is stamped at its instant, which for the serial link
  is a frame time before it is received);
* after that it comes to rest smoothly: from the state (p_H, v_H, a_H) reached at the
  horizon, with s = h - H, tau = ``horizon`` and c = a_H + v_H / tau,
  v = (v_H + c s) exp(-s / tau), a = (a_H - c s / tau) exp(-s / tau) and p its integral,
  so position, velocity and acceleration (hence the law's torque) are continuous and the
  reference travels at most 2 |v_H| tau + |a_H| tau^2 further;
* when no point has arrived for ``timeout`` [s] of the caller's steady clock, that is
  reported (a WARN, counted) and the reference goes on resting where it stands;
* a stream is joined, never snapped to (``Join``): the difference between where the
  reference starts from and the stream, in position and velocity, goes to zero along a
  quintic in at least ``blend_time`` [s], slowly enough that the difference moves at most
  ``join_speed`` [rad/s] (or as fast as it started) and accelerates at most
  ``join_acceleration`` [rad/s^2].  It starts from the held reference for a point that
  arrives after a timeout (a restarted trajectory node) and for the first point ever (the
  reference held at the arm until then), and from the measured position and velocity when
  torque begins to act (``join_from``: enable, a hold, a fault, an e-stop ended).

Before the first point the reference is wherever the arm is.
"""

import math
from typing import List, Optional, Sequence, Tuple

from uwmanip_control.supervision.samples import ReferencePoint

Triple = Tuple[List[float], List[float], List[float]]


def evaluate(point: ReferencePoint, t: float, horizon: float) -> Triple:
    """Return the reference (p, v, a) of ``point`` at time ``t`` [s] (see module docstring)."""
    n = len(point.p)
    if horizon <= 0.0:
        return list(point.p), [0.0] * n, [0.0] * n
    # A point stamped after t (the serial driver stamps a sample a frame time before its
    # receipt) is taken back to t, by at most the horizon.
    h = max(t - point.stamp, -horizon)
    e = min(h, horizon)
    p = [point.p[i] + e * (point.v[i] + 0.5 * e * point.a[i]) for i in range(n)]
    v = [point.v[i] + e * point.a[i] for i in range(n)]
    a = list(point.a)
    if h <= horizon:
        return p, v, a
    # Come to rest with position, velocity and acceleration continuous at the horizon:
    # v(s) = (v_H + c s) exp(-s / tau), c = a_H + v_H / tau.
    tau = horizon
    s = h - horizon
    k = math.exp(-s / tau)
    c = [a[i] + v[i] / tau for i in range(n)]
    return ([p[i] + v[i] * tau * (1.0 - k) + c[i] * tau * tau * (1.0 - k * (1.0 + s / tau))
             for i in range(n)],
            [(v[i] + c[i] * s) * k for i in range(n)],
            [(a[i] - c[i] * s / tau) * k for i in range(n)])


JOIN_SAMPLES = 64  # points per join at which its speed and acceleration are checked
JOIN_GROWTH = 1.25  # the join's duration grows by this factor until within its bounds


class Join:
    """A decaying offset added to the stream: (dp, dv) at ``t0`` to zero at ``t0 + T``.

    Per joint a quintic x(s) with x(0) = dp, x'(0) = dv, x''(0) = 0 and x, x', x'' zero at
    s = T [s]; one T for every joint (they arrive together), the least of the growing
    sequence from max(``min_time``, the rest-to-rest bounds) for which |x'| stays within
    max(``speed``, |dv|) and |x''| within ``accel`` [rad/s^2].
    """

    def __init__(self, dp: Sequence[float], dv: Sequence[float], t0: float,
                 min_time: float, speed: float, accel: float) -> None:
        self.t0 = t0
        self.T = join_duration(dp, dv, min_time, speed, accel)
        self._coef = [_quintic(x, v, self.T) for x, v in zip(dp, dv)]

    @property
    def end(self) -> float:
        """Time [s] when the offset is zero."""
        return self.t0 + self.T

    def at(self, t: float) -> Tuple[List[float], List[float], List[float]]:
        """Return the offset's (position [rad], velocity [rad/s], acceleration) at t [s]."""
        s = min(max(t - self.t0, 0.0), self.T)
        out = [], [], []
        for c0, c1, c3, c4, c5 in self._coef:
            out[0].append(c0 + s * (c1 + s * s * (c3 + s * (c4 + s * c5))))
            out[1].append(c1 + s * s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))
            out[2].append(s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5)))
        return out


def _quintic(dp: float, dv: float, T: float) -> Tuple[float, float, float, float, float]:
    """Coefficients (c0, c1, c3, c4, c5) of x(s) from (dp, dv, 0) to rest at 0 over T [s]."""
    if T <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    return (dp, dv, (-20.0 * dp - 12.0 * dv * T) / (2.0 * T ** 3),
            (30.0 * dp + 16.0 * dv * T) / (2.0 * T ** 4),
            (-12.0 * dp - 6.0 * dv * T) / (2.0 * T ** 5))


def join_duration(dp: Sequence[float], dv: Sequence[float], min_time: float, speed: float,
                  accel: float) -> float:
    """Return the join's duration T [s] (see ``Join``); 0 when there is nothing to join."""
    if not any(dp) and not any(dv):
        return 0.0
    # A rest-to-rest quintic peaks at 1.875 D / T in speed and 5.77 D / T^2 in acceleration.
    T = max([min_time, 1e-3] + [1.875 * abs(x) / speed for x in dp] +
            [math.sqrt(5.78 * abs(x) / accel) for x in dp] + [2.0 * abs(v) / accel for v in dv])
    while True:
        if _within(dp, dv, T, speed, accel):
            return T
        T *= JOIN_GROWTH


def _within(dp: Sequence[float], dv: Sequence[float], T: float, speed: float,
            accel: float) -> bool:
    for x, v in zip(dp, dv):
        _, c1, c3, c4, c5 = _quintic(x, v, T)
        vmax = max(speed, abs(v)) * (1.0 + 1e-9)
        for k in range(1, JOIN_SAMPLES + 1):
            s = T * k / JOIN_SAMPLES
            vel = c1 + s * s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5))
            acc = s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))
            if abs(vel) > vmax or abs(acc) > accel * (1.0 + 1e-9):
                return False
    return True


class ReferenceTracker:
    """Holds the latest reference point and evaluates it at sample times."""

    def __init__(self, timeout: float, horizon: float = 0.1, blend_time: float = 0.2,
                 join_speed: float = 0.3, join_acceleration: float = 1.0,
                 join_first: bool = True) -> None:
        self.timeout = timeout  # [s] silence reported as a timeout
        self.horizon = horizon  # [s] extrapolation, then the decay time constant
        self.blend_time = blend_time  # [s] a join's shortest duration
        self.join_speed = join_speed  # [rad/s] a join's offset moves at most this fast
        self.join_acceleration = join_acceleration  # [rad/s^2] and accelerates at most this
        self.join_first = join_first  # join the first point from the hold at the arm
        self._point: Optional[ReferencePoint] = None
        self._at_arm = False  # the point is the hold at the arm made before any arrived
        self._received = 0.0  # steady time [s] the point arrived
        self._join: Optional[Join] = None
        self.timed_out = False
        self.timeouts = 0

    @property
    def point(self) -> Optional[ReferencePoint]:
        """The point in force (None before the first)."""
        return self._point

    def clear(self) -> None:
        """Forget the point: the next sample holds where the arm is."""
        self._point = None
        self._at_arm = False
        self._join = None
        self.timed_out = False

    def _join_to(self, start: Tuple[Sequence[float], Sequence[float]], point: ReferencePoint,
                 t: float) -> None:
        new = evaluate(point, t, self.horizon)
        n = len(new[0])
        self._join = Join([start[0][i] - new[0][i] for i in range(n)],
                          [start[1][i] - new[1][i] for i in range(n)], t, self.blend_time,
                          self.join_speed, self.join_acceleration)

    def offer(self, point: ReferencePoint, now: float) -> bool:
        """Take a new point at steady time ``now`` [s]; True when it ends a timeout.

        After a timeout, and for the first point after the hold at the arm, the new stream
        is joined from where the held reference stands.
        """
        back = self.timed_out
        if (back or (self._at_arm and self.join_first)) and self._point is not None:
            held = self._at(point.stamp)
            self._join_to((held[0], held[1]), point, point.stamp)
        self._point = point
        self._at_arm = False
        self._received = now
        self.timed_out = False
        return back

    def join_from(self, q: Sequence[float], qd: Sequence[float], t: float) -> None:
        """Join the reference from the measured q [rad], qd [rad/s] at sample time t [s].

        Torque begins to act (enable, a hold, a fault or an e-stop ended): the reference
        starts where the arm is and moves onto the stream within the join's bounds.
        """
        if self._point is None:
            return  # ``at`` holds at the arm
        self._join = None
        self._join_to((q, qd), self._point, t)

    @property
    def joining(self) -> bool:
        """A join is under way."""
        return self._join is not None

    def _at(self, t: float, horizon: Optional[float] = None) -> Triple:
        p, v, a = evaluate(self._point, t, self.horizon if horizon is None else horizon)
        join = self._join
        if join is not None and t < join.end:  # ``at`` drops it once its sample passed
            dp, dv, da = join.at(t)
            p = [p[i] + dp[i] for i in range(len(p))]
            v = [v[i] + dv[i] for i in range(len(v))]
            a = [a[i] + da[i] for i in range(len(a))]
        return p, v, a

    def ahead(self, t: float, lead: float = 0.0) -> Triple:
        """Evaluate the reference at time t [s] with no side effect (latency compensation).

        ``lead`` [s]: how far t is past the sample; the extrapolation's horizon is extended
        by it, so a preview comes to rest that much later, never sooner (a horizon of 0, no
        extrapolation, stays 0).  Call after ``at`` for the same sample, which holds the arm
        when nothing came yet.
        """
        return self._at(t, self.horizon + lead if self.horizon > 0.0 else 0.0)

    def at(self, t: float, q: Sequence[float], now: float) -> Tuple[Triple, bool]:
        """Evaluate the reference (p, v, a) for sample time ``t`` [s].

        ``q`` [rad] is where the arm is, ``now`` [s] the steady time; the flag is True when
        this call found the timeout.
        """
        if self._point is None:  # nothing received yet: hold where the arm is
            n = len(q)
            self._point = ReferencePoint(t, list(q), [0.0] * n, [0.0] * n)
            self._at_arm = True
            self._received = now
            return (list(q), [0.0] * n, [0.0] * n), False
        if self._join is not None and t >= self._join.end:
            self._join = None
        found = False
        if now - self._received > self.timeout and not self.timed_out:
            self.timed_out = True
            self.timeouts += 1
            found = True
        return self._at(t), found
