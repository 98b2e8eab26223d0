"""Reaching terms (Eq. 8-10) in both forms of fin: continuity, oddness, signs."""

import math

from hypothesis import given, strategies as st
import pytest

from uwmanip_control.core import reaching_law as rl

finite = st.floats(-1e3, 1e3, allow_nan=False)
alphas = st.floats(0.05, 3.0)
deltas = st.floats(1e-4, 0.999)
gains = st.floats(1e-3, 100.0)
forms = st.sampled_from(list(rl.FinForm))


@given(alphas, deltas)
def test_fin_is_continuous_at_the_boundary_layer(alpha, delta):
    inside = rl.fin(delta, alpha, delta)
    outside = rl.fin(delta * (1.0 + 1e-12), alpha, delta)
    assert inside == pytest.approx(delta ** alpha, rel=1e-9)
    assert outside == pytest.approx(inside, rel=1e-9)
    assert rl.fin(-delta, alpha, delta) == pytest.approx(-inside, rel=1e-12)


@given(alphas, deltas)
def test_the_papers_fin_jumps_at_the_boundary_layer(alpha, delta):
    paper = rl.FinForm.PAPER
    assert rl.fin(delta, alpha, delta, paper) == pytest.approx(1.0)  # s / delta
    outside = rl.fin(delta * (1.0 + 1e-12), alpha, delta, paper)
    assert outside == pytest.approx(delta ** alpha, rel=1e-9)


@given(finite, alphas, deltas, forms)
def test_fin_is_odd(s, alpha, delta, form):
    assert rl.fin(-s, alpha, delta, form) == -rl.fin(s, alpha, delta, form)


def test_fin_table3_values():
    # Outside: |s|^0.5 sgn(s); inside: s * 0.01^-0.5 = 10 s.
    assert rl.fin(0.25, 0.5, 0.01) == pytest.approx(0.5)
    assert rl.fin(-0.005, 0.5, 0.01) == pytest.approx(-0.05)
    assert rl.fin_slope(0.5, 0.01) == pytest.approx(10.0)
    # The paper's form inside: s / 0.01 = 100 s.
    assert rl.fin(-0.005, 0.5, 0.01, rl.FinForm.PAPER) == pytest.approx(-0.5)
    assert rl.fin_slope(0.5, 0.01, rl.FinForm.PAPER) == pytest.approx(100.0)


@given(finite, gains, gains, st.floats(0.0, 100.0), alphas, deltas, forms)
def test_nrl_reaching_pushes_s_to_zero(s, k1, k2, k3, alpha, delta, form):
    r = rl.nrl_reaching(s, k1, k2, k3, alpha, delta, form)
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


@pytest.mark.parametrize('form', list(rl.FinForm))
def test_linear_gain_is_the_slope_at_zero(form):
    h = 1e-7
    slope = (rl.nrl_reaching(h, 3.0, 6.0, 2.0, 0.5, 0.01, form)
             - rl.nrl_reaching(-h, 3.0, 6.0, 2.0, 0.5, 0.01, form)) / (2 * h)
    assert slope == pytest.approx(rl.linear_gain_nrl(3.0, 6.0, 2.0, 0.5, 0.01, form),
                                  rel=1e-6)
    table3 = {rl.FinForm.CONTINUOUS: 36.0, rl.FinForm.PAPER: 306.0}[form]
    assert rl.linear_gain_nrl(3.0, 6.0, 0.0, 0.5, 0.01, form) == pytest.approx(table3)
