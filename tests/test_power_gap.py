"""The power-gap Newton solver of the semi-implicit scheme against bisection, and the laws' control forms."""

import warnings
import zlib

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest

import stabjax
from stabjax import laws, systems
from stabjax.control_forms import form_value, independent_of_component, power_gap_form
from stabjax.integrators import SemiImplicitEuler
from stabjax.integrators.power_gap import solve_power_gap
from stabjax.integrators.semi_implicit import power_gap_component
from stabjax.simulation.fields import phase_fields

EPS = np.finfo(float).eps
# exponents are Python numbers in the simulator (static): the same here
solve = jax.jit(solve_power_gap, static_argnums=(2, 4))


def _spow(x, p):
    return np.sign(x) * np.abs(x) ** p


def _bisection_root(A, H, inner, target, outer, halvings=200):
    """Root of z + H{{z}^l - X}^q = A by bisection in z on [A, explicit step] (numpy, no transformation)."""

    def g(z):
        return z + H * _spow(_spow(z, inner) - target, outer) - A

    b = A - H * _spow(_spow(A, inner) - target, outer)
    lo, hi = np.minimum(A, b), np.maximum(A, b)
    for _ in range(halvings):
        mid = 0.5 * (lo + hi)
        above = g(mid) > 0
        lo, hi = np.where(above, lo, mid), np.where(above, mid, hi)
    return 0.5 * (lo + hi)


# (gain, inner l, outer q, whether the law's target can be nonzero): the unicycle's stiff and
# paper-figure u2, its phase-2 u1 (target 0 in the law, any target here), FLDIH, and FLDIBP (and the
# slider's phase-2 u1), whose form is offset − k2{x2}^b with target 0
REGIMES = {
    "unicycle stiff u2": (1200.0, 4.0, 0.1 / (4 * 0.3), True),
    "unicycle paper u2": (5.0, 3.0, 0.3 / (3 * 0.4), True),
    "unicycle phase-2 u1": (10.0, 1.0, 0.5, True),
    "FLDIH": (3.0, 1.25 / 0.75, 0.5 / 1.25, True),
    "FLDIBP": (1.5, 0.5 / 0.75, 1.0, False),
}


def _mpmath_root(A, H, inner, target, outer):
    """The same root at 40 digits (mpmath bisection from the float64 inputs): the reference."""
    mp = mpmath.MPContext()
    mp.dps = 40
    A, H, inner, target, outer = (mp.mpf(float(v)) for v in (A, H, inner, target, outer))

    def signed(x, p):
        return mp.sign(x) * abs(x) ** p

    def g(z):
        return z + H * signed(signed(z, inner) - target, outer) - A

    b = A - H * signed(signed(A, inner) - target, outer)
    lo, hi = min(A, b), max(A, b)
    for _ in range(150):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if g(mid) > 0 else (mid, hi)
    return (lo + hi) / 2


