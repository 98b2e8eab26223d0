"""``uwmanip-sim tune``: a gain set for the user's link, from the batched engine.  No rclpy.

The search (``tune``):

1. **Grid.** ``samples`` candidates drawn as a Latin hypercube over the gain box
   (per joint c, k1, k2, delta and Mbar, log-uniform; fin_form either; lead_time 0 or the
   link's latency; tde_lead_time 0 in half the sets, log-uniform over ``TDE_LEAD_BOX`` in
   the rest; reference_lead_time per joint log-uniform over ``PREVIEW_BOX`` in every set;
   alpha = 0.5 and k3 = 0 as in Table 3), plus the controller's default set
   (Table 3 with the elbow's Mbar 0.05) and, if given, the user's own set.
2. **Score.** Each candidate that the discrete-time check passes runs the tracking
   scenario (Section 4.3, waves and model uncertainty; or Section 5's, which adds the
   vehicle's sway: ``TRACKING_SCENARIOS``) and the Section 4.2 step (still water), in one
   batch, at the link's sample period and latency with the measured torque; those that
   meet every bound so far are then held at ``HOLDS`` (the holds are 4/5 of a set's
   simulated time).  A candidate is *feasible* when

   * the step's overshoot is at most ``max_overshoot`` [rad] on both joints,
   * the step's torque peak-to-peak after settling (its last 30 %) is at most
     ``max_chatter`` [N m] on both joints (setpoint chattering), and so is the torque of
     the arm held still at each of ``HOLD_POSES`` (still water, 40 s): where the
     shoulder's inertia is largest, since the step ends at (pi/2, pi/2), where it is
     least, and a set can hold still there yet swing in a limit cycle where it is largest;
     and at the step's end too, since a limit cycle there can take longer than the step's
     10 s to grow (40 s also lets a set the check passes with a slow-decay warning settle:
     the sway-tuned set needed about 30 s); and hanging down on the arm 10 % lighter
     (``LIGHTER_ARM``), where sets the check passes swung by 0.4-0.75 N m,
   * the torque stays within the actuator limits: at most ``max_saturation`` of the
     tracking run's control samples are clipped,
   * the discrete-time check passes (``core.stability.check``, per joint and with the
     joints coupled over the arm's inertia matrices: no UNSTABLE finding), and the coupled
     loop's slowest mode decays at ``min_decay`` [1/s] or faster: -ln(radius) / period
     (0.25 1/s: within 4 s; at 9600 bps a coupled pole radius of at most 0.9953).  Sets on
     the edge of the check (radius 0.9999) hold still on the nominal arm but, held 40 s at
     (pi/2, 0) with its inertia 10 % larger, an end of the range the check covers, swing
     by 1.8 N m pk-pk.
     And the check passes with ``latency_margin`` [s] more latency (6 ms,
     ``LOADED_LATENCY_MARGIN_S``): a set tuned without a margin tracked 0.042 / 0.035 rad
     on the serial chain, but 0.058 / 0.141 rad beside three busy processes (5.4 ms
     jitter); and sets with the TDE extrapolation tuned with a 2 ms margin went unstable
     there (3.3-6.5 ms jitter).

   Feasible candidates rank by the larger of RMSE_j / bar_j over the joints (the tracking
   RMSE against the bar, 0.035 / 0.025 rad by default).
3. **Refinement: an evolution strategy.**  From each of the best ``keep`` feasible grid
   sets, a (mu/mu_w, lambda) evolution strategy with rank-mu covariance adaptation
   (Hansen's CMA-ES without its evolution paths) over the logarithms of the ten gains
   (c, k1, k2, delta, Mbar per joint), of tde_lead_time where the start has it on
   (``LEAD_BOXES``; off, it stays off) and of the reference preview per joint where the
   start has one (``PREVIEW_BOX``); fin_form and lead_time stay the start's:

   * each generation draws ``refine`` sets x = m + sigma A z per start (z standard normal,
     A A^T = C), clipped to ``BOX``, and scores all starts' sets in one batch;
   * the best quarter (feasible sets by score, then infeasible ones by how many bounds they
     break) moves the mean m to their weighted mean (log-rank weights) and pulls C towards
     their steps: C = 0.8 C + 0.2 sum_i w_i y_i y_i^T, y = (x - m_old) / sigma;
   * sigma starts at ``ES_SIGMA0`` (a factor of 1.35 per gain) and shrinks by 0.97 a
     generation while at least a third of the draws are feasible, by 0.9 otherwise;
   * ``generations`` generations.  The winner is the best set ever scored.

   With ``min_decay`` 0, strategies from the earlier shipped sets and from either fin_form
   all ended at the same score, 1.200 (0.042 / 0.030 rad), each with a coupled pole radius
   within 1e-4 of 1: the optimum lies on the check's boundary, and with the margin on the
   margin's, so a better set needs a looser bound or a term outside the loop, not a
   longer search.  With the TDE extrapolation the check alone admits sets that meet the
   bar (0.031 / 0.022 rad), but they are unstable 1 ms late and swing off the nominal
   inertia; with a 2 ms margin its sets reached 0.038 / 0.027 rad and went unstable on the
   serial chain under load.  With
   the 6 ms margin only short extrapolations (4-6 ms) win.  The reference preview is
   outside the loop the check sees: with it the default search meets the bar with every
   margin (0.032 / 0.022 rad, ``config/serial_link.yaml``), without it it ended at
   1.47-1.61x the bar.
4. **Validation.** The winner runs the tracking scenario again on ``validate_seeds`` fresh
   wave seeds; the figures reported are their mean and worst.

Everything is seeded (``seed``): the same call finds the same set.
"""

