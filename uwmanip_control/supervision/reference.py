"""The reference the law follows: the stream of reference points as one function of time.

Pure.  The rule is one, used by the controller and by the bag analysis (``recording``):

* points are kept in time order (a point at or before the last one replaces the points from
  its time on: a new plan overwrites the old one's future); a point may lie in the future,
  as the trajectory node's do (``lookahead``), which is what lets a preview see the real
  plan instead of an extrapolation;
* between two points the reference is the quintic through both, matching position, velocity
  and acceleration at each end (so p, v and a are continuous);
* before the first point it is extrapolated back from it, second order, by at most
  ``horizon`` (a sample stamped a frame time before a point stamped at its receipt);
* after the last point the reference stops smoothly.  A point that arrived at or after its
  time (a stream stamped as it is published) is first extrapolated second order for up to
  ``horizon`` [s], the gap to the next point; a point that arrived ahead of its time (the
  trajectory node's lookahead) needs none.  From the state (p_H, v_H, a_0) reached, over
  T [s] with x = r / T, r the time since: v = v_H (1 - S(x)) + a_0 T x (1 - x)^3, S the
  quintic smoothstep, so position, velocity, acceleration and jerk are continuous (the
  law's torque has no step), it travels v_H T / 2 + a_0 T^2 / 20 and is at rest at r = T.
  Per joint the extrapolation may use at most half of ``stop_distance`` [rad] and T is the
  longest (up to STOP_TIME_MAX) for which the whole stays within it: the reference never
  goes further than ``stop_distance`` past the last point.  A stream that stops stops the
  reference near its last point, whatever the preview (which evaluates the same function,
  later);
* when no point has arrived for ``timeout`` [s] of the caller's steady clock, that is
  reported (a WARN, counted) and the reference goes on resting where it stands;
* a stream is joined, never snapped to (``Join``): the difference between where the
  reference starts from and the stream, in position and velocity, goes to zero along a
  quintic in at least ``blend_time`` [s], slowly enough that the difference moves at most
  ``join_speed`` [rad/s] (or as fast as it started) and accelerates at most
  ``join_acceleration`` [rad/s^2].  A stream that begins after a timeout (a restarted
  trajectory node), or the first stream ever (the reference held at the arm until then), is
  joined from the held reference at its first point's time; until then the held reference
  stands.  When torque begins to act (``join_from``: enable, a hold, a fault, an e-stop
  ended) the reference starts from the measured position and velocity.

Before the first point the reference is wherever the arm is.
"""

from bisect import bisect_right
import math
from typing import List, Optional, Sequence, Tuple

from uwmanip_control.core.trajectory import Point, smoothstep, smoothstep_integral
from uwmanip_control.supervision.samples import ReferencePoint

MAX_POINTS = 20000  # points kept ahead: 1 s of a 10 kHz stream, more is refused
AHEAD_MIN_S = 0.02  # [s] a point that arrives this long before its time was published ahead


def arrived_ahead(point_time: float, received: float) -> bool:
    """Return whether a point for ``point_time`` [s] came ahead of its time.

    It arrived at ``received`` [s] (the same clock) more than AHEAD_MIN_S before its time,
    two periods of the 100 Hz stream (the clocks of two nodes, or simulated time, may differ
    by a few ms).
    """
    return point_time - received > AHEAD_MIN_S


STOP_TIME_MIN = 1e-3  # [s] the shortest stop (a joint at full speed with no room)
STOP_TIME_MAX = 1.0  # [s] the longest (a slow joint has more room than it needs)


def reach_time(v: float, a: float, horizon: float, budget: float) -> float:
    """Return how long [s] a point is extrapolated.

    ``horizon``, shortened so the extrapolation travels at most ``budget`` [rad]:
    |v| h + |a| h^2 / 2 <= budget.
    """
    v, a = abs(v), abs(a)
    if v == 0.0 and a == 0.0:
        return horizon  # standing still: it goes nowhere
    if budget <= 0.0:
        return 0.0
    root = v + math.sqrt(v * v + 2.0 * a * budget)  # h = 2 budget / root, the stable form
    if root == 0.0:  # v and a so small that the travel underflows: it goes nowhere
        return horizon
    return min(horizon, 2.0 * budget / root)