@pytest.mark.parametrize("regime", sorted(REGIMES))
def test_newton_matches_a_40_digit_root_over_stiff_and_crossing_states(regime):
    gain, inner, outer, any_target = REGIMES[regime]
    rng = np.random.default_rng(zlib.crc32(regime.encode()))
    n = 20000
    # the control's zero x̄ at 0 (half the cases) or anywhere in 1e-12 … 0.1 of either sign; the old
    # value A next to it or not (1e-14 … 0.1 away, either side: crossing z = 0 included); h k from
    # non-stiff to stiff
    x_bar = rng.choice([0.0, float(any_target)], n) * 10 ** rng.uniform(-12, -1, n) * rng.choice([-1, 1], n)
    A = rng.choice([0.0, 1.0], n) * x_bar + 10 ** rng.uniform(-14, -1, n) * rng.choice([-1, 1], n)
    H = 10 ** rng.uniform(-4, -2, n) * gain
    target = _spow(x_bar, inner)
    z = np.asarray(solve(jnp.asarray(A), jnp.asarray(H), inner, jnp.asarray(target), outer))
    # every state against float64 bisection in z, which loses the last digits near the control's zero
    bisected = _bisection_root(A, H, inner, target, outer)
    rounding = 64 * EPS * np.maximum(np.abs(A), np.abs(x_bar))
    assert np.all(np.abs(z - bisected) <= 1e-6 * np.abs(A - bisected) + rounding), regime
    # the 30 states where the two differ most and 30 others against 40 digits: within 1e-9 of the
    # step A - z* and 8 ulps of z*
    disagreement = np.abs(z - bisected) / np.maximum(np.abs(A - bisected), rounding)
    for i in np.concatenate([np.argsort(-disagreement)[:30], rng.choice(n, 30, replace=False)]):
        exact = _mpmath_root(A[i], H[i], inner, target[i], outer)
        error = float(abs(mpmath.mpf(float(z[i])) - exact))
        assert error <= 1e-9 * float(abs(mpmath.mpf(float(A[i])) - exact)) + 8 * EPS * float(abs(exact)), (regime, i)
    # repeated steps approach the control's zero monotonically and never cross it (no 2-cycle), to
    # the rounding of its float value {X}^{1/l} and of the step z = A - H w
    z = A
    for _ in range(40):
        previous = z
        z = np.asarray(solve(jnp.asarray(z), jnp.asarray(H), inner, jnp.asarray(target), outer))
        slack = 128 * EPS * np.abs(x_bar) + 4 * EPS * np.abs(previous)
        assert np.all(np.abs(z - x_bar) <= np.abs(previous - x_bar) + slack), regime
        assert np.all((z - x_bar) * np.sign(previous - x_bar) >= -slack), regime
    # a nonzero zero is reached within a step or two where the step is stiff: near x̄ the control is
    # ≈ -gain (l|x̄|^{l-1})^q {z - x̄}^q, stiff where H (l|x̄|^{l-1})^q |A - x̄|^{q-1} > 10 (at x̄ = 0,
    # or farther out, the exponent is lq and the approach is slower)
    near = (x_bar != 0) & (np.abs(A - x_bar) < 0.1 * np.abs(x_bar))
    local_gain = H * (inner * np.where(near, np.abs(x_bar), 1.0) ** (inner - 1)) ** outer
    stiff = near & (local_gain * np.abs(A - x_bar) ** (outer - 1) > 10)
    assert outer == 1 or np.sum(stiff) > 1000, regime
    assert np.all(np.abs(z - x_bar)[stiff] <= 128 * EPS * np.abs(x_bar)[stiff]), regime


@pytest.mark.parametrize("regime", ["unicycle stiff u2", "unicycle paper u2", "FLDIH"])
def test_stopping_once_every_root_converged_changes_no_root(regime):
    # a batch iterates until its slowest root converges, a batch of one state repeated (the same
    # compiled shape) until that state's does: equal bits show that a converged root's state is a
    # fixed point of the iteration, so the early exit changes nothing
    gain, inner, outer, _ = REGIMES[regime]
    rng = np.random.default_rng(7)
    n = 128
    x_bar = rng.choice([0.0, 1.0], n) * 10 ** rng.uniform(-8, -1, n) * rng.choice([-1, 1], n)
    A = x_bar + 10 ** rng.uniform(-12, -1, n) * rng.choice([-1, 1], n)
    H = 10 ** rng.uniform(-4, -2, n) * gain
    target = _spow(x_bar, inner)
    together = np.asarray(solve(jnp.asarray(A), jnp.asarray(H), inner, jnp.asarray(target), outer))
    mapped = jax.jit(jax.vmap(lambda a, h, x: solve_power_gap(a, h, inner, x, outer)))
    assert np.array_equal(np.asarray(mapped(jnp.asarray(A), jnp.asarray(H), jnp.asarray(target))), together)
    alone = [
        float(solve(jnp.full(n, A[i]), jnp.full(n, H[i]), inner, jnp.full(n, target[i]), outer)[0]) for i in range(n)
    ]
    assert np.array_equal(np.asarray(alone), together), regime


