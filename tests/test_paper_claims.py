"""The paper's claims as tests: homogeneous scaling of settling times, settling by T / 2T,
and agreement of fixed-step RK4 with the diffrax reference on the periodic laws."""

import numpy as np
import pytest

from stabjax import dilate, laws, simulate, systems
from stabjax.laws import DEFAULT_PARAMETERS

UNICYCLE = DEFAULT_PARAMETERS["unicycle"]


@pytest.mark.parametrize("name", ["di_g2", "di_desingularized"])
def test_di_settling_time_scales_with_dilation(name, rng):
    law = laws.LAWS[name](**DEFAULT_PARAMETERS[name])
    kappa = DEFAULT_PARAMETERS[name]["kappa"]
    x0 = rng.uniform(-1, 1, size=(3, 2))
    lam = 0.3
    x0_dilated = np.asarray(dilate((1.0, 1 + kappa), lam, x0))
    assert np.allclose(x0_dilated, x0 * lam ** np.array([1.0, 1 + kappa]))  # deflambdar
    result = simulate(systems.double_integrator(), law, np.concatenate([x0, x0_dilated]), t1=10.0, dt=1e-3)
    base, dilated = result.settling_time[:3], result.settling_time[3:]
    # T(Λ_r(λ, x0)) = λ^{-κ} T(x0): within the two error bars, and 1e-4 relative
    # (measured gaps: 1e-6 for di_g2, 2e-5 for di_desingularized)
    errors = result.settling_time_error
    gap = np.abs(dilated - lam ** (-kappa) * base)
    assert np.all(gap <= errors[3:] + lam ** (-kappa) * errors[:3])
    assert np.allclose(dilated, lam ** (-kappa) * base, rtol=1e-4)


# the stiff example: k3 = 1200 > h(4, -0.2, 0.5, 5) ≈ 1126, so thm:unicycle_LFTS_1 holds
STIFF_UNICYCLE = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)


def test_unicycle_small_states_settle_by_T(rng):
    law = laws.unicycle(**STIFF_UNICYCLE)
    assert bool(law.theory().holds)
    # "small": the 0.1-box (measured: all of 200 samples settle; from the 0.3-box only half do)
    x0 = rng.uniform(-0.1, 0.1, size=(16, 3))
    for system in (systems.unicycle_approx(), systems.unicycle()):
        # semi-implicit Euler: RK4 would need h*k3 << 1 to stay off its 2-cycle (tests/test_stiff.py)
        result = simulate(
            system, law, x0, periods=1, steps_per_half_period=1000, method="semi_implicit_euler", tol=1e-4
        )
        assert np.all(result.converged), result.status
        assert np.all(result.settling_time_at_tol <= law.T)
        # x1 reaches 0 only in phase 2: most of the estimates to the origin say so (the ones
        # whose tol-ball is reached in phase 1 with x1 still ~1e-3 cannot; docs/numerics.md)
        assert np.mean(result.settling_time > law.T / 2) >= 0.8


# the cascade study's gains (docs/numerics.md, "Slider"): condition-k4 holds (12 > 5.5), k5 = 64,
# k6 = 128 > K6(64) (k6 = 64 is not enough); the default gains (1, 1.5, 1, 2, 4, 8) are far too slow
SLIDER_TUNED = dict(T=2.0, kappa1=-0.25, kappa2=-0.1, mu=0.5, k1=4.0, k2=4.0, k3=4.0, k4=12.0, k5=64.0, k6=128.0)


def test_slider_homogeneous_small_states_settle_by_2T(rng):
    law = laws.slider_homogeneous(**SLIDER_TUNED)
    report = law.theory()
    assert bool(report.holds)  # every checkable hypothesis, condition-k4 included
    assert {c.name for c in report.unchecked} == {"k5_large", "k6_large"}  # K5, K6 not in the paper
    # "small": the 1e-4 box (x5 peaks at 0.4 - 0.8 rad from it, near 2 rad from the 1e-3 box)
    x0 = rng.uniform(-1e-4, 1e-4, size=(3, 6))
    for system in (systems.slider_approx(), systems.slider()):
        # every coordinate below 1e-5 (max-norm): x6 sits on a numerical floor ~2e6 h^3, 8e-7 here
        result = simulate(
            system, law, x0, periods=2, steps_per_half_period=8000, method="semi_implicit_euler", norm="max", tol=1e-5
        )
        assert np.all(result.converged), result.status
        assert np.all(result.settling_time_at_tol <= 2 * law.T)


@pytest.mark.slow
def test_rk4_agrees_with_reference_on_the_unicycle(rng):
    # the paper's figure gains (not stiff: k3 = 5); measured gaps 2.4e-5 at 500 and 1.5e-6 at
    # 2000 steps per half period: the fixed-step error shrinks as h^2 (the non-smooth origin)
    law = laws.unicycle(T=2, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3, k1=10, k2=5, k3=5)
    x0 = rng.uniform(-0.3, 0.3, size=(3, 3))
    kwargs = dict(periods=2, steps_per_half_period=500)
    fixed = simulate(systems.unicycle(), law, x0, **kwargs)
    reference = simulate(systems.unicycle(), law, x0, method="reference", **kwargs)
    # absolute 1e-4 near the origin (x1 sits on RK4's floor ~2e-5 at h = 2e-3), relative 1e-4 on a
    # state that winds up (x3 = 5.09 rad: the two differ by 4e-4)
    assert np.allclose(fixed.final_state, reference.final_state, rtol=1e-4, atol=1e-4)
    assert np.array_equal(fixed.status, reference.status)
    both = np.isfinite(fixed.settling_time) & np.isfinite(reference.settling_time)
    assert np.allclose(fixed.settling_time[both], reference.settling_time[both], rtol=1e-2)
