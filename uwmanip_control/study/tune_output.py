"""What ``uwmanip-sim tune`` writes: the winner as a params file, the ranked table.  No rclpy."""

from typing import Sequence

from uwmanip_control.study.tune_scoring import hold_label, HOLDS, worst_hold
from uwmanip_control.study.tune_search import TuneResult, written


def fmt_values(values: Sequence[float], digits: int = 4) -> str:
    return '[' + ', '.join(f'{float(x):.{digits}g}' for x in values) + ']'


def params_yaml(result: TuneResult, command: str, path: str = 'my_link.yaml') -> str:
    """Write the winner as a controller params file, its figures as comments.

    ``path``: where the file goes, for its "load with" line.
    """
    best = result.best
    if best is None:
        raise ValueError('no feasible gain set')
    cfg, v = best.config, result.validation
    tr, st = best.tracking, best.step
    preview = cfg.reference_lead_time
    lines = [
        f'# Controller gains tuned for the link: {result.link.describe()}.',
        f'# Found by: {command}',
        f'# ({result.evaluated} candidates in {result.wall_s:.0f} s, batched engine).',
        '# Figures in the link simulation (uwmanip-sim, waves and model uncertainty'
        + (", Section 5's scenario with the vehicle's sway" if result.scenario == 'experiment'
           else '') + '):',
        f'#   tracking RMSE {fmt_values(tr.rmse)} rad (search seed), on seeds {v["seeds"]}: mean '
        f'{fmt_values(v["mean_rmse_rad"])}, worst {fmt_values(v["worst_rmse_rad"])} rad',
        f'#   Section 4.2 step: overshoot {fmt_values(st.overshoot)} rad, torque pk-pk after '
        f'settling {fmt_values(st.torque_pkpk)} N m',
        '#   held still in still water, torque pk-pk after settling: ' + '; '.join(
            f'{fmt_values(h.torque_pkpk)} N m at {hold_label(w)}'
            for w, h in zip(HOLDS, best.holds)),
        f'#   saturated share (tracking) {fmt_values(tr.saturated_share)}; discrete-time check: '
        f'{best.check} (coupled pole radius {best.check_radius:.4f})',
        '# Load with:',
        f'#   ros2 run uwmanip controller --ros-args --params-file {path}',
        '/**/controller:',
        '  ros__parameters:',
        f'    law: {cfg.law.value}',
    ]
    for name, unit in (('c', '1/s'), ('k1', 'rad/s^2'), ('k2', 'rad/s^2'), ('k3', '1/s^2'),
                       ('alpha', '-'), ('delta', 'rad/s'), ('mbar', 'kg m^2')):
        vals = ', '.join(repr(written(x)) for x in getattr(cfg, name))
        lines.append(f'    {name}: [{vals}]'.ljust(40) + f'# [{unit}]')
    lines += [
        f'    fin_form: {cfg.fin_form.value}',
        f'    lead_time: {cfg.lead_time!r}' + ('              # [s] latency compensation'
                                               if cfg.lead_time else '  # [s] no latency '
                                               'compensation'),
        f'    tde_lead_time: {cfg.tde_lead_time!r}' + (
            '          # [s] TDE estimate carried ahead' if cfg.tde_lead_time
            else '  # [s] no TDE extrapolation'),
        (f'    reference_lead_time: [{", ".join(repr(written(x)) for x in preview)}] '
         ).ljust(40) + ('# [s] reference preview' if any(preview)
                        else '# [s] no reference preview'),
        '    tde_torque_source: effort  # the driver reports the torque applied over each '
        'interval',
        '    feedback_timeout: 0.2      # [s] ~10 state frames',
        f'    check_latency: {round(result.link.latency, 4)}    # [s] sample to torque on the '
        "link, for the diagnostics' check",
    ]
    return '\n'.join(lines) + '\n'


def table(result: TuneResult, top: int = 10) -> str:
    """Format the best ``top`` candidates as a Markdown table."""
    head = ('| # | fin_form | lead [s] | TDE lead [s] | preview [s] | c | k1 | k2 | delta | '
            'Mbar | RMSE [rad] | step overshoot [rad] | step pk-pk [N m] | hold pk-pk [N m] | '
            'check | score |')
    out = [head, '|' + '---|' * 16]
    for i, c in enumerate(result.ranked[:top], 1):
        cfg = c.config
        out.append(f'| {i} | {cfg.fin_form.value} | {cfg.lead_time:g} | '
                   f'{cfg.tde_lead_time:g} | {fmt_values(cfg.reference_lead_time, 3)} | '
                   f'{fmt_values(cfg.c, 3)} | '
                   f'{fmt_values(cfg.k1, 3)} | '
                   f'{fmt_values(cfg.k2, 3)} | {fmt_values(cfg.delta, 3)} | '
                   f'{fmt_values(cfg.mbar, 3)} | '
                   f'{fmt_values(c.tracking.rmse) if c.tracking else "-"} | '
                   f'{fmt_values(c.step.overshoot, 3) if c.step else "-"} | '
                   f'{fmt_values(c.step.torque_pkpk, 3) if c.step else "-"} | '
                   f'{fmt_values(worst_hold(c.holds), 3) if c.holds else "-"} | '
                   f'{c.check or "-"} | '
                   + (f'{c.score:.3f}' if c.feasible else '; '.join(c.why)) + ' |')
    return '\n'.join(out)
