"""The paper's Section 4 simulation study: ``uwmanip-sim``.  No rclpy.

    uwmanip-sim compare --scenario setpoint     # Section 4.2, TDE-SMC vs TDE-NRLSMC
    uwmanip-sim compare --scenario tracking     # Section 4.3, all four laws, waves, uncertainty
    uwmanip-sim check --dt 0.016                # discrete-time check of a gain set
    uwmanip-sim tune --baud 9600 --output my_link.yaml   # gains for a link
    uwmanip-sim sweep --plot out/               # robustness to sea, model and link

The plant is integrated by RK4 at ``plant_dt`` (1 ms); the controller samples every
``control_period`` (a whole number of plant steps, 1 ms by default, 16 ms for a 9600 bps
link) and its torque is applied ``latency`` later, held constant (zero-order hold).
"""

import argparse
import math
import sys
from typing import Optional, Sequence

from uwmanip_control.core import stability
from uwmanip_control.core.reaching_law import FinForm
from uwmanip_control.core.sliding_mode import ControllerConfig, Law
from uwmanip_control.study import cli, extras, sweep, tune
from uwmanip_control.study.loop import (COMMAND_FRAME_BYTES, compare, HOST_COMPUTE_S, Link,
                                        result_metrics, RunResult, simulate, STATE_FRAME_BYTES)
from uwmanip_control.study.report import format_table, plot
from uwmanip_control.study.scenarios import (JOINT_NAMES, PAPER_HOLDING_BAND_NM, PAPER_TRACKING,
                                             rmse_floor, Scenario, SCENARIOS, setpoint_scenario,
                                             tracking_scenario)

# The names the benches, the demo and the tests use, from the modules that now hold them.
__all__ = ['compare', 'COMMAND_FRAME_BYTES', 'format_table', 'HOST_COMPUTE_S', 'JOINT_NAMES',
           'Link', 'main', 'PAPER_HOLDING_BAND_NM', 'PAPER_TRACKING', 'plot',
           'result_metrics', 'rmse_floor', 'RunResult', 'Scenario', 'SCENARIOS',
           'setpoint_scenario', 'simulate', 'STATE_FRAME_BYTES', 'tracking_scenario']


PROG = 'uwmanip-sim'


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n')[0])
    sub = p.add_subparsers(dest='command', required=True)
    c = sub.add_parser('compare', help='run the laws on a scenario and print the metrics')
    c.add_argument('--scenario', choices=sorted(SCENARIOS), default='tracking')
    c.add_argument('--law', action='append', choices=[x.value for x in Law],
                   help='law to run (repeatable); default: all laws of the scenario')
    c.add_argument('--duration', type=float, help='simulated time [s]')
    c.add_argument('--dt', type=float, default=0.001, help='plant and control step [s]')
    c.add_argument('--control-period', type=float, help='control sample period [s]')
    c.add_argument('--seed', type=int, help='wave phase seed')
    c.add_argument('--link', type=int, metavar='BAUD',
                   help='simulate the RS232 link at BAUD: 18-byte state frames set the '
                   'control period, the command arrives a frame plus a 9-byte command later, '
                   'TDE uses the applied torque the servos report')
    c.add_argument('--config', help='controller params YAML to simulate (gains)')
    c.add_argument('--fin-form', choices=[x.value for x in FinForm],
                   help="fin's inner segment for the NRL laws (default: the config's, else "
                   'paper)')
    c.add_argument('--jobs', type=int, default=0, help='worker processes (0 = one per core)')
    c.add_argument('--json', action='store_true', help='print one JSON object only')
    c.add_argument('--plot', metavar='DIR', help='write Figures 3-7 as PNGs into DIR')
    k = sub.add_parser('check', help='discrete-time stability check of the default gains')
    k.add_argument('--dt', type=float, required=True, help='control sample period [s]')
    k.add_argument('--latency', type=float, default=None,
                   help='sample-to-torque latency [s] (0.0286 for the 9600 bps link; default: '
                   "the config's check_latency, else 0)")
    k.add_argument('--config', help='controller YAML (ros__parameters) to check')
    k.add_argument('--decoupled', action='store_true',
                   help='only the per-joint rules (skip the coupled rule 5)')
    tune.add_parser(sub)
    sweep.add_parser(sub)
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    if getattr(args, 'plot', None):
        extras.require(PROG, ['matplotlib'])
    if args.command == 'tune':
        return tune.run_cli(args, argv)
    if args.command == 'sweep':
        return sweep.run_cli(args)
    if args.command == 'check':
        cfg, bounds, latency = ControllerConfig(), stability.ARM_INERTIA_BOUNDS, args.latency
        if args.config:
            settings = cli.load_settings(PROG, args.config)
            if settings is None:
                return 2
            cfg, bounds = settings.config, settings.inertia_bounds
            if latency is None:
                latency = settings.check_latency
        coupled = None if args.decoupled or cfg.n_joints != 2 else \
            stability.arm_inertia_matrices()
        findings = stability.check(cfg, args.dt, bounds, latency or 0.0, coupled)
        for f in findings:
            print(f)
        return 1 if any(f.severity is stability.Severity.UNSTABLE for f in findings) else 0
    for name, value in (('dt', args.dt), ('duration', args.duration),
                        ('control-period', args.control_period)):
        if value is not None and not (math.isfinite(value) and value > 0.0):
            return cli.fail(PROG, f'--{name}={value} must be > 0')
    scenario = SCENARIOS[args.scenario]()
    laws = [Law(x) for x in args.law] if args.law else None
    extra = {}
    baud = args.link or scenario.baud  # the scenario's own link unless --link says another
    if baud:
        extra = Link.from_baud(baud).timing()
    if args.control_period:
        extra['control_period'] = args.control_period
    if args.config:
        settings = cli.load_settings(PROG, args.config)
        if settings is None:
            return 2
        base = settings.config
        laws = laws or [base.law]
        if len(laws) != 1:
            return cli.fail(PROG, '--config simulates one law; pass one --law')
        extra['config'] = base.updated(law=laws[0])
    if args.fin_form:
        form = FinForm(args.fin_form)
        if 'config' in extra:
            extra['config'] = extra['config'].updated(fin_form=form)
        else:
            extra['fin_form'] = form
    result, runs = compare(scenario, laws, plant_dt=args.dt, duration=args.duration,
                           seed=args.seed, jobs=args.jobs, **extra)
    if baud:
        timing = {k: v for k, v in extra.items() if k not in ('config', 'fin_form')}
        result['link'] = dict(baud=baud, **timing)
    if args.plot:
        result['plots'] = plot(scenario, runs, args.plot)
    cli.emit(result, args.json, format_table)
    return 0


if __name__ == '__main__':
    sys.exit(main())
