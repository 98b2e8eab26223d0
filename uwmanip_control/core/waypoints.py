"""Waypoint trajectories: a piecewise polynomial through timed points, joined to a reference.

Pure (numpy).  ``plan`` builds one ``WaypointSpline`` from the point the reference is at when
the trajectory starts (the *join*: position [rad], velocity [rad/s], acceleration
[rad/s^2]) and the trajectory's points, each at its time [s] from the start.  What the
points carry decides the interpolation (``Interpolation``), as in ros2_controllers'
joint_trajectory_controller:

* positions, velocities and accelerations: a quintic per segment through all three, so
  position, velocity and acceleration are continuous everywhere;
* positions and velocities: a cubic per segment through both; the acceleration steps at
  each waypoint (a cubic has no freedom left to match it), which the controller's law
  feeds forward as a torque step: give accelerations, or positions only, for a smooth one;
* positions only: the C2 cubic spline through them, clamped to the join's velocity at the
  start and to rest at the end, so position, velocity and acceleration are continuous.

The first segment, from the join to the first point, is always a quintic from the join's
position, velocity and acceleration, so a new trajectory replaces a running one with no
step in any of them.  The last point must be at rest: the spline ends holding it.
"""

import bisect
import enum
import math
from typing import List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from uwmanip_control.core.rejects import Rejected
from uwmanip_control.core.trajectory import Point

MAX_WAYPOINTS = 1000  # points a trajectory may have (a planner's dense path is ~100)
CHECK_SAMPLES = 32  # points per segment at which the limits are checked
LIMIT_SLACK = 1e-9  # relative: a limit met to rounding is met


class Interpolation(str, enum.Enum):
    """How the segments between waypoints are interpolated, by what the points carry."""

    QUINTIC = 'quintic'  # positions, velocities and accelerations
    CUBIC = 'cubic'  # positions and velocities
    SPLINE = 'spline'  # positions only: the C2 cubic spline


class Waypoint(NamedTuple):
    """One point: ``time`` [s] from the trajectory's start, one value per joint each."""

    time: float
    positions: Tuple[float, ...]
    velocities: Optional[Tuple[float, ...]] = None
    accelerations: Optional[Tuple[float, ...]] = None


def _quintic(h: float, p0, v0, a0, p1, v1, a1) -> np.ndarray:
    """Coefficients c0..c5 (rows) of the quintic on [0, h] through both ends' p, v, a."""
    d = p1 - p0
    return np.array([p0, v0, 0.5 * a0,
                     (20.0 * d - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h * h)
                     / (2.0 * h ** 3),
                     (-30.0 * d + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h * h)
                     / (2.0 * h ** 4),
                     (12.0 * d - 6.0 * (v1 + v0) * h - (a0 - a1) * h * h) / (2.0 * h ** 5)])


def _cubic(h: float, p0, v0, p1, v1) -> np.ndarray:
    """Coefficients c0..c5 (rows; c4 = c5 = 0) of the cubic on [0, h] through p and v."""
    d = p1 - p0
    zero = np.zeros_like(p0)
    return np.array([p0, v0, (3.0 * d / h - 2.0 * v0 - v1) / h,
                     (-2.0 * d / h + v0 + v1) / (h * h), zero, zero])


