"""uwmanip-sim tune and sweep, and the coupled discrete-time check against the simulation."""

from dataclasses import replace
import json
import math

import numpy as np
import pytest

from uwmanip_control.core import stability
from uwmanip_control.core.reaching_law import FinForm
from uwmanip_control.core.sliding_mode import ControllerConfig, Law
from uwmanip_control.core.trajectory import HoldProfile
from uwmanip_control.study import loop, sim, sweep, tune_output, tune_scoring, tune_search
from uwmanip_control.study.batch import run_batch, RunSpec
from uwmanip_control.study.scenarios import Scenario
from uwmanip_control.supervision.controller_params import from_yaml
from uwmanip_driver.mock.plant import ArmParameters, Uncertainty, UnderwaterArm

LINK = loop.Link.from_baud(9600)


def _hold_straight_elbow() -> Scenario:
    """Hold at q = (0.3, 0) from a 0.05 rad offset, still water: the elbow is straight."""
    return Scenario('hold', [Law.TDE_NRLSMC], HoldProfile((0.3, 0.0)), (0.25, -0.05), 10.0,
                    None, Uncertainty())


@pytest.mark.parametrize('rate', ['1khz', 'link'])
def test_the_coupled_check_agrees_with_the_simulation_on_both_sides(rate):
    """Gain sets either side of the coupled boundary: the check's verdict is the sim's.

    The per-joint rules approve every set here; with the elbow straight the off-diagonal
    inertia leaves the elbow an effective 0.058 kg m^2, and an Mbar above about twice that
    makes the TDE loop ring.  The simulation uses the nominal arm, and the check is given
    exactly its inertia matrix at the held pose.
    """
    dt, latency = (0.001, 0.0) if rate == '1khz' else (LINK.control_period, LINK.latency)
    if rate == '1khz':
        base = ControllerConfig()
        sets = [(0.1, 0.05), (0.1, 0.07), (0.1, 0.14), (0.1, 0.2)]
        expected = [False, False, True, True]
    else:  # a set of the kind `tune` finds for 9600 bps, then Mbar raised joint by joint
        base = ControllerConfig.create(2, c=(0.74, 1.51), k1=(0.52, 4.35), k2=(10.3, 10.5),
                                       delta=(0.071, 0.185), fin_form=FinForm.PAPER)
        sets = [(0.53, 0.039), (0.53, 0.06), (0.53, 0.08), (0.9, 0.039)]
        expected = [False, True, True, True]
    mat = np.array(UnderwaterArm(ArmParameters()).mass_matrix((0.3, 0.0)))
    verdicts = []
    specs = []
    for mbar in sets:
        cfg = base.updated(mbar=mbar)
        diag = [(mat[0, 0], mat[0, 0]), (mat[1, 1], mat[1, 1])]
        per_joint = stability.check(cfg, dt, diag, latency)
        assert all(f.severity is not stability.Severity.UNSTABLE for f in per_joint
                   if f.rule == 'eq17'), mbar
        coupled = stability.coupled(cfg, dt, [mat], latency)
        verdicts.append(stability.worst(coupled) is stability.Severity.UNSTABLE)
        specs.append(RunSpec(config=cfg, control_period=dt if rate == 'link' else None,
                             latency=latency, measured_torque=rate == 'link'))
    runs = run_batch(_hold_straight_elbow(), specs, steady_fraction=0.3)
    assert verdicts == expected
    for unstable, run, mbar in zip(verdicts, runs, sets):
        ringing = max(run.torque_pkpk) > 0.5  # [N m] over the last 3 s of a hold
        assert ringing == unstable, (mbar, run.torque_pkpk)


def test_the_coupled_rule_is_in_the_cli_and_sees_what_the_per_joint_rules_miss(capsys):
    # The old link set: per joint only a slow-decay warning, coupled unstable.
    assert sim.main(['check', '--dt', '0.01875', '--config', 'config/serial_link.yaml',
                     '--decoupled']) == 0
    assert 'coupled' not in capsys.readouterr().out
    old = 'config/serial_link.yaml'
    assert sim.main(['check', '--dt', '0.01875', '--latency', '0.0286', '--config', old]) in (0, 1)
    out = capsys.readouterr().out
    assert 'joints coupled tde_loop_coupled' in out and 'joints coupled eq17_coupled' in out


