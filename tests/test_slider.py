"""The slider law of Theorem ``thm:slider_LFTS``: its cascade structure and where it settles.

Measured behaviour (docs/numerics.md, "Slider"): with (k1, k2, k3, k4, k5) = (4, 4, 4, 12, 64)
and k6 = 128 the homogeneous variant settles by 2T (every coordinate below 1e-5) from the 1e-4 box
on slider_approx and on the slider; k6 = 64 is below K6(64); the law as written settles nowhere.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from stabjax import laws, simulate, systems, trajectory

# condition-k4: k4 = 12 > 2^{-2κ2} k3^{1/(1+κ2)} = 2^{0.2} 4^{1/0.9} ≈ 5.5
TUNED = dict(T=2.0, kappa1=-0.25, kappa2=-0.1, mu=0.5, k1=4.0, k2=4.0, k3=4.0, k4=12.0, k5=64.0, k6=128.0)
BOX = 1e-4


def _phase_1_x4_rate_with_x5_bar(law, x34):
    """ẋ4 = u1 x5 of slider-simp1 in phase 1 with x5 := x̄5 (the first stage of the cascade)."""
    x = jnp.concatenate([jnp.zeros_like(x34), x34, jnp.zeros_like(x34)], axis=-1)
    _, _, x5_bar, _ = law.virtual_controls(x)
    u1 = law.phase_feedbacks()[0](x)[..., 0]
    return u1 * x5_bar


def test_first_stage_of_the_variant_is_the_thmDI_double_integrator(rng):
    # proof of thm:slider_LFTS: (x3, x4) with x5 = x̄5 must be the FLDI loop with k1 = k3, k2 = k4,
    # l = r3/r4 = 1/(1+κ2), which is what condition-k4 = g(1/(1+κ2), κ2, k3) is about
    kappa2 = TUNED["kappa2"]
    fldi = laws.di_desingularized(kappa=kappa2, l=1 / (1 + kappa2), k1=TUNED["k3"], k2=TUNED["k4"])
    x34 = rng.normal(size=(200, 2)) * 10.0 ** rng.uniform(-4, 0, size=(200, 2))
    expected = np.asarray(fldi.feedback(jnp.asarray(x34)))[..., 0]
    got = np.asarray(_phase_1_x4_rate_with_x5_bar(laws.slider_homogeneous(**TUNED), jnp.asarray(x34)))
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-300)
    # as written, ẋ4 = -k4{e4}^{r5(1+μ)} = -k4{e4}^{0.6}: not FLDI (whose exponent is 1+2κ2 = 0.8)
    as_written = np.asarray(_phase_1_x4_rate_with_x5_bar(laws.slider(**TUNED), jnp.asarray(x34)))
    r4 = 1 + kappa2
    e4 = np.sign(x34[:, 1]) * np.abs(x34[:, 1]) ** (1 / r4) + TUNED["k3"] ** (1 / r4) * x34[:, 0]
    r5 = (r4 + kappa2) * (1 - TUNED["mu"])
    np.testing.assert_allclose(
        as_written, -TUNED["k4"] * np.sign(e4) * np.abs(e4) ** (r5 * (1 + TUNED["mu"])), rtol=1e-10, atol=1e-300
    )
    assert not np.allclose(as_written, expected, rtol=1e-2)


def _settle(law, system, x0, steps_per_half_period, certify=False):
    # max-norm: the theorem's x(τ) = 0 in every coordinate (ρ̄ < 1e-6 would accept |x5| < 4e-3);
    # x5 chatters across 0 and holds x6 on a numerical floor ~2e6 h^3, hence h <= 1.25e-4
    return simulate(
        system,
        law,
        x0,
        periods=2,
        steps_per_half_period=steps_per_half_period,
        method="semi_implicit_euler",
        norm="max",
        tol=1e-5,
        certify=certify,
    )


# the fast end-to-end claim (both systems, h = 1.25e-4) is tests/test_paper_claims.py::
# test_slider_homogeneous_small_states_settle_by_2T


def test_coarse_step_leaves_x6_on_a_floor_above_tol(rng):
    # the same run at h = 5e-4: x6 stays at ~5e-5 (8x per halving of h: numerical, not the law)
    law = laws.slider_homogeneous(**TUNED)
    x0 = rng.uniform(-BOX, BOX, size=(2, 6))
    result = _settle(law, systems.slider_approx(), x0, steps_per_half_period=2000)
    assert not np.any(result.converged)
    assert np.all(np.abs(result.final_state[:, 5]) > 1e-5)
    assert np.all(np.abs(result.final_state[:, 5]) < 1e-3)


@pytest.mark.slow  # 11 s; the slider law as written, not settling, stays in the default run
@pytest.mark.filterwarnings("ignore:.*stalled on a floor")
def test_k6_below_K6_does_not_settle(rng):
    # the theorem's "k6 >= K6(k5)": at k5 = 64, k6 = 64 is not enough (x6 cannot follow x̄6)
    law = laws.slider_homogeneous(**dict(TUNED, k6=64.0))
    x0 = rng.uniform(-BOX, BOX, size=(6, 6))
    result = simulate(
        systems.slider_approx(), law, x0, periods=2, steps_per_half_period=1000, method="semi_implicit_euler", tol=1e-6
    )
    assert not np.any(result.converged)
    assert np.all(result.floor > 1.0)  # ρ̄ grows from ~1e-4: the loop is unstable, not slow


@pytest.mark.filterwarnings("ignore:.*stalled on a floor")
def test_law_as_written_does_not_settle_at_the_tuned_gains(rng):
    law = laws.slider(**TUNED)
    x0 = rng.uniform(-BOX, BOX, size=(6, 6))
    result = simulate(
        systems.slider_approx(), law, x0, periods=2, steps_per_half_period=1000, method="semi_implicit_euler", tol=1e-6
    )
    assert not np.any(result.converged)
    assert np.all(result.floor > 1.0)


@pytest.mark.slow
@pytest.mark.parametrize("T", [2.0, 4.0])
@pytest.mark.parametrize("system", [systems.slider_approx(), systems.slider()], ids=["slider_approx", "slider"])
def test_variant_settles_by_2T(system, T, rng):
    law = laws.slider_homogeneous(**dict(TUNED, T=T))
    x0 = rng.uniform(-BOX, BOX, size=(8, 6))
    result = _settle(law, system, x0, steps_per_half_period=int(4000 * T), certify=True)
    assert np.all(result.converged), result.status
    assert np.all(result.settling_time_at_tol <= 2 * law.T)
    # settled by 2T at dt/2 as well (the last exit time itself moves by ~1%: docs/numerics.md)
    assert np.all(result.status_refined == result.status)


@pytest.mark.slow
def test_exact_flow_settles_within_the_first_period(rng):
    # (x3 … x6) reach 0 in phase 1 and (x1, x2) in phase 2 of the first period; the exits in the
    # second period come from the numerical residual that phase 1 re-amplifies (x̄5 ∝ e4^{0.4})
    law = laws.slider_homogeneous(**TUNED)
    x0 = rng.uniform(-BOX, BOX, size=(3, 6))
    traj = trajectory(
        systems.slider(), law, x0, periods=1, steps_per_half_period=8000, method="semi_implicit_euler", save_every=40
    )
    size = np.max(np.abs(traj.x), axis=-1)
    late_phase_2 = (traj.t > 0.95 * law.T) & (traj.t <= law.T)
    assert np.all(size[:, late_phase_2] < 1e-5)
    phase_1_end = np.argmin(np.abs(traj.t - law.T / 2))
    assert np.all(np.max(np.abs(traj.x[:, phase_1_end, 2:]), axis=-1) < 1e-5)  # (x3 … x6) done by T/2
    assert np.all(np.abs(traj.x[:, phase_1_end, 1]) > 1e-3)  # while ẋ2 = u1 >= 0 has moved x2


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:.*stalled on a floor")
def test_default_gains_do_not_settle(rng):
    # the earlier defaults (k1, …, k6) = (1, 1.5, 1, 2, 4, 8): the (x3, x4) stage alone needs
    # ~2.3 s from the 1e-3 box, more than T/2 = 1
    law = laws.slider_homogeneous(
        **{
            **laws.DEFAULT_PARAMETERS["slider_homogeneous"],
            "k1": 1.0,
            "k2": 1.5,
            "k3": 1.0,
            "k4": 2.0,
            "k5": 4.0,
            "k6": 8.0,
        }
    )
    x0 = rng.uniform(-BOX, BOX, size=(6, 6))
    result = simulate(
        systems.slider_approx(), law, x0, periods=2, steps_per_half_period=1000, method="semi_implicit_euler", tol=1e-6
    )
    assert not np.any(result.converged)