from dataclasses import dataclass, field, replace
import math
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from uwmanip_control.core import hardware, stability
from uwmanip_control.core.reaching_law import FinForm
from uwmanip_control.core.sliding_mode import ControllerConfig, Law
from uwmanip_control.study import cli
from uwmanip_control.study.batch import BatchResult, run_batch, RunSpec
from uwmanip_control.study.loop import link_timing
from uwmanip_control.study.scenarios import (experiment_scenario, hold_scenario, Scenario,
                                             setpoint_scenario, tracking_scenario)
from uwmanip_driver.mock.plant import Uncertainty

# The box of the search, per joint: (low, high), sampled log-uniformly.
BOX: Dict[str, Tuple[Tuple[float, float], Tuple[float, float]]] = {
    'c': ((0.3, 10.0), (0.3, 10.0)),  # [1/s]
    'k1': ((0.01, 15.0), (0.01, 15.0)),  # [rad/s^2]
    'k2': ((0.2, 100.0), (0.2, 100.0)),  # [rad/s^2]
    'delta': ((0.005, 0.5), (0.005, 0.5)),  # [rad/s]
    'mbar': ((0.05, 1.2), (0.01, 0.25)),  # [kg m^2]
}
# tde_lead_time's box [s], log-uniform where it is on (half the grid; 0 = off for the rest).
TDE_LEAD_BOX = (0.002, 0.08)
# [s] the compensations the strategy moves, where the start has them on.  Not lead_time:
# the grid draws it 0 or the link's latency, and moving it too ended worse (the default
# search 1.116 against 1.097, six starts and 80 generations 1.110, at lead_time ~13 ms).
LEAD_BOXES = {'tde_lead_time': TDE_LEAD_BOX}
# reference_lead_time's box [s] per joint, log-uniform: the preview of the reference, on in
# every set of a compensated search (it is feedforward: the check, the step and the holds,
# whose references stand still, cannot see it; only the tracking can).
PREVIEW_BOX = (0.005, 0.5)
PROG = 'uwmanip-sim tune'
STEP_SETTLED_FRACTION = 0.3  # the step's last 30 % (3 s of 10 s) is "after settling"
WRITTEN_DIGITS = 5  # significant digits of every gain the search draws and writes
ES_SIGMA0 = 0.3  # the evolution strategy's first step, on the log gains
ES_SHRINK = (0.97, 0.9)  # sigma's factor a generation: a third feasible or more; fewer
ES_COVARIANCE_RATE = 0.2  # the rank-mu update's weight on the selected steps
# [rad] where a candidate must also hold still: joint 2 at 0 makes the shoulder's inertia
# largest (M11 = 2.05 kg m^2, the coupled check's worst case), hanging down and stretched out
# level (gravity's stiffness largest); and the step's end, where it is least, for 40 s: a
# limit cycle there can take longer to grow than the step's 10 s.
HOLD_POSES: Tuple[Tuple[float, float], ...] = ((0.0, 0.0), (math.pi / 2, 0.0),
                                               (math.pi / 2, math.pi / 2))
