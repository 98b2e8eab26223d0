"""The four laws, TDE (Eq. 7), saturation, start-up, gaps, validation, bumpless changes."""

import math

from hypothesis import given, settings, strategies as st
import pytest

from uwmanip_control.core import reaching_law as rl
from uwmanip_control.core import tde
from uwmanip_control.core.sliding_mode import (ControllerConfig, Law, LAW_SPEC, SampleRejected,
                                               SlidingModeController)
from uwmanip_control.core.validation import ParameterError


class DoubleIntegrator:
    """M qdd + H = tau per joint, integrated exactly under a zero-order hold."""

    def __init__(self, m, h, q0=(0.0, 0.0)):
        self.m, self.h = m, h
        self.q = list(q0)
        self.qd = [0.0] * len(m)

    def step(self, tau, dt):
        for i in range(len(self.m)):
            a = (tau[i] - self.h[i]) / self.m[i]
            self.q[i] += self.qd[i] * dt + 0.5 * a * dt * dt
            self.qd[i] += a * dt


def run_loop(ctrl, plant, dt, steps, ref=(0.5, -0.3), t0=0.0):
    outs = []
    for k in range(steps):
        out = ctrl.step(t0 + k * dt, plant.q, plant.qd, ref, (0.0, 0.0), (0.0, 0.0))
        plant.step(out.tau, dt)
        outs.append(out)
    return outs


@pytest.mark.parametrize('delay', [1, 3])
def test_tde_is_exact_after_lambda_samples_when_mbar_equals_m(delay):
    h = (3.0, -2.0)
    cfg = ControllerConfig.create(2, law=Law.TDE_NRLSMC, mbar=(0.1, 0.1), delay_samples=delay)
    ctrl = SlidingModeController(cfg)
    outs = run_loop(ctrl, DoubleIntegrator((0.1, 0.1), h), 0.001, 20)
    # Sample 0 starts the buffers; pairs exist from sample 1; sample `delay` uses a real one.
    assert outs[0].h_hat == [0.0, 0.0]
    for out in outs[delay:]:
        assert out.h_hat == pytest.approx(list(h), abs=1e-9)


def test_tde_estimator_pairs_torque_with_the_following_acceleration():
    m = tde.new_memory(1, 1, [0.0])
    assert tde.take_sample(m, 0.0, [0.0], [0.0], False, 0.1, 0.0) == tde.FIRST
    m.tau_prev[0] = 2.0  # applied from t = 0 on
    assert tde.take_sample(m, 0.01, [0.5], [0.0], False, 0.1, 0.0) == tde.CONTINUED
    h = [0.0]
    assert tde.estimate(m, [0.02], 0.0, h)  # a = 50 rad/s^2 under tau = 2
    assert h == pytest.approx([2.0 - 0.02 * 50.0])
    # The torque the arm reports instead of the one recorded, when asked to.
    tde.take_sample(m, 0.02, [1.0], [3.0], True, 0.1, 0.0)
    tde.estimate(m, [0.02], 0.0, h)
    assert h == pytest.approx([3.0 - 0.02 * 50.0])
    # A gap longer than max_gap restarts from the applied torque at rest.
    assert tde.take_sample(m, 0.5, [1.0], [3.0], True, 0.1, 0.0) == tde.GAP
    assert not tde.estimate(m, [0.02], 0.0, h) and h == [2.0]


def test_a_new_delay_keeps_the_most_recent_pairs():
    m = tde.new_memory(1, 3, [0.0])
    for k in range(5):  # the pair taken at sample k >= 1 has the torque 10 k
        m.tau_prev[0] = 10.0 * k
        tde.take_sample(m, 0.1 * k, [0.0], [0.0], False, 1.0, 0.0)

    def oldest_first(mem):
        lam, head = len(mem.buf_tau), int(mem.scalars[tde.HEAD])
        return [mem.buf_tau[(head + j) % lam] for j in range(lam)]
    assert oldest_first(m) == [20.0, 30.0, 40.0]
    assert oldest_first(tde.resized(m, 2)) == [30.0, 40.0]
    assert oldest_first(tde.resized(m, 5)) == [20.0, 20.0, 20.0, 30.0, 40.0]