def test_the_arms_inertia_matrices_come_from_the_urdf():
    mats = stability.arm_inertia_matrices()
    assert len(mats) == 39
    arm = UnderwaterArm(ArmParameters())
    nominal = mats[1::3]  # the scale-1.0 matrices
    for k, mat in enumerate(nominal):
        q2 = -2.4 + 4.8 * k / 12
        assert np.allclose(mat, arm.mass_matrix((0.0, q2)), rtol=1e-12)


def test_tune_finds_a_feasible_set_that_meets_its_constraints(tmp_path):
    cons = tune_scoring.Constraints()
    shipped = from_yaml('config/serial_link.yaml').config  # a feasible start, as --start
    # keep=1: a grid this small holds no feasible set of its own (half its sets carry the
    # TDE extrapolation at random), so the strategy starts from the shipped set.
    result = tune_search.tune(LINK, samples=32, keep=1, refine=4, seed=3, generations=3,
                              start=shipped)
    assert result.best is not None and result.best.feasible
    assert result.evaluated == 32 + 2 + 4 * 3  # grid, default, start; 3 generations
    best = result.best
    assert max(best.step.overshoot) <= cons.max_overshoot
    assert max(best.step.torque_pkpk) <= cons.max_chatter
    assert max(best.tracking.saturated_share) <= cons.max_saturation
    # The winner's check, redone from its config, passes; the ranking is by score.
    findings = stability.check(best.config, LINK.control_period, stability.ARM_INERTIA_BOUNDS,
                               LINK.latency, stability.arm_inertia_matrices())
    assert stability.worst(findings) is not stability.Severity.UNSTABLE
    assert stability.decay_rate(best.check_radius, LINK.control_period) >= cons.min_decay
    scores = [c.score for c in result.ranked]
    assert scores == sorted(scores) and math.isfinite(scores[0])
    assert result.validation['seeds'] == [101, 102, 103, 104]
    # The params file it writes loads as the node would load it, with the same gains.
    path = tmp_path / 'link.yaml'
    path.write_text(tune_output.params_yaml(result, 'uwmanip-sim tune --samples 32'))
    loaded = from_yaml(str(path)).config
    for name in ('c', 'k1', 'k2', 'k3', 'alpha', 'delta', 'mbar', 'fin_form', 'lead_time',
                 'tde_lead_time'):
        # exactly as scored: the search draws the gains it writes
        assert getattr(loaded, name) == getattr(best.config, name), name
    # Seeded: the same search finds the same set (shown on a shorter one, run twice).
    short = [tune_search.tune(LINK, samples=8, keep=1, refine=4, seed=5, generations=1,
                              start=shipped, validate_seeds=(101,)) for _ in range(2)]
    assert short[0].best is not None and short[0].best.config == short[1].best.config
    assert [c.score for c in short[0].ranked] == [c.score for c in short[1].ranked]


# tune's winner with the TDE extrapolation (the default search with a 2 ms latency margin).
EXTRAPOLATED = ControllerConfig.create(
    2, law=Law.TDE_NRLSMC, alpha=(0.5, 0.5), k3=(0.0, 0.0), c=(4.05, 3.05),
    k1=(0.0509, 0.0124), k2=(7.93, 44.6), delta=(0.0669, 0.0146), mbar=(0.392, 0.022),
    fin_form=FinForm.PAPER, lead_time=0.028625, tde_lead_time=0.015273)


def test_the_check_sees_the_tde_extrapolation_and_agrees_with_the_simulation():
    """Carrying H_hat further ahead makes the sampled loop ring: the check's coupled radius
    at the held pose crosses 1 between 25 and 30 ms, and the simulation, held there from a
    0.05 rad offset, settles below it and swings at the torque limits above it."""
    sc = replace(_hold_straight_elbow(), duration=20.0)
    mat = np.array(UnderwaterArm(ArmParameters()).mass_matrix((0.3, 0.0)))
    leads = (EXTRAPOLATED.tde_lead_time, 0.025, 0.03, 0.04)
    cfgs = [EXTRAPOLATED.updated(tde_lead_time=h) for h in leads]
    radii = [stability.coupled(cfg, LINK.control_period, [mat], LINK.latency)[1].value
             for cfg in cfgs]
    runs = run_batch(sc, [RunSpec(config=cfg, **LINK.timing()) for cfg in cfgs],
                     steady_fraction=tune_scoring.STEP_SETTLED_FRACTION)
    assert [r >= 1.0 for r in radii] == [False, False, True, True], radii
    for radius, run in zip(radii, runs):
        if radius < 1.0:
            assert max(run.torque_pkpk) < 0.05, (radius, run.torque_pkpk)  # [N m] settled
        else:
            assert max(run.torque_pkpk) > 10.0, (radius, run.torque_pkpk)  # swinging
    # Off, the same gains settle more slowly (radius nearer 1): the extrapolation is damping.
    off = stability.coupled(EXTRAPOLATED.updated(tde_lead_time=0.0), LINK.control_period,
                            [mat], LINK.latency)[1].value
    assert off > radii[0]


