"""The study's simulation loop: plant + one law at 1 ms, with the link's rate and latency.

The plant is integrated by RK4 at ``plant_dt`` (1 ms); the controller samples every
``control_period`` (a whole number of plant steps, 1 ms by default, 18.75 ms for a 9600 bps
link) and its torque is applied ``latency`` later, held constant (zero-order hold).  No
rclpy.
"""

import concurrent.futures
from dataclasses import dataclass, replace
import math
import os
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from uwmanip_control.core import metrics
from uwmanip_control.core.reaching_law import FinForm
from uwmanip_control.core.sliding_mode import (ControllerConfig, Law, law_leads,
                                               SlidingModeController)
from uwmanip_control.core.trajectory import previewed
from uwmanip_control.study.scenarios import JOINT_NAMES, rmse_floor, Scenario
from uwmanip_driver.link import protocol
from uwmanip_driver.mock.plant import ArmParameters, quantise, UnderwaterArm
from uwmanip_driver.mock.waves import SwayField, WaveField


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

    @staticmethod
    def from_rows(law: Law, rows, config: ControllerConfig) -> 'RunResult':
        """Build from rows of (t, p1, p2, q1, q2, tau1, tau2, s1, s2), as the loops record."""
        data = np.asarray(rows, dtype=np.float64).reshape(-1, 9)
        return RunResult(law, data[:, 0], data[:, 1:3], data[:, 3:5], data[:, 5:7],
                         data[:, 7:9], config)


def timing_steps(plant_dt: float, control_period: Optional[float], latency: float,
                 duration: float) -> Tuple[int, int, int]:
    """(plant steps per control sample, latency [plant steps], plant steps in the run)."""
    period = plant_dt if control_period is None else control_period
    return (max(1, int(round(period / plant_dt))), int(round(latency / plant_dt)),
            int(round(duration / plant_dt)))


def default_config(scenario: Scenario, law: Law) -> ControllerConfig:
    """Return the scenario's gains for ``law``, the rest at the controller's defaults."""
    return ControllerConfig.create(2, law=law, **scenario.gains.get(law, {}))


def prepare(scenario: Scenario, law: Law, plant_dt: float, duration: Optional[float],
            seed: Optional[int], config: Optional[ControllerConfig],
            arm_params: Optional[ArmParameters], fin_form: Optional[FinForm] = None
            ) -> Tuple[int, UnderwaterArm, ControllerConfig, Optional[WaveField]]:
    """Return a run's length [plant steps], plant, validated law and wave field.

    ``config`` None: the scenario's gains for ``law``; ``fin_form`` replaces the form of fin;
    ``seed`` the waves' phases.  Both engines start from it (``simulate``, ``engine.run``).
    """
    duration = scenario.duration if duration is None else duration
    waves = None
    if scenario.waves is not None:
        wp = scenario.waves if seed is None else replace(scenario.waves, seed=seed)
        waves = WaveField(wp, grid_step=plant_dt / 2.0)
    params = arm_params or ArmParameters(uncertainty=scenario.uncertainty)
    sway = SwayField(scenario.sway, grid_step=plant_dt / 2.0) if scenario.sway else None
    arm = UnderwaterArm(params, waves, sway)
    if config is None:
        config = default_config(scenario, law)
    if fin_form is not None:
        config = config.updated(fin_form=fin_form)
    return int(round(duration / plant_dt)), arm, config.validated(), waves


def simulate(scenario: Scenario, law: Law, plant_dt: float = 0.001,
             control_period: Optional[float] = None, latency: float = 0.0,
             duration: Optional[float] = None, seed: Optional[int] = None,
             config: Optional[ControllerConfig] = None,
             quantise_counts: Optional[int] = None,
             arm_params: Optional[ArmParameters] = None,
             measured_torque: bool = False, fin_form: Optional[FinForm] = None) -> RunResult:
    """Run one law on the scenario; the controller only sees measured q, qd and time.

    ``config`` None: the scenario's gains for ``law``; ``fin_form`` replaces the form of fin.
    """
    n, arm, config, waves = prepare(scenario, law, plant_dt, duration, seed, config,
                                    arm_params, fin_form)
    duration = n * plant_dt
    ctrl = SlidingModeController(config)
    every, lag, n = timing_steps(plant_dt, control_period, latency, duration)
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
    leads = law_leads(config)
    preview = any(leads)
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
            if preview:  # latency compensation and preview: joint i's at t + leads[i]
                pc, vc, ac = previewed(sample, t, leads)
                out = control(t, q, (state[2], state[3]), pc, vc, ac, measured)
            else:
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
    return RunResult.from_rows(law, rows, config)


STATE_FRAME_BYTES = protocol.frame_bytes(protocol.FrameType.STATE)  # 18 on the wire
COMMAND_FRAME_BYTES = protocol.frame_bytes(protocol.FrameType.COMMAND)  # 9
HOST_COMPUTE_S = 0.0005  # driver + controller time between the two frames


@dataclass(frozen=True)
class Link:
    """The link between the host and the servos: sample period and sample-to-torque latency.

    control_period [s], latency [s]; ``baud`` when they are the RS232 link's (``from_baud``).
    The one model of the link for every study tool.
    """

    control_period: float
    latency: float
    baud: Optional[int] = None

    @staticmethod
    def from_baud(baud: int) -> 'Link':
        """Return the RS232 link at ``baud`` (8N1).

        State frames stream back to back, so a sample is one frame old when its last byte
        arrives; the command frame then takes its own wire time to reach the servos.
        """
        period = protocol.frame_time(protocol.FrameType.STATE, baud)
        return Link(period, period + HOST_COMPUTE_S
                    + protocol.frame_time(protocol.FrameType.COMMAND, baud), baud)

    def timing(self) -> Dict:
        """Return the run's timing arguments; TDE pairs the torque the servos report."""
        return {'control_period': self.control_period, 'latency': self.latency,
                'measured_torque': True}

    def describe(self) -> str:
        head = f'{self.baud} bps: ' if self.baud else ''
        return (f'{head}sample period {self.control_period * 1e3:.2f} ms, latency '
                f'{self.latency * 1e3:.1f} ms')


def result_metrics(run: RunResult) -> Dict:
    return metrics.summarise(run.t, run.q_ref, run.q, run.tau, JOINT_NAMES)


def compare(scenario: Scenario, laws: Optional[Sequence[Law]] = None, jobs: int = 0,
            **kwargs) -> Tuple[Dict, Dict[Law, RunResult]]:
    """Run the laws on the fast engine; (metrics, runs by law).

    Compiled (numba), the laws run one after the other in this process; as plain Python
    they run in ``jobs`` processes (0 = one per core).
    """
    from uwmanip_control.study import engine  # it builds on this module
    laws = list(laws or scenario.laws)
    jobs = 1 if engine.JIT else max(1, min(jobs or os.cpu_count() or 1, len(laws)))
    if jobs > 1:
        with concurrent.futures.ProcessPoolExecutor(jobs) as pool:
            futures = {law: pool.submit(engine.run, scenario, law, **kwargs) for law in laws}
            runs = {law: f.result() for law, f in futures.items()}
    else:
        runs = {law: engine.run(scenario, law, **kwargs) for law in laws}
    out = {'scenario': scenario.name,
           'controllers': {law.label: result_metrics(run) for law, run in runs.items()},
           'rmse_floor_rad': rmse_floor(scenario)}
    return out, runs
