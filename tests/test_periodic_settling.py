"""Settling times of the periodic laws: the phase-aware estimate against an independent reference,
certification, and horizons longer than the settling."""

import warnings

import numpy as np
import pytest
from _unicycle_reference import reference_settling_times, sliding_settling_times

from stabjax import laws, simulate, systems
from stabjax.integrators import SemiImplicitEuler

# the paper's planned figure (fig:simu1): T = 2, ν = 0.5, κ1 = -0.5, κ2 = -0.1, l = 3, k1 = 10, k2 = k3 = 5
PAPER = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)
TOL = 1e-4
#: the ladder reaches tol·10^-4; the reference resolves the arrival to the same depth
DEPTH = TOL * 1e-4


@pytest.fixture(scope="module")
def paper_point():
    x0 = np.random.default_rng(1).uniform(-0.2, 0.2, size=(24, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = simulate(
            systems.unicycle(),
            laws.unicycle(**PAPER),
            x0,
            periods=5,
            steps_per_half_period=500,
            method="semi_implicit_euler",
            tol=TOL,
            certify=True,
        )
    # numpy RK4 at a step 8x finer, the exact phase-2 tail of x1 (tests/_unicycle_reference.py)
    reference = reference_settling_times(PAPER, x0, periods=5, steps_per_half_period=8 * 500, depth=DEPTH)
    return x0, result, reference


def test_paper_point_intervals_contain_the_reference(paper_point):
    _, result, reference = paper_point
    assert np.all(np.isfinite(reference)) and np.all(result.converged)
    gap = np.abs(result.settling_time - reference)
    contains = gap <= result.settling_time_error
    # measured: 23 of 24 here, 59 of 60 on 60 states (the miss: a phase 1 that ends with x3 ~ 1e-5,
    # where the step decides whether x2 is left for the next period)
    assert contains.mean() >= 0.95, (gap, result.settling_time_error)
    assert np.mean(gap <= 5e-3 * reference) >= 0.95
    # the bars are not vacuous: a few milliseconds on times of 3 to 7 s
    assert np.median(result.settling_time_error) < 2e-2


def test_paper_point_times_are_certified(paper_point):
    _, result, _ = paper_point
    assert np.mean(result.certified[result.converged] == 1) >= 0.95


def test_paper_point_arrivals_are_in_phase_2(paper_point):
    # x1 is not steered in phase 1 (ẋ1 = |x2|^ν cos x3 >= 0 there): the arrivals lie in (kT + T/2, (k+1)T]
    _, result, reference = paper_point
    phase_2 = np.mod(result.settling_time, PAPER["T"]) >= PAPER["T"] / 2 - 1e-12
    assert np.all(phase_2[np.isfinite(reference)])
    # and the time after which the state stays in the tol ball is not after the arrival
    assert np.all(result.settling_time_at_tol <= result.settling_time + 1e-12)


# the stiff gains: k3 = 1200 > h(l, κ2, ν, k2) ≈ 1126
STIFF = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)


@pytest.fixture(scope="module")
def stiff_point():
    x0 = np.random.default_rng(3).uniform(-0.1, 0.1, size=(24, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # two periods: the settling (by T) must not move when the horizon is longer
        runs = {
            components: simulate(
                systems.unicycle_approx(),
                laws.unicycle(**STIFF),
                x0,
                periods=2,
                steps_per_half_period=1000,
                method=SemiImplicitEuler(components=components),
                tol=TOL,
                certify=True,
            )
            for components in ("declared", "actuated")
        }
    return x0, runs["declared"], sliding_settling_times(STIFF, x0), runs["actuated"]


def test_stiff_reference_is_converged(stiff_point):
    x0, _, reference, _ = stiff_point
    assert np.all(np.isfinite(reference))
    # a longer RK4 reaching phase at a finer step moves it by less than 1e-5 s (measured 6e-7)
    finer = sliding_settling_times(STIFF, x0, reach_time=0.1, h=5e-6)
    np.testing.assert_allclose(finer, reference, rtol=0, atol=1e-5)


def test_stiff_point_intervals_contain_the_reference(stiff_point):
    _, result, reference, _ = stiff_point
    assert np.all(result.converged)
    gap = np.abs(result.settling_time - reference)
    # measured: 24 of 24 contained, median error 2.1e-3 relative (the step's first-order error:
    # 9.1e-4 at 2000 steps per half period), bars 8.6e-3 s; before x2 was implicit (its 2-cycle
    # ±1e-13 set x3 = x̄3 = ∓6e-4, which phase 2 fed back into x2) 22 of 24, 10 within 0.5%, and 4
    # of 24 on two periods
    assert np.mean(gap <= result.settling_time_error) >= 0.95
    assert np.mean(gap <= 5e-3 * reference) >= 0.95
    assert np.median(result.settling_time_error) < 2e-2
    assert np.mean(result.certified[result.converged] == 1) >= 0.95
    assert not np.any(result.reexcited)


def test_stiff_point_with_x2_explicit_is_flagged_not_falsely_certain(stiff_point):
    # the default scheme (implicit in x1 and x3 only): on two periods the leaked residual is settled
    # again in period 2 and most times are a period late; the dt/2 pair does not claim otherwise:
    # measured 4 of 24 contained, 10 of the 20 late ones certified at dt/2. Escalation certifies 20 of
    # them at dt/4 or dt/8: the scheme's own limit as h -> 0 is a period late (x2's explicit 2-cycle of
    # about 1e-13 sets x3 = x̄3 ~ |x2|^0.3 ~ 6e-4 at every step), which no refinement of the step reveals
    _, _, reference, explicit_x2 = stiff_point
    late = explicit_x2.settling_time > reference + 0.5
    assert late.mean() >= 0.5
    assert np.mean(explicit_x2.certify_level[late] == 1) <= 0.6


def test_a_longer_horizon_does_not_move_the_settling_time():
    # RK4 at h = 5e-3 leaves floors that the next phase 1 re-excites (x1 driven by |x2|^ν):
    # the first settling is kept, and the re-excited trajectories are flagged
    x0 = np.random.default_rng(1).uniform(-0.2, 0.2, size=(60, 3))
    runs = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for periods in (3, 6):
            runs[periods] = simulate(
                systems.unicycle(),
                laws.unicycle(**PAPER),
                x0,
                periods=periods,
                steps_per_half_period=200,
                method="rk4",
                tol=1e-6,
            )
    short, long = runs[3], runs[6]
    settled_early = short.converged & (short.settling_time < 5.5)
    assert settled_early.sum() >= 10
    assert np.all(long.converged[settled_early])
    np.testing.assert_allclose(long.settling_time[settled_early], short.settling_time[settled_early], atol=1e-9, rtol=0)
    reexcited = long.reexcited == 1
    assert reexcited.any()  # measured: 8 of 60
    # re-excited: the ball is left again after the arrival, so "stays settled from" comes later
    assert np.all(long.settling_time_at_tol[reexcited] > long.settling_time[reexcited] + PAPER["T"] / 2)
    assert np.all(long.reexcited[~long.converged] == 0)


def test_the_refined_floor_tells_a_held_residual_from_the_steps():
    # k3 = 30 below h(4, -0.1, 0.5, 2) = 45: phase 1 leaves x3 ≈ 9e-3 that phase 2 (u2 = 0) holds, ρ̄
    # just below tol 1e-4; at dt/2 the floor stays (measured ratio 0.96 – 0.98). RK4's 2-cycle at the
    # stiff point is the step's: it falls as h^5 in ρ̄ (ratio 1/32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        held = simulate(
            systems.unicycle(),
            laws.unicycle(**{**STIFF, "kappa2": -0.1, "k2": 2.0, "k3": 30.0}),
            np.array([[0.00163202, -0.00037211, -0.06589034]]),
            periods=1,
            steps_per_half_period=2000,
            method="semi_implicit_euler",
            tol=TOL,
            certify=True,
        )
        numerical = simulate(
            systems.unicycle_approx(),
            laws.unicycle(**STIFF),
            np.array([[0.0, 0.0, 0.1]]),
            periods=1,
            dt=1e-4,
            method="rk4",
            tol=TOL,
            certify=True,
        )
    assert abs(held.final_state[0, 2]) > 5e-3 and held.floor[0] > TOL / 10
    assert held.floor_refined[0] / held.floor[0] > 0.9
    assert numerical.floor_refined[0] / numerical.floor[0] < 0.5