class _Scored:
    """A stand-in for a scored Candidate: what EvolutionStrategy.tell reads."""

    def __init__(self, score: float, feasible: bool = True, why=()):
        self.score, self.feasible, self.why = score, feasible, list(why)


def test_the_evolution_strategy_finds_the_minimum_of_a_known_bowl():
    """On a score with a known minimum (a badly scaled quadratic bowl in the log gains,
    centred mid-box, up to 6x from the start) the strategy ends within 1 % of it, never
    leaves the box, and is seeded."""
    start = ControllerConfig.create(2, law=Law.TDE_NRLSMC)
    es = tune_search.EvolutionStrategy(start, 24)
    target = tune_search.LOG_BOX.mean(axis=1)
    assert np.max(np.abs(target - es.mean)) > np.log(5.0)
    weights = np.linspace(1.0, 4.0, 10)  # badly scaled: the covariance has to adapt

    def run(seed):
        es = tune_search.EvolutionStrategy(start, 24)
        rng = np.random.default_rng(seed)
        for _ in range(150):
            xs = es.ask(rng)
            box = tune_search.LOG_BOX
            assert np.all(xs >= box[:, 0]) and np.all(xs <= box[:, 1])
            es.tell(xs, [_Scored(float(np.sum(weights * (x - target) ** 2))) for x in xs])
        return es.mean

    mean = run(5)
    assert np.max(np.abs(mean - target)) < 0.01
    assert np.array_equal(run(5), mean)
    best = es.configs(mean[None, :])[0]  # the start's law, form and lead; the gains moved
    assert best.fin_form is start.fin_form and best.lead_time == start.lead_time
    assert best.c == pytest.approx(np.exp(target[:2]), rel=0.01)


def test_the_grid_draws_the_tde_extrapolation_in_half_its_sets():
    """With ``tde_lead`` half the sets have tde_lead_time 0 (off), the others a value in
    ``TDE_LEAD_BOX`` spread over it; without, every set has it off."""
    on = tune_search.grid(Law.TDE_NRLSMC, 64, 7, tde_lead=True)
    leads = np.array([cfg.tde_lead_time for cfg in on])
    assert np.sum(leads == 0.0) == 32
    lo, hi = tune_search.TDE_LEAD_BOX
    drawn = np.sort(leads[leads > 0.0])
    assert drawn[0] >= lo and drawn[-1] <= hi and drawn[-1] / drawn[0] > 10.0
    off = tune_search.grid(Law.TDE_NRLSMC, 64, 7)
    assert all(cfg.tde_lead_time == 0.0 for cfg in off)
    assert off[0].c != on[0].c or off[0].k1 != on[0].k1  # another hypercube: one more axis


def test_the_grid_draws_a_reference_preview_in_every_set_and_the_strategy_moves_it():
    """With ``preview`` each set's reference_lead_time is drawn per joint over
    ``PREVIEW_BOX``; a strategy started from a set with it moves both joints' values (a
    joint at 0 starts at the box's low end), and from a set without it keeps it 0."""
    on = tune_search.grid(Law.TDE_NRLSMC, 64, 7, tde_lead=True, preview=True)
    lo, hi = tune_search.PREVIEW_BOX
    for j in range(2):
        drawn = np.sort([cfg.reference_lead_time[j] for cfg in on])
        assert drawn[0] >= lo and drawn[-1] <= hi and drawn[-1] / drawn[0] > 30.0
    assert all(cfg.reference_lead_time == (0.0, 0.0)
               for cfg in tune_search.grid(Law.TDE_NRLSMC, 64, 7, tde_lead=True))
    start = ControllerConfig.create(2, law=Law.TDE_NRLSMC, reference_lead_time=(0.0, 0.1))
    es = tune_search.EvolutionStrategy(start, 16)
    assert len(es.mean) == 12
    assert es.mean[-2:] == pytest.approx([math.log(lo), math.log(0.1)])
    drawn = es.configs(es.ask(np.random.default_rng(3)))
    values = [x for cfg in drawn for x in cfg.reference_lead_time]
    assert all(lo <= x <= hi for x in values)  # joint 1's clipped at the low end, some
    assert len({cfg.reference_lead_time[1] for cfg in drawn}) == 16
    assert all(x == tune_search.written(x) for x in values)  # scored as written
    plain = tune_search.EvolutionStrategy(ControllerConfig.create(2, law=Law.TDE_NRLSMC), 16)
    assert len(plain.mean) == 10 and all(
        cfg.reference_lead_time == (0.0, 0.0)
        for cfg in plain.configs(plain.ask(np.random.default_rng(3))))