def stop_time(v: float, a: float, budget: float) -> float:
    """Return the stop's duration T [s] from (v, a): the longest within ``budget`` [rad].

    The stop travels |v| T / 2 + |a| T^2 / 20 at most (``rest``); T is at most
    STOP_TIME_MAX and at least STOP_TIME_MIN.
    """
    v, a = abs(v), abs(a)
    if budget <= 0.0:
        return STOP_TIME_MIN
    if v == 0.0 and a == 0.0:
        return STOP_TIME_MAX  # standing still: it goes nowhere
    root = 0.5 * v + math.sqrt(0.25 * v * v + 0.2 * a * budget)
    if root == 0.0:  # (a budget so small it underflows)
        return STOP_TIME_MIN
    return max(STOP_TIME_MIN, min(STOP_TIME_MAX, 2.0 * budget / root))


def rest(point: ReferencePoint, s: float, horizon: float, stop_distance: float) -> Point:
    """Return the reference (p, v, a) ``s`` >= 0 [s] past ``point`` (module docstring)."""
    p, v, a = [], [], []
    for p0, v0, a0 in zip(point.p, point.v, point.a):
        h = 0.0 if point.ahead else reach_time(v0, a0, horizon, 0.5 * stop_distance)
        e = min(s, h)
        ph, vh = p0 + e * (v0 + 0.5 * e * a0), v0 + e * a0
        if s <= h:
            p.append(ph)
            v.append(vh)
            a.append(a0)
            continue
        T = stop_time(vh, a0, stop_distance - abs(v0) * h - 0.5 * abs(a0) * h * h)
        x = min((s - h) / T, 1.0)
        w = 1.0 - x
        smooth, slope, _ = smoothstep(x)
        area_s = smoothstep_integral(x)
        bump = x * w ** 3  # g(x): carries a0 away, g'(0) = 1
        area_g = x * x * (0.5 - x + 0.75 * x * x - 0.2 * x ** 3)
        p.append(ph + vh * T * (x - area_s) + a0 * T * T * area_g)
        v.append(vh * (1.0 - smooth) + a0 * T * bump)
        a.append(-vh * slope / T + a0 * w * w * (1.0 - 4.0 * x))
    return p, v, a


def before(point: ReferencePoint, s: float, horizon: float) -> Point:
    """Return the reference ``s`` <= 0 [s] from ``point``: second order, at most horizon."""
    e = max(s, -horizon)
    return ([p0 + e * (v0 + 0.5 * e * a0) for p0, v0, a0 in zip(point.p, point.v, point.a)],
            [v0 + e * a0 for v0, a0 in zip(point.v, point.a)], list(point.a))


def between(p0: ReferencePoint, p1: ReferencePoint, t: float) -> Point:
    """Return the quintic through ``p0`` and ``p1`` (p, v, a at both) at t [s] between."""
    T = p1.stamp - p0.stamp
    s = t - p0.stamp
    out: Point = ([], [], [])
    for x0, v0, a0, x1, v1, a1 in zip(p0.p, p0.v, p0.a, p1.p, p1.v, p1.a):
        d = x1 - x0 - v0 * T - 0.5 * a0 * T * T
        dv = v1 - v0 - a0 * T
        da = a1 - a0
        c3 = (10.0 * d - 4.0 * dv * T + 0.5 * da * T * T) / T ** 3
        c4 = (-15.0 * d + 7.0 * dv * T - da * T * T) / T ** 4
        c5 = (6.0 * d - 3.0 * dv * T + 0.5 * da * T * T) / T ** 5
        out[0].append(x0 + s * (v0 + s * (0.5 * a0 + s * (c3 + s * (c4 + s * c5)))))
        out[1].append(v0 + s * (a0 + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5))))
        out[2].append(a0 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5)))
    return out