def test_the_closed_form_square_root_gap_matches_newton():
    # inner 1, outer 1/2 compiled in take the closed form; as arrays (traced) they take Newton
    rng = np.random.default_rng(11)
    n = 4000
    x_bar = rng.choice([0.0, 1.0], n) * 10 ** rng.uniform(-12, -1, n) * rng.choice([-1, 1], n)
    A = rng.choice([0.0, 1.0], n) * x_bar + rng.choice([0.0, 1.0], n) * 10 ** rng.uniform(-14, -1, n)
    A *= rng.choice([-1, 1], n)
    A[:10] = x_bar[:10]  # c = A - X = 0: the step stays at the control's zero
    H = 10 ** rng.uniform(-6, 2, n)
    args = (jnp.asarray(A), jnp.asarray(H))
    closed = np.asarray(solve(*args, 1.0, jnp.asarray(x_bar), 0.5))
    newton = np.asarray(jax.jit(solve_power_gap)(*args, jnp.asarray(1.0), jnp.asarray(x_bar), jnp.asarray(0.5)))
    assert np.array_equal(closed[:10], A[:10])
    assert np.all(np.abs(closed - newton) <= 16 * EPS * np.maximum(np.abs(A), np.abs(x_bar)))


def test_component_falls_back_to_explicit_where_the_input_gain_changes_sign():
    form = power_gap_form(jnp.asarray(0.3), 2.0, 1.0, 0.0, 0.5)
    h, x = 0.01, 0.3
    # cos x3 < 0: ẋ1 = cos(x3) u1 increases with x1, implicit Euler need not have one root
    z = power_gap_component(0.0, -0.5, form, jnp.asarray(x), h)
    assert float(z) == pytest.approx(x + h * (-0.5) * (-2.0 * x**0.5), rel=1e-14)
    # a control independent of its component: the explicit value with the updated others
    assert float(power_gap_component(0.1, 2.0, independent_of_component(jnp.asarray(0.7)), jnp.asarray(x), h)) == (
        pytest.approx(x + h * (0.1 + 2.0 * 0.7), rel=1e-15)
    )


def _law_cases():
    for name, cls in sorted(laws.LAWS.items()):
        law = cls(**cls.defaults)
        for system_name in law.systems:
            system_cls = systems.SYSTEMS[system_name]
            system = system_cls(nu=0.3) if system_name == "modified_double_integrator" else system_cls()
            yield pytest.param(law, system, id=f"{name}-{system_name}")
    chain = laws.chain_of_integrators_law(kappa=-0.2, gains=(1.0, 3.0, 8.0), ls=(2.0, 3.0))
    yield pytest.param(chain, systems.chain_of_integrators(3), id="backstepping-chain3")


@pytest.mark.parametrize("law, system", list(_law_cases()))
def test_control_forms_reproduce_the_feedback_and_ignore_their_component(law, system):
    rng = np.random.default_rng(1)
    x = jnp.asarray(rng.uniform(-0.3, 0.3, (64, system.n_states)))
    for phase, (feedback, forms) in enumerate(zip(law.phase_feedbacks(), law.phase_control_forms(), strict=False)):
        u = feedback(x)
        for j, c in system.implicit_pairs:
            declared = forms(x, j)
            assert declared is not None and declared[c] is not None, (law.name, phase, j)
            np.testing.assert_allclose(form_value(declared[c], x[:, j]), u[:, c], rtol=1e-13, atol=1e-15)
            # the form is computed from the other components and the sign of x_j: moving x_j on its
            # side changes none of its fields
            moved = x.at[:, j].multiply(jnp.asarray(rng.uniform(0.2, 3.0, 64)))
            for field, again in zip(declared[c], forms(moved, j)[c], strict=False):
                np.testing.assert_array_equal(np.broadcast_to(field, (64,)), np.broadcast_to(again, (64,)))
    actuation = system.actuation(x)
    for phase, feedback in enumerate(law.phase_feedbacks()):
        closed_loop = phase_fields(system, law)[phase]
        for k, (j, c) in enumerate(system.implicit_pairs):
            drift, input_gain = actuation[k]
            np.testing.assert_allclose(
                drift + input_gain * feedback(x)[:, c], jax.vmap(closed_loop)(x)[:, j], rtol=1e-13, atol=1e-15
            )