@pytest.mark.parametrize('on', [(), ('tde_lead_time',), ('lead_time', 'tde_lead_time')])
def test_the_evolution_strategy_moves_the_tde_extrapolation_only_where_it_is_on(on):
    rng = np.random.default_rng(2)
    start = ControllerConfig.create(2, law=Law.TDE_NRLSMC, **dict.fromkeys(on, 0.01))
    es = tune_search.EvolutionStrategy(start, 16)
    moved = 'tde_lead_time' in on
    assert len(es.mean) == 10 + moved
    drawn = es.configs(es.ask(rng))
    assert all(cfg.lead_time == start.lead_time for cfg in drawn)  # the start's, as fin_form
    values = [cfg.tde_lead_time for cfg in drawn]
    if moved:
        lo, hi = tune_search.LEAD_BOXES['tde_lead_time']
        assert es.mean[10] == pytest.approx(math.log(0.01))
        assert len(set(values)) == 16 and all(lo <= x <= hi for x in values)
        assert all(x == tune_search.written(x) for x in values)  # scored as written
    else:
        assert values == [0.0] * 16


def test_the_evolution_strategy_steers_away_from_broken_bounds():
    """Infeasible draws rank after feasible ones, by how many bounds they break, and a
    generation with few feasible draws shrinks the step faster."""
    start = ControllerConfig.create(2, law=Law.TDE_NRLSMC)
    es = tune_search.EvolutionStrategy(start, 8)
    xs = es.mean + np.outer(np.arange(8) - 3.5, np.ones(10)) * 0.1
    # Only the two lowest draws are feasible; the next break one bound; the rest two.
    cands = [_Scored(1.0 + i) if i < 2 else _Scored(math.inf, False, ['a'] * (1 + (i > 3)))
             for i in range(8)]
    before = es.mean.copy()
    es.tell(xs, cands)
    assert np.all(es.mean < before)  # towards the feasible end
    assert es.sigma == pytest.approx(tune_search.ES_SIGMA0 * tune_search.ES_SHRINK[1])
    with pytest.raises(ValueError):
        tune_search.EvolutionStrategy(start, 1)


# The best set of ``uwmanip-sim tune --baud 9600 --no-check`` before the holds were required
# (0.037 / 0.016 rad on Section 4.3), which the check calls unstable (coupled radius 1.15).
LIMIT_CYCLING = ControllerConfig.create(
    2, law=Law.TDE_NRLSMC, alpha=(0.5, 0.5), k3=(0.0, 0.0), c=(4.0459, 4.4758),
    k1=(0.18136, 0.31887), k2=(7.4739, 40.0), delta=(0.14587, 0.094617), mbar=(0.6007, 0.048205),
    fin_form=FinForm.PAPER)


def test_a_set_that_swings_at_rest_is_refused_even_without_the_check():
    """It tracks better than any set the check passes, and it never holds still.

    Held at rest in still water where the shoulder's inertia is largest, its torque keeps
    swinging by newton-metres: the limit cycle the check predicts.  The shipped sets hold
    still there.  So the search refuses it by the holds alone, with the check off.
    """
    findings = stability.check(LIMIT_CYCLING, LINK.control_period,
                               stability.ARM_INERTIA_BOUNDS, LINK.latency,
                               stability.arm_inertia_matrices())
    assert stability.worst(findings) is stability.Severity.UNSTABLE
    shipped = [from_yaml(f'config/{name}.yaml').config
               for name in ('serial_link', 'serial_link_sway')]
    swinging, *held = tune_scoring.score([LIMIT_CYCLING, *shipped], LINK,
                                         tune_scoring.Constraints(check=False))
    assert max(swinging.tracking.rmse[j] / (0.035, 0.025)[j] for j in range(2)) < 1.1
    assert not swinging.feasible
    assert swinging.holds[0].torque_pkpk[0] > 5.0  # N m, hanging down
    expected = [0, 1, 3]  # not at the step's end (HOLDS[2]); hanging down on both arms
    assert [w for w in swinging.why if w.startswith('hold chatter')] == [
        f'hold chatter {max(swinging.holds[i].torque_pkpk):.3f} N m at '
        f'{tune_scoring.hold_label(tune_scoring.HOLDS[i])}' for i in expected]
    assert tune_scoring.hold_label(tune_scoring.HOLDS[3]) == \
        'q = (0, 0) rad on the arm 10 % lighter'
    assert max(swinging.step.torque_pkpk) < 0.1  # the step alone would have let it pass
    for cand in held:
        assert cand.feasible, cand.why
        assert all(max(h.torque_pkpk) < 0.1 for h in cand.holds)


