"""Settling times against exact answers and an independent DOP853 reference."""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from stabjax import Status, laws, settling, simulate, systems
from stabjax.laws import DEFAULT_PARAMETERS


def np_spow(x, a):
    return np.sign(x) * np.abs(x) ** a


@pytest.mark.parametrize("a, k", [(0.5, 1.0), (0.8, 2.0), (0.95, 1.0), (0.3, 0.7)])
def test_scalar_law_exact_settling_time(a, k):
    x0 = np.array([[1.0], [-0.3], [2.5]])
    exact = np.abs(x0[:, 0]) ** (1 - a) / (k * (1 - a))  # READING.md, scalar check
    law = laws.integrator_power(kappa=a - 1, k=k)
    result = simulate(systems.integrator(), law, x0, t1=float(np.ceil(1.5 * exact.max())), dt=1e-3, method="rk4")
    assert np.all(result.converged)
    error = np.abs(result.settling_time - exact)
    assert np.all(error <= 1e-6 * exact), error / exact
    # the estimate bounds the extrapolation error; the step's own error (~1e-8 T here) is certify's job
    assert np.all(error <= result.settling_time_error + 1e-7 * exact)


def test_near_zero_degree_tail_bias_is_removed_and_error_is_honest():
    # κ = -0.05: from the tol ball the time to go is tol^{0.05}/0.05 ≈ 10 out of 20
    a, k = 0.95, 1.0
    x0 = np.array([[1.0], [0.5], [-2.0]])
    exact = np.abs(x0[:, 0]) ** (1 - a) / (k * (1 - a))
    result = simulate(systems.integrator(), laws.integrator_power(kappa=a - 1, k=k), x0, t1=32.0, dt=2e-3, method="rk4")
    tail = exact - result.settling_time_at_tol
    assert np.allclose(tail, result.tol ** (1 - a) / (k * (1 - a)), rtol=1e-3)  # the bias is real
    error = np.abs(result.settling_time - exact)
    assert np.all(error < 1e-8 * exact)
    # honest up to rounding of t (1e-10 of T), and not pessimistic by more than 100x
    assert np.all(error <= result.settling_time_error + 1e-10 * exact)
    # not absurdly pessimistic: within 100x of the actual error, or the documented floor of
    # settling.STEP_ERROR steps (the ladder does not see the integrator's own error)
    floor = settling.STEP_ERROR * float(result.dt)
    assert np.all(result.settling_time_error <= np.maximum(100 * np.maximum(error, 1e-10 * exact), floor))


def test_near_zero_degree_double_integrator_error_bars_are_honest():
    # κ = -0.05 on di_g2 (monotone): compare with the same law at h/2 and the exact scaling
    law = laws.di_g2(kappa=-0.05, k1=1.0, k2=3.0)
    x0 = np.array([[1.0, 0.0], [0.5 ** (1 / 1), 0.0]])  # dilation λ = 0.5 of the first state (r1 = 1)
    result = simulate(systems.double_integrator(), law, x0, t1=40.0, dt=2e-3, method="rk4")
    assert np.all(result.converged)
    # T(Λ(λ,x)) = λ^{-κ} T(x) (homogeneity): the extrapolated times obey it, the at-tol ones do not
    # here the ladder is far from geometric (error bars of 1-20%): check the bars are honest
    t_big, t_small = result.settling_time
    e_big, e_small = result.settling_time_error
    assert abs(t_small - 0.5**0.05 * t_big) <= e_small + 0.5**0.05 * e_big
    # and the extrapolation removes most of the tail that the at-tol times miss
    assert np.all(result.settling_time - result.settling_time_at_tol > 1.0)


def _di_fields():
    """Independent numpy transcriptions of FLDIBP, FLDIH, FLDI/FLDI1: field, weights, degree."""

    def g1(kappa, k1, k2):
        return lambda x: np.array(
            [x[1], -k1 * np_spow(x[0], 1 + 2 * kappa) - k2 * np_spow(x[1], (1 + 2 * kappa) / (1 + kappa))]
        )

    def g2(kappa, k1, k2):
        return lambda x: np.array(
            [
                x[1],
                -k2
                * np_spow(
                    np_spow(x[1], (1 - kappa) / (1 + kappa))
                    + k1 ** ((1 - kappa) / (1 + kappa)) * np_spow(x[0], 1 - kappa),
                    (1 + 2 * kappa) / (1 - kappa),
                ),
            ]
        )

    def desing(kappa, l, k1, k2):
        return lambda x: np.array(
            [
                x[1],
                -k2
                * np_spow(
                    np_spow(x[1], l) - np_spow(-k1 * np_spow(x[0], 1 + kappa), l), (1 + 2 * kappa) / (l * (1 + kappa))
                ),
            ]
        )

    return {"di_g1": g1, "di_g2": g2, "di_desingularized": desing}


