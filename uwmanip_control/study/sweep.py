"""``uwmanip-sim sweep``: how the laws hold up as sea, model and link change.  No rclpy.

One factor at a time around the Section 4.3 tracking scenario (waves hs 0.2 m, tp 3 s,
the paper's model error, 1 kHz): each value of each factor runs every law on every seed,
all in one batch (``batch.run_batch``).  The factors:

* ``seed``: the wave phases (the other factors are averaged over ``seeds``);
* ``hs`` [m]: significant wave height; ``tp`` [s]: peak period;
* ``uncertainty``: a scale on the paper's model error (dM 0.1, dC 0.1, dD -0.1, dG 0.2):
  0 = the nominal plant, 2 = twice the paper's error, -1 = the error reversed (an arm
  10 % lighter than nominal); from -4.5 to 5;
* ``baud``: the RS232 link (0 = control at every 1 ms plant step).

Per value and law: the tracking RMSE per joint, mean and worst over the seeds, and how many
runs diverged.
"""

from dataclasses import replace
import math
import os
from typing import Dict, List, Optional, Sequence

from uwmanip_control.core.sliding_mode import ControllerConfig, Law
from uwmanip_control.study import cli
from uwmanip_control.study.batch import run_batch, RunSpec
from uwmanip_control.study.scenarios import tracking_scenario
from uwmanip_driver.mock.plant import Uncertainty

DEFAULTS: Dict[str, List[float]] = {
    'seed': [1, 2, 3, 4, 5, 6, 7, 8],
    'hs': [0.0, 0.1, 0.2, 0.4, 0.8],
    'tp': [1.0, 2.0, 3.0, 5.0, 8.0],
    'uncertainty': [-1.0, 0.0, 0.5, 1.0, 1.5, 2.0],
    'baud': [0, 115200, 38400, 19200, 9600],
}
PROG = 'uwmanip-sim sweep'
UNITS = {'seed': '', 'hs': 'm', 'tp': 's', 'uncertainty': 'x paper', 'baud': 'bps'}


def _scaled(scale: float) -> Uncertainty:
    paper = Uncertainty.paper()
    return Uncertainty(paper.d_m * scale, paper.d_c * scale, paper.d_d * scale,
                       paper.d_g * scale)


def _spec(law: Law, config: Optional[ControllerConfig], factor: str, value: float,
          seed: int) -> RunSpec:
    base = tracking_scenario().waves
    waves, unc, baud = base, None, None
    if factor == 'seed':
        seed = int(value)
    elif factor == 'hs':
        waves = replace(base, hs=float(value))
    elif factor == 'tp':
        waves = replace(base, tp=float(value))
    elif factor == 'uncertainty':
        unc = _scaled(float(value))
    elif factor == 'baud':
        baud = int(value) or None
    else:
        raise ValueError(f'unknown factor {factor!r}')
    cfg = config.updated(law=law) if config is not None else None
    return RunSpec(law=law, config=cfg, seed=seed, waves=waves, uncertainty=unc, baud=baud)


def sweep(factors: Dict[str, Sequence[float]], laws: Sequence[Law],
          seeds: Sequence[int] = (1, 2, 3), duration: Optional[float] = None,
          config: Optional[ControllerConfig] = None) -> Dict:
    """Run the sweep; {'factors': {name: [{'value', 'laws': {label: figures}}]}, ...}."""
    keys, specs = [], []
    for factor, values in factors.items():
        for value in values:
            for law in laws:
                for seed in ([0] if factor == 'seed' else seeds):
                    keys.append((factor, value, law))
                    specs.append(_spec(law, config, factor, value, seed))
    results = run_batch(tracking_scenario(), specs, duration=duration)
    table: Dict[tuple, List] = {}
    for key, res in zip(keys, results):
        table.setdefault(key, []).append(res)
    out: Dict = {'scenario': 'tracking', 'runs': len(specs), 'seeds': list(seeds),
                 'factors': {}}
    for factor, values in factors.items():
        rows = []
        for value in values:
            per_law = {}
            for law in laws:
                runs = table[(factor, value, law)]
                ok = [r for r in runs if not r.diverged]
                mean = [sum(r.rmse[j] for r in ok) / len(ok) if ok else math.nan
                        for j in range(2)]
                worst = [max(r.rmse[j] for r in ok) if ok else math.nan for j in range(2)]
                per_law[law.label] = {'rmse_mean_rad': mean, 'rmse_worst_rad': worst,
                                      'diverged': len(runs) - len(ok)}
            rows.append({'value': value, 'laws': per_law})
        out['factors'][factor] = rows
    return out


