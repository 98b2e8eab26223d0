"""A recorded run as arrays, cut into segments, with the paper's metrics per segment.  Pure.

The input is what any recorder of the standard topics holds (``bag_io`` reads it from a
rosbag2); nothing here knows the plant.  Definitions (doc/experiments.md):

* **Samples** are the JointState stamps [s].  The **error** at a sample is e = q_r - q, the
  reference q_r evaluated at that stamp from the reference messages by the controller's own
  rule (``supervision.reference.PointStream``: a point's time is its stamp plus its
  ``time_from_start``, ahead when that is after its log time; the quintic between two
  points, the stop after the last, with the recorded ``reference_horizon`` and
  ``reference_stop_distance``), from the points logged by the sample's stamp, as the
  controller knew them.  Samples before the first
  reference point are left out.  ``reference='controller'`` takes the law's own reference
  (``controller/reference``, stamped with the sample it was used for) instead.
* **Torque**: the controller's applied torque (``controller/torque_applied``, by stamp) where
  recorded, else the JointState effort (the arm's applied torque).
* **Segments**: a new segment starts where the controller's parameter set
  (``controller/parameters``) changes the law or a gain (any value except
  ``IGNORED_PARAMETERS``); the law and gains in force are reported with it.
* Rise time, overshoot and RMSE: ``core.metrics`` over the segment, its time starting at 0;
  ``rmse_from_s`` / ``rmse_to_s`` narrow the RMSE window only.  Chattering and mean torque
  over the segment's last 20 %.  Saturation share: the share of samples with |tau| at the
  torque limit in force (``torque_limits``, else the actuators' peaks).
* **Sample rate** [Hz]: (samples - 1) / span; **jitter**: the standard deviation of the
  stamp differences [ms].  **Feedback timeouts**: stamp gaps longer than the controller's
  ``feedback_timeout``; **reference timeouts**: gaps of the reference stream longer than
  ``reference_timeout`` (defaults 0.1 s and 0.5 s when no parameters were recorded).
"""

from dataclasses import dataclass, field
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from uwmanip_control.core import hardware, metrics
from uwmanip_control.core.params import defaults
from uwmanip_control.supervision.controller_params import SPECS as CONTROLLER_SPECS
from uwmanip_control.supervision.reference import PointStream
from uwmanip_control.supervision.samples import ReferencePoint

CONTROLLER_DEFAULTS = defaults(CONTROLLER_SPECS)
LOGGED_BY_S = 1e-6  # [s] a point logged this close after a sample's stamp was known to it
IGNORED_PARAMETERS = frozenset({'publish_study_topics', 'check_latency', 'inertia_bounds',
                                'use_sim_time', 'start_type_description_service'})
DEFAULT_FEEDBACK_TIMEOUT_S = 0.1
DEFAULT_REFERENCE_TIMEOUT_S = 0.5
MIN_SAMPLES = 3  # a segment with fewer samples has no metrics


class RecordingError(ValueError):
    """A recording that cannot be analysed; the message says what is missing."""


@dataclass
class Series:
    """Stamped rows: ``t`` [s] shape (n,), ``values`` a dict of arrays shape (n, joints)."""

    t: np.ndarray
    values: Dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class Recording:
    """What a run's bag holds, in the joints' order (joint names from the JointStates)."""

    joints: List[str]
    states: Series  # position [rad], velocity [rad/s], effort [N m] (or absent)
    reference: Optional[Series] = None  # trajectory's: position, velocity, acceleration
    law_reference: Optional[Series] = None  # controller/reference: position
    torque: Optional[Series] = None  # controller/torque_applied: effort [N m]
    parameters: List[Tuple[float, Dict[str, Any]]] = field(default_factory=list)
    notes: List[str] = field(default_factory=list)


@dataclass
class Segment:
    """A stretch of constant law and gains: [t_start, t_end] [s] in sample stamps."""

    index: int
    t_start: float
    t_end: float
    parameters: Dict[str, Any]

    @property
    def law(self) -> str:
        return str(self.parameters.get('law', 'unknown'))


def _law_key(params: Dict[str, Any]) -> Tuple:
    return tuple(sorted((k, repr(v)) for k, v in params.items() if k not in IGNORED_PARAMETERS))


def segments(rec: Recording) -> List[Segment]:
    """Cut the run where the controller's law or gains change (one segment without them)."""
    t = rec.states.t
    if len(t) == 0:
        raise RecordingError('no joint_states samples')
    t0, t1 = float(t[0]), float(t[-1])
    events = sorted(rec.parameters, key=lambda e: e[0])
    out: List[Segment] = []
    current: Dict[str, Any] = {}
    start = t0
    for stamp, params in events:
        if not current:
            current = dict(params)
            continue
        if _law_key(params) == _law_key(current):
            current = dict(params)  # an ignored value changed: same segment
            continue
        if t0 < stamp < t1 and stamp > start:
            out.append(Segment(len(out), start, stamp, current))
            start = stamp
        current = dict(params)
    out.append(Segment(len(out), start, t1, current))
    return out