def reference_settling_time(field, weights, kappa, x0, shrink=1e-3):
    """T(x0) by DOP853 (rtol 1e-11) and homogeneity: integrate until the homogeneous norm
    ρ̄ = Σ|x_i|^{1/r_i} has shrunk by ``shrink`` (event), dilate the state back by 1/shrink
    (time scales by shrink^{-κ}), repeat: T = Σ_j shrink^{-κ j} τ_j."""
    r = np.asarray(weights)

    def rho(x):
        return np.sum(np.abs(x) ** (1 / r))

    x, total, scale = np.asarray(x0, float), 0.0, 1.0
    for _ in range(200):
        target = shrink * rho(x)

        def event(t, y, target=target):
            return rho(y) - target

        event.terminal, event.direction = True, -1
        sol = solve_ivp(
            lambda t, y: field(y), (0, 1e4), x, method="DOP853", rtol=1e-11, atol=1e-13 * rho(x), events=event
        )
        tau = sol.t_events[0][0]
        total += scale * tau
        x, scale = shrink ** (-r) * sol.y_events[0][0], scale * shrink ** (-kappa)
        if scale * tau < 1e-13 * total:
            return total
    raise AssertionError("reference did not converge")


def _check_against_reference(name, x0):
    params = DEFAULT_PARAMETERS[name]
    kappa = params["kappa"]
    field = _di_fields()[name](**params)
    reference = np.array([reference_settling_time(field, (1.0, 1 + kappa), kappa, x) for x in x0])
    result = simulate(
        systems.double_integrator(),
        laws.LAWS[name](**params),
        x0,
        t1=float(np.ceil(1.5 * reference.max())),
        dt=1e-3,
        method="rk4",
    )
    relative = np.abs(result.settling_time - reference) / reference
    assert np.all(relative < 5e-3), relative
    assert np.all(np.abs(result.settling_time - reference) <= result.settling_time_error), relative


def test_di_g2_against_dop853_reference():
    _check_against_reference("di_g2", np.array([[1.0, 0.0]]))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["di_g1", "di_g2", "di_desingularized"])
def test_di_laws_against_dop853_reference(name):
    _check_against_reference(name, np.array([[1.0, 0.0], [0.3, 1.0], [-0.5, 0.8]]))


@pytest.mark.slow
def test_di_modified_against_diffrax_reference():
    # (DOP853 is very slow on ẋ1 = |x1|^ν x2 at tight tolerance; use the diffrax reference)
    params = DEFAULT_PARAMETERS["di_modified"]
    law, system = laws.di_modified(**params), systems.modified_double_integrator(params["nu"])
    x0 = np.array([[1.0, 0.0], [0.3, 1.0], [-0.5, 0.8]])
    fixed = simulate(system, law, x0, t1=8.0, dt=1e-3, method="rk4")
    reference = simulate(system, law, x0, t1=8.0, dt=1e-3, method="reference")
    relative = np.abs(fixed.settling_time - reference.settling_time) / reference.settling_time
    assert np.all(relative < 5e-3), relative


def test_kappa2_near_zero_on_the_slice_is_in_tol_not_settled():
    # κ2 = -0.05 on the paper's slice: ρ̄ shrinks by a factor per period instead of reaching 0
    # within 4T. Inside tol at 4T is then a tail still descending, not an arrival: its floor does not
    # shrink at dt/2, so the verdict is in_tol (once a ladder spanning the switches extrapolated it
    # to 834 s on an 8 s horizon, then a time capped inside the final interval passed for an arrival)
    law = laws.unicycle(T=2, nu=0.5, kappa1=-0.5, kappa2=-0.05, l=3, k1=10, k2=5, k3=5)
    x0 = np.array([[0.0, 0.15, -0.15], [0.0, -0.3, 0.15], [0.0, 0.3, 0.3]])
    result = simulate(
        systems.unicycle(), law, x0, periods=4, steps_per_half_period=200, method="semi_implicit_euler", tol=1e-4
    )
    in_tol = result.status == Status.IN_TOL
    assert np.any(in_tol) and not np.any(result.converged)
    assert np.all(np.isnan(result.settling_time[in_tol]))
    assert np.all((result.settling_time_lower[in_tol] > 0) & (result.settling_time_lower[in_tol] <= 8.0))
    assert np.all(result.floor_ratio[in_tol] > 0.5)  # above the threshold: the descent sets it (0.61), not the step


