"""The link-rate study: the defaults fail at 9600 bps, the shipped serial gains do not."""

import os

import pytest

from uwmanip_control.core import stability
from uwmanip_control.core.sliding_mode import ControllerConfig, Law
from uwmanip_control.study import sim
from uwmanip_control.supervision.controller_params import from_yaml

LINK_YAML = os.path.join(os.path.dirname(__file__), '..', 'config', 'serial_link.yaml')


def test_link_timing_of_9600_bps():
    t = sim.Link.from_baud(9600).timing()
    assert t['control_period'] == pytest.approx(0.01875)
    assert t['latency'] == pytest.approx(0.01875 + 0.0005 + 9 * 10 / 9600)


def test_the_check_flags_table3_at_the_link_rate_and_not_at_1khz():
    t = sim.Link.from_baud(9600).timing()
    b = stability.ARM_INERTIA_BOUNDS
    assert stability.worst(stability.check(ControllerConfig(), 0.001, b)) is \
        stability.Severity.OK
    assert stability.worst(stability.check(ControllerConfig(), t['control_period'], b,
                                           t['latency'])) is stability.Severity.UNSTABLE
    link = from_yaml(LINK_YAML).config
    assert stability.worst(stability.check(link, t['control_period'], b, t['latency'])) \
        is not stability.Severity.UNSTABLE


def test_serial_gains_restore_smooth_torque_at_9600_bps():
    timing = sim.Link.from_baud(9600).timing()
    scn = sim.setpoint_scenario()
    default = sim.result_metrics(sim.simulate(scn, Law.TDE_NRLSMC, **timing))
    link = sim.result_metrics(sim.simulate(
        scn, Law.TDE_NRLSMC, config=from_yaml(LINK_YAML).config, **timing))
    assert min(default['torque_pk_pk_steady_nm']) > 5.0  # Table 3 chatters on the link
    assert max(link['torque_pk_pk_steady_nm']) < 0.2
    # and holds the setpoint: within 2 mrad over the last 2 s of the 10 s step.
    assert max(link['rmse_steady_rad']) < 2e-3


def test_the_shipped_sway_set_is_what_tune_reports_and_beats_the_link_set_with_sway():
    """config/serial_link_sway.yaml: its header's RMSE is the Section 5 scenario's, its check
    passes with the joints coupled, and it holds the swaying arm better than serial_link.yaml
    by tune's measure (the larger RMSE_j / bar_j): 1.99 against 4.22."""
    import re

    from uwmanip_control.study.batch import run_batch, RunSpec
    from uwmanip_control.study.scenarios import experiment_scenario
    from uwmanip_control.study.loop import Link
    from uwmanip_control.study.tune_scoring import Constraints
    path = os.path.join(os.path.dirname(LINK_YAML), 'serial_link_sway.yaml')
    header = open(path).read()
    stated = [float(x) for x in re.search(r'tracking RMSE \[([\d.]+), ([\d.]+)\]',
                                          header).groups()]
    link = Link.from_baud(9600)
    sway, plain = (from_yaml(p).config for p in (path, LINK_YAML))
    runs = run_batch(experiment_scenario(), [RunSpec(config=cfg, **link.timing())
                                             for cfg in (sway, plain)])
    assert runs[0].rmse == pytest.approx(stated, abs=1e-4)
    bar = Constraints().rmse_bar
    scores = [max(r.rmse[j] / bar[j] for j in range(2)) for r in runs]
    assert scores[0] < 0.8 * scores[1], scores
    findings = stability.check(sway, link.control_period, stability.ARM_INERTIA_BOUNDS,
                               link.latency, stability.arm_inertia_matrices())
    assert stability.worst(findings) is not stability.Severity.UNSTABLE


def test_the_shipped_link_sets_hold_still_on_an_arm_10_percent_lighter_or_heavier():
    """Held 40 s in still water at tune's three poses and with the elbow straight, with the
    arm's inertia 10 % off either way (the range the coupled check covers): both shipped
    link sets keep the torque within tune's 0.1 N m pk-pk after settling.  (The set shipped
    before them swung by 0.75 N m hanging down on the lighter arm.)"""
    from dataclasses import replace

    from uwmanip_control.study.batch import run_batch, RunSpec
    from uwmanip_control.study.scenarios import hold_scenario
    from uwmanip_control.study.loop import Link
    from uwmanip_control.study.tune_scoring import HOLD_POSES, STEP_SETTLED_FRACTION
    from uwmanip_driver.mock.plant import Uncertainty
    link = Link.from_baud(9600)
    paths = (LINK_YAML, os.path.join(os.path.dirname(LINK_YAML), 'serial_link_sway.yaml'))
    cfgs = [from_yaml(p).config for p in paths]
    for q in HOLD_POSES + ((0.3, 0.0),):
        for d_m in (-0.1, 0.1):
            scn = replace(hold_scenario(q), uncertainty=Uncertainty(d_m=d_m))
            for path, run in zip(paths, run_batch(
                    scn, [RunSpec(config=c, **link.timing()) for c in cfgs],
                    steady_fraction=STEP_SETTLED_FRACTION)):
                assert not run.diverged and max(run.torque_pkpk) < 0.1, (path, q, d_m, run)


def test_the_shipped_link_set_meets_the_bar_with_every_margin():
    """config/serial_link.yaml, as tune scores it with its default constraints (the check
    passing 6 ms late, the decay margin, the step, the four holds): feasible, tracking the
    Section 4.3 scenario within 0.035 / 0.025 rad, on four fresh wave seeds too, as its
    header says.  Without its reference preview the same gains track 0.044 / 0.041 rad."""
    import re

    from uwmanip_control.study.batch import run_batch, RunSpec
    from uwmanip_control.study.scenarios import tracking_scenario
    from uwmanip_control.study.loop import Link
    from uwmanip_control.study.tune_scoring import Constraints, score
    link = Link.from_baud(9600)
    shipped = from_yaml(LINK_YAML).config
    assert all(r > 0.0 for r in shipped.reference_lead_time)
    (cand,) = score([shipped], link, Constraints())
    assert cand.feasible, cand.why
    bar = Constraints().rmse_bar
    assert all(cand.tracking.rmse[j] <= bar[j] for j in range(2)), cand.tracking.rmse
    header = open(LINK_YAML).read()
    stated = [float(x) for x in re.search(r'tracking RMSE \[([\d.]+), ([\d.]+)\]',
                                          header).groups()]
    assert cand.tracking.rmse == pytest.approx(stated, abs=1e-4)
    runs = run_batch(tracking_scenario(), [RunSpec(config=shipped, seed=s, **link.timing())
                                           for s in (101, 102, 103, 104)])
    assert all(r.rmse[j] <= bar[j] for r in runs for j in range(2))
    (plain,) = run_batch(tracking_scenario(), [RunSpec(
        config=shipped.updated(reference_lead_time=(0.0, 0.0)), **link.timing())])
    assert all(plain.rmse[j] > bar[j] for j in range(2))