def test_acceleration_filter_smooths_with_the_documented_pole():
    m = tde.new_memory(1, 1, [0.0])
    tde.take_sample(m, 0.0, [0.0], [0.0], False, 0.1, 10.0)
    tde.take_sample(m, 0.001, [0.001], [0.0], False, 0.1, 10.0)  # raw step to 1 rad/s^2
    g = 1.0 - math.exp(-2.0 * math.pi * 10.0 * 0.001)
    assert m.acc == pytest.approx([g])


@pytest.mark.parametrize('form', list(rl.FinForm))
def test_closed_loop_follows_the_reaching_law_on_a_double_integrator(form):
    dt = 0.0005
    cfg = ControllerConfig.create(2, law=Law.TDE_NRLSMC, mbar=(0.2, 0.2), fin_form=form)
    ctrl = SlidingModeController(cfg)
    outs = run_loop(ctrl, DoubleIntegrator((0.2, 0.2), (1.0, -1.0)), dt, 3000)
    # Integrate s_dot = -reaching(s) from the sample where TDE is exact.
    s_model = list(outs[2].s)
    for k in range(2, 2999):
        for i in range(2):
            r = rl.nrl_reaching(s_model[i], 3.0, 6.0, 0.0, 0.5, 0.01, form)
            s_model[i] -= dt * r
        for i in range(2):
            assert outs[k + 1].s[i] == pytest.approx(s_model[i], abs=2e-3)
    assert max(abs(x) for x in outs[-1].s) < 1e-3


def test_law_outputs_match_equations_8_and_11():
    for law in Law:
        cfg = ControllerConfig.create(2, law=law, k3=0.7, epsilon=4.0, mbar=(0.1, 0.1))
        ctrl = SlidingModeController(cfg)
        ctrl.reset([1.5, -0.5])
        out = ctrl.step(0.0, (0.1, 0.2), (0.3, -0.1), (0.4, 0.1), (0.2, 0.0), (1.0, -2.0))
        for i in range(2):
            e = (0.4, 0.1)[i] - (0.1, 0.2)[i]
            ed = (0.2, 0.0)[i] - (0.3, -0.1)[i]
            s = 5.0 * e + ed
            if law.uses_nrl:
                r = rl.nrl_reaching(s, 3.0, 6.0, 0.7, 0.5, 0.01, cfg.fin_form)
            else:
                r = rl.sign_reaching(s, 4.0, 0.7)
            tau = 0.1 * ((1.0, -2.0)[i] + 5.0 * ed + r)
            if law.uses_tde:
                tau += (1.5, -0.5)[i]  # H_hat starts from the applied torque
            assert out.tau_command[i] == pytest.approx(tau)
            assert out.s[i] == pytest.approx(s)


def test_saturation_feeds_the_applied_torque_back_into_tde():
    cfg = ControllerConfig.create(2, law=Law.TDE_SMC, torque_limits=(1.0, 1.0), mbar=(0.1, 0.1))
    ctrl = SlidingModeController(cfg)
    plant = DoubleIntegrator((0.1, 0.1), (5.0, 5.0))  # needs 5 N m, gets 1
    outs = run_loop(ctrl, plant, 0.001, 500)
    for prev, out in zip(outs, outs[1:]):
        assert all(abs(x) <= 1.0 for x in out.tau)
        # H_hat = tau_applied(t - 1) - Mbar qdd: the applied 1 N m, never the command.
        a = [(prev.tau[i] - 5.0) / 0.1 for i in range(2)]
        assert out.h_hat == pytest.approx([prev.tau[i] - 0.1 * a[i] for i in range(2)])
    assert outs[-1].saturated == [True, True]
    # No wind-up: the estimate is the true load, not a growing integral.
    assert outs[-1].h_hat == pytest.approx([5.0, 5.0], rel=1e-6)


def test_start_up_has_no_kick_and_starts_from_the_applied_torque():
    ctrl = SlidingModeController(ControllerConfig())
    ctrl.reset([20.0, 1.0])
    out = ctrl.step(0.0, (1.5, 1.5), (0.0, 0.0), (1.5, 1.5), (0.0, 0.0), (0.0, 0.0))
    assert out.restarted
    assert out.tau == pytest.approx([20.0, 1.0])  # e = e_dot = 0: exactly the held torque
    # The first sample differentiates nothing: a stale zero velocity cannot kick.
    out = ctrl.step(0.001, (1.5, 1.5), (0.0, 0.0), (1.5, 1.5), (0.0, 0.0), (0.0, 0.0))
    assert out.tau == pytest.approx([20.0, 1.0])