# The best set of the evolution strategy with the check off and the holds at the first two
# poses only: 0.033 / 0.023 rad on Section 4.3, the bar met.  Coupled radius 1.033.
MEETS_THE_BAR = ControllerConfig.create(
    2, law=Law.TDE_NRLSMC, alpha=(0.5, 0.5), k3=(0.0, 0.0), c=(5.0955, 2.9181),
    k1=(0.41053, 0.18394), k2=(6.3584, 84.143), delta=(0.19669, 0.1169), mbar=(0.68718, 0.021527),
    fin_form=FinForm.CONTINUOUS)


def test_the_set_that_meets_the_bar_swings_where_the_step_ends():
    """The bar's tracking, a quiet step and quiet holds where the shoulder's inertia is
    largest; but held 40 s where the step ends, the limit cycle the check predicts has grown
    to newton-metres.  The step's 10 s were too short to show it: the third hold pose."""
    findings = stability.check(MEETS_THE_BAR, LINK.control_period,
                               stability.ARM_INERTIA_BOUNDS, LINK.latency,
                               stability.arm_inertia_matrices())
    assert stability.worst(findings) is stability.Severity.UNSTABLE
    (cand,) = tune_scoring.score([MEETS_THE_BAR], LINK, tune_scoring.Constraints(check=False))
    assert all(cand.tracking.rmse[j] <= (0.035, 0.025)[j] for j in range(2))
    assert max(cand.step.overshoot) < 0.05 and max(cand.step.torque_pkpk) < 0.1
    first, second, step_end, lighter = cand.holds
    assert tune_scoring.HOLD_POSES[2] == (math.pi / 2, math.pi / 2)
    assert max(first.torque_pkpk) < 0.1 and max(second.torque_pkpk) < 0.1
    assert step_end.torque_pkpk[0] > 5.0  # N m
    # (hanging down on the lighter arm it swings too)
    holds = tune_scoring.HOLDS
    assert cand.why == [f'hold chatter {max(h.torque_pkpk):.3f} N m at '
                        f'{tune_scoring.hold_label(w)}'
                        for w, h in ((holds[2], step_end), (holds[3], lighter))]


# The optimum of the evolution strategy with ``min_decay`` 0 (any set the check passes):
# 0.042 / 0.030 rad on Section 4.3, coupled pole radius 0.99992 (decay 0.004 1/s).
ON_THE_EDGE = ControllerConfig.create(
    2, law=Law.TDE_NRLSMC, alpha=(0.5, 0.5), k3=(0.0, 0.0), c=(3.8127, 3.1312),
    k1=(0.41448, 0.44745), k2=(6.605, 26.101), delta=(0.21586, 0.4813), mbar=(0.55381, 0.047705),
    fin_form=FinForm.CONTINUOUS)