# The arm 10 % lighter than nominal, the low end of the inertia range the check covers.
# Hanging down on it, a set the check passes can still swing in a limit cycle: one default
# search's winner (seed 2, 1.071) by 0.43 N m pk-pk, the link set shipped before by 0.75.
LIGHTER_ARM = Uncertainty(d_m=-0.1)
# Every hold: (pose [rad], on the lighter arm).
HOLDS: Tuple[Tuple[Tuple[float, float], bool], ...] = tuple(
    (q, False) for q in HOLD_POSES) + (((0.0, 0.0), True),)
# [s] How much later the check must pass too: the jitter measured on the serial chain beside
# three busy processes (2.6-6.5 ms), three times the driver's latency p99 WARN bound.  With
# 2 ms, sets with the TDE extrapolation won (0.038 / 0.027 rad) and went unstable on the
# chain under that load; the check's radius rises 4x faster with latency with it.
LOADED_LATENCY_MARGIN_S = 3.0 * hardware.MAX_DRIVER_LATENCY_P99_MS * 1e-3
# The scenarios a set can be tuned to track (the step is always Section 4.2's).
TRACKING_SCENARIOS = {'tracking': tracking_scenario, 'experiment': experiment_scenario}


@dataclass
class Link:
    """The link a gain set is tuned for: sample period and sample-to-torque latency [s]."""

    control_period: float
    latency: float
    baud: Optional[int] = None

    @staticmethod
    def from_baud(baud: int) -> 'Link':
        t = link_timing(baud)
        return Link(t['control_period'], t['latency'], baud)

    def timing(self) -> Dict:
        """Return the RunSpec timing fields: TDE pairs the torque the servos report."""
        return {'control_period': self.control_period, 'latency': self.latency,
                'measured_torque': True}

    def describe(self) -> str:
        head = f'{self.baud} bps: ' if self.baud else ''
        return (f'{head}sample period {self.control_period * 1e3:.2f} ms, latency '
                f'{self.latency * 1e3:.1f} ms')


@dataclass
class Constraints:
    """The bounds a tuned set must meet (see the module docstring)."""

    max_chatter: float = 0.1  # [N m] step torque pk-pk after settling
    max_overshoot: float = 0.05  # [rad] Section 4.2 step
    max_saturation: float = 0.01  # share of tracking control samples clipped
    min_decay: float = 0.25  # [1/s] the coupled loop's slowest mode, when the check is on
    # [s] the check must pass this much later too: LOADED_LATENCY_MARGIN_S
    latency_margin: float = LOADED_LATENCY_MARGIN_S
    rmse_bar: Tuple[float, float] = (0.035, 0.025)  # [rad] ranking scale, and the bar
    check: bool = True  # the discrete-time check must pass


@dataclass
class Candidate:
    """One gain set and its figures; ``score`` = max_j RMSE_j / bar_j (inf: infeasible)."""

    config: ControllerConfig
    tracking: Optional[BatchResult] = None
    step: Optional[BatchResult] = None
    holds: List[BatchResult] = field(default_factory=list)  # one per HOLDS
    check: str = ''
    check_radius: float = math.nan
    feasible: bool = False
    score: float = math.inf
    why: List[str] = field(default_factory=list)

    def row(self) -> Dict:
        cfg = self.config
        out = {name: list(getattr(cfg, name)) for name in ('c', 'k1', 'k2', 'delta', 'mbar')}
        out['fin_form'] = cfg.fin_form.value
        out['lead_time'] = cfg.lead_time
        out['tde_lead_time'] = cfg.tde_lead_time
        out['reference_lead_time'] = list(cfg.reference_lead_time)
        out['law'] = cfg.law.value
        out['feasible'] = self.feasible
        out['score'] = self.score
        out['why_not'] = self.why
        if self.tracking is not None:
            out['tracking_rmse_rad'] = self.tracking.rmse
            out['tracking_saturated_share'] = self.tracking.saturated_share
        if self.step is not None:
            out['step_overshoot_rad'] = self.step.overshoot
            out['step_torque_pkpk_nm'] = self.step.torque_pkpk
        if self.holds:
            out['hold_torque_pkpk_nm'] = {hold_label(w): h.torque_pkpk
                                          for w, h in zip(HOLDS, self.holds)}
        out['check'] = self.check
        out['check_coupled_radius'] = self.check_radius
        return out


