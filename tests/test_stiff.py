"""Stiff gains and chattering: the issue's unicycle example (k3 = 1200 > h ≈ 1126)."""

import warnings

import numpy as np

from stabjax import Status, laws, simulate, systems

STIFF = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)


def _run(dt, method, norm="max", tol=None):
    law = laws.unicycle(**STIFF)
    assert bool(law.theory().holds)
    # x2 = 0: phase 1 reduces to ẋ3 = -k3 {x3}^{1/3}, which reaches 0 at 1.5 x3^{2/3}/k3 ≈ 4e-4
    x0 = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, -0.4]])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = simulate(systems.unicycle_approx(), law, x0, periods=1, dt=dt, method=method, norm=norm, tol=tol)
    # the chattering warning comes exactly when some trajectory is CHATTERING
    assert any("stalled on a floor" in str(w.message) for w in caught) == bool(
        np.any(result.status == Status.CHATTERING)
    )
    return result


def test_rk4_two_cycle_amplitude_and_chattering_status():
    coarse, fine = _run(1e-4, "rk4"), _run(2.5e-5, "rk4")
    # issue: about 4e-3 at h = 1e-4 and 5e-4 at h = 2.5e-5
    assert np.allclose(coarse.floor, 4e-3, rtol=0.05)
    assert np.allclose(fine.floor, 5e-4, rtol=0.05)
    # a 2-cycle of ẏ = -k{y}^β scales as (k h)^{1/(1-β)}: ratio 4^{1.5} = 8 for h/4
    assert np.allclose(coarse.floor / fine.floor, 4**1.5, rtol=0.01)
    assert np.all(coarse.status == Status.CHATTERING) and np.all(fine.status == Status.CHATTERING)
    assert not np.any(coarse.converged)
    assert np.allclose(np.abs(coarse.final_state[:, 2]), coarse.floor)


def test_homogeneous_norm_sees_the_same_cycle_as_a_small_radius():
    # the amplitudes are those of x3 (max-norm); x3 has weight r3 = 1+κ2-ν = 0.3, so in
    # ρ̄ (the default settling norm) the 4e-3 cycle is a radius 4e-3^{1/0.3} ≈ 1e-8, below 1e-6
    max_norm, homogeneous = _run(1e-4, "rk4"), _run(1e-4, "rk4", norm="homogeneous", tol=1e-6)
    assert np.allclose(homogeneous.floor, max_norm.floor ** (1 / 0.3), rtol=0.05)
    assert np.all(homogeneous.status == Status.SETTLED)


def test_semi_implicit_euler_settles_where_rk4_chatters():
    result = _run(1e-4, "semi_implicit_euler")
    assert np.all(result.status == Status.SETTLED)
    assert np.all(result.floor < 1e-12)
    exact = 1.5 * np.abs([0.1, -0.4]) ** (2 / 3) / STIFF["k3"]  # |x3|^{1-β}/(k3 (1-β)), β = 1/3
    # at h = 1e-4 the exact times are 2.7 and 6.8 steps: the reported time is first order in h,
    # measured at h = 1e-5 (11% and 4.6% high) and 5e-6 (5.8% and 2.4%), its error bar containing exact
    fine, finer = _run(1e-5, "semi_implicit_euler"), _run(5e-6, "semi_implicit_euler")
    error_fine, error_finer = fine.settling_time - exact, finer.settling_time - exact
    assert np.all(np.abs(error_fine) < 0.15 * exact)
    assert np.all(np.abs(error_fine) <= fine.settling_time_error)
    assert np.all(np.abs(error_finer) <= finer.settling_time_error)
    assert np.all((error_fine / error_finer > 1.6) & (error_fine / error_finer < 2.4))