def _clamped_spline(t: np.ndarray, p: np.ndarray, v_start: np.ndarray
                    ) -> Tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations at the knots of the C2 cubic spline through ``p``.

    ``t`` (n + 1 knots [s]), ``p`` (n + 1, joints); clamped: velocity ``v_start`` at the
    first knot, 0 at the last.  The tridiagonal system in the knots' accelerations is
    solved by the Thomas algorithm (diagonally dominant: no pivoting needed).
    """
    h = np.diff(t)
    d = np.diff(p, axis=0) / h[:, None]
    n = len(h)
    lower = np.concatenate([h, [0.0]])[:n + 1]  # row i's M_{i-1} coefficient is h[i-1]
    diag = np.empty(n + 1)
    diag[0], diag[n] = 2.0 * h[0], 2.0 * h[n - 1]
    diag[1:n] = 2.0 * (h[:-1] + h[1:])
    upper = np.concatenate([h, [0.0]])  # row i's M_{i+1} coefficient is h[i]
    rhs = np.empty_like(p)
    rhs[0] = 6.0 * (d[0] - v_start)
    rhs[1:n] = 6.0 * (d[1:] - d[:-1])
    rhs[n] = 6.0 * (0.0 - d[n - 1])
    c, r = np.empty(n + 1), np.empty_like(p)
    c[0], r[0] = upper[0] / diag[0], rhs[0] / diag[0]
    for i in range(1, n + 1):
        m = diag[i] - lower[i - 1] * c[i - 1]
        c[i] = upper[i] / m if i < n else 0.0
        r[i] = (rhs[i] - lower[i - 1] * r[i - 1]) / m
    acc = np.empty_like(p)
    acc[n] = r[n]
    for i in range(n - 1, -1, -1):
        acc[i] = r[i] - c[i] * acc[i + 1]
    vel = np.empty_like(p)
    vel[:n] = d - h[:, None] * (2.0 * acc[:n] + acc[1:]) / 6.0
    vel[n] = 0.0
    return vel, acc


class WaypointSpline:
    """A reference profile: the piecewise polynomial ``plan`` builds, in profile time [s].

    ``sample(t)`` gives the join's point extrapolated at rest before ``start`` (never used:
    the profile starts there) and the last point, at rest, after the end.
    """

    def __init__(self, start: float, knots: np.ndarray, coeffs: np.ndarray,
                 interpolation: Interpolation, last: Sequence[float]) -> None:
        self.start = float(start)
        self.knots = [float(x) for x in knots]  # profile times [s], join first
        self.coeffs = coeffs  # (segments, 6, joints)
        self._rows = [[[float(c) for c in coeffs[s, :, j]] for j in range(coeffs.shape[2])]
                      for s in range(coeffs.shape[0])]
        self.interpolation = interpolation
        self.end = self.knots[-1]
        self.last = [float(x) for x in last]  # the last point's positions, exactly

    @property
    def waypoint_times(self) -> List[float]:
        """Profile times [s] of the trajectory's points (not the join)."""
        return self.knots[1:]

    def sample(self, t: float) -> Point:
        n = len(self.last)
        if t >= self.end:
            return list(self.last), [0.0] * n, [0.0] * n
        s = max(0, min(bisect.bisect_right(self.knots, t) - 1, len(self._rows) - 1))
        x = max(t - self.knots[s], 0.0)
        p, v, a = [], [], []
        for c0, c1, c2, c3, c4, c5 in self._rows[s]:
            p.append(c0 + x * (c1 + x * (c2 + x * (c3 + x * (c4 + x * c5)))))
            v.append(c1 + x * (2.0 * c2 + x * (3.0 * c3 + x * (4.0 * c4 + x * 5.0 * c5))))
            a.append(2.0 * c2 + x * (6.0 * c3 + x * (12.0 * c4 + x * 20.0 * c5)))
        return p, v, a

    def dense(self, per_segment: int = CHECK_SAMPLES) -> Tuple[np.ndarray, ...]:
        """(t, p, v, a) at ``per_segment`` points of every segment, both ends included."""
        x = np.linspace(0.0, 1.0, per_segment)
        ts, ps, vs, accs = [], [], [], []
        for s, c in enumerate(self.coeffs):
            h = self.knots[s + 1] - self.knots[s]
            tau = x * h
            pw = np.vstack([tau ** k for k in range(6)])  # (6, samples)
            dpw = np.vstack([k * tau ** (k - 1) if k else 0.0 * tau for k in range(6)])
            ddpw = np.vstack([k * (k - 1) * tau ** (k - 2) if k > 1 else 0.0 * tau
                              for k in range(6)])
            ts.append(self.knots[s] + tau)
            ps.append(pw.T @ c)
            vs.append(dpw.T @ c)
            accs.append(ddpw.T @ c)
        return np.concatenate(ts), np.vstack(ps), np.vstack(vs), np.vstack(accs)


def interpolation_of(points: Sequence[Waypoint]) -> Interpolation:
    """Return what the points carry: every point the same fields, or Rejected."""
    has_v = {p.velocities is not None for p in points}
    has_a = {p.accelerations is not None for p in points}
    if len(has_v) > 1 or len(has_a) > 1:
        raise Rejected('trajectory_malformed', 'velocities and accelerations must be given '
                       'in every point or in none')
    if True in has_a and False in has_v:
        raise Rejected('trajectory_malformed', 'accelerations without velocities')
    if True in has_a:
        return Interpolation.QUINTIC
    return Interpolation.CUBIC if True in has_v else Interpolation.SPLINE