def test_extrapolation_beyond_the_horizon_is_capped_and_flagged():
    # a synthetic tail n(t) = (10 - t)^5 seen until t1 = 8: three ladder exits before t1 are
    # geometric enough for Aitken to place the arrival near 10, after the horizon
    h, horizon = 0.01, 8.0
    levels = settling.levels_for(jnp.asarray(100.0))
    carry = settling.init_carry(jnp.asarray(10.0**5), levels)
    for k in range(1, int(horizon / h) + 1):
        t = k * h
        carry = settling.update_carry(carry, t, jnp.asarray((10.0 - t) ** 5), levels, False, False)
    time_at_tol, settling_time, error, _ = settling.settling_estimate(
        carry, settling.SettlingContext(levels, jnp.asarray(h), horizon=horizon)
    )
    assert float(time_at_tol) == pytest.approx(10 - 10**0.4, abs=h)
    assert float(settling_time) == horizon  # capped
    # where capped, the error estimate says the arrival was not seen (it spans past the horizon)
    assert float(error) > horizon - float(time_at_tol)
    uncapped = settling.settling_estimate(carry, settling.SettlingContext(levels, jnp.asarray(h)))[1]
    assert float(uncapped) > horizon


@pytest.mark.parametrize("name", ["di_g1", "di_desingularized"])
def test_di_laws_one_state_against_dop853_reference(name):
    # the fast-suite share of the slow test above: the spiralling di_g1 and the desingularized law
    _check_against_reference(name, np.array([[0.3, 1.0]]))


@pytest.mark.slow  # the diffrax reference takes ~130 s on ẋ1 = |x1|^ν x2 (2 cores)
def test_di_modified_one_state_against_diffrax_reference():
    params = DEFAULT_PARAMETERS["di_modified"]
    law, system = laws.di_modified(**params), systems.modified_double_integrator(params["nu"])
    x0 = np.array([[0.3, 1.0]])
    fixed = simulate(system, law, x0, t1=8.0, dt=1e-3, method="rk4")
    reference = simulate(system, law, x0, t1=8.0, dt=1e-3, method="reference")
    relative = np.abs(fixed.settling_time - reference.settling_time) / reference.settling_time
    assert np.all(fixed.converged) and np.all(relative < 5e-3), relative


@pytest.mark.slow  # the diffrax reference takes ~6 min over 3 periods here (2 cores)
def test_unicycle_fixed_step_against_reference_one_state():
    # a periodic law through the reference's phase-by-phase solves: the same statuses and times
    law = laws.unicycle(T=2, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3, k1=10, k2=5, k3=5)
    x0 = np.array([[-0.1, 0.1, -0.1]])
    kwargs = dict(periods=3, steps_per_half_period=500, tol=1e-4)
    fixed = simulate(systems.unicycle(), law, x0, method="semi_implicit_euler", **kwargs)
    reference = simulate(systems.unicycle(), law, x0, method="reference", **kwargs)
    assert np.array_equal(fixed.status, reference.status) and np.all(fixed.converged)
    # semi-implicit Euler is first order: 2e-3 s at h = 2e-3 (docs/numerics.md); the bar covers it
    assert np.abs(fixed.settling_time - reference.settling_time)[0] < 5e-3
    assert (
        np.abs(fixed.settling_time - reference.settling_time)[0]
        <= fixed.settling_time_error[0] + reference.settling_time_error[0] + 5e-3
    )


def test_the_unicycle_knows_its_tail_exponent_and_the_slider_does_not():
    from stabjax import laws as law_registry

    law = law_registry.unicycle(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)
    # phase 2: ẋ1 = -k1 cos(x3) {x1}^{1+κ1}, time left ∝ |x1|^{-κ1}; ρ̄ ∋ |x1|^{1/(ν-κ2)}, |x|_inf = |x1|
    assert float(law.tail_exponent()) == pytest.approx(0.5 * 0.7, rel=1e-12)
    assert float(law.tail_exponent("max")) == pytest.approx(0.5, rel=1e-12)
    assert law_registry.default_law("slider").tail_exponent() is None


def test_a_known_exponent_extrapolates_two_exit_times_exactly():
    arrival, scale, exponent = 3.0, 0.8, 0.35
    levels = 1e-4 * 10.0 ** np.arange(-4, 4)
    times = jnp.asarray(arrival - scale * levels**exponent)
    usable = jnp.asarray([False, False, False, False, True, True, False, False])  # tol and 10 tol only
    estimate, error, found = settling.known_exponent_settling_time(times, usable, 0.0, exponent)
    assert bool(found)
    assert float(estimate) == pytest.approx(arrival, abs=1e-12)
    # the bar is the spread over p (1 ± 10 %), twice: it covers an exponent 10 % off
    off, _, _ = settling.known_exponent_settling_time(times, usable, 0.0, 1.1 * exponent)
    assert abs(float(off) - arrival) <= float(error)
    assert float(error) < 0.5 * (arrival - float(times[4]))
    _, _, none = settling.known_exponent_settling_time(times, usable, 0.0, jnp.nan)
    assert not bool(none)
