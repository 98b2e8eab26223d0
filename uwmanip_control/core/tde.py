"""Time-delay estimation (paper Eq. 7): H_hat(t) = tau(t - lambda) - Mbar qdd(t - lambda).

Pure Python, per joint, no clock: every call carries its own time.

* lambda is a whole number of samples (``delay_samples``, default 1).
* tau(t - lambda) is the torque that was *applied*, after saturation.  Feeding back the
  unsaturated command would let the estimate wind up while an actuator is at its limit.
* qdd is the backward difference of the measured joint velocity over each sample interval,
  optionally smoothed by a first-order low-pass with cutoff ``accel_cutoff_hz`` (0 = off).
  The difference over [t_{k-1}, t_k] is the mean acceleration produced by the torque held
  over that interval, tau_{k-1}, so each buffer entry pairs tau_{k-1} with that difference.

Measured torque: where the arm reports the torque applied over each interval (JointState
``effort``), ``update`` can pair that with the interval's acceleration instead of the torque
commanded one sample earlier; see ``update``.

Start-up and restart
--------------------
The buffers start as if the arm had been at rest under the torque ``tau0`` that is being
applied now (zero if unknown): every slot holds (tau0, qdd = 0).  The first estimate is then
H_hat = tau0 and the first command is tau0 + Mbar u: no jump beyond the small Mbar u term, and
no velocity is differentiated against a stale or zero sample.  After a gap in the feedback the
same restart is made from the last applied torque.
"""

from collections import deque
import math
from typing import List, Optional, Sequence


class TimeDelayEstimator:
    """Delay buffers and acceleration estimate for n joints."""

    def __init__(self, n_joints: int, delay_samples: int = 1, accel_cutoff_hz: float = 0.0):
        if n_joints < 1:
            raise ValueError(f'n_joints={n_joints} must be >= 1')
        if not (isinstance(delay_samples, int) and 1 <= delay_samples <= 1000):
            raise ValueError(f'delay_samples={delay_samples!r} must be an integer in [1, 1000]')
        if not (math.isfinite(accel_cutoff_hz) and accel_cutoff_hz >= 0.0):
            raise ValueError(f'accel_cutoff_hz={accel_cutoff_hz!r} must be >= 0 (0 = off)')
        self.n = n_joints
        self.delay_samples = delay_samples
        self.accel_cutoff_hz = accel_cutoff_hz
        self._buf: deque = deque(maxlen=delay_samples)
        self._tau_prev: List[float] = [0.0] * n_joints
        self._qd_prev: Optional[List[float]] = None
        self._acc: List[float] = [0.0] * n_joints
        self._pairs = 0
        self.reset()

    def reset(self, tau0: Optional[Sequence[float]] = None) -> None:
        """Restart from the arm at rest under the applied torque tau0 [N m] (zeros if None)."""
        tau = [0.0] * self.n if tau0 is None else [float(x) for x in tau0]
        self._tau_prev = tau
        self._qd_prev = None
        self._acc = [0.0] * self.n
        self._pairs = 0
        self._buf.clear()
        for _ in range(self.delay_samples):
            self._buf.append((tuple(tau), (0.0,) * self.n))

    @property
    def started(self) -> bool:
        """True once a velocity sample has been seen since the last reset."""
        return self._qd_prev is not None

    def update(self, dt: float, qd: Sequence[float],
               tau_measured: Optional[Sequence[float]] = None) -> None:
        """Take a new velocity sample qd [rad/s] taken dt [s] after the previous one.

        ``tau_measured`` [N m], when the arm reports it, is the torque that was actually
        applied over the interval that just ended; it is paired with that interval's
        acceleration instead of the torque this estimator recorded as commanded.  That keeps
        the pairing exact when commands reach the actuators late (a loaded computer, a slow
        serial link), where the commanded torque of the previous sample was not yet in force.
        """
        n = self.n
        if self._qd_prev is not None:
            prev = self._qd_prev
            raw = [(qd[i] - prev[i]) / dt for i in range(n)]
            fc = self.accel_cutoff_hz
            if fc > 0.0:
                g = 1.0 - math.exp(-2.0 * math.pi * fc * dt)
                acc = self._acc
                self._acc = [acc[i] + g * (raw[i] - acc[i]) for i in range(n)]
            else:
                self._acc = raw
            tau = self._tau_prev if tau_measured is None else tau_measured
            self._buf.append((tuple(tau), tuple(self._acc)))
            self._pairs += 1
        self._qd_prev = list(qd)

    @property
    def measured(self) -> bool:
        """True when ``estimate`` comes from a measured pair, not the restart's (tau0, 0)."""
        return self._pairs >= self.delay_samples

    def estimate(self, mbar: Sequence[float]) -> List[float]:
        """H_hat [N m] per joint from the oldest buffered (tau, qdd) pair."""
        tau, acc = self._buf[0]
        return [tau[i] - mbar[i] * acc[i] for i in range(self.n)]

    def record_applied(self, tau_applied: Sequence[float]) -> None:
        """Store the torque [N m] that is applied from now until the next sample."""
        self._tau_prev = list(tau_applied)

    @property
    def acceleration(self) -> List[float]:
        """Latest acceleration estimate [rad/s^2]."""
        return list(self._acc)

    def set_delay(self, delay_samples: int) -> None:
        """Change lambda, keeping the most recent pairs (padding with the oldest)."""
        if not (isinstance(delay_samples, int) and 1 <= delay_samples <= 1000):
            raise ValueError(f'delay_samples={delay_samples!r} must be an integer in [1, 1000]')
        old = list(self._buf)
        self._buf = deque(maxlen=delay_samples)
        pad = [old[0]] * max(0, delay_samples - len(old))
        for item in pad + old[-delay_samples:]:
            self._buf.append(item)
        self.delay_samples = delay_samples