def test_a_set_on_the_edge_of_the_check_is_refused_by_the_margin_and_swings_when_heavier():
    """The check passes it and the simulation holds it still at the first three holds, so
    without a margin it would have been the winner.  With the arm's inertia 10 % larger, an
    end of the range the check covers, it swings at (pi/2, 0), and 10 % lighter hanging
    down: the margin (``min_decay``) refuses it before it is simulated."""
    from uwmanip_control.study.scenarios import hold_scenario
    constraints = tune_scoring.Constraints
    loose, strict = (tune_scoring.score([ON_THE_EDGE], LINK,
                                        constraints(min_decay=d, latency_margin=0.0))[0]
                     for d in (0.0, constraints().min_decay))
    # Held hanging down on the arm 10 % lighter it swings as well (the fourth hold, which
    # came after the margin): that alone refuses it too.
    assert [w for w in loose.why if 'lighter' not in w] == [], loose.why
    assert loose.holds[3].torque_pkpk[0] > 1.0  # N m
    assert loose.check == 'warn' and 0.9999 < loose.check_radius < 1.0
    assert max(loose.tracking.rmse[j] / (0.035, 0.025)[j] for j in range(2)) < 1.21
    assert not strict.feasible and strict.tracking is None  # refused before it is simulated
    decay = stability.decay_rate(strict.check_radius, 0.01875)
    assert strict.why == [f'slow decay {decay:.3f} 1/s (coupled radius '
                          f'{strict.check_radius:.4f})']
    shipped = from_yaml('config/serial_link.yaml').config
    heavier = replace(hold_scenario((math.pi / 2, 0.0)), uncertainty=Uncertainty(d_m=0.1))
    edge, kept = run_batch(heavier, [RunSpec(config=cfg, **LINK.timing())
                                     for cfg in (ON_THE_EDGE, shipped)],
                           steady_fraction=tune_scoring.STEP_SETTLED_FRACTION)
    assert edge.torque_pkpk[0] > 1.0  # N m, still swinging after 28 s
    assert max(kept.torque_pkpk) < 0.05


# tune's winner before the latency margin (e37e65b's serial_link.yaml): 0.046 / 0.033 rad,
# and on the serial chain 0.042 / 0.035 rad, but 0.058 / 0.141 beside three busy processes.
LATE_SENSITIVE = ControllerConfig.create(
    2, law=Law.TDE_NRLSMC, alpha=(0.5, 0.5), k3=(0.0, 0.0), c=(3.4981, 2.771),
    k1=(1.2314, 9.6556), k2=(4.2114, 11.408), delta=(0.24363, 0.36973),
    mbar=(0.58006, 0.046303), fin_form=FinForm.CONTINUOUS)


def test_a_set_that_the_check_fails_a_little_late_is_refused_by_the_latency_margin():
    """It passes the check at the link's latency with the decay margin, and fails it 2 ms
    later (the driver's latency p99 WARN bound): refused before it is simulated."""
    cons = replace(tune_scoring.Constraints(), latency_margin=0.002)
    loose, strict = (tune_scoring.score([LATE_SENSITIVE], LINK, replace(cons, latency_margin=m))[0]
                     for m in (0.0, cons.latency_margin))
    # Held hanging down on the arm 10 % lighter it swings as well (the fourth hold, which
    # came after the margin): that alone refuses it too.
    assert [w for w in loose.why if 'lighter' not in w] == [], loose.why
    assert loose.holds[3].torque_pkpk[0] > 1.0  # N m
    assert stability.decay_rate(loose.check_radius, LINK.control_period) >= cons.min_decay
    late = stability.check(LATE_SENSITIVE, LINK.control_period, stability.ARM_INERTIA_BOUNDS,
                           LINK.latency + 0.002, stability.arm_inertia_matrices())
    radius = next(f.value for f in late if f.rule == 'tde_loop_coupled')
    assert radius > 1.0
    assert strict.why == [f'unstable 2 ms late (coupled radius {radius:.4f})']
    assert strict.tracking is None


# The default search's winner with a 2 ms latency margin and the TDE extrapolation:
# 0.038 / 0.027 rad; on the serial chain 0.031 / 0.030 quiet, but unstable beside three
# busy processes in two runs of two (0.19 / 0.29 and 0.27 / 0.55 rad, torque saturating).
EXTRAPOLATED_2MS = ControllerConfig.create(
    2, law=Law.TDE_NRLSMC, alpha=(0.5, 0.5), k3=(0.0, 0.0), c=(4.0379, 3.0817),
    k1=(0.033457, 0.013975), k2=(8.101, 45.102), delta=(0.060518, 0.011926),
    mbar=(0.39044, 0.021805), fin_form=FinForm.PAPER, lead_time=0.028625,
    tde_lead_time=0.015167)


def test_the_default_latency_margin_refuses_the_extrapolated_set_that_failed_under_load():
    """With 2 ms it is feasible; the default 6 ms (the chain's jitter under three busy
    processes) refuses it.  The check's radius rises about 40x faster with 6 ms more latency
    for it than for the shipped set, which carries TDE 5.5 ms ahead, not 15 ms."""
    assert tune_scoring.Constraints().latency_margin == pytest.approx(0.006)
    two_ms, default = (tune_scoring.score([EXTRAPOLATED_2MS], LINK, cons)[0] for cons in (
        replace(tune_scoring.Constraints(), latency_margin=0.002), tune_scoring.Constraints()))
    assert two_ms.feasible, two_ms.why
    assert not default.feasible and default.tracking is None
    assert default.why[0].startswith('unstable 6 ms late')
    shipped = from_yaml('config/serial_link.yaml').config
    assert 0.0 < shipped.tde_lead_time < 0.4 * EXTRAPOLATED_2MS.tde_lead_time
    mats = stability.arm_inertia_matrices()

    def rise(cfg):
        at = [stability.coupled(cfg, LINK.control_period, mats, LINK.latency + x)[1].value
              for x in (0.0, 0.006)]
        return at[1] - at[0]
    assert rise(EXTRAPOLATED_2MS) > 10.0 * rise(shipped)


