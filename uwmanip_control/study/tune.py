"""``uwmanip-sim tune``: a gain set for the user's link, from the batched engine.  No rclpy.

The command line: the search is ``tune_search``'s (its docstring says how it works), the
score ``tune_scoring``'s, the file it writes ``tune_output``'s.
"""

import math
from typing import Sequence

from uwmanip_control.core.sliding_mode import Law
from uwmanip_control.study import cli
from uwmanip_control.study.loop import Link
from uwmanip_control.study.tune_output import fmt_values, params_yaml, table
from uwmanip_control.study.tune_scoring import Constraints, TRACKING_SCENARIOS
from uwmanip_control.study.tune_search import tune

PROG = 'uwmanip-sim tune'


def add_parser(sub) -> None:
    """Add the ``tune`` subcommand of ``uwmanip-sim``."""
    t = sub.add_parser('tune', help='search gains for a link (batched engine)')
    link = t.add_mutually_exclusive_group()
    link.add_argument('--baud', type=int, help='the RS232 link (default 9600)')
    link.add_argument('--period', type=float, help='control sample period [s] (with --latency)')
    t.add_argument('--latency', type=float, help='sample-to-torque latency [s] (with --period)')
    t.add_argument('--law', choices=[x.value for x in Law if x.uses_tde],
                   default=Law.TDE_NRLSMC.value)
    t.add_argument('--scenario', choices=sorted(TRACKING_SCENARIOS), default='tracking',
                   help='the tracking scenario scored: Section 4.3 (tracking) or Section 5 '
                   'with the sway (experiment)')
    t.add_argument('--samples', type=int, default=4096, help='grid size (Latin hypercube)')
    t.add_argument('--keep', type=int, default=3,
                   help='best feasible grid sets the evolution strategy starts from')
    t.add_argument('--refine', type=int, default=64,
                   help="sets a generation, per start (the strategy's population)")
    t.add_argument('--generations', type=int, default=50,
                   help='generations of the evolution strategy')
    t.add_argument('--seed', type=int, default=1, help='seed of the search')
    t.add_argument('--max-chatter', type=float, default=0.1,
                   help='step torque pk-pk after settling [N m] (default 0.1)')
    t.add_argument('--max-overshoot', type=float, default=0.05,
                   help='Section 4.2 step overshoot [rad] (default 0.05)')
    t.add_argument('--max-saturation', type=float, default=0.01,
                   help='share of tracking control samples clipped (default 0.01)')
    defaults = Constraints()
    t.add_argument('--latency-margin', type=float, default=defaults.latency_margin,
                   help='the check must also pass this much later [s] (default '
                   f'{defaults.latency_margin:g}, the jitter of the serial chain beside three '
                   'busy processes; 0: off)')
    t.add_argument('--min-decay', type=float, default=defaults.min_decay,
                   help="decay rate of the check's slowest coupled mode [1/s] (default "
                   f'{defaults.min_decay:g}; 0: any set the check passes)')
    t.add_argument('--rmse-bar', type=float, nargs=2, default=(0.035, 0.025),
                   metavar=('J1', 'J2'), help='tracking RMSE bar [rad] (ranking scale)')
    t.add_argument('--no-compensation', action='store_true',
                   help='search without latency compensation (lead_time, '
                   'tde_lead_time and reference_lead_time 0 only)')
    t.add_argument('--no-check', action='store_true',
                   help='do not require the discrete-time check (not advised)')
    t.add_argument('--start', metavar='YAML', help='a controller params file to include')
    t.add_argument('--output', metavar='YAML', help='write the winner as a params file')
    t.add_argument('--top', type=int, default=10, help='rows of the candidates table')
    t.add_argument('--json', action='store_true', help='print one JSON object only')


def run_cli(args, argv: Sequence[str]) -> int:
    """Run ``uwmanip-sim tune``; 0 when a feasible set was found, 1 if none, 2 bad input."""
    import json
    import shlex
    if args.period is not None or args.latency is not None:
        if args.period is None or args.latency is None:
            return cli.fail(PROG, '--period and --latency go together')
        if not (args.period > 0.0 and args.latency >= 0.0 and math.isfinite(args.period)
                and math.isfinite(args.latency)):
            return cli.fail(PROG, '--period must be > 0 s and --latency >= 0 s')
        link = Link(args.period, args.latency)
    else:
        baud = args.baud or 9600
        if baud <= 0:
            return cli.fail(PROG, f'--baud={baud} must be > 0')
        link = Link.from_baud(baud)
    for name in ('samples', 'keep', 'generations', 'top'):
        if getattr(args, name) < 1:
            return cli.fail(PROG, f'--{name} must be >= 1')
    if args.refine < 2:
        return cli.fail(PROG, f'--refine={args.refine} must be >= 2')
    for name, unit in (('min_decay', '1/s'), ('latency_margin', 's')):
        value = getattr(args, name)
        if not (math.isfinite(value) and value >= 0.0):
            return cli.fail(PROG, f"--{name.replace('_', '-')}={value} must be >= 0 {unit}")
    bounds = (args.max_chatter, args.max_overshoot, args.max_saturation) + tuple(args.rmse_bar)
    if not all(math.isfinite(x) and x > 0.0 for x in bounds):
        return cli.fail(PROG, 'the bounds and the bar must be > 0')
    start = None
    if args.start:
        settings = cli.load_settings(PROG, args.start)
        if settings is None:
            return 2
        start = settings.config
    constraints = Constraints(args.max_chatter, args.max_overshoot, args.max_saturation,
                              args.min_decay, args.latency_margin, tuple(args.rmse_bar),
                              not args.no_check)
    result = tune(link, Law(args.law), constraints, args.samples, args.keep, args.refine,
                  args.seed, args.generations, start=start, compensate=not args.no_compensation,
                  scenario=args.scenario)
    command = 'uwmanip-sim ' + ' '.join(shlex.quote(a) for a in argv)
    if result.best is not None and args.output:
        with open(args.output, 'w') as f:
            f.write(params_yaml(result, command, args.output))
    summary = {'link': {'control_period': link.control_period, 'latency': link.latency,
                        'baud': link.baud},
               'law': result.law.value, 'scenario': result.scenario,
               'evaluated': result.evaluated,
               'wall_s': result.wall_s, 'feasible': sum(c.feasible for c in result.ranked),
               'best': result.best.row() if result.best else None,
               'validation': result.validation, 'meets_bar': result.meets_bar,
               'candidates': [c.row() for c in result.ranked[:args.top]],
               'output': args.output if result.best is not None else None}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f'link: {link.describe()}; {result.evaluated} candidates in '
              f'{result.wall_s:.0f} s, {summary["feasible"]} feasible')
        print(table(result, args.top))
        if result.best is not None:
            v = result.validation
            print(f'winner on fresh seeds {v["seeds"]}: RMSE mean '
                  f'{fmt_values(v["mean_rmse_rad"])}, worst {fmt_values(v["worst_rmse_rad"])} '
                  f'rad; bar {fmt_values(v["bar_rad"])}: '
                  + ('met' if result.meets_bar else 'NOT met'))
            if args.output:
                print(f'wrote {args.output}')
        else:
            print('no gain set meets the constraints')
    return 0 if result.best is not None else 1
