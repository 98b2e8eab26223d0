"""Time-delay estimation (paper Eq. 7): H_hat(t) = tau(t - lambda) - Mbar qdd(t - lambda).

Pure Python, per joint, no clock: every call carries its own time.  Written once, as plain
functions over the lists of a ``TdeMemory``: the controller (``sliding_mode``) runs them as
they are, the study's engine compiles the same source with numba (arrays in the lists'
place).

* lambda is a whole number of samples (``delay_samples``, default 1).
* tau(t - lambda) is the torque that was *applied*, after saturation.  Feeding back the
  unsaturated command would let the estimate wind up while an actuator is at its limit.
* qdd is the backward difference of the measured joint velocity over each sample interval,
  optionally smoothed by a first-order low-pass with cutoff ``accel_cutoff_hz`` (0 = off).
  The difference over [t_{k-1}, t_k] is the mean acceleration produced by the torque held
  over that interval, tau_{k-1}, so each buffer entry pairs tau_{k-1} with that difference.

Measured torque: where the arm reports the torque applied over each interval (JointState
``effort``), ``take_sample`` pairs that with the interval's acceleration instead of the torque
commanded one sample earlier.  That keeps the pairing exact when commands reach the actuators
late (a loaded computer, a slow serial link).

Start-up and restart
--------------------
The buffers start as if the arm had been at rest under the torque ``tau0`` that is being
applied now (zero if unknown): every slot holds (tau0, qdd = 0).  The first estimate is then
H_hat = tau0 and the first command is tau0 + Mbar u: no jump beyond the small Mbar u term, and
no velocity is differentiated against a stale or zero sample.  After a gap in the feedback
longer than ``max_gap`` the same restart is made from the last applied torque.
"""

import math
from typing import List, NamedTuple, Sequence

# The slots of ``TdeMemory.scalars``.
T_PREV = 0  # time of the last sample [s]
HEAD = 1  # the ring's oldest slot
PAIRS = 2  # measured (tau, qdd) pairs since the last restart
STARTED = 3  # 1.0 once a sample has been taken since the last reset
HAVE_H = 4  # 1.0 while h_prev holds the last sample's measured H_hat
DT = 5  # the last sample interval [s] (0 at a restart's first sample)
N_SCALARS = 6

# What ``take_sample`` did.
CONTINUED = 0
FIRST = 1  # the first sample since a reset: the buffers restarted
GAP = 2  # a sample interval longer than max_gap: the buffers restarted


class TdeMemory(NamedTuple):
    """The estimator's state for n joints and a delay of lambda samples.

    buf_tau, buf_acc: the delay ring of (applied torque [N m], qdd [rad/s^2]), slot j of
    joint i at j n + i, slot ``scalars[HEAD]`` the oldest; tau_prev: the torque applied from
    the last sample on [N m], which the next pair takes; qd_prev: the last velocity sample
    [rad/s]; acc: the (filtered) acceleration estimate [rad/s^2]; h_prev: the last measured
    H_hat [N m] (for ``tde_lead_time``); scalars: see the slot names above.
    """

    buf_tau: List[float]
    buf_acc: List[float]
    tau_prev: List[float]
    qd_prev: List[float]
    acc: List[float]
    h_prev: List[float]
    scalars: List[float]


