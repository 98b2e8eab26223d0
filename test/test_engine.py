"""The fast engines against the reference loop (``loop.simulate``, the real controller).

engine.run must equal loop.simulate to 1e-12 rad, compiled or as plain Python; the batch
must equal engine.run to 1e-9 rad, run for run, and its figures must equal core.metrics on
the recorded series.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from uwmanip_control.core import metrics
from uwmanip_control.core.sliding_mode import ControllerConfig, Law
from uwmanip_control.study import engine
from uwmanip_control.study.batch import run_batch, RunSpec
from uwmanip_control.study.loop import Link, simulate
from uwmanip_control.study.scenarios import (experiment_scenario, setpoint_scenario,
                                             tracking_scenario)
from uwmanip_driver.mock.plant import ArmParameters, Uncertainty
from uwmanip_driver.mock.waves import WaveParameters

VARIANTS = {
    '1khz': {},
    'link9600': Link.from_baud(9600).timing(),
    'quantised_latency': {'quantise_counts': 800_000, 'latency': 0.003},
    'slow_period': {'control_period': 0.005, 'measured_torque': True},
}


def _worst(a, b) -> float:
    return max(float(np.max(np.abs(a.q - b.q))), float(np.max(np.abs(a.s - b.s))))


@pytest.mark.parametrize('variant', sorted(VARIANTS))
@pytest.mark.parametrize('law', list(Law))
def test_the_fast_engine_equals_the_reference_loop(law, variant):
    sc = tracking_scenario()
    old = simulate(sc, law, duration=2.0, **VARIANTS[variant])
    new = engine.run(sc, law, duration=2.0, **VARIANTS[variant])
    assert _worst(old, new) < 1e-12
    assert np.max(np.abs(old.tau - new.tau)) < 1e-9  # [N m]
    assert np.array_equal(old.t, new.t) and np.array_equal(old.q_ref, new.q_ref)


def test_the_whole_tracking_run_and_the_setpoint_are_equal():
    for sc, law in ((tracking_scenario(), Law.TDE_NRLSMC), (setpoint_scenario(), Law.TDE_SMC)):
        old, new = simulate(sc, law), engine.run(sc, law)
        assert len(new.t) == len(old.t) == int(round(sc.duration / 0.001))
        assert _worst(old, new) < 1e-12, sc.name


@pytest.mark.parametrize('law', [Law.TDE_NRLSMC, Law.SMC])
def test_the_section_5_scenario_with_the_vehicles_sway_is_equal_in_every_engine(law):
    sc = experiment_scenario()
    assert sc.sway is not None and sc.baud == 9600
    link = Link.from_baud(sc.baud).timing()
    old = simulate(sc, law, duration=2.0, **link)
    new = engine.run(sc, law, duration=2.0, **link)
    assert _worst(old, new) < 1e-12
    (res,) = run_batch(sc, [RunSpec(law=law, baud=9600)], duration=2.0, record=True)
    assert np.max(np.abs(res.run.q - new.q)) < 1e-9
    still = experiment_scenario()
    still.sway = None
    fixed = engine.run(still, law, duration=2.0, **link)
    assert _worst(fixed, new) > 1e-3  # the sway moves the arm


def test_gains_delay_and_filter_of_a_given_config_are_honoured():
    cfg = ControllerConfig.create(2, law=Law.TDE_NRLSMC, c=(7.0, 4.0), k1=(2.0, 5.0),
                                  delay_samples=3, accel_cutoff_hz=40.0, mbar=(0.2, 0.08))
    old = simulate(tracking_scenario(), cfg.law, duration=2.0, config=cfg, seed=4)
    new = engine.run(tracking_scenario(), cfg.law, duration=2.0, config=cfg, seed=4)
    assert _worst(old, new) < 1e-12
    plain = engine.run(tracking_scenario(), cfg.law, duration=2.0, seed=4)
    assert _worst(plain, new) > 1e-4  # the config made a difference


@pytest.mark.parametrize('law', [Law.TDE_NRLSMC, Law.TDE_SMC])
def test_latency_compensation_is_the_same_in_both_engines(law):
    link = Link.from_baud(9600).timing()
    cfg = ControllerConfig.create(2, law=law, mbar=(0.3, 0.04), c=(1.5, 1.5),
                                  lead_time=link['latency'])
    old = simulate(tracking_scenario(), law, duration=3.0, config=cfg, **link)
    new = engine.run(tracking_scenario(), law, duration=3.0, config=cfg, **link)
    assert _worst(old, new) < 1e-12
    off = engine.run(tracking_scenario(), law, duration=3.0, config=cfg.updated(lead_time=0.0),
                     **link)
    assert _worst(off, new) > 1e-4  # the lead changed the run
    (res,) = run_batch(tracking_scenario(), [RunSpec(config=cfg, baud=9600)], duration=3.0,
                       record=True)
    assert np.max(np.abs(res.run.q - new.q)) < 1e-9


@pytest.mark.parametrize('lead,delay', [(0.0, 1), (1.0, 1), (1.0, 3)])
def test_the_tde_extrapolation_is_the_same_in_every_engine(lead, delay):
    link = Link.from_baud(9600).timing()
    cfg = ControllerConfig.create(2, law=Law.TDE_NRLSMC, mbar=(0.3, 0.02), c=(3.0, 3.0),
                                  lead_time=lead * link['latency'], tde_lead_time=0.02,
                                  delay_samples=delay)
    old = simulate(tracking_scenario(), cfg.law, duration=3.0, config=cfg, **link)
    new = engine.run(tracking_scenario(), cfg.law, duration=3.0, config=cfg, **link)
    assert _worst(old, new) < 1e-12
    off = engine.run(tracking_scenario(), cfg.law, duration=3.0,
                     config=cfg.updated(tde_lead_time=0.0), **link)
    assert _worst(off, new) > 1e-4  # the extrapolation changed the run
    (res,) = run_batch(tracking_scenario(), [RunSpec(config=cfg, baud=9600)], duration=3.0,
                       record=True)
    assert np.max(np.abs(res.run.q - new.q)) < 1e-9


@pytest.mark.parametrize('lead', [0.0, 1.0])
def test_the_reference_preview_is_the_same_in_every_engine(lead):
    """reference_lead_time per joint, alone and on top of the latency compensation: the
    reference loop, the fast engine and the batch agree; a preview between plant steps is
    taken at its own time (core.sliding_mode.law_leads), as the controller takes it on the
    vehicle, not rounded to a plant step."""
    link = Link.from_baud(9600).timing()
    cfg = ControllerConfig.create(2, law=Law.TDE_NRLSMC, mbar=(0.3, 0.04), c=(1.5, 2.0),
                                  lead_time=lead * link['latency'],
                                  reference_lead_time=(0.07, 0.2))
    old = simulate(tracking_scenario(), cfg.law, duration=3.0, config=cfg, **link)
    new = engine.run(tracking_scenario(), cfg.law, duration=3.0, config=cfg, **link)
    assert _worst(old, new) < 1e-12
    off = engine.run(tracking_scenario(), cfg.law, duration=3.0,
                     config=cfg.updated(reference_lead_time=(0.0, 0.0)), **link)
    assert _worst(off, new) > 1e-4  # the preview changed the run
    between_cfg = cfg.updated(reference_lead_time=(0.0702, 0.1998))
    between = engine.run(tracking_scenario(), cfg.law, duration=3.0, config=between_cfg,
                         **link)
    assert _worst(simulate(tracking_scenario(), cfg.law, duration=3.0, config=between_cfg,
                           **link), between) < 1e-12
    assert _worst(between, new) > 1e-6  # not the nearest plant step's
    (res, other) = run_batch(tracking_scenario(), [
        RunSpec(config=cfg, baud=9600), RunSpec(config=cfg.updated(
            reference_lead_time=(0.0, 0.3)), baud=9600)], duration=3.0, record=True)
    assert np.max(np.abs(res.run.q - new.q)) < 1e-9
    alone = engine.run(tracking_scenario(), cfg.law, duration=3.0,
                       config=cfg.updated(reference_lead_time=(0.0, 0.3)), **link)
    assert np.max(np.abs(other.run.q - alone.q)) < 1e-9  # one batch, two previews


def test_the_same_source_as_plain_python_is_bitwise_the_reference_loop():
    code = (
        'import json, numpy as np\n'
        'from uwmanip_control.study import engine, loop, scenarios\n'
        'from uwmanip_control.core.sliding_mode import Law\n'
        'assert not engine.JIT\n'
        'out = {}\n'
        'for law in Law:\n'
        '    sc = scenarios.tracking_scenario()\n'
        '    a = loop.simulate(sc, law, duration=0.5, **loop.Link.from_baud(9600).timing())\n'
        '    b = engine.run(sc, law, duration=0.5, **loop.Link.from_baud(9600).timing())\n'
        '    out[law.value] = [bool(np.array_equal(a.q, b.q)), bool(np.array_equal(a.tau, '
        'b.tau))]\n'
        'from uwmanip_control.study.batch import run_batch, RunSpec\n'
        'res = run_batch(scenarios.tracking_scenario(), [RunSpec(law=Law.TDE_SMC, seed=2)],\n'
        '                duration=0.5, record=True)\n'
        'one = engine.run(scenarios.tracking_scenario(), Law.TDE_SMC, duration=0.5, seed=2)\n'
        'out["batch"] = [bool(np.array_equal(one.q, res[0].run.q)), True]\n'
        'print(json.dumps(out))\n')
    env = dict(os.environ, UWMANIP_NO_JIT='1')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    expected = {law.value: [True, True] for law in Law}
    expected['batch'] = [True, True]  # the batch's plain-Python path, run for run
    assert json.loads(done.stdout) == expected


def _specs():
    rough = WaveParameters(hs=0.4, tp=2.0)
    return [RunSpec(law=Law.TDE_NRLSMC), RunSpec(law=Law.SMC, seed=3),
            RunSpec(law=Law.TDE_SMC, baud=9600), RunSpec(law=Law.NRLSMC, waves=rough),
            RunSpec(law=Law.TDE_NRLSMC, uncertainty=Uncertainty(0.3, -0.2, 0.5, -0.3),
                    baud=19200, seed=9),
            RunSpec(config=ControllerConfig.create(2, c=(8.0, 8.0), delay_samples=2),
                    control_period=0.004, latency=0.006)]


def test_a_batch_equals_its_runs_made_one_by_one():
    sc = tracking_scenario()
    specs = _specs()
    results = run_batch(sc, specs, duration=3.0, from_time=0.5, record=True)
    assert len(results) == len(specs)
    for spec, res in zip(specs, results):
        unc = spec.uncertainty or sc.uncertainty
        scen = sc if spec.waves is None else tracking_scenario()
        if spec.waves is not None:
            scen.waves = spec.waves
        one = engine.run(scen, res.config.law, duration=3.0, seed=spec.seed,
                         config=res.config, arm_params=ArmParameters(uncertainty=unc),
                         **spec.timing())
        assert np.max(np.abs(one.q - res.run.q)) < 1e-9, spec
        e = one.q_ref - one.q
        k0 = 500
        ss = metrics.steady_slice(len(one.t))
        for j in range(2):
            assert res.rmse[j] == pytest.approx(metrics.rmse(e[k0:, j]), rel=1e-9)
            assert res.overshoot[j] == pytest.approx(metrics.overshoot(e[:, j]), rel=1e-9,
                                                     abs=1e-12)
            pk = float(np.ptp(one.tau[ss, j]))
            assert res.torque_pkpk[j] == pytest.approx(pk, rel=1e-9, abs=1e-12)
            assert res.steady_error[j] == pytest.approx(float(np.mean(np.abs(e[ss, j]))),
                                                        rel=1e-9)
        assert not res.diverged


def test_the_batch_figures_without_series_are_the_same():
    sc = tracking_scenario()
    with_series = run_batch(sc, _specs(), duration=2.0, record=True)
    without = run_batch(sc, _specs(), duration=2.0)
    for a, b in zip(with_series, without):
        assert b.run is None
        assert a.as_dict() == b.as_dict()


def test_the_batch_reports_each_runs_law_and_saturation():
    sc = setpoint_scenario()  # TDE-NRLSMC's step saturates the shoulder at first
    results = run_batch(sc, [RunSpec(law=Law.TDE_SMC), RunSpec(law=Law.TDE_NRLSMC)],
                        duration=2.0, record=True)
    assert [r.config.law for r in results] == [Law.TDE_SMC, Law.TDE_NRLSMC]
    for r in results:
        at_limit = np.mean(np.abs(r.run.tau) >= np.array([28.0, 11.0]), axis=0)
        assert r.saturated_share == pytest.approx(list(at_limit), abs=1e-12)
        assert json.loads(json.dumps(r.as_dict()))['law'] == r.config.law.value
    assert results[1].saturated_share[0] > 0.01