class PointStream:
    """Reference points in time order, evaluated as one function of time (module docstring).

    ``horizon`` [s] and ``stop_distance`` [rad] are the rest's bounds.
    """

    def __init__(self, horizon: float, stop_distance: float,
                 points: Sequence[ReferencePoint] = ()) -> None:
        self.horizon = horizon
        self.stop_distance = stop_distance
        self._points: List[ReferencePoint] = []
        self._times: List[float] = []
        for point in points:
            self.add(point)

    def __len__(self) -> int:
        return len(self._points)

    @property
    def first(self) -> ReferencePoint:
        return self._points[0]

    @property
    def last(self) -> ReferencePoint:
        return self._points[-1]

    def add(self, point: ReferencePoint) -> bool:
        """Append ``point``; one at or before the last replaces those from its time on.

        False (nothing kept) when MAX_POINTS are already held.
        """
        if self._times and point.stamp <= self._times[-1]:
            cut = bisect_right(self._times, point.stamp - 1e-12)
            del self._points[cut:], self._times[cut:]
        if len(self._points) >= MAX_POINTS:
            return False
        self._points.append(point)
        self._times.append(point.stamp)
        return True

    def forget_before(self, t: float) -> None:
        """Drop the points not needed from ``t`` [s] on (one at or before it stays)."""
        i = bisect_right(self._times, t) - 1
        if i > 0:
            del self._points[:i], self._times[:i]

    def at(self, t: float) -> Point:
        """Return the reference (p [rad], v [rad/s], a [rad/s^2]) at time t [s]."""
        pts = self._points
        i = bisect_right(self._times, t) - 1
        if i < 0:
            return before(pts[0], t - pts[0].stamp, self.horizon)
        if i == len(pts) - 1:
            if self.horizon <= 0.0:
                last = pts[-1]
                n = len(last.p)
                return list(last.p), [0.0] * n, [0.0] * n
            return rest(pts[-1], t - pts[-1].stamp, self.horizon, self.stop_distance)
        return between(pts[i], pts[i + 1], t)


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

    def at(self, t: float) -> Point:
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


WARP_MIN_ROOM = 0.05  # [s] of plan left after a stall below which the stop is after it


class Warped:
    """A stream slowed to rest along its own path: ``stream`` at sigma(t) from ``t0`` [s].

    sigma' goes from 1 to 0 along 1 - S(x), x = (t - t0) / T, S the quintic smoothstep, so
    sigma reaches ``t0 + T / 2`` (the stream's last point, T = 2 (t_last - t0)) at rest.
    The chain rule gives v = V sigma', a = A sigma'^2 + V sigma'': position, velocity and
    acceleration continuous, the deceleration about 1.875 |v| / T.
    """

    def __init__(self, stream: PointStream, t0: float, T: float) -> None:
        self.stream = stream
        self.t0 = t0
        self.T = T

    def sigma(self, t: float) -> Tuple[float, float, float]:
        """Return (sigma, sigma', sigma'') at t [s]."""
        if t <= self.t0:
            return t, 1.0, 0.0
        x = min((t - self.t0) / self.T, 1.0)
        smooth, slope, _ = smoothstep(x)
        return (self.t0 + self.T * (x - smoothstep_integral(x)), 1.0 - smooth,
                -slope / self.T)

    def at(self, t: float) -> Point:
        """Return the slowed reference (p, v, a) at t [s]."""
        s, ds, dds = self.sigma(t)
        p, v, a = self.stream.at(s)
        return (p, [x * ds for x in v],
                [a[i] * ds * ds + v[i] * dds for i in range(len(v))])