def reference_at(ref: Series, t: np.ndarray, params: Optional[Dict[str, Any]] = None
                 ) -> Tuple[np.ndarray, np.ndarray]:
    """Return the reference position at stamps ``t`` [s] and a mask of the stamps it covers.

    The controller's rule (``PointStream``) with its ``reference_horizon`` and
    ``reference_stop_distance`` from ``params`` (the spec's defaults where absent), and
    what it knew: at each sample the points logged by then (``received``, where recorded),
    in the order they came.
    """
    values = {**CONTROLLER_DEFAULTS, **(params or {})}
    n = ref.values['position'].shape[1]
    zeros = np.zeros_like(ref.values['position'])
    v = ref.values.get('velocity', zeros)
    a = ref.values.get('acceleration', zeros)
    ahead = ref.values.get('ahead', np.zeros((len(ref), 1), bool))
    received = ref.values.get('received', ref.t.reshape(-1, 1))[:, 0]
    order = np.argsort(received, kind='stable')
    stream = PointStream(float(values['reference_horizon']),
                         float(values['reference_stop_distance']))
    out = np.empty((len(t), n))
    k = 0
    for i in np.argsort(t, kind='stable'):
        tk = float(t[i])
        while k < len(order) and (received[order[k]] <= tk + LOGGED_BY_S or
                                  len(stream) == 0):
            j = order[k]
            stream.add(ReferencePoint(float(ref.t[j]), ref.values['position'][j].tolist(),
                                      v[j].tolist(), a[j].tolist(), bool(ahead[j, 0])))
            k += 1
        out[i] = stream.at(tk)[0]
    return out, t >= ref.t[0]