def _config(law: Law, values: Dict) -> ControllerConfig:
    return ControllerConfig.create(2, law=law, alpha=(0.5, 0.5), k3=(0.0, 0.0), **values)


def written(x: float) -> float:
    """Round a gain to ``WRITTEN_DIGITS`` significant digits, as the params file writes it.

    The search scores the gains it writes: a winner on a bound (the margin) stays on its
    side of it once written and loaded.
    """
    return float(f'{float(x):.{WRITTEN_DIGITS}g}')


def latin_hypercube(samples: int, dims: int, rng: np.random.Generator) -> np.ndarray:
    """Draw ``samples`` points in [0, 1)^dims, each dimension's strata 1/samples wide hit once."""
    strata = np.argsort(rng.random((dims, samples)), axis=1).T  # a permutation per dimension
    return (strata + rng.random((samples, dims))) / samples


def grid(law: Law, samples: int, seed: int, leads: Sequence[float] = (0.0,),
         tde_lead: bool = False, preview: bool = False) -> List[ControllerConfig]:
    """Draw ``samples`` gain sets, a Latin hypercube over ``BOX`` (log-uniform), seeded.

    fin_form takes either form, and lead_time each of ``leads`` [s], in equal shares.
    ``tde_lead``: tde_lead_time is 0 in half the sets, log-uniform over ``TDE_LEAD_BOX`` in
    the other half (else 0 in all).  ``preview``: reference_lead_time log-uniform over
    ``PREVIEW_BOX`` per joint in every set (else 0).
    """
    names = [(name, j) for name in BOX for j in range(2)]
    points = latin_hypercube(samples, len(names) + 2 + int(tde_lead) + 2 * int(preview),
                             np.random.default_rng(seed))
    lo_p, hi_p = np.log(PREVIEW_BOX)
    out = []
    lo_h, hi_h = np.log(TDE_LEAD_BOX)
    for p in points:
        values: Dict[str, List[float]] = {name: [0.0, 0.0] for name in BOX}
        for (name, j), x in zip(names, p):
            lo, hi = BOX[name][j]
            values[name][j] = written(math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo))))
        form = FinForm.PAPER if p[-2] < 0.5 else FinForm.CONTINUOUS
        lead = leads[min(int(p[-1] * len(leads)), len(leads) - 1)]
        h_lead = 0.0
        if tde_lead and p[len(names)] >= 0.5:
            h_lead = written(math.exp(lo_h + (2.0 * p[len(names)] - 1.0) * (hi_h - lo_h)))
        ahead = (0.0, 0.0)
        if preview:
            at = len(names) + int(tde_lead)
            ahead = tuple(written(math.exp(lo_p + x * (hi_p - lo_p))) for x in p[at:at + 2])
        out.append(_config(law, {**{k: tuple(v) for k, v in values.items()},
                                 'fin_form': form, 'lead_time': lead,
                                 'tde_lead_time': h_lead, 'reference_lead_time': ahead}))
    return out


GAINS = ('c', 'k1', 'k2', 'delta', 'mbar')  # the gains the strategy moves, per joint
LOG_BOX = np.log(np.array([BOX[name][j] for name in GAINS for j in range(2)]))  # (10, 2)


def _rank_key(cand: 'Candidate') -> Tuple[int, float]:
    """Order candidates for selection: feasible by score, then by how many bounds broken."""
    return (0, cand.score) if cand.feasible else (1, float(len(cand.why)))