def test_a_feedback_gap_restarts_cleanly():
    ctrl = SlidingModeController(ControllerConfig.create(2, max_gap=0.05))
    plant = DoubleIntegrator((0.1, 0.1), (2.0, 1.0), q0=(0.5, -0.3))
    outs = run_loop(ctrl, plant, 0.001, 300)
    held = outs[-1].tau
    plant.qd = [3.0, -3.0]  # the arm moved while feedback was gone
    out = ctrl.step(1.0, plant.q, plant.qd, (0.5, -0.3), (0.0, 0.0), (0.0, 0.0))
    assert out.restarted and ctrl.restarts == 1
    # H_hat restarts from the last applied torque; no velocity difference across the gap.
    assert out.h_hat == pytest.approx(held)


def test_time_must_increase():
    ctrl = SlidingModeController(ControllerConfig())
    ctrl.step(1.0, (0, 0), (0, 0), (0, 0), (0, 0), (0, 0))
    with pytest.raises(SampleRejected, match='does not follow'):
        ctrl.step(1.0, (0, 0), (0, 0), (0, 0), (0, 0), (0, 0))
    with pytest.raises(SampleRejected, match='expected 2'):
        ctrl.step(2.0, (0,), (0, 0), (0, 0), (0, 0), (0, 0))


@pytest.mark.parametrize('name,value,rule', [
    ('c', 0.0, '(0, inf)'), ('c', -1.0, '(0, inf)'), ('k1', 0.0, '(0, inf)'),
    ('k2', -2.0, '(0, inf)'), ('k3', -0.1, '[0, inf)'), ('delta', 0.0, '(0, 1)'),
    ('delta', 1.0, '(0, 1)'), ('alpha', 0.0, '(0, inf)'), ('mbar', 0.0, '(0, inf)'),
    ('mbar', (0.1, -0.1), '(0, inf)'), ('torque_limits', 0.0, '(0, 28]'),
    ('torque_limits', 29.0, '(0, 28]'),
    ('epsilon', -1.0, '[0, inf)'), ('c', math.nan, 'finite'), ('k1', math.inf, 'finite'),
    ('c', (1.0, 2.0, 3.0), 'exactly 2'), ('k1', 'x', 'a number or exactly 2 numbers'),
    ('delay_samples', 0, 'in [1, 1000]'), ('delay_samples', 1.5, 'an integer'),
    ('accel_cutoff_hz', -1.0, '[0, 10000]'), ('max_gap', 0.0, '[0.001, 10]'),
    ('law', 'pid', 'one of smc'), ('gain', 1.0, 'known controller parameter'),
])
def test_invalid_parameters_name_the_rule(name, value, rule):
    """The config is checked by the law's specs (LAW_SPECS): their rule, word for word."""
    with pytest.raises(ParameterError) as err:
        ControllerConfig().updated(**{name: value})
    msg = str(err.value)
    assert name in msg and rule in msg
    assert repr(value)[:3] in msg or 'nan' in msg or 'inf' in msg
    spec = LAW_SPEC.get(name)
    if spec is not None and spec.range_text:
        assert spec.range_text in msg  # the same range the node declares and the README shows


@settings(max_examples=60, deadline=None)
@given(st.floats(0.01, 3.0), st.floats(0.1, 30.0))
def test_valid_parameters_are_accepted_and_broadcast(c, k1):
    cfg = ControllerConfig().updated(c=c, k1=k1)
    assert cfg.c == (c, c) and cfg.k1 == (k1, k1)


def test_law_switch_is_bumpless_and_blends_out():
    def run(blend):
        cfg = ControllerConfig.create(2, law=Law.TDE_NRLSMC, blend_time=blend, mbar=(0.1, 0.1))
        ctrl = SlidingModeController(cfg)
        plant = DoubleIntegrator((0.1, 0.1), (8.0, 3.0))
        outs = run_loop(ctrl, plant, 0.001, 400)
        ctrl.set_config(cfg.updated(law=Law.SMC))
        more = run_loop(ctrl, plant, 0.001, 2000, t0=0.4)
        return outs[-1].tau, more
    before, after = run(0.2)
    step = max(abs(after[0].tau[i] - before[i]) for i in range(2))
    assert step < 0.05
    raw_before, raw_after = run(0.0)
    assert max(abs(raw_after[0].tau[i] - raw_before[i]) for i in range(2)) > 2.0
    # After ~10 time constants the offset is gone: pure SMC output remains.
    last = after[-1]
    e_dot = last.e_dot
    for i in range(2):
        r = rl.sign_reaching(last.s[i], 5.0, 0.0)
        assert last.tau_command[i] == pytest.approx(0.1 * (5.0 * e_dot[i] + r), abs=1e-3)


