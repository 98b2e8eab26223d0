"""Whether a gain set is feasible on a link, and its score: ``tune_search``'s step 2.  No rclpy.

A set runs the tracking scenario and the Section 4.2 step in one batch, at the link's sample
period and latency; those meeting every bound so far are held still at ``HOLDS``.  The
bounds are ``Constraints``; the score is the larger of RMSE_j / bar_j (``Candidate``).
"""

from dataclasses import dataclass, field, replace
import math
from typing import Dict, List, Optional, Sequence, Tuple

from uwmanip_control.core import hardware, stability
from uwmanip_control.core.sliding_mode import ControllerConfig
from uwmanip_control.study.batch import BatchResult, run_batch, RunSpec
from uwmanip_control.study.loop import Link
from uwmanip_control.study.scenarios import (experiment_scenario, hold_scenario, Scenario,
                                             setpoint_scenario, tracking_scenario)
from uwmanip_driver.mock.plant import Uncertainty

GAINS = ('c', 'k1', 'k2', 'delta', 'mbar')  # the gains a set is told by (and searched), per joint
STEP_SETTLED_FRACTION = 0.3  # the step's last 30 % (3 s of 10 s) is "after settling"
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
        out = {name: list(getattr(cfg, name)) for name in GAINS}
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


def worst_hold(holds: Sequence[BatchResult]) -> List[float]:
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