class EvolutionStrategy:
    """The refinement's (mu/mu_w, lambda) strategy from one start (see the module docstring).

    Pure numpy, seeded through the generator given to ``ask``: x are the natural logarithms
    of ``GAINS`` per joint, in ``BOX``, then of tde_lead_time, in ``LEAD_BOXES``, where the
    start has it on (else it stays 0), then of both joints' reference_lead_time, in
    ``PREVIEW_BOX``, where the start has it on for either joint (else both stay 0; a
    joint's value below the box starts at its low end).  fin_form and lead_time stay the
    start's.
    """

    def __init__(self, start: ControllerConfig, population: int):
        if population < 2:
            raise ValueError(f'population={population} must be >= 2')
        self.start = start
        self.population = population
        x0 = [math.log(getattr(start, name)[j]) for name in GAINS for j in range(2)]
        self.leads = [name for name in LEAD_BOXES if getattr(start, name) > 0.0]
        x0 += [math.log(getattr(start, name)) for name in self.leads]
        self.preview = any(start.reference_lead_time)
        if self.preview:
            x0 += [math.log(max(r, PREVIEW_BOX[0])) for r in start.reference_lead_time]
        self.box = np.vstack([LOG_BOX] + [np.log(LEAD_BOXES[name]) for name in self.leads]
                             + [np.log(PREVIEW_BOX)] * (2 * int(self.preview)))
        self.mean = np.clip(np.array(x0), self.box[:, 0], self.box[:, 1])
        self.sigma = ES_SIGMA0
        self.cov = np.eye(len(self.mean))
        parents = max(2, population // 4)
        w = math.log(parents + 0.5) - np.log(np.arange(1, parents + 1))
        self.weights = w / w.sum()

    def ask(self, rng: np.random.Generator) -> np.ndarray:
        """Draw a generation: (population, 10 to 13) log gains, clipped to the box."""
        z = rng.standard_normal((self.population, len(self.mean)))
        xs = self.mean + self.sigma * z @ np.linalg.cholesky(self.cov).T
        return np.clip(xs, self.box[:, 0], self.box[:, 1])

    def configs(self, xs: np.ndarray) -> List[ControllerConfig]:
        """Return the gain sets of ``xs``: the start's, with its fin_form and lead_time."""
        out = []
        for x in xs:
            values = {name: (written(math.exp(x[2 * i])), written(math.exp(x[2 * i + 1])))
                      for i, name in enumerate(GAINS)}
            for j, name in enumerate(self.leads):
                values[name] = written(math.exp(x[2 * len(GAINS) + j]))
            if self.preview:
                values['reference_lead_time'] = tuple(written(math.exp(v)) for v in x[-2:])
            out.append(self.start.updated(**values))
        return out

    def tell(self, xs: np.ndarray, cands: Sequence['Candidate']) -> None:
        """Move the mean, the covariance and sigma by the scored generation ``cands``."""
        order = sorted(range(len(cands)), key=lambda i: _rank_key(cands[i]))
        y = (xs[order[:len(self.weights)]] - self.mean) / self.sigma
        self.mean = self.mean + self.sigma * self.weights @ y
        rate = ES_COVARIANCE_RATE
        cov = (1.0 - rate) * self.cov + rate * (y.T * self.weights) @ y
        self.cov = (cov + cov.T) / 2.0 + 1e-12 * np.eye(len(self.mean))
        feasible = sum(c.feasible for c in cands) / len(cands)
        self.sigma *= ES_SHRINK[0] if feasible >= 1.0 / 3.0 else ES_SHRINK[1]


def _check(cfg: ControllerConfig, link: Link, matrices, extra_latency: float = 0.0
           ) -> Tuple[str, float]:
    findings = stability.check(cfg, link.control_period, stability.ARM_INERTIA_BOUNDS,
                               link.latency + extra_latency, matrices)
    radius = next((f.value for f in findings if f.rule == 'tde_loop_coupled'), math.nan)
    return stability.worst(findings).value, radius


def score(configs: Sequence[ControllerConfig], link: Link, constraints: Constraints,
          duration: Optional[float] = None, seed: Optional[int] = None,
          matrices=None, scenario: Optional[Scenario] = None) -> List[Candidate]:
    """Check, run and rank ``configs`` (see the module docstring); in their order.

    The discrete-time check goes first (about 10 ms, twice with the latency margin): only the
    sets it passes are simulated.
    ``matrices``: the inertia matrices of the coupled check (default
    ``stability.arm_inertia_matrices()``).  ``scenario``: the tracking scenario (default
    Section 4.3's).
    """
    cands = [Candidate(cfg) for cfg in configs]
    if constraints.check:
        if matrices is None:
            matrices = stability.arm_inertia_matrices()
        for cand in cands:
            cand.check, cand.check_radius = _check(cand.config, link, matrices)
            if cand.check == stability.Severity.UNSTABLE.value:
                cand.why.append(f'check unstable (coupled radius {cand.check_radius:.4f})')
                continue
            decay = stability.decay_rate(cand.check_radius, link.control_period)
            if decay < constraints.min_decay:
                cand.why.append(f'slow decay {decay:.3f} 1/s (coupled radius '
                                f'{cand.check_radius:.4f})')
                continue
            if constraints.latency_margin > 0.0:
                late, radius = _check(cand.config, link, matrices, constraints.latency_margin)
                if late == stability.Severity.UNSTABLE.value:
                    cand.why.append(f'unstable {constraints.latency_margin * 1e3:g} ms late '
                                    f'(coupled radius {radius:.4f})')
    live = [c for c in cands if not c.why]
    timing = link.timing()
    track = run_batch(scenario or tracking_scenario(),
                      [RunSpec(config=c.config, seed=seed, **timing) for c in live],
                      duration=duration)
    steps = run_batch(setpoint_scenario(), [RunSpec(config=c.config, **timing) for c in live],
                      steady_fraction=STEP_SETTLED_FRACTION)
    for cand, tr, st in zip(live, track, steps):
        cand.tracking, cand.step = tr, st
        why = cand.why
        if tr.diverged or st.diverged:
            why.append('diverged')
            continue
        if max(st.overshoot) > constraints.max_overshoot:
            why.append(f'step overshoot {max(st.overshoot):.3f} rad')
        if max(st.torque_pkpk) > constraints.max_chatter:
            why.append(f'step chatter {max(st.torque_pkpk):.3f} N m')
        if max(tr.saturated_share) > constraints.max_saturation:
            why.append(f'saturated {max(tr.saturated_share):.1%}')
    # Only the sets that are feasible so far are held: the holds are 4/5 of a set's run.
    quiet = [c for c in live if not c.why]
    holds = [run_batch(hold_run(w), [RunSpec(config=c.config, **timing) for c in quiet],
                       steady_fraction=STEP_SETTLED_FRACTION) for w in HOLDS]
    for i, cand in enumerate(quiet):
        cand.holds = [h[i] for h in holds]
        if any(h.diverged for h in cand.holds):
            cand.why.append('diverged')
            continue
        for w, h in zip(HOLDS, cand.holds):
            if max(h.torque_pkpk) > constraints.max_chatter:
                cand.why.append(f'hold chatter {max(h.torque_pkpk):.3f} N m at '
                                f'{hold_label(w)}')
    for cand in live:
        cand.feasible = not cand.why
        if cand.feasible:
            cand.score = max(cand.tracking.rmse[j] / constraints.rmse_bar[j] for j in range(2))
    return cands


@dataclass
class TuneResult:
    """The winner with its validation, the ranked candidates and what the search cost."""

    link: Link
    law: Law
    scenario: str
    best: Optional[Candidate]
    ranked: List[Candidate]
    evaluated: int
    wall_s: float
    validation: Dict = field(default_factory=dict)

    @property
    def meets_bar(self) -> bool:
        """True when the winner's worst validated RMSE is within the bar on both joints."""
        return bool(self.validation) and all(self.validation['worst_rmse_rad'][j] <=
                                             self.validation['bar_rad'][j] for j in range(2))


def tune(link: Link, law: Law = Law.TDE_NRLSMC, constraints: Constraints = Constraints(),
         samples: int = 1024, keep: int = 2, refine: int = 48, seed: int = 1,
         generations: int = 40, validate_seeds: Sequence[int] = (101, 102, 103, 104),
         start: Optional[ControllerConfig] = None, compensate: bool = True,
         scenario: str = 'tracking') -> TuneResult:
    """Search for the gain set (see the module docstring).

    ``keep`` starts of the evolution strategy, ``refine`` sets a generation each,
    ``generations`` generations.
    ``compensate``: lead_time is searched too, 0 or the link's latency (half the grid each),
    and so are tde_lead_time and reference_lead_time (``grid``).
    ``scenario``: the name of the tracking scenario scored and validated
    (``TRACKING_SCENARIOS``).
    """
    t0 = time.perf_counter()
    tracking = TRACKING_SCENARIOS[scenario]()
    matrices = stability.arm_inertia_matrices()
    leads = (0.0, round(link.latency, 6)) if compensate else (0.0,)
    configs = grid(law, samples, seed, leads, tde_lead=compensate, preview=compensate) + [
        ControllerConfig.create(2, law=law)]
    if start is not None:
        configs.append(start.updated(law=law))
    pool = score(configs, link, constraints, matrices=matrices, scenario=tracking)
    evaluated = len(pool)
    starts = sorted((c for c in pool if c.feasible), key=lambda c: c.score)[:keep]
    strategies = [EvolutionStrategy(c.config, refine) for c in starts]
    rng = np.random.default_rng(seed)
    for _ in range(generations if strategies else 0):
        draws = [es.ask(rng) for es in strategies]
        scored = score([cfg for es, xs in zip(strategies, draws) for cfg in es.configs(xs)],
                       link, constraints, matrices=matrices, scenario=tracking)
        pool += scored
        evaluated += len(scored)
        for i, (es, xs) in enumerate(zip(strategies, draws)):
            es.tell(xs, scored[i * refine:(i + 1) * refine])
    ranked = sorted(pool, key=lambda c: c.score)
    winner = ranked[0] if ranked and ranked[0].feasible else None
    validation: Dict = {}
    if winner is not None:
        timing = link.timing()
        runs = run_batch(tracking, [RunSpec(config=winner.config, seed=s, **timing)
                                    for s in validate_seeds])
        rmse = np.array([r.rmse for r in runs])
        validation = {'seeds': list(validate_seeds), 'mean_rmse_rad': rmse.mean(0).tolist(),
                      'worst_rmse_rad': rmse.max(0).tolist(),
                      'bar_rad': list(constraints.rmse_bar),
                      'diverged': any(r.diverged for r in runs)}
    return TuneResult(link, law, scenario, winner, ranked, evaluated,
                      time.perf_counter() - t0, validation)


def _worst(holds: Sequence[BatchResult]) -> List[float]:
    """Return the largest hold torque pk-pk [N m] over the poses, per joint."""
    return [max(h.torque_pkpk[j] for h in holds) for j in range(2)]


def hold_run(hold: Tuple[Tuple[float, float], bool]) -> Scenario:
    """Return the scenario of one of ``HOLDS``: hold_scenario, on the lighter arm if so."""
    q, lighter = hold
    scenario = hold_scenario(q)
    return replace(scenario, uncertainty=LIGHTER_ARM) if lighter else scenario


def hold_label(hold: Tuple[Tuple[float, float], bool]) -> str:
    """Name one of ``HOLDS`` as the table, the JSON and the why-not do."""
    q, lighter = hold
    return pose_label(q) + (' on the arm 10 % lighter' if lighter else '')


def pose_label(q: Sequence[float]) -> str:
    """Format a hold pose as in the table, the JSON and the why-not: 'q = (0, 1.571) rad'."""
    return 'q = (' + ', '.join(f'{x:.4g}' for x in q) + ') rad'


def _fmt(values: Sequence[float], digits: int = 4) -> str:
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
        f'#   tracking RMSE {_fmt(tr.rmse)} rad (search seed), on seeds {v["seeds"]}: mean '
        f'{_fmt(v["mean_rmse_rad"])}, worst {_fmt(v["worst_rmse_rad"])} rad',
        f'#   Section 4.2 step: overshoot {_fmt(st.overshoot)} rad, torque pk-pk after '
        f'settling {_fmt(st.torque_pkpk)} N m',
        '#   held still in still water, torque pk-pk after settling: ' + '; '.join(
            f'{_fmt(h.torque_pkpk)} N m at {hold_label(w)}'
            for w, h in zip(HOLDS, best.holds)),
        f'#   saturated share (tracking) {_fmt(tr.saturated_share)}; discrete-time check: '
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
                   f'{cfg.tde_lead_time:g} | {_fmt(cfg.reference_lead_time, 3)} | '
                   f'{_fmt(cfg.c, 3)} | '
                   f'{_fmt(cfg.k1, 3)} | '
                   f'{_fmt(cfg.k2, 3)} | {_fmt(cfg.delta, 3)} | {_fmt(cfg.mbar, 3)} | '
                   f'{_fmt(c.tracking.rmse) if c.tracking else "-"} | '
                   f'{_fmt(c.step.overshoot, 3) if c.step else "-"} | '
                   f'{_fmt(c.step.torque_pkpk, 3) if c.step else "-"} | '
                   f'{_fmt(_worst(c.holds), 3) if c.holds else "-"} | {c.check or "-"} | '
                   + (f'{c.score:.3f}' if c.feasible else '; '.join(c.why)) + ' |')
    return '\n'.join(out)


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
            print(f'winner on fresh seeds {v["seeds"]}: RMSE mean {_fmt(v["mean_rmse_rad"])}, '
                  f'worst {_fmt(v["worst_rmse_rad"])} rad; bar {_fmt(v["bar_rad"])}: '
                  + ('met' if result.meets_bar else 'NOT met'))
            if args.output:
                print(f'wrote {args.output}')
        else:
            print('no gain set meets the constraints')
    return 0 if result.best is not None else 1
