"""The paper's Section 4 simulation study: ``uwmanip-sim``.  No rclpy.

    uwmanip-sim compare --scenario setpoint     # Section 4.2, TDE-SMC vs TDE-NRLSMC
    uwmanip-sim compare --scenario tracking     # Section 4.3, all four laws, waves, uncertainty
    uwmanip-sim check --dt 0.016                # discrete-time check of a gain set

The plant is integrated by RK4 at ``plant_dt`` (1 ms); the controller samples every
``control_period`` (a whole number of plant steps, 1 ms by default, 16 ms for a 9600 bps
link) and its torque is applied ``latency`` later, held constant (zero-order hold).
"""

import argparse
import concurrent.futures
from dataclasses import dataclass, field, replace
import json
import math
import os
import sys
from typing import Dict, List, Optional, Sequence

import numpy as np

from uwmanip_control.core import metrics, stability
from uwmanip_control.core.sliding_mode import ControllerConfig, Law, SlidingModeController
from uwmanip_control.core.trajectory import HoldProfile, SineProfile
from uwmanip_driver.mock.plant import ArmParameters, quantise, Uncertainty, UnderwaterArm
from uwmanip_driver.mock.waves import WaveField, WaveParameters

JOINT_NAMES = ['joint1', 'joint2']

# Table 4 and 5 of the paper, for the side-by-side comparison.
PAPER_TRACKING = {
    'SMC': [(0.27, 1.2120, 0.4939), (1.79, 1.6470, 1.8770)],
    'NRLSMC': [(0.27, 0.3187, 0.4941), (1.13, 1.6500, 1.8770)],
    'TDE-SMC': [(1.34, 0.0001, 0.0261), (1.09, 0.0002, 0.0077)],
    'TDE-NRLSMC': [(1.14, 0.0002, 0.0145), (1.09, 0.0001, 0.0045)],
}
PAPER_HOLDING_BAND_NM = (19.28, 22.36)


@dataclass
class Scenario:
    """One simulated experiment."""

    name: str
    laws: Sequence[Law]
    reference: object
    q0: Sequence[float]
    duration: float
    waves: Optional[WaveParameters]
    uncertainty: Uncertainty
    gains: Dict[Law, Dict] = field(default_factory=dict)


def setpoint_scenario() -> Scenario:
    """Section 4.2: q_d = (pi/2, pi/2) from rest, still water, epsilon = 5, k = 0."""
    sign_gains = {'epsilon': 5.0, 'k3': 0.0}
    nrl_gains = {'k1': 3.0, 'k2': 6.0, 'k3': 0.0}
    return Scenario('setpoint', [Law.TDE_SMC, Law.TDE_NRLSMC],
                    HoldProfile((math.pi / 2, math.pi / 2)), (0.0, 0.0), 10.0, None,
                    Uncertainty(), {Law.TDE_SMC: sign_gains, Law.TDE_NRLSMC: nrl_gains})


def tracking_scenario() -> Scenario:
    """Section 4.3: Eq. 21 from q0 = (0.01, 0.01), waves and model uncertainty, 30 s."""
    sign_gains = {'epsilon': 5.0, 'k3': 3.0}  # "k = 3" for SMC and TDE-SMC
    nrl_gains = {'k1': 3.0, 'k2': 6.0, 'k3': 0.0}  # Table 3
    return Scenario('tracking', list(Law), SineProfile(), (0.01, 0.01), 30.0,
                    WaveParameters(), Uncertainty.paper(),
                    {Law.SMC: sign_gains, Law.TDE_SMC: sign_gains, Law.NRLSMC: nrl_gains,
                     Law.TDE_NRLSMC: nrl_gains})


SCENARIOS = {'setpoint': setpoint_scenario, 'tracking': tracking_scenario}


@dataclass
class RunResult:
    """Time series at the plant rate; arrays have shape (samples, joints)."""

    law: Law
    t: np.ndarray
    q_ref: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    s: np.ndarray
    config: ControllerConfig