def format_sweep(result: Dict) -> str:
    """Format the sweep as Markdown tables, one per factor: mean RMSE joint 1 / joint 2 [rad]."""
    lines = [f'{result["runs"]} runs of the tracking scenario; RMSE [rad] joint 1 / joint 2, '
             f'mean over seeds {result["seeds"]} (worst in brackets)']
    for factor, rows in result['factors'].items():
        laws = list(rows[0]['laws'])
        unit = f' [{UNITS[factor]}]' if UNITS.get(factor) else ''
        lines += ['', f'{factor}{unit} | ' + ' | '.join(laws), '---|' * len(laws) + '---']
        for row in rows:
            cells = []
            for law in laws:
                f = row['laws'][law]
                cell = (f'{f["rmse_mean_rad"][0]:.4f} / {f["rmse_mean_rad"][1]:.4f} '
                        f'({f["rmse_worst_rad"][0]:.4f} / {f["rmse_worst_rad"][1]:.4f})')
                if f['diverged']:
                    cell += f', {f["diverged"]} diverged'
                cells.append(cell)
            value = row['value']
            label = '1 kHz' if factor == 'baud' and not value else f'{value:g}'
            lines.append(f'{label} | ' + ' | '.join(cells))
    return '\n'.join(lines)


def plot_sweep(result: Dict, directory: str) -> List[str]:
    """One PNG per factor: mean RMSE of each law against the factor, a panel per joint."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    os.makedirs(directory, exist_ok=True)
    paths = []
    for factor, rows in result['factors'].items():
        values = [r['value'] for r in rows]
        x = list(range(len(values))) if factor == 'baud' else values
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
        for j, ax in enumerate(axes):
            for law in rows[0]['laws']:
                ax.plot(x, [r['laws'][law]['rmse_mean_rad'][j] for r in rows], marker='o',
                        label=law)
            ax.set_yscale('log')
            ax.set_title(f'joint {j + 1}')
            ax.set_xlabel(f'{factor} [{UNITS[factor]}]' if UNITS.get(factor) else factor)
            ax.set_ylabel('RMSE [rad]')
            if factor == 'baud':
                ax.set_xticks(x, ['1 kHz' if not v else f'{v:g}' for v in values])
            ax.grid(True, which='both', alpha=0.3)
        axes[0].legend(fontsize=8)
        fig.tight_layout()
        path = os.path.join(directory, f'sweep_{factor}.png')
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def add_parser(sub) -> None:
    """Add the ``sweep`` subcommand of ``uwmanip-sim``."""
    s = sub.add_parser('sweep', help='robustness of the laws to sea state, model and link')
    s.add_argument('--law', action='append', choices=[x.value for x in Law],
                   help='law to run (repeatable); default: all four')
    s.add_argument('--factor', action='append', choices=sorted(DEFAULTS),
                   help='factor to sweep (repeatable); default: all')
    for name in sorted(DEFAULTS):
        s.add_argument(f'--{name}', type=float, nargs='+', metavar='V',
                       help=f'values of {name} (default {DEFAULTS[name]})')
    s.add_argument('--seeds', type=int, nargs='+', default=[1, 2, 3],
                   help='wave seeds each point is averaged over (default 1 2 3)')
    s.add_argument('--duration', type=float, help='simulated time [s] (default 30)')
    s.add_argument('--config', help='controller params YAML (gains) for every law')
    s.add_argument('--json', action='store_true', help='print one JSON object only')
    s.add_argument('--plot', metavar='DIR', help='write RMSE-against-factor PNGs into DIR')


def run_cli(args) -> int:
    """Run ``uwmanip-sim sweep``; 2 on bad input."""
    def bad(message: str) -> int:
        return cli.fail(PROG, message)
    factors = {}
    for name in (args.factor or sorted(DEFAULTS)):
        values = getattr(args, name) or DEFAULTS[name]
        for v in values:
            low = -4.5 if name == 'uncertainty' else 0.0
            high = 5.0 if name == 'uncertainty' else math.inf
            if not (math.isfinite(v) and low <= v <= high) or (name == 'tp' and v <= 0.0):
                return bad(f'--{name} {v:g} is out of range')
            if name in ('seed', 'baud') and v != int(v):
                return bad(f'--{name} takes whole numbers, not {v:g}')
        factors[name] = values
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        return bad(f'--duration={args.duration} must be > 0')
    config = None
    if args.config:
        settings = cli.load_settings(PROG, args.config)
        if settings is None:
            return 2
        config = settings.config
    laws = [Law(x) for x in args.law] if args.law else list(Law)
    result = sweep(factors, laws, args.seeds, args.duration, config)
    if args.plot:
        result['plots'] = plot_sweep(result, args.plot)
    cli.emit(result, args.json, format_sweep)
    return 0
