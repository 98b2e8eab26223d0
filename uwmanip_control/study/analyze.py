"""``uwmanip-analyze BAG [BAG ...]``: the paper's Tables 4-6 from rosbag2 recordings.

Reads bags from ``ros2 bag record`` on a vehicle, from ``uwmanip-demo`` or
``uwmanip-experiment``, or from any writer (MCAP or sqlite3), from the standard topics only,
cuts each run where the controller's law or gains changed (``controller/parameters``), and
prints per run and segment: rise time, overshoot and RMSE per joint, the chattering
measures, the share of time in saturation, the sample rate and its jitter, feedback and
reference timeouts, and the law and gains in force.  Definitions: ``study/recording.py``
and doc/experiments.md.

    uwmanip-analyze BAG [BAG ...] [--json] [--plot DIR] [--from S] [--to S]
                    [--reference trajectory|controller] [--namespace NS] [--controller NAME]

Exit codes: 0, or 2 with one line naming the bag and what is wrong (unreadable, empty, a
topic missing) or a bad option.
"""

import argparse
import json
import math
import os
import sys
from typing import Any, Dict, List, Optional, Sequence

from uwmanip_control.core.sliding_mode import PER_JOINT
from uwmanip_control.study import extras
from uwmanip_control.study.recording import RecordingError

GAIN_KEYS = PER_JOINT + ('delay_samples',)  # the law's gains, from its specs