def plan(join: Point, start: float, points: Sequence[Waypoint]) -> WaypointSpline:
    """Return the spline from ``join`` through ``points``.

    ``join``: p, v, a at profile time ``start`` [s]; ``points``: times from ``start``,
    strictly increasing and > 0, the last at rest.

    Raises Rejected: no points or more than ``MAX_WAYPOINTS``; times not increasing;
    lengths that differ from the join's; values not finite; the last point not at rest.
    """
    if not points:
        raise Rejected('trajectory_empty', 'a trajectory needs at least one point')
    if len(points) > MAX_WAYPOINTS:
        raise Rejected('trajectory_too_long', f'{len(points)} points; at most {MAX_WAYPOINTS}')
    n = len(join[0])
    kind = interpolation_of(points)
    times = [p.time for p in points]
    for k, wp in enumerate(points):
        for field in ('positions', 'velocities', 'accelerations'):
            values = getattr(wp, field)
            if values is None:
                continue
            if len(values) != n:
                raise Rejected('trajectory_malformed', f'point {k}: {len(values)} {field} '
                               f'for {n} joints')
            if not all(math.isfinite(x) for x in values):
                raise Rejected('trajectory_not_finite', f'point {k}: {field} {list(values)}')
        if not math.isfinite(wp.time):
            raise Rejected('trajectory_not_finite', f'point {k}: time_from_start {wp.time}')
    if times[0] <= 0.0 or any(b <= a for a, b in zip(times, times[1:])):
        raise Rejected('trajectory_times', f'time_from_start must increase from > 0 s: '
                       f'{[round(t, 6) for t in times[:8]]}{"..." if len(times) > 8 else ""}')
    last = points[-1]
    for field in ('velocities', 'accelerations'):
        values = getattr(last, field)
        if values is not None and any(x != 0.0 for x in values):
            raise Rejected('trajectory_end_moving', f'the last point has {field} '
                           f'{list(values)}: it must be at rest (the trajectory ends holding '
                           'it)')
    t = np.array([0.0] + times)
    p = np.array([join[0]] + [wp.positions for wp in points], dtype=float)
    j_v, j_a = np.array(join[1], dtype=float), np.array(join[2], dtype=float)
    if kind is Interpolation.SPLINE:
        v, a = _clamped_spline(t, p, j_v)
        v[0], a[0], a[-1] = j_v, j_a, 0.0
    else:
        v = np.array([j_v] + [wp.velocities for wp in points], dtype=float)
        a = np.array([j_a] + [wp.accelerations or (0.0,) * n for wp in points], dtype=float)
    coeffs = []
    for s in range(len(points)):
        h = t[s + 1] - t[s]
        if kind is Interpolation.CUBIC and s > 0:
            coeffs.append(_cubic(h, p[s], v[s], p[s + 1], v[s + 1]))
            continue
        a_end = a[s + 1]
        if kind is Interpolation.CUBIC:  # the join's quintic meets the next cubic's start
            a_end = (2.0 * _cubic(t[s + 2] - t[s + 1], p[s + 1], v[s + 1], p[s + 2],
                                  v[s + 2])[2]) if s + 2 < len(t) else np.zeros(n)
        coeffs.append(_quintic(h, p[s], v[s], a[s], p[s + 1], v[s + 1], a_end))
    return WaypointSpline(start, start + t, np.array(coeffs), kind, points[-1].positions)


def beyond_limits(spline: WaypointSpline, position_limits: Sequence[Tuple[float, float]],
                  speeds: Sequence[float], accelerations: Sequence[float],
                  names: Sequence[str]) -> str:
    """Return why ``spline`` leaves the limits ('' if it does not).

    Judged at ``CHECK_SAMPLES`` points per segment: position [rad] outside
    ``position_limits``, speed [rad/s] over ``speeds``, acceleration [rad/s^2] over
    ``accelerations``, per joint of ``names``.

    The first segment leaves the join's own state, which was not the trajectory's to
    choose: there a joint may be as fast, and accelerate as much, as the join was.
    """
    t, p, v, a = spline.dense()
    rel = t - spline.start
    first = np.arange(len(t)) < CHECK_SAMPLES
    join_v, join_a = np.abs(v[0]), np.abs(a[0])
    for j, name in enumerate(names):
        lo, hi = position_limits[j]
        checks = [(p[:, j], lo, hi, 'rad', 'position_limits'),
                  (np.abs(v[:, j]), None, np.where(first, max(speeds[j], join_v[j]),
                                                   speeds[j]), 'rad/s', 'speed_limits'),
                  (np.abs(a[:, j]), None, np.where(first, max(accelerations[j], join_a[j]),
                                                   accelerations[j]), 'rad/s^2',
                   'acceleration_limits')]
        for values, low, high, unit, what in checks:
            high = np.broadcast_to(np.asarray(high, dtype=float), values.shape)
            slack = LIMIT_SLACK * np.maximum(1.0, np.abs(high))
            over = values > high + slack
            if low is not None:
                over |= values < low - slack
            bad = np.nonzero(over)[0]
            if len(bad):
                k = bad[np.argmax(np.abs(values[bad]))]
                bound = f'[{low:g}, {high[k]:g}]' if low is not None else f'{high[k]:g}'
                return (f'{name} reaches {values[k]:.4g} {unit} at {rel[k]:.3f} s, beyond '
                        f'{what} {bound}')
    return ''
