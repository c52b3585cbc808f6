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
    result = simulate(
        systems.double_integrator(), law, np.concatenate([x0, x0_dilated]), t1=10.0, dt=1e-3, method="rk4"
    )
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


# Definition epsilontoujours from the start time s = T/2, at the paper's figure gains (docs/numerics.md,
# "Paper claims: findings"): the arrival is 3T/2 + δ > s + T, δ = |Δx1|^{-κ1}/(-κ1 k1) ∝ ε^{-κ1(ν-κ2)}
PAPER_FIGURE = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)
EXCESS_EXPONENT = -PAPER_FIGURE["kappa1"] * (PAPER_FIGURE["nu"] - PAPER_FIGURE["kappa2"])  # 0.3


def _on_rho_spheres(radii, n, seed=7):
    """Dilations Λ_r(ε) (deflambdar) of the same n directions of ρ̄ = 1, r the phase-1 weights."""
    p = PAPER_FIGURE
    r = np.array([p["nu"] - p["kappa2"], 1.0, 1 + p["kappa2"] - p["nu"]])
    d = np.random.default_rng(seed).normal(size=(n, 3))
    d = d / np.sum(np.abs(d) ** (1 / r), -1, keepdims=True) ** r
    return np.concatenate([d * eps**r for eps in radii])


@pytest.fixture(scope="module")
def from_half_period():
    from _unicycle_reference import arrival_times

    radii, n = (1e-3, 1e-5), 4
    x0 = _on_rho_spheres(radii, n)
    s, T = 1.0, PAPER_FIGURE["T"]
    # two reference steps: RK4 for phase 1, phase 2 exact (tests/_unicycle_reference.py)
    coarse, fine = (arrival_times(PAPER_FIGURE, x0, t0=s, h=h, periods=2)[0] for h in (4e-4, 2e-4))
    with pytest.warns(UserWarning, match="k3_bound"):  # k3 = 5 < h(l, κ2, ν, k2) = 202.4: outside the theorem
        result = simulate(
            systems.unicycle(),
            laws.unicycle(**PAPER_FIGURE),
            x0,
            periods=2,
            t0=s,
            steps_per_half_period=4000,
            method="rk4",
        )
    return radii, n, s + T, coarse, fine, result


def test_from_half_period_a_small_state_arrives_after_s_plus_T(from_half_period):
    radii, n, deadline, coarse, fine, result = from_half_period
    excess = fine - deadline
    # every state arrives in the phase 2 after the next phase 1, δ > 0 (1.7e-3 … 1.6e-2 s measured),
    # far above the reference's step dependence (|δ(h) − δ(h/2)| ≤ 6e-8 s measured)
    assert np.all((excess > 1e-3) & (excess < 0.05)), excess
    assert np.allclose(coarse, fine, rtol=0, atol=1e-6)
    # stabjax from t0 = T/2 says the same: settled, after s + T, its bar around the reference
    assert np.all(result.status == 0), result.status
    stabjax_excess = np.asarray(result.settling_time) - PAPER_FIGURE["T"]
    assert np.all(np.abs(stabjax_excess - excess) <= np.asarray(result.settling_time_error))
    assert np.all(np.abs(stabjax_excess - excess) < 1e-4)  # measured ≤ 4e-5 (h = 2.5e-4)


def test_the_excess_shrinks_at_the_homogeneous_exponent(from_half_period):
    radii, n, deadline, _, fine, result = from_half_period
    excess = (fine - deadline).reshape(len(radii), n)
    slopes = np.log10(excess[0] / excess[1]) / np.log10(radii[0] / radii[1])
    # -κ1(ν-κ2) = 0.3 exactly on the approximation; measured 0.2996 - 0.2998 on the real unicycle
    assert np.allclose(slopes, EXCESS_EXPONENT, atol=0.005), slopes
    stabjax_excess = (np.asarray(result.settling_time) - PAPER_FIGURE["T"]).reshape(len(radii), n)
    stabjax_slopes = np.log10(stabjax_excess[0] / stabjax_excess[1]) / np.log10(radii[0] / radii[1])
    assert np.allclose(stabjax_slopes, EXCESS_EXPONENT, atol=0.005), stabjax_slopes


@pytest.mark.slow
def test_excess_exponent_fit_over_three_decades():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "figures"))
    import unicycle_t0_excess as excess

    radii = 10.0 ** np.arange(-3.0, -6.01, -0.5)
    _, rows = excess.measure(start_times=(0.0, 1.0, 1.5), radii=radii)
    for s, row in rows.items():
        for name in ("reference", "stabjax"):
            mean, half, _ = excess.fit_exponent(radii, excess.tail_of(PAPER_FIGURE, row[name]))
            # measured 0.2997 - 0.3000, half-widths ≤ 3e-4
            assert abs(mean - EXCESS_EXPONENT) < 0.005 and half < 0.002, (s, name, mean, half)
        holds = row["reference"] <= s + PAPER_FIGURE["T"]
        # the claim fails for every state from T/2 and holds for every one from 0 and 3T/4
        assert not holds.any() if s == 1.0 else holds.all(), (s, holds.mean())
