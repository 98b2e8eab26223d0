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
* a point that arrives after a timeout (a restarted trajectory node) is blended in: the
  difference between the held reference and the new one, in position and velocity, decays
  with ``blend_time`` [s], so the new stream is joined without a step.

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


class ReferenceTracker:
    """Holds the latest reference point and evaluates it at sample times."""

    def __init__(self, timeout: float, horizon: float = 0.1, blend_time: float = 0.2) -> None:
        self.timeout = timeout  # [s] silence reported as a timeout
        self.horizon = horizon  # [s] extrapolation, then the decay time constant
        self.blend_time = blend_time  # [s] joining a new stream after a timeout
        self._point: Optional[ReferencePoint] = None
        self._received = 0.0  # steady time [s] the point arrived
        self._offset: Optional[Tuple[List[float], List[float], float]] = None
        self.timed_out = False
        self.timeouts = 0

    @property
    def point(self) -> Optional[ReferencePoint]:
        """The point in force (None before the first)."""
        return self._point

    def clear(self) -> None:
        """Forget the point: the next sample holds where the arm is."""
        self._point = None
        self._offset = None
        self.timed_out = False

    def offer(self, point: ReferencePoint, now: float) -> bool:
        """Take a new point at steady time ``now`` [s]; True when it ends a timeout.

        After a timeout the new stream is blended in from where the held reference stands.
        """
        back = self.timed_out
        if back and self._point is not None and self.blend_time > 0.0:
            t = point.stamp
            held = self._at(t)
            new = evaluate(point, t, self.horizon)
            self._offset = ([held[0][i] - new[0][i] for i in range(len(new[0]))],
                            [held[1][i] - new[1][i] for i in range(len(new[1]))], t)
        self._point = point
        self._received = now
        self.timed_out = False
        return back

    def _at(self, t: float, horizon: Optional[float] = None) -> Triple:
        p, v, a = evaluate(self._point, t, self.horizon if horizon is None else horizon)
        if self._offset is not None:
            dp, dv, t0 = self._offset
            s = max(t - t0, 0.0)
            k = math.exp(-s / self.blend_time)
            if k < 1e-9:
                self._offset = None
            else:
                # offset(s) = (dp + (dp / T + dv) s) exp(-s / T): starts at dp with rate dv
                # and dies out; its derivative is added to the velocity.
                T = self.blend_time
                p = [p[i] + (dp[i] + (dp[i] / T + dv[i]) * s) * k for i in range(len(p))]
                v = [v[i] + (dv[i] - (dp[i] / T + dv[i]) * s / T) * k for i in range(len(v))]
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
            self._received = now
            return (list(q), [0.0] * n, [0.0] * n), False
        found = False
        if now - self._received > self.timeout and not self.timed_out:
            self.timed_out = True
            self.timeouts += 1
            found = True
        return self._at(t), found