def simulate(scenario: Scenario, law: Law, plant_dt: float = 0.001,
             control_period: Optional[float] = None, latency: float = 0.0,
             duration: Optional[float] = None, seed: Optional[int] = None,
             config: Optional[ControllerConfig] = None,
             quantise_counts: Optional[int] = None,
             arm_params: Optional[ArmParameters] = None,
             measured_torque: bool = False) -> RunResult:
    """Run one law on the scenario; the controller only sees measured q, qd and time."""
    duration = scenario.duration if duration is None else duration
    waves = None
    if scenario.waves is not None:
        wp = scenario.waves if seed is None else replace(scenario.waves, seed=seed)
        waves = WaveField(wp, grid_step=plant_dt / 2.0)
    params = arm_params or ArmParameters(uncertainty=scenario.uncertainty)
    arm = UnderwaterArm(params, waves)
    if config is None:
        config = ControllerConfig.create(2, law=law, **scenario.gains.get(law, {}))
    ctrl = SlidingModeController(config)
    period = plant_dt if control_period is None else control_period
    every = max(1, int(round(period / plant_dt)))
    lag = int(round(latency / plant_dt))
    n = int(round(duration / plant_dt))
    ref = scenario.reference
    state = (float(scenario.q0[0]), float(scenario.q0[1]), 0.0, 0.0)
    rows: List = []
    record = rows.append
    tau = (0.0, 0.0)
    pending: List = []  # (apply_at_step, torque) for the latency
    s_last = [0.0, 0.0]
    interval_sum = [0.0, 0.0]  # applied torque integrated since the last sample
    step = arm.step_applied
    saturate = arm.saturate
    control = ctrl.step
    sample = ref.sample
    finite = math.isfinite
    for k in range(n):
        t = k * plant_dt
        p, v, a = sample(t)
        if k % every == 0:
            q = (state[0], state[1])
            if quantise_counts:
                q = (quantise(q[0], quantise_counts), quantise(q[1], quantise_counts))
            measured = None
            if measured_torque and k:
                measured = [x / every for x in interval_sum]
            interval_sum = [0.0, 0.0]
            out = control(t, q, (state[2], state[3]), p, v, a, measured)
            s_last = out.s
            if lag:
                pending.append((k + lag, out.tau))
            else:
                tau = out.tau
        while pending and pending[0][0] <= k:
            tau = pending.pop(0)[1]
        applied = saturate(tau)
        interval_sum[0] += applied[0]
        interval_sum[1] += applied[1]
        record((t, p[0], p[1], state[0], state[1], applied[0], applied[1], s_last[0],
                s_last[1]))
        state = step(t, state, applied, plant_dt)
        if not finite(state[2] + state[3]):
            raise FloatingPointError(f'{law.value}: the simulation diverged at t={t:.3f} s')
    data = np.array(rows).reshape(-1, 9)
    t_arr, qr_arr, q_arr = data[:, 0], data[:, 1:3], data[:, 3:5]
    tau_arr, s_arr = data[:, 5:7], data[:, 7:9]
    return RunResult(law, t_arr, qr_arr, q_arr, tau_arr, s_arr, config)


STATE_FRAME_BYTES = 18  # protocol.py: STATE frame on the wire
COMMAND_FRAME_BYTES = 9  # protocol.py: COMMAND frame on the wire
HOST_COMPUTE_S = 0.0005  # driver + controller time between the two frames


def link_timing(baud: int) -> Dict:
    """Control period and sample-to-torque latency of the RS232 link at ``baud`` (8N1).

    State frames stream back to back, so a sample is one frame old when its last byte
    arrives; the command frame then takes its own wire time to reach the servos.
    """
    byte = 10.0 / baud
    period = STATE_FRAME_BYTES * byte
    return {'control_period': period,
            'latency': period + HOST_COMPUTE_S + COMMAND_FRAME_BYTES * byte,
            'measured_torque': True}


def result_metrics(run: RunResult) -> Dict:
    return metrics.summarise(run.t, run.q_ref, run.q, run.tau, JOINT_NAMES)


def rmse_floor(scenario: Scenario, c: float = 5.0) -> List[float]:
    """|e(0)| / sqrt(2 c T): no law with s(0) > 0 can do better while s reaches zero."""
    p, _, _ = scenario.reference.sample(0.0)
    return [abs(p[i] - scenario.q0[i]) / math.sqrt(2.0 * c * scenario.duration)
            for i in range(2)]


