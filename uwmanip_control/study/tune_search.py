"""The search of ``uwmanip-sim tune``: a gain set for the user's link.  No rclpy.

The feasibility and the score of a set are ``tune_scoring``'s, the params file it writes
``tune_output``'s, the command line ``tune``'s.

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


from dataclasses import dataclass, field
import math
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from uwmanip_control.core import stability
from uwmanip_control.core.reaching_law import FinForm
from uwmanip_control.core.sliding_mode import ControllerConfig, Law
from uwmanip_control.study.batch import run_batch, RunSpec
from uwmanip_control.study.loop import Link
from uwmanip_control.study.tune_scoring import (Candidate, Constraints, GAINS, score,
                                                TRACKING_SCENARIOS)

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
WRITTEN_DIGITS = 5  # significant digits of every gain the search draws and writes
ES_SIGMA0 = 0.3  # the evolution strategy's first step, on the log gains
ES_SHRINK = (0.97, 0.9)  # sigma's factor a generation: a third feasible or more; fewer
ES_COVARIANCE_RATE = 0.2  # the rank-mu update's weight on the selected steps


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
