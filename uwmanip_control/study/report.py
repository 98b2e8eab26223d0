"""The study's report: the Tables 4-5 layout and Figures 3-7.  No rclpy."""

import os
from typing import Dict, List

from uwmanip_control.core.sliding_mode import Law
from uwmanip_control.study.scenarios import (JOINT_NAMES, PAPER_EXPERIMENT, PAPER_HOLDING_BAND_NM,
                                             PAPER_TRACKING,
                                             Scenario)


def format_table(result: Dict) -> str:
    """Format the Tables 4-5 layout, ours beside the paper's where the paper has numbers."""
    lines = [f"scenario: {result['scenario']}"]
    paper = PAPER_TRACKING if result['scenario'] == 'tracking' else {}
    experiment = result['scenario'] == 'experiment'
    for j, jname in enumerate(JOINT_NAMES):
        lines.append(f'\n{jname}: {"controller":<11} {"rise [s]":>9} {"overshoot [rad]":>16} '
                     f'{"RMSE [rad]":>11}   '
                     + ('paper, Table 6: RMSE' if experiment else 'paper: rise  overshoot  RMSE'))
        for label, m in result['controllers'].items():
            jm = m['joints'][j]
            row = (f'{"":8}{label:<11} {jm["rise_time_s"]:9.3f} {jm["overshoot_rad"]:16.4f} '
                   f'{jm["rmse_rad"]:11.4f}')
            if label in paper:
                pr, po, pe = paper[label][j]
                row += f'   {pr:11.2f} {po:10.4f} {pe:7.4f}'
            if experiment and label in PAPER_EXPERIMENT:
                row += f'   {PAPER_EXPERIMENT[label][j]:20.4f}'
            lines.append(row)
    lines.append('\nsteady state (last 20 %):  torque pk-pk [N m]   mean [N m]   TV [N m/s]')
    for label, m in result['controllers'].items():
        pk = ' / '.join(f'{x:.4f}' for x in m['torque_pk_pk_steady_nm'])
        mean = ' / '.join(f'{x:.3f}' for x in m['torque_mean_steady_nm'])
        tv = ' / '.join(f'{x:.2f}' for x in m['torque_tv_steady_nm_per_s'])
        lines.append(f'  {label:<11} {pk:>22} {mean:>18} {tv:>16}')
    if result['scenario'] in ('tracking', 'experiment'):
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
