"""The batched study engine: many independent runs of one scenario at once.  No rclpy.

Each run has its own law and gains, wave seed and sea state, model uncertainty and link
timing (``RunSpec``); they share the scenario's reference, start and duration.  Every run is
``engine._loop``, the single-run engine's own arithmetic, so a batch equals the runs made one
by one (``test_engine.py`` holds it to 1e-9 rad); with numba the runs are spread over the
cores (``engine.run_many``), and the wave table of each distinct sea state is built once.

Per run the batch returns the figures the searches need (``BatchResult``), computed at the
plant rate inside the loop, and, with ``record=True``, the whole time series.
"""

from dataclasses import dataclass, replace
import math
from typing import Dict, List, Optional, Sequence

import numpy as np

from uwmanip_control.core.sliding_mode import ControllerConfig, Law, law_leads
from uwmanip_control.study import engine
from uwmanip_control.study.engine import JIT, N_STATS, run_many, Stats
from uwmanip_control.study.loop import default_config, Link, RunResult, timing_steps
from uwmanip_control.study.scenarios import Scenario
from uwmanip_driver.mock.plant import ArmParameters, Uncertainty, UnderwaterArm
from uwmanip_driver.mock.waves import SwayField, WaveField, WaveParameters


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch.  None takes the scenario's own value.

    config: the law and gains (None: the scenario's gains for ``law``); seed: wave phases;
    waves: the sea state (replaces the scenario's, seed included unless ``seed`` is set);
    uncertainty: the true plant against the nominal; baud: the RS232 link (None: control
    and torque at every plant step, as at 1 kHz); control_period [s], latency [s] and
    measured_torque (TDE pairs the torque the servos report) override the link's.
    """

    law: Law = Law.TDE_NRLSMC
    config: Optional[ControllerConfig] = None
    seed: Optional[int] = None
    waves: Optional[WaveParameters] = None
    uncertainty: Optional[Uncertainty] = None
    baud: Optional[int] = None
    control_period: Optional[float] = None
    latency: Optional[float] = None
    measured_torque: Optional[bool] = None

    def timing(self) -> Dict:
        """control_period [s], latency [s] and measured_torque of this run."""
        out = Link.from_baud(self.baud).timing() if self.baud else {
            'control_period': None, 'latency': 0.0, 'measured_torque': False}
        if self.control_period is not None:
            out['control_period'] = self.control_period
        if self.latency is not None:
            out['latency'] = self.latency
        if self.measured_torque is not None:
            out['measured_torque'] = self.measured_torque
        return out


@dataclass
class BatchResult:
    """The figures of one run, per joint [joint1, joint2].

    rmse [rad] from ``from_time`` on; steady_error [rad]: mean |e| over the steady state (the
    last ``steady_fraction``); torque_pkpk [N m]: applied torque peak-to-peak over the
    steady state; overshoot [rad] (core.metrics.overshoot); saturated_share: the share of
    control samples whose command was clipped; diverged: the run blew up (figures NaN).
    """

    spec: RunSpec
    config: ControllerConfig
    rmse: List[float]
    steady_error: List[float]
    torque_pkpk: List[float]
    overshoot: List[float]
    saturated_share: List[float]
    diverged: bool
    run: Optional[RunResult] = None

    def as_dict(self) -> Dict:
        return {'law': self.config.law.value, 'rmse_rad': self.rmse,
                'steady_error_rad': self.steady_error, 'torque_pkpk_nm': self.torque_pkpk,
                'overshoot_rad': self.overshoot, 'saturated_share': self.saturated_share,
                'diverged': self.diverged}


def run_batch(scenario: Scenario, specs: Sequence[RunSpec], plant_dt: float = 0.001,
              duration: Optional[float] = None, from_time: float = 0.0,
              steady_fraction: float = 0.2, quantise_counts: Optional[int] = None,
              record: bool = False) -> List[BatchResult]:
    """Run every spec on the scenario; the figures of each, in order."""
    if not specs:
        return []
    duration = scenario.duration if duration is None else duration
    n = int(round(duration / plant_dt))
    if n < 1:
        raise ValueError(f'duration {duration} s is shorter than one plant step')
    sway = SwayField(scenario.sway, grid_step=plant_dt / 2.0) if scenario.sway else None
    fields: Dict[Optional[WaveParameters], int] = {}  # each sea state's table, built once
    tables: List = []
    plants: Dict[Uncertainty, object] = {}  # each model error's plant constants, once
    pks, gs, field, everys, lags, measured, configs = [], [], [], [], [], [], []
    for spec in specs:
        wp = spec.waves if spec.waves is not None else scenario.waves
        if wp is not None and spec.seed is not None:
            wp = replace(wp, seed=spec.seed)
        if wp not in fields:
            fields[wp] = len(tables)
            waves = None if wp is None else WaveField(wp, grid_step=plant_dt / 2.0)
            tables.append(engine.wave_table(waves, n, sway))
        field.append(fields[wp])
        unc = spec.uncertainty if spec.uncertainty is not None else scenario.uncertainty
        if unc not in plants:
            plants[unc] = UnderwaterArm(ArmParameters(uncertainty=unc)).constants
        pks.append(plants[unc])
        cfg = (spec.config or default_config(scenario, spec.law)).validated()
        configs.append(cfg)
        gs.append(engine.law_record(cfg))
        timing = spec.timing()
        every, lag, _ = timing_steps(plant_dt, timing['control_period'], timing['latency'],
                                     duration)
        everys.append(every)
        lags.append(lag)
        measured.append(bool(timing['measured_torque']))
    ref = engine.reference_table(scenario.reference, n, plant_dt)
    tables_by_leads: Dict[tuple, int] = {}
    refcs: List = []
    lead_idx = []
    for cfg in configs:  # the reference each law reads (law_leads), each table once
        leads = law_leads(cfg)
        if leads not in tables_by_leads:
            tables_by_leads[leads] = len(refcs)
            refcs.append(engine.reference_table(scenario.reference, n, plant_dt, leads)
                         if any(leads) else ref)
        lead_idx.append(tables_by_leads[leads])
    from_k = max(0, min(n - 1, int(round(from_time / plant_dt))))
    steady_k = max(0, min(n - 1, int(round(n * (1.0 - steady_fraction)))))
    count = len(specs)
    q01, q02 = float(scenario.q0[0]), float(scenario.q0[1])
    counts = int(quantise_counts or 0)
    if JIT:
        rows = np.zeros((count if record else 1, n if record else 1, 9))
        stats = np.zeros((count, N_STATS))
        run_many(engine.records(pks), engine.records(gs), ref, np.asarray(refcs),
                 np.asarray(lead_idx, dtype=np.int64), np.asarray(tables),
                 np.asarray(field, dtype=np.int64), q01, q02, n, plant_dt,
                 np.asarray(everys, dtype=np.int64), np.asarray(lags, dtype=np.int64), counts,
                 np.asarray(measured), rows, record, from_k, steady_k, stats)
    else:
        rows = [[[0.0] * 9 for _ in range(n if record else 1)]
                for _ in range(count if record else 1)]
        stats = [[0.0] * N_STATS for _ in range(count)]
        run_many(pks, gs, ref, refcs, lead_idx, tables, field, q01, q02, n, plant_dt, everys,
                 lags, counts, measured, rows, record, from_k, steady_k, stats)
    out = []
    for r, spec in enumerate(specs):
        st = [float(x) for x in stats[r]]
        run = None
        if record:
            run = RunResult.from_rows(configs[r].law, rows[r], configs[r])
        out.append(_result(spec, configs[r], st, everys[r], n, run))
    return out


def _result(spec: RunSpec, cfg: ControllerConfig, st: List[float], every: int, n: int,
            run: Optional[RunResult]) -> BatchResult:
    diverged = st[Stats.DIVERGED] >= 0.0
    nan = [math.nan, math.nan]
    if diverged:
        return BatchResult(spec, cfg, nan, nan, nan, nan, nan, True, run)
    samples = -(-n // every)
    n_rmse, n_ss = max(st[Stats.N_RMSE], 1.0), max(st[Stats.N_SS], 1.0)
    return BatchResult(
        spec, cfg,
        rmse=[math.sqrt(st[Stats.SUM_E2 + j] / n_rmse) for j in range(2)],
        steady_error=[st[Stats.SUM_ABS_E_SS + j] / n_ss for j in range(2)],
        torque_pkpk=[st[Stats.TAU_MAX + j] - st[Stats.TAU_MIN + j] for j in range(2)],
        overshoot=[st[Stats.OVERSHOOT + j] for j in range(2)],
        saturated_share=[st[Stats.SAT + j] / samples for j in range(2)],
        diverged=False, run=run)


__all__: Sequence[str] = ('BatchResult', 'run_batch', 'RunSpec')
