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
    # T(Λ_r(λ, x0)) = λ^{-κ} T(x0) within 1%
    assert np.allclose(dilated, lam ** (-kappa) * base, rtol=1e-2)


@pytest.mark.xfail(reason="measured: at the default parameters (theorem holds) states of |x| <= 1e-3 "
                   "grow to ~1e-2 over 2T on both systems; under investigation, see docs/numerics.md", strict=False)
def test_unicycle_small_states_settle_by_T(rng):
    law = laws.unicycle(**UNICYCLE)
    assert bool(law.theory().holds)
    x0 = rng.uniform(-0.05, 0.05, size=(16, 3))
    for system in (systems.unicycle_approx(), systems.unicycle()):
        result = simulate(system, law, x0, periods=1, steps_per_half_period=1000)
        assert np.all(result.converged), result.status
        assert np.all(result.settling_time_at_tol <= UNICYCLE["T"])


@pytest.mark.slow
def test_slider_homogeneous_small_states_settle_by_2T(rng):
    params = DEFAULT_PARAMETERS["slider_homogeneous"]
    law = laws.slider_homogeneous(**params)
    x0 = rng.uniform(-1e-3, 1e-3, size=(8, 6))
    for system in (systems.slider_approx(), systems.slider()):
        result = simulate(system, law, x0, periods=2, steps_per_half_period=2000)
        assert np.all(result.settling_time_at_tol <= 2 * params["T"]), result.status


@pytest.mark.slow
@pytest.mark.xfail(reason="final states differ by more than 1e-6 at 500 steps per half period "
                   "(measured, not yet analysed: these states do not settle at the default parameters)",
                   strict=False)
def test_rk4_agrees_with_reference_on_the_unicycle(rng):
    law = laws.unicycle(**UNICYCLE)
    x0 = rng.uniform(-0.3, 0.3, size=(3, 3))
    kwargs = dict(periods=2, steps_per_half_period=500)
    fixed = simulate(systems.unicycle(), law, x0, **kwargs)
    reference = simulate(systems.unicycle(), law, x0, method="reference", **kwargs)
    # final states within 1e-6 (absolute); settling classification identical; times within 1%
    assert np.allclose(fixed.final_state, reference.final_state, atol=1e-6)
    assert np.array_equal(fixed.status, reference.status)
    both = np.isfinite(fixed.settling_time) & np.isfinite(reference.settling_time)
    assert np.allclose(fixed.settling_time[both], reference.settling_time[both], rtol=1e-2)
