"""Tracking and chattering metrics (Tables 4-5).  Pure numpy.

Definitions (also in doc/results.md):
* RMSE [rad]: sqrt(mean(e^2)) over the whole run, e = q_r - q.
* Rise time [s], for tracking as for a step: the 10-90 % rule applied to the initial error,
  i.e. the time from |e| first falling below 0.9 |e(0)| to |e| first falling below
  0.1 |e(0)|.  NaN if the error never falls that far.
* Overshoot [rad]: the largest excursion of e to the side opposite to e(0) after e first
  crosses zero: max(0, -sgn(e(0)) e(t)).  0 if e never changes sign.
* Steady state: the last ``steady_fraction`` (20 %) of the run.
* Chattering: the steady-state torque peak-to-peak [N m] and total variation per second
  [N m/s] (sum |tau_k - tau_{k-1}| / window length), and the steady-state mean torque.
"""

import math
from typing import Dict, List

import numpy as np


def percentile(values, p: float) -> float:
    """Nearest-rank percentile p in [0, 100] of a non-empty sequence."""
    xs = sorted(values)
    k = max(0, min(len(xs) - 1, int(math.ceil(p / 100.0 * len(xs))) - 1))
    return xs[k]


def rmse(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(e))))


def rise_time(t: np.ndarray, e: np.ndarray) -> float:
    e0 = abs(float(e[0]))
    if e0 == 0.0:
        return 0.0
    mag = np.abs(e)
    hi = np.nonzero(mag <= 0.9 * e0)[0]
    lo = np.nonzero(mag <= 0.1 * e0)[0]
    if len(hi) == 0 or len(lo) == 0:
        return math.nan
    return float(t[lo[0]] - t[hi[0]])


def overshoot(e: np.ndarray) -> float:
    sgn = math.copysign(1.0, float(e[0])) if e[0] != 0.0 else 1.0
    crossed = np.nonzero(sgn * e <= 0.0)[0]
    if len(crossed) == 0:
        return 0.0
    return float(max(0.0, np.max(-sgn * e[crossed[0]:])))


def steady_slice(n: int, steady_fraction: float = 0.2) -> slice:
    return slice(int(round(n * (1.0 - steady_fraction))), n)


def chattering(t: np.ndarray, tau: np.ndarray, steady_fraction: float = 0.2) -> Dict:
    """Per-joint steady-state torque statistics; tau has shape (samples, joints)."""
    sl = steady_slice(len(t), steady_fraction)
    window = tau[sl]
    span = float(t[sl][-1] - t[sl][0]) or 1.0
    return {
        'torque_pk_pk_steady_nm': [float(x) for x in np.ptp(window, axis=0)],
        'torque_tv_steady_nm_per_s': [float(x) for x in
                                      np.sum(np.abs(np.diff(window, axis=0)), axis=0) / span],
        'torque_mean_steady_nm': [float(x) for x in np.mean(window, axis=0)],
    }


def summarise(t: np.ndarray, q_ref: np.ndarray, q: np.ndarray, tau: np.ndarray,
              joint_names: List[str], steady_fraction: float = 0.2) -> Dict:
    """All metrics of one run; arrays have shape (samples, joints)."""
    e = q_ref - q
    joints = []
    for j, name in enumerate(joint_names):
        joints.append({'name': name, 'rise_time_s': rise_time(t, e[:, j]),
                       'overshoot_rad': overshoot(e[:, j]), 'rmse_rad': rmse(e[:, j])})
    out = {'joints': joints}
    out.update(chattering(t, tau, steady_fraction))
    sl = steady_slice(len(t), steady_fraction)
    out['rmse_steady_rad'] = [rmse(e[sl, j]) for j in range(len(joint_names))]
    return out