# The winner of ``uwmanip-sim tune --baud 9600 --min-decay 0 --latency-margin 0`` (the check
# alone, with the TDE extrapolation; 246 s): the bar met, 0.031 / 0.022 rad.
BAR_BY_THE_CHECK_ALONE = ControllerConfig.create(
    2, law=Law.TDE_NRLSMC, alpha=(0.5, 0.5), k3=(0.0, 0.0), c=(4.6083, 3.6717),
    k1=(0.025643, 0.010211), k2=(7.86, 22.224), delta=(0.19884, 0.018084),
    mbar=(0.37703, 0.033099), fin_form=FinForm.PAPER, lead_time=0.028625,
    tde_lead_time=0.025967)


def test_the_set_that_meets_the_bar_by_the_check_alone_is_fragile():
    """It meets the bar and every bound with the check passing (radius 0.9995), so the
    search finds it when the margins are off.  But 1 ms more latency makes the loop
    unstable, and off the nominal inertia (10 % lighter hanging down, 10 % heavier at
    (pi/2, 0): both inside the range the check covers) it swings by newton-metres.  The
    margins refuse it; the shipped link set meets the bar with them by the reference
    preview, which the check cannot see."""
    from uwmanip_control.study.scenarios import hold_scenario
    loose = tune_scoring.Constraints(min_decay=0.0, latency_margin=0.0)
    found, refused = (tune_scoring.score([BAR_BY_THE_CHECK_ALONE], LINK, cons)[0]
                      for cons in (replace(loose, check=True), tune_scoring.Constraints()))
    assert all(found.tracking.rmse[j] <= (0.035, 0.025)[j] for j in range(2))
    assert found.check == 'warn' and found.check_radius < 1.0
    # On the nominal arm every bound holds; the lighter arm's hold, which came after this
    # search, refuses it now.
    assert [w for w in found.why if 'lighter' not in w] == [] and found.why, found.why
    assert not refused.feasible and refused.tracking is None  # refused before simulation
    late = stability.coupled(BAR_BY_THE_CHECK_ALONE, LINK.control_period,
                             stability.arm_inertia_matrices(), LINK.latency + 0.001)
    assert late[1].severity is stability.Severity.UNSTABLE and late[1].value > 1.02
    lighter = replace(hold_scenario((0.0, 0.0)), uncertainty=Uncertainty(d_m=-0.1))
    heavier = replace(hold_scenario((math.pi / 2, 0.0)), uncertainty=Uncertainty(d_m=0.1))
    for scn in (lighter, heavier):
        (run,) = run_batch(scn, [RunSpec(config=BAR_BY_THE_CHECK_ALONE, **LINK.timing())],
                           steady_fraction=tune_scoring.STEP_SETTLED_FRACTION)
        assert run.torque_pkpk[0] > 1.0  # N m, swinging after 28 s


def test_tune_cli_writes_json_and_the_file_and_refuses_bad_input(tmp_path, capsys):
    out = tmp_path / 'found.yaml'
    rc = sim.main(['tune', '--samples', '16', '--keep', '2', '--refine', '4',
                   '--generations', '2', '--json', '--start', 'config/serial_link.yaml',
                   '--output', str(out)])
    summary = json.loads(capsys.readouterr().out)
    assert rc == (0 if summary['best'] else 1)
    if summary['best']:
        assert out.is_file() and summary['output'] == str(out)
        assert summary['validation']['bar_rad'] == [0.035, 0.025]
    assert summary['link']['baud'] == 9600
    # the grid, the default set and the start; then 4 sets x 2 generations from each of the
    # (at most 2) feasible starts: the shipped start is one
    assert summary['evaluated'] - (16 + 2) in (4 * 2, 2 * 4 * 2)
    assert rc == 0  # the shipped set is feasible, so a winner exists
    for bad in (['--period', '0.01'], ['--baud', '-3'], ['--samples', '0'],
                ['--max-chatter', '-1'], ['--start', str(tmp_path / 'missing.yaml')],
                ['--refine', '1'], ['--generations', '0'], ['--min-decay', '-0.1'],
                ['--min-decay', 'nan'], ['--latency-margin', '-0.001']):
        assert sim.main(['tune', *bad]) == 2, bad
        err = capsys.readouterr().err
        assert err.startswith('uwmanip-sim tune:') and err.count('\n') == 1