def compare(scenario: Scenario, laws: Optional[Sequence[Law]] = None, jobs: int = 0,
            **kwargs) -> Dict:
    """Run the laws (in ``jobs`` processes, 0 = one per core) and collect their metrics."""
    laws = list(laws or scenario.laws)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(laws)))
    if jobs > 1:
        with concurrent.futures.ProcessPoolExecutor(jobs) as pool:
            futures = {law: pool.submit(simulate, scenario, law, **kwargs) for law in laws}
            runs = {law: f.result() for law, f in futures.items()}
    else:
        runs = {law: simulate(scenario, law, **kwargs) for law in laws}
    out = {'scenario': scenario.name,
           'controllers': {law.label: result_metrics(run) for law, run in runs.items()},
           'rmse_floor_rad': rmse_floor(scenario)}
    return out, runs


def format_table(result: Dict) -> str:
    """Format the Tables 4-5 layout, ours beside the paper's where the paper has numbers."""
    lines = [f"scenario: {result['scenario']}"]
    paper = PAPER_TRACKING if result['scenario'] == 'tracking' else {}
    for j, jname in enumerate(JOINT_NAMES):
        lines.append(f'\n{jname}: {"controller":<11} {"rise [s]":>9} {"overshoot [rad]":>16} '
                     f'{"RMSE [rad]":>11}   paper: rise  overshoot  RMSE')
        for label, m in result['controllers'].items():
            jm = m['joints'][j]
            row = (f'{"":8}{label:<11} {jm["rise_time_s"]:9.3f} {jm["overshoot_rad"]:16.4f} '
                   f'{jm["rmse_rad"]:11.4f}')
            if label in paper:
                pr, po, pe = paper[label][j]
                row += f'   {pr:11.2f} {po:10.4f} {pe:7.4f}'
            lines.append(row)
    lines.append('\nsteady state (last 20 %):  torque pk-pk [N m]   mean [N m]   TV [N m/s]')
    for label, m in result['controllers'].items():
        pk = ' / '.join(f'{x:.4f}' for x in m['torque_pk_pk_steady_nm'])
        mean = ' / '.join(f'{x:.3f}' for x in m['torque_mean_steady_nm'])
        tv = ' / '.join(f'{x:.2f}' for x in m['torque_tv_steady_nm_per_s'])
        lines.append(f'  {label:<11} {pk:>22} {mean:>18} {tv:>16}')
    if result['scenario'] == 'tracking':
        floor = result['rmse_floor_rad']
        lines.append(f'\nRMSE floor |e(0)|/sqrt(2cT): {floor[0]:.4f} / {floor[1]:.4f} rad')
    else:
        lo, hi = PAPER_HOLDING_BAND_NM
        lines.append(f'\npaper: TDE-SMC joint-1 torque oscillates {lo}-{hi} N m '
                     f'(midpoint {(lo + hi) / 2:.2f}, {hi - lo:.2f} pk-pk)')
    return '\n'.join(lines)