def new_memory(n: int, delay_samples: int, tau0: Sequence[float]) -> TdeMemory:
    """Return a memory for n joints at rest under tau0 [N m] that restarts at its first sample."""
    m = TdeMemory([0.0] * (delay_samples * n), [0.0] * (delay_samples * n), [0.0] * n,
                  [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * N_SCALARS)
    for i in range(n):
        m.tau_prev[i] = tau0[i]
    restart(m)
    return m


def restart(m: TdeMemory) -> None:
    """Fill every slot with (tau_prev, 0) and forget the acceleration: the arm at rest."""
    n = len(m.acc)
    for j in range(len(m.buf_acc) // n):
        for i in range(n):
            m.buf_tau[j * n + i] = m.tau_prev[i]
            m.buf_acc[j * n + i] = 0.0
    for i in range(n):
        m.acc[i] = 0.0
    m.scalars[HEAD] = 0.0
    m.scalars[PAIRS] = 0.0
    m.scalars[HAVE_H] = 0.0


def take_sample(m: TdeMemory, t: float, qd, tau_measured, use_measured: bool,
                max_gap: float, accel_cutoff_hz: float) -> int:
    """Take the velocity sample qd [rad/s] of time t [s]; return CONTINUED, FIRST or GAP.

    The interval that just ended gives one (torque, acceleration) pair: the torque is
    ``tau_measured`` [N m] when ``use_measured`` (what the arm reports it applied), else the
    torque this memory recorded as applied.  The caller checks that t increases.
    """
    sc = m.scalars
    kind = CONTINUED
    dt = 0.0
    if sc[STARTED] == 0.0:
        kind = FIRST
    else:
        dt = t - sc[T_PREV]
        if dt > max_gap:
            kind = GAP
    n = len(m.acc)
    if kind != CONTINUED:
        restart(m)
    else:
        head = int(sc[HEAD])
        filtered = accel_cutoff_hz > 0.0
        g = 1.0 - math.exp(-2.0 * math.pi * accel_cutoff_hz * dt) if filtered else 1.0
        for i in range(n):
            raw = (qd[i] - m.qd_prev[i]) / dt
            if filtered:
                m.acc[i] = m.acc[i] + g * (raw - m.acc[i])
            else:
                m.acc[i] = raw
            m.buf_tau[head * n + i] = tau_measured[i] if use_measured else m.tau_prev[i]
            m.buf_acc[head * n + i] = m.acc[i]
        sc[HEAD] = float((head + 1) % (len(m.buf_acc) // n))
        sc[PAIRS] += 1.0
    for i in range(n):
        m.qd_prev[i] = qd[i]
    sc[T_PREV] = t
    sc[STARTED] = 1.0
    sc[DT] = dt
    return kind


def estimate(m: TdeMemory, mbar, tde_lead_time: float, h) -> bool:
    """Write H_hat [N m] per joint into h; return True when it comes from a measured pair.

    H_hat is the oldest pair's tau - Mbar qdd.  With ``tde_lead_time`` T [s] > 0 a measured
    H_hat is carried ahead along the slope of its last two measured values,
    H_hat + T (H_hat_k - H_hat_{k-1}) / dt_k; never from the restart's (tau0, 0), which is
    no measurement.
    """
    sc = m.scalars
    n = len(m.acc)
    head = int(sc[HEAD])
    measured = sc[PAIRS] >= len(m.buf_acc) // n
    carry = measured and tde_lead_time > 0.0 and sc[HAVE_H] != 0.0
    dt = sc[DT]
    for i in range(n):
        raw = m.buf_tau[head * n + i] - mbar[i] * m.buf_acc[head * n + i]
        if carry:
            h[i] = raw + tde_lead_time * (raw - m.h_prev[i]) / dt
        else:
            h[i] = raw
        m.h_prev[i] = raw
    sc[HAVE_H] = 1.0 if measured else 0.0
    return measured


def resized(m: TdeMemory, delay_samples: int) -> TdeMemory:
    """Return the memory with lambda changed: the most recent pairs, padded with the oldest."""
    n = len(m.acc)
    old_lam = len(m.buf_acc) // n
    head = int(m.scalars[HEAD])
    order = [(head + j) % old_lam for j in range(old_lam)]  # oldest first
    keep = [order[0]] * max(0, delay_samples - old_lam) + order[-delay_samples:]
    out = TdeMemory([m.buf_tau[j * n + i] for j in keep for i in range(n)],
                    [m.buf_acc[j * n + i] for j in keep for i in range(n)],
                    list(m.tau_prev), list(m.qd_prev), list(m.acc), list(m.h_prev),
                    list(m.scalars))
    out.scalars[HEAD] = 0.0
    return out