SIMULATIONS = {
    "unicycle stiff": (
        laws.unicycle(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0),
        systems.unicycle_approx(),
        0.1,
        dict(periods=1, steps_per_half_period=1000),
    ),
    "unicycle paper figure": (
        laws.unicycle(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0),
        systems.unicycle(),
        0.2,
        dict(periods=3, steps_per_half_period=500),
    ),
    "slider variant": (
        laws.slider_homogeneous(
            T=2.0, kappa1=-0.25, kappa2=-0.1, mu=0.5, k1=4.0, k2=4.0, k3=4.0, k4=12.0, k5=64.0, k6=128.0
        ),
        systems.slider(),
        1e-4,
        dict(periods=2, steps_per_half_period=4000),
    ),
    "di_desingularized": (
        laws.di_desingularized(kappa=-0.25, l=3.0, k1=1.0, k2=20.0),
        systems.double_integrator(),
        1.0,
        dict(t1=8.0, dt=1e-3),
    ),
    "di_g1": (laws.di_g1(kappa=-0.25, k1=1.0, k2=1.5), systems.double_integrator(), 1.0, dict(t1=12.0, dt=1e-3)),
}


#: 9 – 21 s each: in the slow set; di_g1 stays in the default run (the unicycle's and the slider's
#: Newton solves against a 40-digit root stay there too, in test_newton_matches_a_40_digit_root…)
SLOW_SIMULATIONS = ("slider variant", "unicycle stiff", "unicycle paper figure", "di_desingularized")


@pytest.mark.parametrize(
    "case",
    [pytest.param(case, marks=pytest.mark.slow) if case in SLOW_SIMULATIONS else case for case in sorted(SIMULATIONS)],
)
def test_simulations_agree_with_bisection(case):
    law, system, box, options = SIMULATIONS[case]
    x0 = np.random.default_rng(2).uniform(-box, box, (32, system.n_states))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # the same scheme (implicit in the actuated components) with the two solvers
        implicit = tuple(j for j, _ in system.actuated)
        newton = stabjax.simulate(system, law, x0, method=SemiImplicitEuler(implicit), tol=1e-4, **options)
        bisection = stabjax.simulate(
            system, law, x0, method=SemiImplicitEuler(implicit, solver="bisection"), tol=1e-4, **options
        )
    np.testing.assert_array_equal(newton.status, bisection.status)
    both = np.isfinite(newton.settling_time) & np.isfinite(bisection.settling_time)
    assert np.array_equal(np.isfinite(newton.settling_time), np.isfinite(bisection.settling_time))
    # far within the step: bisection's own 48 halvings leave ~1e-15 of a step per component
    h = np.max(newton.dt)
    np.testing.assert_allclose(newton.settling_time[both], bisection.settling_time[both], rtol=0, atol=1e-4 * h)
    np.testing.assert_allclose(newton.max_norm, bisection.max_norm, rtol=1e-9)
    # at the end both sit on the explicit components' floor (the slider's x5 2-cycle), in either phase
    floor = np.maximum(newton.floor, bisection.floor)
    assert np.all(np.abs(newton.final_norm - bisection.final_norm) <= 2 * floor + 1e-12 * newton.max_norm)
    assert "Newton" in newton.attrs()["method_detail"]