class ReferenceTracker:
    """Holds the reference points and evaluates the reference at sample times."""

    def __init__(self, timeout: float, horizon: float = 0.1, blend_time: float = 0.2,
                 join_speed: float = 0.3, join_acceleration: float = 1.0,
                 join_first: bool = True, stop_distance: float = 0.03,
                 stall: float = 0.1) -> None:
        self.timeout = timeout  # [s] silence reported as a timeout
        self.blend_time = blend_time  # [s] a join's shortest duration
        self.join_speed = join_speed  # [rad/s] a join's offset moves at most this fast
        self.join_acceleration = join_acceleration  # [rad/s^2] and accelerates at most this
        self.join_first = join_first  # join the first point from the hold at the arm
        self._horizon = horizon  # [s] the rest's longest time constant
        self._stop_distance = stop_distance  # [rad] the rest's travel past the last point
        self._stream: Optional[PointStream] = None
        self._held: Optional[PointStream] = None  # in force before the stream's first point
        self._at_arm = False  # the stream is the hold at the arm made before any arrived
        self._received = 0.0  # steady time [s] the last point arrived
        self.stall = stall  # [s] of silence after which the reference slows to a stop
        self._stalled = False  # that silence was found (until the next point)
        self._warp: Optional[Warped] = None  # the stream slowing to its last point
        self._t_sample = -math.inf  # the last sample time [s] evaluated
        self._latest = -math.inf  # the latest time [s] evaluated (a preview's)
        self.stops = 0  # stalls met by slowing along the plan to its last point
        self._join: Optional[Join] = None
        self.timed_out = False
        self.timeouts = 0
        self.refused = 0  # points refused: MAX_POINTS already held

    @property
    def horizon(self) -> float:
        """[s] how far a point that came late is extrapolated (``PointStream``)."""
        return self._horizon

    @property
    def stop_distance(self) -> float:
        """[rad] how far past its last point a stream without a plan ahead stops."""
        return self._stop_distance

    def configure(self, horizon: float, stop_distance: float) -> None:
        """Set the stop's bounds, for the points held too (a change of parameters)."""
        self._horizon, self._stop_distance = horizon, stop_distance
        for held in (self._stream, self._held):
            stream = getattr(held, 'stream', held)  # (a Warped holds its stream)
            if stream is not None:
                stream.horizon, stream.stop_distance = horizon, stop_distance

    @property
    def point(self) -> Optional[ReferencePoint]:
        """The newest reference point in force; None before the first."""
        return None if self._stream is None else self._stream.last

    def _new_stream(self, points: Sequence[ReferencePoint]) -> PointStream:
        return PointStream(self._horizon, self._stop_distance, points)

    def clear(self) -> None:
        """Forget the points: the next sample holds where the arm is."""
        self._stream = self._held = None
        self._at_arm = False
        self._join = None
        self._warp = None
        self._stalled = False
        self.timed_out = False

    def _stream_at(self, t: float) -> Point:
        """Evaluate the stream (before its first point the held reference) at t [s], no join."""
        if self._held is not None and t < self._stream.first.stamp:
            return self._held.at(t)
        return (self._warp or self._stream).at(t)

    def _join_at(self, start: Point, t: float) -> None:
        """Join from ``start`` (p, v) at t [s] onto the stream there."""
        new = self._stream.at(t)
        n = len(new[0])
        self._join = Join([start[0][i] - new[0][i] for i in range(n)],
                          [start[1][i] - new[1][i] for i in range(n)], t, self.blend_time,
                          self.join_speed, self.join_acceleration)

    def offer(self, point: ReferencePoint, now: float) -> bool:
        """Take a new point at steady time ``now`` [s]; True when it ends a timeout.

        After a timeout, and for the first point after the hold at the arm, the new stream
        is joined, at its first point's time, from where the held reference stands then.
        """
        back = self.timed_out
        if self._stalled and self._stream is not None and not back:
            # The stream comes back after a stall: join it from where the slowed reference
            # is now (the stall may have been a late point, the slowing barely begun).
            start = self._at(self._t_sample)
            self._warp = None
            self._stalled = False
            if not self._stream.add(point):
                self.refused += 1
                return False
            self._join = None
            self._join_at(start, self._t_sample)
        elif (back or (self._at_arm and self.join_first)) and self._stream is not None:
            old = self._warp or self._stream
            self._stream = self._new_stream([point])
            self._held = old
            self._warp = None
            self._join_at(old.at(point.stamp), point.stamp)
        elif self._stream is None or self._at_arm:
            self._stream = self._new_stream([point])  # (the hold at the arm is dropped)
        elif self._held is not None and point.stamp <= self._stream.first.stamp:
            self._stream = self._new_stream([point])  # replaces the joined stream's start
            self._join_at(self._held.at(point.stamp), point.stamp)
        elif not self._stream.add(point):
            self.refused += 1
            return False
        self._at_arm = False
        self._received = now
        self._stalled = False
        self.timed_out = False
        return back

    def join_from(self, q: Sequence[float], qd: Sequence[float], t: float) -> None:
        """Join the reference from the measured q [rad], qd [rad/s] at sample time t [s].

        Torque begins to act (enable, a hold, a fault or an e-stop ended): the reference
        starts where the arm is and moves onto the stream within the join's bounds (before
        the stream's first point, the arm's own state coming to rest is held until then).
        """
        if self._stream is None:
            return  # ``at`` holds at the arm
        n = len(q)
        self._warp = None
        if self._held is not None and t < self._stream.first.stamp:
            self._held = self._new_stream([ReferencePoint(t, list(q), list(qd), [0.0] * n)])
            self._join_at(self._held.at(self._stream.first.stamp), self._stream.first.stamp)
            return
        self._held = None
        self._join = None
        self._join_at((list(q), list(qd), [0.0] * n), t)

    @property
    def joining(self) -> bool:
        """A join is under way."""
        return self._join is not None

    def _at(self, t: float) -> Point:
        p, v, a = self._stream_at(t)
        join = self._join
        if join is not None and join.t0 <= t < join.end:  # ``at`` drops it once passed
            dp, dv, da = join.at(t)
            p = [p[i] + dp[i] for i in range(len(p))]
            v = [v[i] + dv[i] for i in range(len(v))]
            a = [a[i] + da[i] for i in range(len(a))]
        return p, v, a

    def ahead(self, t: float) -> Point:
        """Evaluate the reference at time t [s] with no side effect (the preview).

        The same function as ``at``, later: a preview sees the points ahead when the
        stream has them (the trajectory node's ``lookahead``) and the stream's rest when
        not.  Call after ``at`` for the same sample, which holds the arm when nothing came
        yet.
        """
        self._latest = max(self._latest, t)
        return self._at(t)

    def _slow_down(self, t: float, now: float) -> None:
        """After ``stall`` [s] of silence, slow the stream to rest at its last point.

        Along the points it has (the plan published ahead), from the latest time anything
        was evaluated (so no preview ever sees a value change), when at least
        WARP_MIN_ROOM of plan is left; else its stop after the last point stands.
        """
        if self._stalled or self._at_arm or now - self._received <= self.stall:
            return
        self._stalled = True
        t0 = max(t, self._latest)
        room = self._stream.last.stamp - t0
        if room >= WARP_MIN_ROOM and (self._held is None or t0 >= self._stream.first.stamp):
            self._warp = Warped(self._stream, t0, 2.0 * room)
            self.stops += 1

    def at(self, t: float, q: Sequence[float], now: float) -> Tuple[Point, bool]:
        """Evaluate the reference (p, v, a) for sample time ``t`` [s].

        ``q`` [rad] is where the arm is, ``now`` [s] the steady time; the flag is True when
        this call found the timeout.
        """
        if self._stream is None:  # nothing received yet: hold where the arm is
            n = len(q)
            self._stream = self._new_stream([ReferencePoint(t, list(q), [0.0] * n,
                                                            [0.0] * n)])
            self._at_arm = True
            self._received = now
            return (list(q), [0.0] * n, [0.0] * n), False
        if self._join is not None and t >= self._join.end:
            self._join = None
        if self._held is not None and t >= self._stream.first.stamp:
            self._held = None
        self._slow_down(t, now)
        self._stream.forget_before(self._warp.sigma(t)[0] if self._warp else t)
        self._t_sample = t
        self._latest = max(self._latest, t)
        found = False
        if now - self._received > self.timeout and not self.timed_out:
            self.timed_out = True
            self.timeouts += 1
            found = True
        return self._at(t), found
