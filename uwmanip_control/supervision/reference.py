"""The reference the law follows between reference messages.  Pure.

The last point is extrapolated to each sample time, second order, for at most ``timeout``
[s] past its stamp.  When no point has arrived for ``timeout`` [s] of the caller's steady
clock, the last point's position is held with zero velocity and acceleration until a new
point arrives.  Before the first point the reference is wherever the arm is.
"""

from typing import List, Optional, Sequence, Tuple

from uwmanip_control.supervision.samples import ReferencePoint

Triple = Tuple[List[float], List[float], List[float]]


class ReferenceTracker:
    """Holds the latest reference point and evaluates it at sample times."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout  # [s]
        self._point: Optional[ReferencePoint] = None
        self._received = 0.0  # steady time [s] the point arrived
        self.timed_out = False
        self.timeouts = 0

    @property
    def point(self) -> Optional[ReferencePoint]:
        """The point in force (None before the first)."""
        return self._point

    def clear(self) -> None:
        """Forget the point: the next sample holds where the arm is."""
        self._point = None
        self.timed_out = False

    def offer(self, point: ReferencePoint, now: float) -> bool:
        """Take a new point at steady time ``now`` [s]; True when it ends a timeout."""
        self._point = point
        self._received = now
        back = self.timed_out
        self.timed_out = False
        return back

    def at(self, t: float, q: Sequence[float], now: float) -> Tuple[Triple, bool]:
        """Evaluate the reference (p, v, a) for sample time ``t`` [s].

        ``q`` [rad] is where the arm is, ``now`` [s] the steady time; the flag is True when
        this call found the timeout.
        """
        ref = self._point
        if ref is None:  # nothing received yet: hold where the arm is
            n = len(q)
            self._point = ref = ReferencePoint(t, list(q), [0.0] * n, [0.0] * n)
            self._received = now
            return (ref.p, ref.v, ref.a), False
        if now - self._received > self.timeout:
            found = not self.timed_out
            if found:
                self.timed_out = True
                self.timeouts += 1
            n = len(ref.p)
            return (ref.p, [0.0] * n, [0.0] * n), found
        h = min(max(t - ref.stamp, 0.0), self.timeout)
        p = [ref.p[i] + h * (ref.v[i] + 0.5 * h * ref.a[i]) for i in range(len(ref.p))]
        v = [ref.v[i] + h * ref.a[i] for i in range(len(ref.p))]
        return (p, v, ref.a), False
