"""The Section 4 study: the bar of the paper's Tables 4-5 and Figures 3-4."""

import json
import math
import os

import pytest

from uwmanip_control.core.sliding_mode import Law
from uwmanip_control.study import sim


@pytest.fixture(scope='module')
def tracking():
    result, _ = sim.compare(sim.tracking_scenario(), jobs=2)
    return result


@pytest.fixture(scope='module')
def setpoint():
    result, runs = sim.compare(sim.setpoint_scenario(), jobs=2)
    return result, runs


def rmse(result, label):
    return [j['rmse_rad'] for j in result['controllers'][label]['joints']]


def test_rmse_floor_of_the_tracking_case():
    assert sim.rmse_floor(sim.tracking_scenario()) == pytest.approx([0.0183, 0.0057], abs=1e-4)


def test_tde_nrlsmc_is_near_the_physical_floor_and_the_paper(tracking):
    ours = rmse(tracking, 'TDE-NRLSMC')
    floor = tracking['rmse_floor_rad']
    paper = (0.0145, 0.0045)
    for j in range(2):
        assert ours[j] >= floor[j] * 0.99  # nothing beats the floor
        assert ours[j] <= 1.35 * floor[j]
        assert ours[j] <= 2.0 * paper[j]


def test_tde_laws_order_as_in_the_paper(tracking):
    nrl, smc_tde = rmse(tracking, 'TDE-NRLSMC'), rmse(tracking, 'TDE-SMC')
    for j in range(2):
        assert nrl[j] <= 1.10 * smc_tde[j]
        for weak in ('SMC', 'NRLSMC'):
            assert rmse(tracking, weak)[j] >= 5.0 * max(nrl[j], smc_tde[j])


def test_setpoint_tde_smc_chatters_and_tde_nrlsmc_does_not(setpoint):
    result, _ = setpoint
    smc = result['controllers']['TDE-SMC']
    nrl = result['controllers']['TDE-NRLSMC']
    assert smc['torque_pk_pk_steady_nm'][0] >= 1.0
    assert max(nrl['torque_pk_pk_steady_nm']) < 0.01 * smc['torque_pk_pk_steady_nm'][0]
    mid = sum(sim.PAPER_HOLDING_BAND_NM) / 2.0
    for m in (smc, nrl):
        assert m['torque_mean_steady_nm'][0] == pytest.approx(mid, rel=0.15)


def test_setpoint_reaches_the_target(setpoint):
    _, runs = setpoint
    for run in runs.values():
        assert abs(run.q[-1, 0] - math.pi / 2) < 1e-3 and abs(run.q[-1, 1] - math.pi / 2) < 1e-3


def test_cli_json_has_the_documented_shape(capsys):
    assert sim.main(['compare', '--scenario', 'tracking', '--duration', '2', '--json',
                     '--jobs', '1']) == 0
    out = capsys.readouterr().out.strip()
    data = json.loads(out)  # exactly one JSON object, nothing else
    assert data['scenario'] == 'tracking'
    assert set(data['controllers']) == {'SMC', 'NRLSMC', 'TDE-SMC', 'TDE-NRLSMC'}
    c = data['controllers']['TDE-NRLSMC']
    assert [j['name'] for j in c['joints']] == ['joint1', 'joint2']
    assert set(c['joints'][0]) == {'name', 'rise_time_s', 'overshoot_rad', 'rmse_rad'}
    assert len(c['torque_pk_pk_steady_nm']) == 2 and len(c['torque_mean_steady_nm']) == 2


def test_cli_writes_the_figures(tmp_path, capsys):
    assert sim.main(['compare', '--scenario', 'setpoint', '--duration', '1', '--plot',
                     str(tmp_path), '--jobs', '1']) == 0
    names = sorted(os.listdir(tmp_path))
    assert names == ['fig3_tde_smc_setpoint.png', 'fig4_tde_nrlsmc_setpoint.png']
    assert all(os.path.getsize(tmp_path / n) > 10000 for n in names)
    assert sim.main(['compare', '--law', 'tde_nrlsmc', '--law', 'smc', '--duration', '1',
                     '--plot', str(tmp_path / 't'), '--jobs', '1']) == 0
    assert sorted(os.listdir(tmp_path / 't')) == ['fig5_tracking.png', 'fig6_errors.png',
                                                  'fig7_torques.png']
    capsys.readouterr()


def test_cli_rejects_bad_options(capsys):
    assert sim.main(['compare', '--dt', '0']) == 2
    assert '--dt=0.0 must be > 0' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sim.main(['compare', '--law', 'pid'])
    capsys.readouterr()


def test_seed_changes_the_waves_but_not_the_ordering():
    a, _ = sim.compare(sim.tracking_scenario(), [Law.TDE_NRLSMC], duration=3.0, seed=1, jobs=1)
    b, _ = sim.compare(sim.tracking_scenario(), [Law.TDE_NRLSMC], duration=3.0, seed=2, jobs=1)
    ra, rb = rmse(a, 'TDE-NRLSMC'), rmse(b, 'TDE-NRLSMC')
    assert ra != rb
    assert ra == pytest.approx(rb, rel=0.1)


def test_the_section_5_scenario_runs_on_its_link_beside_table_6(capsys):
    assert sim.main(['compare', '--scenario', 'experiment', '--duration', '3']) == 0
    text = capsys.readouterr().out
    assert 'scenario: experiment' in text and 'paper, Table 6: RMSE' in text
    assert '0.2990' in text and '0.3795' in text  # TDE-NRLSMC's Table 6 row
    assert sim.main(['compare', '--scenario', 'experiment', '--duration', '3', '--law',
                     'tde_nrlsmc', '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['link']['baud'] == 9600  # the scenario's own link, with no --link
    assert data['link']['control_period'] == pytest.approx(0.01875)
    sc = sim.SCENARIOS['experiment']()
    assert sc.waves.tp == pytest.approx(1.0 / 1.5) and sc.waves.hs == 0.2
    # At 1.5 Hz the waves barely reach the arm's base 1 m down: exp(-k z), k = w^2 / g.
    k = (2 * math.pi * 1.5) ** 2 / 9.81
    assert math.exp(-k * sc.waves.depth) < 2e-4