def _match(series: Series, key: str, t: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Rows of ``series`` stamped exactly at ``t`` (to the nanosecond) and the mask of hits."""
    ns = np.round(series.t * 1e9).astype(np.int64)
    want = np.round(t * 1e9).astype(np.int64)
    order = np.argsort(ns, kind='stable')
    ns_sorted = ns[order]
    pos = np.clip(np.searchsorted(ns_sorted, want), 0, max(len(ns) - 1, 0))
    hit = (len(ns) > 0) & (ns_sorted[pos] == want) if len(ns) else np.zeros(len(t), bool)
    rows = series.values[key][order][pos] if len(ns) else np.zeros((len(t), 0))
    return rows, hit


def _limits(params: Dict[str, Any], n: int) -> np.ndarray:
    lim = params.get('torque_limits')
    if lim is None:
        return np.array(hardware.PEAK_TORQUE_NM[:n], dtype=float)
    if isinstance(lim, (int, float)):
        return np.full(n, float(lim))
    return np.array(list(lim)[:n], dtype=float)


def _gaps(t: np.ndarray, limit: float) -> int:
    return int(np.sum(np.diff(t) > limit)) if len(t) > 1 else 0


def _none_if_nan(x: float) -> Optional[float]:
    return None if x is None or not math.isfinite(x) else float(x)


@dataclass
class Aligned:
    """A recording on its sample stamps: t [s], q_ref and q [rad], tau [N m], with masks."""

    t: np.ndarray
    q_ref: np.ndarray
    q: np.ndarray
    covered: np.ndarray  # samples with a reference
    tau: np.ndarray
    has_tau: np.ndarray  # samples with a torque


def align(rec: Recording, reference: str = 'trajectory') -> Aligned:
    """Evaluate reference and torque at every sample (see the module's definitions)."""
    t_all = rec.states.t
    q_all = rec.states.values['position']
    if reference == 'controller':
        if rec.law_reference is None:
            raise RecordingError('no controller/reference messages (needed by '
                                 '--reference controller)')
        q_ref_all, covered = _match(rec.law_reference, 'position', t_all)
    else:
        if rec.reference is None:
            raise RecordingError('no reference messages')
        first = rec.parameters[0][1] if rec.parameters else None
        q_ref_all, covered = reference_at(rec.reference, t_all, first)
    if rec.torque is not None:
        tau_all, has_tau = _match(rec.torque, 'effort', t_all)
    elif 'effort' in rec.states.values:
        tau_all, has_tau = rec.states.values['effort'], np.ones(len(t_all), bool)
    else:
        tau_all, has_tau = np.zeros_like(q_all), np.zeros(len(t_all), bool)
    return Aligned(t_all, q_ref_all, q_all, covered, tau_all, has_tau)


def in_segment(t: np.ndarray, seg: Segment, last: bool) -> np.ndarray:
    """Mask of the stamps of ``seg``; a stamp at a cut belongs to the later segment."""
    inside = (t >= seg.t_start) & (t <= seg.t_end)
    return inside if last else inside & (t < seg.t_end)


def analyse(rec: Recording, reference: str = 'trajectory',
            rmse_from_s: Optional[float] = None,
            rmse_to_s: Optional[float] = None) -> List[Dict[str, Any]]:
    """Metrics of every segment (see the module's definitions); NaN is reported as None."""
    n_j = len(rec.joints)
    al = align(rec, reference)
    t_all, q_all, q_ref_all, covered = al.t, al.q, al.q_ref, al.covered
    tau_all, has_tau = al.tau, al.has_tau
    out = []
    cuts = segments(rec)
    for seg in cuts:
        inside = in_segment(t_all, seg, seg.index + 1 == len(cuts))
        sel = inside & covered
        t = t_all[sel]
        result: Dict[str, Any] = {'segment': seg.index, 'law': seg.law,
                                  't_start_s': seg.t_start, 't_end_s': seg.t_end,
                                  'samples': int(np.sum(sel))}
        if len(t) < MIN_SAMPLES:
            result['joints'] = [{'name': j, 'rise_time_s': None, 'overshoot_rad': None,
                                 'rmse_rad': None} for j in rec.joints]
            result['note'] = f'{len(t)} samples with a reference: no metrics'
            out.append(result)
            continue
        tr = t - t[0]
        q, q_ref = q_all[sel], q_ref_all[sel]
        with_tau = sel & has_tau
        tau, t_tau = tau_all[with_tau], t_all[with_tau] - t[0]
        e = q_ref - q
        window = np.ones(len(tr), bool)
        if rmse_from_s is not None:
            window &= tr >= rmse_from_s
        if rmse_to_s is not None:
            window &= tr <= rmse_to_s
        joints = []
        for j, name in enumerate(rec.joints):
            joints.append({
                'name': name,
                'rise_time_s': _none_if_nan(metrics.rise_time(tr, e[:, j])),
                'overshoot_rad': metrics.overshoot(e[:, j]),
                'rmse_rad': metrics.rmse(e[window, j]) if np.any(window) else None})
        result['joints'] = joints
        if len(tau) >= MIN_SAMPLES:
            result.update(metrics.chattering(t_tau, tau))
            lim = _limits(seg.parameters, n_j)
            result['saturation_share'] = [float(np.mean(np.abs(tau[:, j]) >= lim[j] * (1 - 1e-9)))
                                          for j in range(n_j)]
        dt = np.diff(t_all[inside])
        span = float(t_all[inside][-1] - t_all[inside][0]) if np.any(inside) else 0.0
        result['sample_rate_hz'] = (int(np.sum(inside)) - 1) / span if span > 0 else None
        result['sample_jitter_ms'] = float(np.std(dt) * 1e3) if len(dt) else None
        fb = float(seg.parameters.get('feedback_timeout', DEFAULT_FEEDBACK_TIMEOUT_S))
        rt = float(seg.parameters.get('reference_timeout', DEFAULT_REFERENCE_TIMEOUT_S))
        result['feedback_timeouts'] = _gaps(t_all[inside], fb)
        if rec.reference is not None:
            rin = (rec.reference.t >= seg.t_start) & (rec.reference.t <= seg.t_end)
            result['reference_timeouts'] = _gaps(rec.reference.t[rin], rt)
        result['rmse_window_s'] = [rmse_from_s, rmse_to_s]
        result['parameters'] = dict(sorted(seg.parameters.items()))
        out.append(result)
    return out


def expected_count(t: Sequence[float]) -> int:
    """How many messages a periodic stream stamped ``t`` [s] held: gaps counted by period.

    The period is the median stamp difference; a gap of k periods stands for k - 1 lost
    messages.  Used to report how much of a stream a recorder got.
    """
    t = np.asarray(t, dtype=float)
    if len(t) < 3:
        return len(t)
    d = np.diff(np.sort(t))
    period = float(np.median(d))
    if period <= 0.0:
        return len(t)
    return int(len(t) + np.sum(np.maximum(np.round(d / period) - 1, 0)))


# [s] how near a recorded stamp must be to a counter's last stamp to be that message: far
# below the 1 ms between samples, far above a float stamp's rounding (0.24 us in 2026).
SAME_STAMP_S = 1e-6


def counted_share(stamps: Sequence[float], counter: Sequence[Tuple[float, float]],
                  newest: bool = True) -> Optional[Tuple[int, int]]:
    """Return (recorded, published) of a stream between the first and last counter reading.

    ``counter``: (stamp [s], messages published so far) from the publisher's diagnostics;
    ``stamps``: the recorded messages' stamps.  With ``newest`` each reading's stamp is that
    of the newest message the count includes (``<counter>_last_stamp_ns``), and the share is
    exact: the messages published between the readings are those stamped after the first
    reading's and up to the last's.  Otherwise it is the diagnostics message's own stamp, and
    a message stamped before a reading but published after it (a sample is stamped when it
    was taken, tens of ms before its publication on the link) falls on the wrong side, so
    the share is off by the latency's change between the readings, in messages.  None with
    fewer than two readings.
    """
    if len(counter) < 2:
        return None
    ordered = sorted(counter)
    (t0, v0), (t1, v1) = ordered[0], ordered[-1]
    t = np.asarray(stamps, dtype=float)
    if newest:
        t0, t1 = t0 + SAME_STAMP_S, t1 + SAME_STAMP_S
    return int(np.sum((t > t0) & (t <= t1))), int(round(v1 - v0))