def plot(scenario: Scenario, runs: Dict, outdir: str) -> List[str]:
    """Figures 3-7 as PNG files; returns their paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    os.makedirs(outdir, exist_ok=True)
    paths = []

    def save(fig, name):
        path = os.path.join(outdir, name)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)

    if scenario.name == 'setpoint':
        for law, fig_no in ((Law.TDE_SMC, 3), (Law.TDE_NRLSMC, 4)):
            if law not in runs:
                continue
            r = runs[law]
            fig, ax = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
            for j in range(2):
                ax[0, j].plot(r.t, r.tau[:, j], label=f'tau{j + 1}')
                ax[0, j].set_ylabel('torque [N m]')
                ax[1, j].plot(r.t, r.q_ref[:, j] - r.q[:, j], label=f'e{j + 1}', color='C1')
                ax[1, j].set_ylabel('error [rad]')
                ax[1, j].set_xlabel('time [s]')
                ax[0, j].set_title(f'joint {j + 1}')
                for a in ax[:, j]:
                    a.grid(True)
                    a.legend()
            fig.suptitle(f'Fig. {fig_no}: {law.label}, setpoint (pi/2, pi/2), no disturbance')
            save(fig, f'fig{fig_no}_{law.value}_setpoint.png')
        return paths
    if Law.TDE_NRLSMC in runs:
        r = runs[Law.TDE_NRLSMC]
        fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        for j in range(2):
            ax[j].plot(r.t, r.q_ref[:, j], 'k--', label='reference')
            ax[j].plot(r.t, r.q[:, j], label='TDE-NRLSMC')
            ax[j].set_ylabel(f'q{j + 1} [rad]')
            ax[j].grid(True)
            ax[j].legend()
        ax[1].set_xlabel('time [s]')
        fig.suptitle('Fig. 5: tracking with waves and model uncertainty')
        save(fig, 'fig5_tracking.png')
    for fig_no, what, ylabel, fname in ((6, 'e', 'error [rad]', 'fig6_errors.png'),
                                        (7, 'tau', 'torque [N m]', 'fig7_torques.png')):
        fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        for law, r in runs.items():
            data = r.q_ref - r.q if what == 'e' else r.tau
            for j in range(2):
                ax[j].plot(r.t, data[:, j], label=law.label, linewidth=0.8)
        for j in range(2):
            ax[j].set_ylabel(f'joint {j + 1} {ylabel}')
            ax[j].grid(True)
            ax[j].legend()
        ax[1].set_xlabel('time [s]')
        fig.suptitle(f'Fig. {fig_no}: {"tracking errors" if what == "e" else "control inputs"}'
                     ' of the four laws')
        save(fig, fname)
    return paths


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='uwmanip-sim', description=__doc__.split('\n')[0])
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
    c.add_argument('--jobs', type=int, default=0, help='worker processes (0 = one per core)')
    c.add_argument('--json', action='store_true', help='print one JSON object only')
    c.add_argument('--plot', metavar='DIR', help='write Figures 3-7 as PNGs into DIR')
    k = sub.add_parser('check', help='discrete-time stability check of the default gains')
    k.add_argument('--dt', type=float, required=True, help='control sample period [s]')
    k.add_argument('--latency', type=float, default=0.0,
                   help='sample-to-torque latency [s] (0.0286 for the 9600 bps link)')
    k.add_argument('--config', help='controller YAML (ros__parameters) to check')
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == 'check':
        cfg = ControllerConfig()
        if args.config:
            from uwmanip_control.core.params_file import \
                controller_config_from_yaml
            cfg = controller_config_from_yaml(args.config)
        findings = stability.check(cfg, args.dt, stability.ARM_INERTIA_BOUNDS, args.latency)
        for f in findings:
            print(f)
        return 1 if any(f.severity is stability.Severity.UNSTABLE for f in findings) else 0
    for name, value in (('dt', args.dt), ('duration', args.duration),
                        ('control-period', args.control_period)):
        if value is not None and not (math.isfinite(value) and value > 0.0):
            print(f'uwmanip-sim: --{name}={value} must be > 0', file=sys.stderr)
            return 2
    scenario = SCENARIOS[args.scenario]()
    laws = [Law(x) for x in args.law] if args.law else None
    extra = {}
    if args.link:
        extra = link_timing(args.link)
    if args.control_period:
        extra['control_period'] = args.control_period
    if args.config:
        from uwmanip_control.core.params_file import \
            controller_config_from_yaml
        base = controller_config_from_yaml(args.config)
        laws = laws or [base.law]
        if len(laws) != 1:
            print('uwmanip-sim: --config simulates one law; pass one --law', file=sys.stderr)
            return 2
        extra['config'] = base.updated(law=laws[0])
    result, runs = compare(scenario, laws, plant_dt=args.dt, duration=args.duration,
                           seed=args.seed, jobs=args.jobs, **extra)
    if args.link:
        timing = {k: v for k, v in extra.items() if k != 'config'}
        result['link'] = dict(baud=args.link, **timing)
    if args.plot:
        result['plots'] = plot(scenario, runs, args.plot)
    if args.json:
        print(json.dumps(result))
    else:
        print(format_table(result))
        for path in result.get('plots', []):
            print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
