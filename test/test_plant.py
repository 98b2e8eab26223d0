"""The underwater arm: structure of Eq. 1, energy, buoyancy, waves, integration."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from uwmanip_driver.mock.plant import ArmParameters, quantise, Uncertainty, UnderwaterArm
from uwmanip_driver.mock.waves import jonswap, pierson_moskowitz, WaveField, WaveParameters

angles = st.floats(-math.pi, math.pi)
rates = st.floats(-6.0, 6.0)


@settings(max_examples=200)
@given(angles, angles)
def test_mass_matrix_is_symmetric_positive_definite(q1, q2):
    m = np.array(UnderwaterArm().mass_matrix((q1, q2)))
    assert m[0, 1] == m[1, 0]
    assert np.all(np.linalg.eigvalsh(m) > 0.0)


@settings(max_examples=200)
@given(angles, angles, rates, rates)
def test_mdot_minus_2c_is_skew_symmetric(q1, q2, v1, v2):
    arm = UnderwaterArm()
    h = 1e-6
    mp = np.array(arm.mass_matrix((q1 + h * v1, q2 + h * v2)))
    mm = np.array(arm.mass_matrix((q1 - h * v1, q2 - h * v2)))
    mdot = (mp - mm) / (2 * h)
    n = mdot - 2.0 * np.array(arm.coriolis_matrix((q1, q2), (v1, v2)))
    assert np.allclose(n, -n.T, atol=1e-5)


@settings(max_examples=50, deadline=None)
@given(angles, angles, rates, rates)
def test_inlined_derivative_matches_the_term_by_term_model(q1, q2, v1, v2):
    waves = WaveField(WaveParameters(hs=0.5, depth=0.2))
    arm = UnderwaterArm(ArmParameters(uncertainty=Uncertainty.paper()), waves)
    state, tau, wave = (q1, q2, v1, v2), (3.0, -1.0), waves.kinematics(1.234)
    m = np.array(arm.mass_matrix(state[:2]))
    c = np.array(arm.coriolis_matrix(state[:2], state[2:]))
    rhs = (np.array(tau) - c @ np.array(state[2:]) - np.array(arm.gravity_vector(state[:2]))
           + np.array(arm.hydro_forces(state, wave)))
    assert np.allclose(arm.derivative(state, tau, wave)[2:], np.linalg.solve(m, rhs),
                       rtol=1e-9, atol=1e-9)


def run(arm, state, seconds, dt=0.001, tau=(0.0, 0.0)):
    for k in range(int(seconds / dt)):
        state = arm.step(k * dt, state, tau, dt)
    return state


def test_energy_is_conserved_without_drag_waves_or_torque():
    arm = UnderwaterArm(ArmParameters(c_d=0.0))  # buoyancy and added mass stay: conservative
    s0 = (1.2, -0.7, 0.5, 1.0)
    s1 = run(arm, s0, 3.0)
    assert arm.energy(s1) == pytest.approx(arm.energy(s0), rel=1e-6)


def test_energy_decays_with_drag():
    arm = UnderwaterArm()
    s0 = (1.2, -0.7, 0.5, 1.0)
    energies = [arm.energy(s0)]
    s = s0
    for _ in range(6):
        s = run(arm, s, 0.5)
        energies.append(arm.energy(s))
    assert all(b < a for a, b in zip(energies, energies[1:]))
    assert energies[-1] < 0.5 * energies[0]


def test_buoyancy_lowers_the_holding_torque_and_matches_the_paper_band():
    q = (math.pi / 2, math.pi / 2)
    wet = UnderwaterArm().holding_torque(q)[0]
    dry = UnderwaterArm(ArmParameters(submerged=False)).holding_torque(q)[0]
    assert dry == pytest.approx(35.3, abs=0.1)  # 10*9.81*0.15 + 7*9.81*0.3
    assert wet < dry
    assert wet == pytest.approx((19.28 + 22.36) / 2.0, rel=0.01)


def test_holding_torque_holds_the_arm_still():
    arm = UnderwaterArm()
    q = (0.9, -0.4)
    s = run(arm, (q[0], q[1], 0.0, 0.0), 1.0, tau=arm.holding_torque(q))
    assert s[0] == pytest.approx(q[0], abs=1e-9) and s[1] == pytest.approx(q[1], abs=1e-9)


def test_uncertainty_scales_gravity_and_inertia():
    q = (0.7, 0.3)
    nominal, true = UnderwaterArm(), UnderwaterArm(ArmParameters(uncertainty=Uncertainty.paper()))
    assert true.gravity_vector(q)[0] == pytest.approx(1.2 * nominal.gravity_vector(q)[0])
    assert true.mass_matrix(q)[0][0] == pytest.approx(1.1 * nominal.mass_matrix(q)[0][0])


def test_torque_is_saturated_at_the_actuator_peaks():
    assert UnderwaterArm().saturate((100.0, -100.0)) == (28.0, -11.0)


def test_invalid_arm_parameters_are_refused():
    with pytest.raises(ValueError, match='masses'):
        UnderwaterArm(ArmParameters(masses=(0.0, 7.0)))
    with pytest.raises(ValueError, match='joint_inertias'):
        UnderwaterArm(ArmParameters(joint_inertias=(0.01, 0.135)))


def test_rk4_converges_at_fourth_order():
    arm = UnderwaterArm(ArmParameters(c_d=0.0))
    s0 = (1.0, 0.5, 0.0, 0.0)
    ref = run(arm, s0, 0.5, dt=0.0001)
    err = [abs(run(arm, s0, 0.5, dt=dt)[0] - ref[0]) for dt in (0.004, 0.002)]
    assert err[0] / err[1] > 10.0  # 2^4 = 16 for a fourth-order method


def test_wave_spectra_and_synthesis():
    wp = 2 * math.pi / 3.0
    w = np.linspace(0.2, 8.0, 4000)
    m0 = np.trapezoid(pierson_moskowitz(w, 0.2, wp), w)
    assert 4 * math.sqrt(m0) == pytest.approx(0.2, rel=0.02)
    m0j = np.trapezoid(jonswap(w, 0.2, wp), w)
    assert 4 * math.sqrt(m0j) == pytest.approx(0.2, rel=0.05)
    field = WaveField(WaveParameters(n_bands=200, w_max_ratio=5.0))
    assert field.surface_hs() == pytest.approx(0.2, rel=0.06)


def test_waves_are_reproducible_and_grid_lookup_equals_direct_sum():
    a, b = WaveField(WaveParameters(seed=7)), WaveField(WaveParameters(seed=7))
    c = WaveField(WaveParameters(seed=8))
    assert a.kinematics(2.5) == b.kinematics(2.5)
    assert a.kinematics(2.5) != c.kinematics(2.5)
    direct = a.direct(np.array([2.5]))[0]
    assert np.allclose(a.kinematics(2.5), direct, atol=1e-12)
    # The table (angle addition from each chunk's first point) over several chunks, against
    # the band-by-band sum: no error accumulates along a chunk.
    grid = a.grid_array(3 * 4096 + 7)
    times = np.arange(grid.shape[1]) * a.grid_step
    assert np.max(np.abs(grid.T - a.direct(times))) < 1e-13
    assert [a.kinematics(float(i) * a.grid_step) for i in (0, 4095, 4096, 12290)] == \
        [tuple(grid[:, i]) for i in (0, 4095, 4096, 12290)]
    # Acceleration is the time derivative of velocity.
    h = 1e-5
    up, um = a.kinematics(3.0 + h), a.kinematics(3.0 - h)
    ax = (up[0] - um[0]) / (2 * h)
    assert ax == pytest.approx(a.kinematics(3.0)[2], rel=1e-4)


def test_velocity_decays_with_depth():
    shallow = WaveField(WaveParameters(depth=0.0))
    deep = WaveField(WaveParameters(depth=5.0))
    ts = np.linspace(0, 20, 400)
    rms = [np.sqrt(np.mean(f.direct(ts)[:, 0] ** 2)) for f in (shallow, deep)]
    assert rms[1] < 0.3 * rms[0]


def test_invalid_wave_parameters_are_refused():
    with pytest.raises(ValueError, match='tp'):
        WaveField(WaveParameters(tp=0.0))


def test_encoder_quantisation():
    step = 2 * math.pi / 800000
    assert quantise(1.0, 800000) == pytest.approx(1.0, abs=step / 2)
    assert round(quantise(1.0, 800000) / step) == pytest.approx(quantise(1.0, 800000) / step)


def test_a_swaying_base_acts_on_the_wet_mass_and_moves_the_flow():
    """The base's acceleration a_b: a pseudo-force -m_wet a_b at each link's centre.

    Checked against its definition: the generalised force of a horizontal force F on the
    centre of each link is F d(x_centre)/dq, by finite differences of the kinematics.
    """
    from uwmanip_driver.mock.waves import SwayField, SwayParameters
    arm = UnderwaterArm(ArmParameters(), None)
    q, qd, tau = (0.4, -0.7), (0.0, 0.0), (0.0, 0.0)
    ab = 1.3  # [m/s^2]
    still = arm.derivative((*q, *qd), tau)
    moved = arm.derivative((*q, *qd), tau, base_accel=ab)
    k = arm.constants
    l1, lc1, lc2 = k.l1, k.lc1, k.lc2

    def centres(q1, q2):
        return (lc1 * math.sin(q1), l1 * math.sin(q1) + lc2 * math.sin(q1 + q2))
    eps = 1e-7
    gen = []
    for j in range(2):
        dq = [0.0, 0.0]
        dq[j] = eps
        plus = centres(q[0] + dq[0], q[1] + dq[1])
        minus = centres(q[0] - dq[0], q[1] - dq[1])
        gen.append(sum(-m * ab * (p - n) / (2 * eps)
                       for m, p, n in zip((k.mw1, k.mw2), plus, minus)))
    m = np.array(arm.mass_matrix(q))
    expected = np.linalg.solve(m, gen)
    assert np.allclose(np.array(moved[2:]) - np.array(still[2:]), expected, rtol=1e-6)
    # The wet masses: the links less the water they displace.
    assert 0.0 < k.mw1 < 10.0 and 0.0 < k.mw2 < 7.0
    # The flow the plant sees is the water's less the base's (here: still water).
    sway = SwayField(SwayParameters(amplitude=0.02, period=0.5), grid_step=0.0005)
    swaying = UnderwaterArm(ArmParameters(), None, sway)
    (ux, uy, ax, ay), a_b = swaying.flow(0.1)
    vb, ab2 = sway.kinematics(0.1)
    assert (ux, uy, ax, ay, a_b) == (-vb, 0.0, -ab2, 0.0, ab2)
    w = 2 * math.pi / 0.5
    assert vb == pytest.approx(0.02 * w * math.cos(w * 0.1))
    assert ab2 == pytest.approx(-0.02 * w * w * math.sin(w * 0.1))
