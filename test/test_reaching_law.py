"""Reaching terms (Eq. 8-10): continuity, oddness, signs."""

import math

from hypothesis import given, strategies as st
import pytest

from uwmanip_control.core import reaching_law as rl

finite = st.floats(-1e3, 1e3, allow_nan=False)
alphas = st.floats(0.05, 3.0)
deltas = st.floats(1e-4, 0.999)
gains = st.floats(1e-3, 100.0)


@given(alphas, deltas)
def test_fin_is_continuous_at_the_boundary_layer(alpha, delta):
    inside = rl.fin(delta, alpha, delta)
    outside = rl.fin(delta * (1.0 + 1e-12), alpha, delta)
    assert inside == pytest.approx(delta ** alpha, rel=1e-9)
    assert outside == pytest.approx(inside, rel=1e-9)
    assert rl.fin(-delta, alpha, delta) == pytest.approx(-inside, rel=1e-12)


@given(finite, alphas, deltas)
def test_fin_is_odd(s, alpha, delta):
    assert rl.fin(-s, alpha, delta) == -rl.fin(s, alpha, delta)


def test_fin_table3_values():
    # Outside: |s|^0.5 sgn(s); inside: s * 0.01^-0.5 = 10 s.
    assert rl.fin(0.25, 0.5, 0.01) == pytest.approx(0.5)
    assert rl.fin(-0.005, 0.5, 0.01) == pytest.approx(-0.05)
    assert rl.fin_slope(0.5, 0.01) == pytest.approx(10.0)


@given(finite, gains, gains, st.floats(0.0, 100.0), alphas, deltas)
def test_nrl_reaching_pushes_s_to_zero(s, k1, k2, k3, alpha, delta):
    r = rl.nrl_reaching(s, k1, k2, k3, alpha, delta)
    if s == 0.0:
        assert r == 0.0
    else:
        assert math.copysign(1.0, r) == math.copysign(1.0, s)
        assert (s > 0.0) == (r > 0.0)  # V = s^2 / 2 decreases under s_dot = -r (Eq. 15)


@given(finite, gains, st.floats(0.0, 100.0))
def test_sign_reaching_pushes_s_to_zero(s, eps, k):
    r = rl.sign_reaching(s, eps, k)
    assert s * r >= 0.0
    if s != 0.0:
        assert abs(r) >= eps


def test_linear_gain_is_the_slope_at_zero():
    h = 1e-7
    slope = (rl.nrl_reaching(h, 3.0, 6.0, 2.0, 0.5, 0.01)
             - rl.nrl_reaching(-h, 3.0, 6.0, 2.0, 0.5, 0.01)) / (2 * h)
    assert slope == pytest.approx(rl.linear_gain_nrl(3.0, 6.0, 2.0, 0.5, 0.01), rel=1e-6)
    assert rl.linear_gain_nrl(3.0, 6.0, 0.0, 0.5, 0.01) == pytest.approx(36.0)
