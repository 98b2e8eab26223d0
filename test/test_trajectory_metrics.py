"""Reference profiles, profile switching, metrics definitions, the discrete-time check."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from uwmanip_control.core import metrics, stability
from uwmanip_control.core.sliding_mode import ControllerConfig, Law
from uwmanip_control.core.trajectory import (HoldProfile, QuinticMove,
                                             ReferenceGenerator, setpoint_from, sine_from,
                                             SineProfile)
from uwmanip_control.core.validation import ParameterError


def test_sine_default_is_equation_21():
    p, v, a = SineProfile().sample(3.0)
    assert p == pytest.approx([0.6 * math.sin(-7.0), 0.2 * math.sin(-7.0)])
    assert v == pytest.approx([0.6 * math.cos(-7.0), 0.2 * math.cos(-7.0)])
    assert a == pytest.approx([-0.6 * math.sin(-7.0), -0.2 * math.sin(-7.0)])


def test_quintic_move_is_rest_to_rest():
    m = QuinticMove((0.0, 1.0), (1.0, -1.0), 2.0, 1.0)
    for t, pos in ((0.0, [0.0, 1.0]), (1.0, [0.0, 1.0]), (3.0, [1.0, -1.0]), (9.0, [1.0, -1.0])):
        p, v, a = m.sample(t)
        assert p == pytest.approx(pos) and v == [0.0, 0.0] and a == [0.0, 0.0]
    p, v, _ = m.sample(2.0)
    assert p == pytest.approx([0.5, 0.0]) and v[0] == pytest.approx(1.875 / 2.0)


def derivative_checks(gen, t0, t1, n=4000):
    ts = np.linspace(t0, t1, n)
    pts = [gen.sample(t) for t in ts]
    p = np.array([x[0] for x in pts])
    v = np.array([x[1] for x in pts])
    a = np.array([x[2] for x in pts])
    dt = ts[1] - ts[0]
    return p, v, a, dt


def assert_derivatives(gen, t0, t1, atol_v, atol_a):
    """Velocity and acceleration of ``gen`` are the derivatives of its position on [t0, t1]."""
    p, v, a, dt = derivative_checks(gen, t0, t1)
    assert np.allclose(np.gradient(p, dt, axis=0)[2:-2], v[2:-2], atol=atol_v)
    assert np.allclose(np.gradient(v, dt, axis=0)[2:-2], a[2:-2], atol=atol_a)


@settings(max_examples=25, deadline=None)
@given(st.floats(0.5, 20.0), st.sampled_from(['sine', 'setpoint', 'hold']))
def test_switching_profiles_never_jumps(t_switch, kind):
    gen = ReferenceGenerator(SineProfile(), blend_time=1.0)
    before = gen.sample(t_switch)
    if kind == 'sine':
        new = sine_from(2, 0.3, 2.0, 0.0, 0.5)
    elif kind == 'setpoint':
        new = setpoint_from(before[0], (1.0, 1.0), 2.0, t_switch)
    else:
        new = HoldProfile(tuple(before[0]))
    gen.switch(t_switch, new)
    after = gen.sample(t_switch)
    for k in range(3):
        assert after[k] == pytest.approx(before[k], abs=1e-12)
    # Velocity and acceleration stay the derivatives of position through the blend.
    assert_derivatives(gen, t_switch, t_switch + 2.0, 2e-3, 2e-2)
    # After the blend the new profile alone remains.
    assert gen.sample(t_switch + 1.5)[0] == pytest.approx(new.sample(t_switch + 1.5)[0])


finite = st.floats(-3.0, 3.0)


@settings(max_examples=25, deadline=None)
@given(st.lists(finite, min_size=6, max_size=6), st.floats(0.0, 20.0))
def test_beginning_from_a_held_point_joins_it_and_then_the_profile(held, t0):
    """A restarted trajectory node starts at the controller's point (p, v, a), no step."""
    point = (held[0:2], held[2:4], held[4:6])
    gen = ReferenceGenerator(SineProfile(), blend_time=1.0)
    gen.begin_from(t0, point)
    start = gen.sample(t0)
    for k in range(3):
        assert start[k] == pytest.approx(point[k], abs=1e-12)
    assert_derivatives(gen, t0, t0 + 1.5, 5e-3, 5e-2)
    assert gen.sample(t0 + 1.2)[0] == pytest.approx(SineProfile().sample(t0 + 1.2)[0])
    with pytest.raises(ParameterError):
        gen.begin_from(t0, ([0.0], [0.0], [0.0]))


def test_bad_profile_values_are_refused():
    with pytest.raises(ParameterError, match='amplitude'):
        sine_from(2, -1.0, 1.0, 0.0, 0.0)
    with pytest.raises(ParameterError, match='exactly 2'):
        sine_from(2, [0.1, 0.2, 0.3], 1.0, 0.0, 0.0)
    with pytest.raises(ParameterError, match='move_duration'):
        setpoint_from((0.0, 0.0), (1.0, 1.0), -1.0, 0.0)


def test_metric_definitions():
    t = np.linspace(0.0, 10.0, 10001)
    e = np.exp(-t)
    assert metrics.rmse(np.array([3.0, -4.0])) == pytest.approx(math.sqrt(12.5))
    assert metrics.rise_time(t, e) == pytest.approx(math.log(9.0), abs=2e-3)
    assert metrics.overshoot(e) == 0.0
    e2 = np.exp(-t) * np.cos(3.0 * t)
    assert metrics.overshoot(e2) == pytest.approx(-np.min(e2))
    tau = np.column_stack([np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0), np.ones(len(t))])
    ch = metrics.chattering(t, tau)
    assert ch['torque_pk_pk_steady_nm'] == [2.0, 0.0]
    assert ch['torque_mean_steady_nm'][1] == 1.0
    assert ch['torque_tv_steady_nm_per_s'][0] == pytest.approx(2.0 * 2000 / 2.0, rel=1e-3)


def test_stability_check_at_1khz_and_at_the_link_rate():
    cfg = ControllerConfig()
    fast = stability.check(cfg, 0.001, stability.ARM_INERTIA_BOUNDS)
    assert stability.worst(fast) is stability.Severity.OK
    unknown = stability.check(cfg, 0.001)
    assert any(f.rule == 'eq17' and 'cannot be checked' in f.message for f in unknown)
    bad = stability.check(cfg.updated(mbar=(0.1, 0.5)), 0.001, stability.ARM_INERTIA_BOUNDS)
    assert any(f.rule == 'eq17' and f.severity is stability.Severity.UNSTABLE and f.joint == 1
               for f in bad)
    with pytest.raises(ValueError, match='dt'):
        stability.check(cfg, 0.0)


def test_sign_law_is_reported_as_chattering_by_design():
    f = stability.check(ControllerConfig(law=Law.TDE_SMC), 0.001, stability.ARM_INERTIA_BOUNDS)
    assert any(x.rule == 'sign_band' for x in f)


def test_the_trajectory_refuses_a_profile_or_target_beyond_its_limits():
    from uwmanip_control.core.params import defaults
    from uwmanip_control.supervision.trajectory_params import Settings, SPECS
    values = defaults(SPECS)
    Settings(values)  # Eq. 21 and the pi/2 setpoint fit the URDF soft limits
    for key, bad in (('target', [1.8, 0.0]), ('amplitude', [1.9, 0.2]),
                     ('offset', [0.0, -2.2])):
        with pytest.raises(ParameterError, match='position_limits'):
            Settings(dict(values, **{key: bad}))