def _fmt(x: Any, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return '-'
    if isinstance(x, float):
        return f'{x:.{digits}f}'
    if isinstance(x, (list, tuple)):
        return ' / '.join(_fmt(v, digits) for v in x)
    return str(x)


def read_bags(bags: Sequence[str], ns: str = '', controller: str = 'controller') -> Dict:
    """{bag: Recording}, each bag read once (BagError naming the first bad one)."""
    from uwmanip_control.study.bag_io import read_bag
    return {bag: read_bag(bag, ns, controller) for bag in bags}


def analyse_bags(bags: Sequence[str], reference: str = 'trajectory',
                 rmse_from_s: Optional[float] = None, rmse_to_s: Optional[float] = None,
                 ns: str = '', controller: str = 'controller') -> List[Dict[str, Any]]:
    """Every segment of every bag as the JSON rows (``{'bag': ..., 'segment': ...}``)."""
    return analyse_recordings(read_bags(bags, ns, controller), reference, rmse_from_s,
                              rmse_to_s)


def analyse_recordings(recordings: Dict, reference: str = 'trajectory',
                       rmse_from_s: Optional[float] = None,
                       rmse_to_s: Optional[float] = None) -> List[Dict[str, Any]]:
    """Return the JSON rows of ``{bag: Recording}``."""
    from uwmanip_control.study.bag_io import BagError
    from uwmanip_control.study.recording import analyse
    runs = []
    for bag, rec in recordings.items():
        try:
            rows = analyse(rec, reference, rmse_from_s, rmse_to_s)
        except RecordingError as err:
            raise BagError(bag, str(err)) from None
        for row in rows:
            runs.append(dict({'bag': bag}, **row))
    return runs


def markdown(runs: List[Dict[str, Any]]) -> str:
    """Tables in the form of the paper's Tables 4-6, plus run quality and gains."""
    out = ['## Tracking (Tables 4 and 6)', '',
           '| bag | segment | law | t [s] | joint | rise time [s] | overshoot [rad] | '
           'RMSE [rad] |', '|---|---|---|---|---|---|---|---|']
    for r in runs:
        span = f'{r["t_start_s"]:.2f}-{r["t_end_s"]:.2f}'
        for j in r['joints']:
            out.append(f'| {r["bag"]} | {r["segment"]} | {r["law"]} | {span} | {j["name"]} | '
                       f'{_fmt(j["rise_time_s"], 3)} | {_fmt(j["overshoot_rad"])} | '
                       f'{_fmt(j["rmse_rad"])} |')
    out += ['', '## Chattering (Table 5): the last 20 % of each segment', '',
            '| bag | segment | law | torque pk-pk [N m] | torque TV [N m/s] | mean torque '
            '[N m] | saturation [%] |', '|---|---|---|---|---|---|---|']
    for r in runs:
        sat = r.get('saturation_share')
        out.append(f'| {r["bag"]} | {r["segment"]} | {r["law"]} | '
                   f'{_fmt(r.get("torque_pk_pk_steady_nm"), 3)} | '
                   f'{_fmt(r.get("torque_tv_steady_nm_per_s"), 1)} | '
                   f'{_fmt(r.get("torque_mean_steady_nm"), 3)} | '
                   f'{_fmt([100.0 * x for x in sat], 1) if sat else "-"} |')
    out += ['', '## Run quality', '',
            '| bag | segment | samples | rate [Hz] | jitter [ms] | feedback timeouts | '
            'reference timeouts |', '|---|---|---|---|---|---|---|']
    for r in runs:
        out.append(f'| {r["bag"]} | {r["segment"]} | {r["samples"]} | '
                   f'{_fmt(r.get("sample_rate_hz"), 1)} | {_fmt(r.get("sample_jitter_ms"), 3)}'
                   f' | {_fmt(r.get("feedback_timeouts"))} | '
                   f'{_fmt(r.get("reference_timeouts"))} |')
    out += ['', '## Law and gains in force', '',
            '| bag | segment | law | ' + ' | '.join(GAIN_KEYS) + ' |',
            '|---|---|---|' + '---|' * len(GAIN_KEYS)]
    for r in runs:
        p = r.get('parameters', {})
        out.append(f'| {r["bag"]} | {r["segment"]} | {r["law"]} | ' +
                   ' | '.join(_fmt(p.get(k), 3) for k in GAIN_KEYS) + ' |')
    return '\n'.join(out) + '\n'


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def plot(recordings: Dict, outdir: str, reference: str = 'trajectory') -> List[str]:
    """Figures 5-7 and 10 style PNGs: tracking, errors and torques of every segment."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    from uwmanip_control.study.recording import align, in_segment, segments
    os.makedirs(outdir, exist_ok=True)
    curves = []
    for bag, rec in recordings.items():
        al = align(rec, reference)
        cuts = segments(rec)
        for seg in cuts:
            m = in_segment(al.t, seg, seg.index + 1 == len(cuts)) & al.covered
            if np.sum(m) < 2:
                continue
            label = f'{os.path.basename(os.path.normpath(bag))} #{seg.index} {seg.law}'
            t = al.t[m] - al.t[m][0]
            curves.append((label, rec.joints, t, al.q_ref[m], al.q[m],
                           al.tau[m & al.has_tau], al.t[m & al.has_tau] - al.t[m][0]))
    if not curves:
        return []
    n_j = len(curves[0][1])
    paths = []
    figures = (('tracking', 'q [rad]'), ('errors', 'error q_r - q [rad]'),
               ('torques', 'torque [N m]'))
    for name, ylabel in figures:
        fig, ax = plt.subplots(n_j, 1, figsize=(10, 3 * n_j), sharex=True, squeeze=False)
        for label, joints, t, q_ref, q, tau, t_tau in curves:
            for j in range(n_j):
                a = ax[j, 0]
                if name == 'tracking':
                    a.plot(t, q_ref[:, j], '--', linewidth=0.8, label=f'{label} reference')
                    a.plot(t, q[:, j], linewidth=0.9, label=f'{label} q')
                elif name == 'errors':
                    a.plot(t, q_ref[:, j] - q[:, j], linewidth=0.9, label=label)
                elif len(t_tau):
                    a.plot(t_tau, tau[:, j], linewidth=0.7, label=label)
                a.set_title(joints[j])
                a.set_ylabel(ylabel)
                a.grid(True)
                a.legend(fontsize=7)
        ax[-1, 0].set_xlabel('time from the segment start [s]')
        fig.tight_layout()
        path = os.path.join(outdir, f'{name}.png')
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog='uwmanip-analyze', description=__doc__.split('\n')[0])
    p.add_argument('bags', nargs='+', metavar='BAG', help='rosbag2 folders (MCAP or sqlite3)')
    p.add_argument('--json', action='store_true', help='print exactly one JSON object')
    p.add_argument('--plot', metavar='DIR', help='write tracking, error and torque PNGs here')
    p.add_argument('--from', dest='t_from', type=float, metavar='S',
                   help='RMSE from S seconds after each segment starts')
    p.add_argument('--to', dest='t_to', type=float, metavar='S',
                   help='RMSE up to S seconds after each segment starts')
    p.add_argument('--reference', choices=('trajectory', 'controller'), default='trajectory',
                   help="reference: the trajectory's messages evaluated at each sample "
                        "(default), or the law's own (controller/reference)")
    p.add_argument('--namespace', default='', help='the stack namespace, e.g. /arm1')
    p.add_argument('--controller', default='controller', help='the controller node name')
    args = p.parse_args(argv)
    for name in ('t_from', 't_to'):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v >= 0.0):
            p.error(f'--{name[2:]} must be a finite number >= 0')
    if args.t_from is not None and args.t_to is not None and args.t_to <= args.t_from:
        p.error('--to must be after --from')
    extras.require('uwmanip-analyze', ['rosbags'] + (['matplotlib'] if args.plot else []))
    from uwmanip_control.study.bag_io import BagError
    try:
        recordings = read_bags(args.bags, args.namespace, args.controller)
        runs = analyse_recordings(recordings, args.reference, args.t_from, args.t_to)
        paths = plot(recordings, args.plot, args.reference) if args.plot else []
    except BagError as err:
        print(f'uwmanip-analyze: {err}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(_json_safe({'runs': runs})))
        return 0
    print(markdown(runs), end='')
    for path in paths:
        print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