def test_tune_scores_the_scenario_it_is_given(capsys):
    """--scenario experiment: scored and validated on Section 5's scenario, with the sway."""
    from uwmanip_control.study.scenarios import experiment_scenario
    rc = sim.main(['tune', '--scenario', 'experiment', '--samples', '16', '--keep', '2',
                   '--refine', '4', '--generations', '2', '--json', '--start',
                   'config/serial_link.yaml'])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0 and summary['scenario'] == 'experiment'
    best = summary['best']
    cfg = ControllerConfig.create(
        2, law=Law(best['law']), alpha=(0.5, 0.5), k3=(0.0, 0.0),
        fin_form=FinForm(best['fin_form']), lead_time=best['lead_time'],
        tde_lead_time=best['tde_lead_time'],
        **{k: tuple(best[k]) for k in ('c', 'k1', 'k2', 'delta', 'mbar',
                                       'reference_lead_time')})
    scenario = experiment_scenario()
    assert scenario.sway is not None
    (run,) = run_batch(scenario, [RunSpec(config=cfg, **LINK.timing())])
    assert run.rmse == pytest.approx(best['tracking_rmse_rad'], abs=1e-12)
    # ... which is not what the Section 4.3 scenario gives the same set
    (other,) = run_batch(tune_scoring.TRACKING_SCENARIOS['tracking'](),
                         [RunSpec(config=cfg, **LINK.timing())])
    assert max(abs(a - b) for a, b in zip(other.rmse, run.rmse)) > 1e-3
    with pytest.raises(SystemExit) as refused:  # argparse's one line and exit code 2
        sim.main(['tune', '--scenario', 'setpoint'])
    assert refused.value.code == 2 and "invalid choice: 'setpoint'" in capsys.readouterr().err


def test_sweep_varies_one_factor_at_a_time_and_matches_the_batch():
    result = sweep.sweep({'hs': [0.0, 0.4], 'uncertainty': [-1.0]}, [Law.TDE_NRLSMC],
                         seeds=(1, 2), duration=3.0)
    assert result['runs'] == 6
    rows = result['factors']['hs']
    assert [r['value'] for r in rows] == [0.0, 0.4]
    direct = run_batch(sim.tracking_scenario(), [
        RunSpec(law=Law.TDE_NRLSMC, seed=s,
                waves=sim.tracking_scenario().waves.__class__(hs=0.4)) for s in (1, 2)],
        duration=3.0)
    mean = [float(np.mean([r.rmse[j] for r in direct])) for j in range(2)]
    assert rows[1]['laws']['TDE-NRLSMC']['rmse_mean_rad'] == pytest.approx(mean, rel=1e-12)
    # Still water and a calm sea track alike; the lighter arm is where Table 3's elbow
    # Mbar of 0.1 rings (rule 5).
    calm = rows[0]['laws']['TDE-NRLSMC']['rmse_mean_rad']
    light = result['factors']['uncertainty'][0]['laws']['TDE-NRLSMC']['rmse_mean_rad']
    assert light[1] > 3.0 * calm[1]


def test_sweep_cli_prints_tables_json_and_plots(tmp_path, capsys):
    assert sim.main(['sweep', '--factor', 'baud', '--baud', '0', '9600', '--law', 'tde_smc',
                     '--seeds', '1', '--duration', '2', '--plot', str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert 'baud [bps] | TDE-SMC' in text and '1 kHz |' in text
    assert (tmp_path / 'sweep_baud.png').stat().st_size > 1000
    assert sim.main(['sweep', '--factor', 'tp', '--tp', '2', '--law', 'smc', '--seeds', '1',
                     '--duration', '1', '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert list(data['factors']) == ['tp'] and data['runs'] == 1
    for bad in (['--tp', '0'], ['--uncertainty', '9'], ['--baud', '9600.5'],
                ['--duration', '-1']):
        assert sim.main(['sweep', *bad]) == 2, bad
        assert capsys.readouterr().err.startswith('uwmanip-sim sweep:')