def test_gain_change_applies_at_the_next_sample():
    ctrl = SlidingModeController(ControllerConfig.create(2, law=Law.NRLSMC, blend_time=0.0))
    args = ((0.0, 0.0), (0.0, 0.0), (0.5, 0.5), (0.0, 0.0), (0.0, 0.0))
    a = ctrl.step(0.0, *args)
    ctrl.set_config(ctrl.config.updated(k2=12.0))
    b = ctrl.step(0.001, *args)
    assert b.tau_command[0] - a.tau_command[0] == pytest.approx(0.1 * 6.0 * math.tanh(2.5),
                                                                rel=1e-6)


class RampingLoad(DoubleIntegrator):
    """A DoubleIntegrator whose load H [N m] grows by ``slope`` [N m/s], held per interval."""

    def __init__(self, m, h, slope):
        super().__init__(m, h)
        self.slope = slope
        self.t = 0.0

    def step(self, tau, dt):
        super().step(tau, dt)
        self.t += dt
        self.h = [self.h[i] + self.slope[i] * dt for i in range(len(self.h))]


@settings(max_examples=40, deadline=None)
@given(slope=st.floats(-50.0, 50.0), lead=st.floats(0.001, 0.1), dt=st.floats(0.001, 0.03))
def test_tde_extrapolation_carries_a_ramping_load_along_its_slope(slope, lead, dt):
    # Mbar = M: the raw H_hat is the load of the last interval whatever the torque, so the
    # extrapolated estimate must be that plus lead times the ramp's slope, from the second
    # measured sample on, and the raw one before.
    m, h0 = (0.1, 0.2), (1.0, -2.0)
    outs = {}
    for hl in (0.0, lead):
        cfg = ControllerConfig.create(2, law=Law.TDE_NRLSMC, mbar=m, tde_lead_time=hl,
                                      torque_limits=(28.0, 28.0))  # saturated or not
        outs[hl] = run_loop(SlidingModeController(cfg), RampingLoad(m, h0, (slope, -slope)),
                            dt, 8)
    for k, (off, on) in enumerate(zip(outs[0.0], outs[lead])):
        if k < 2:  # sample 0 is the restart's tau0, sample 1 the first measured estimate
            assert on.h_hat == pytest.approx(off.h_hat, abs=1e-9)
        else:
            assert on.h_hat == pytest.approx([off.h_hat[0] + lead * slope,
                                              off.h_hat[1] - lead * slope], abs=1e-6)


def test_tde_extrapolation_does_not_kick_at_a_restart_or_a_gain_change():
    # The arm holds a 16 N m load; the controller starts from no torque.  Its first measured
    # H_hat jumps from the restart's 0 to 16 N m: extrapolating that jump would command
    # tens of N m more.  Nor does it extrapolate across a change of Mbar.
    m, h = (0.5, 0.1), (16.0, 4.0)
    cfg = ControllerConfig.create(2, law=Law.TDE_NRLSMC, mbar=m, tde_lead_time=0.05,
                                  blend_time=0.0)
    ctrl = SlidingModeController(cfg)
    plant = DoubleIntegrator(m, h)
    outs = run_loop(ctrl, plant, 0.02, 3, ref=(0.0, 0.0))
    assert [o.h_hat[0] for o in outs] == pytest.approx([0.0, 16.0, 16.0], abs=1e-9)
    ctrl.set_config(cfg.updated(mbar=(0.25, 0.05)))  # H_hat now differs: no slope across it
    out = ctrl.step(0.06, plant.q, plant.qd, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    raw = ctrl.raw_estimate()
    assert out.h_hat == pytest.approx(raw, abs=1e-12)
    gap = ctrl.step(0.06 + 2 * cfg.max_gap, plant.q, plant.qd, (0.0, 0.0), (0.0, 0.0),
                    (0.0, 0.0))
    assert gap.restarted  # a gap restarts TDE from the applied torque: raw, not carried
    assert gap.h_hat == pytest.approx(ctrl.raw_estimate(), abs=1e-12)
    assert gap.h_hat == pytest.approx(out.tau, abs=1e-12)
