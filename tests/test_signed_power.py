"""spow {x}^a and abspow |x|^a: exact values, zero, extreme magnitudes, gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from stabjax import abspow, spow

EXPONENTS = (0.0, 0.2, 0.5, 1.0, 4 / 3, 2.5)
EXTREMES = np.array([5e-324, 1e-310, 1e-300, 1e-30, 1.0, 1e30, 1e300, 1.7e308])


def test_exact_values():
    # powers are evaluated as exp(a log|x|) (vectorized on XLA CPU): exact to a few ulp
    cases = [
        (spow, 8.0, 1 / 3, 2.0),
        (spow, -8.0, 1 / 3, -2.0),
        (spow, -2.0, 2.0, -4.0),
        (spow, -3.0, 1.0, -3.0),
        (spow, -0.25, 0.5, -0.5),
        (spow, 1e-6, 0.5, 1e-3),
        (abspow, -8.0, 2 / 3, 4.0),
        (abspow, -2.0, 3.0, 8.0),
        (abspow, 1e4, 1.5, 1e6),
    ]
    for f, x, a, expected in cases:
        assert float(f(x, a)) == pytest.approx(expected, rel=4e-15, abs=0), (f.__name__, x, a)
        assert np.sign(float(f(x, a))) == np.sign(expected)
    # exponent 0: exp(0) = 1 exactly
    assert float(spow(3.0, 0.0)) == 1.0 and float(spow(-3.0, 0.0)) == -1.0
    assert float(abspow(-5.0, 0.0)) == 1.0


@pytest.mark.parametrize("a", EXPONENTS + (-0.5,))
def test_zero_at_zero(a):
    assert float(spow(0.0, a)) == 0.0
    assert float(spow(-0.0, a)) == 0.0
    assert float(abspow(0.0, a)) == (1.0 if a == 0 else 0.0)


def test_matches_numpy_formula_at_random_points(rng):
    x = rng.normal(size=200) * 10.0 ** rng.uniform(-5, 5, size=200)
    a = rng.uniform(0.05, 3.0, size=200)
    np.testing.assert_allclose(spow(x, a), np.sign(x) * np.abs(x) ** a, rtol=1e-14)
    np.testing.assert_allclose(abspow(x, a), np.abs(x) ** a, rtol=1e-14)


@pytest.mark.parametrize("a", EXPONENTS)
def test_no_nan_for_huge_and_tiny(a):
    x = np.concatenate([EXTREMES, -EXTREMES, [0.0]])
    for f in (spow, abspow):
        value = np.asarray(f(x, a))
        assert not np.any(np.isnan(value)), (f.__name__, a, value)
    # where the true value is representable it is returned; XLA on CPU flushes subnormal
    # inputs (|x| < 2.2e-308) to zero, so those behave as x = 0
    with np.errstate(over="ignore"):
        expected = np.sign(x) * np.abs(x) ** a
    ok = np.isfinite(expected) & (np.abs(x) >= np.finfo(float).tiny)
    np.testing.assert_allclose(np.asarray(spow(x, a))[ok], expected[ok], rtol=1e-13)


@pytest.mark.parametrize("a", EXPONENTS)
def test_gradients_finite_everywhere(a):
    x = jnp.asarray(np.concatenate([EXTREMES[:-2], -EXTREMES[:-2], [0.0]]))
    for f in (spow, abspow):
        dx = jax.vmap(jax.grad(f, argnums=0), in_axes=(0, None))(x, a)
        da = jax.vmap(jax.grad(f, argnums=1), in_axes=(0, None))(x, jnp.asarray(a))
        assert np.all(np.isfinite(dx)), (f.__name__, a, dx)
        assert np.all(np.isfinite(da)), (f.__name__, a, da)


def test_gradient_values_away_from_zero(rng):
    x = rng.uniform(0.1, 5.0, size=20) * rng.choice([-1.0, 1.0], size=20)
    a = rng.uniform(0.1, 2.5, size=20)
    d_spow_dx = jax.vmap(jax.grad(spow, 0))(jnp.asarray(x), jnp.asarray(a))
    np.testing.assert_allclose(d_spow_dx, a * np.abs(x) ** (a - 1), rtol=1e-13)
    d_spow_da = jax.vmap(jax.grad(spow, 1))(jnp.asarray(x), jnp.asarray(a))
    np.testing.assert_allclose(d_spow_da, np.sign(x) * np.abs(x) ** a * np.log(np.abs(x)), rtol=1e-12)
    d_abspow_dx = jax.vmap(jax.grad(abspow, 0))(jnp.asarray(x), jnp.asarray(a))
    np.testing.assert_allclose(d_abspow_dx, a * np.sign(x) * np.abs(x) ** (a - 1), rtol=1e-13)
    # against a central difference, independently of the formula
    h = 1e-6
    fd = (np.sign(x + h) * np.abs(x + h) ** a - np.sign(x - h) * np.abs(x - h) ** a) / (2 * h)
    np.testing.assert_allclose(d_spow_dx, fd, rtol=1e-6)


def test_documented_gradient_values_at_zero():
    # d/dx {x}^a at 0: 1 when a = 1, 0 otherwise (exact for a > 1, a finite convention for a < 1)
    assert float(jax.grad(spow, 0)(0.0, 1.0)) == 1.0
    for a in (0.3, 0.5, 2.0, 3.0):
        assert float(jax.grad(spow, 0)(0.0, a)) == 0.0
        assert float(jax.grad(spow, 1)(0.0, a)) == 0.0
        assert float(jax.grad(abspow, 0)(0.0, a)) == 0.0
        assert float(jax.grad(abspow, 1)(0.0, a)) == 0.0
    assert float(jax.grad(abspow, 0)(0.0, 1.0)) == 0.0


def test_jit_vmap_and_broadcast(rng):
    x = rng.normal(size=(4, 3))
    a = np.array([0.5, 1.0, 2.0])
    np.testing.assert_array_equal(jax.jit(spow)(x, a), spow(x, a))
    batched = jax.vmap(spow, in_axes=(0, None))(jnp.asarray(x), jnp.asarray(a))
    np.testing.assert_array_equal(batched, spow(x, a))
    assert spow(x, 0.5).shape == (4, 3)


def test_float32_stays_float32():
    x = jnp.asarray([0.0, -2.0, 3.0], dtype=jnp.float32)
    assert spow(x, jnp.float32(0.5)).dtype == jnp.float32


@pytest.mark.parametrize("a", (0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 0.25 + 1e-14, 0.4, 2.5, -0.5))
def test_constant_exponents_match_the_formula_and_the_traced_path(rng, a):
    # a Python exponent is specialised at trace time (sqrt, multiplies); an array one is not
    x = np.concatenate([rng.normal(size=50) * 10.0 ** rng.uniform(-6, 6, size=50), [0.0, -0.0]])
    nonzero = x != 0
    expected_spow = np.where(nonzero, np.sign(x) * np.abs(np.where(nonzero, x, 1.0)) ** a, 0.0)
    expected_abspow = np.where(nonzero, np.abs(np.where(nonzero, x, 1.0)) ** a, 1.0 if a == 0 else 0.0)
    # an exponent within 1e-12 of a special value is evaluated at that value: |Δa log|x|| relative
    rtol = 1e-14 + 2e-14 * np.max(np.abs(np.log(np.abs(x[nonzero])))) if a == 0.25 + 1e-14 else 1e-14
    np.testing.assert_allclose(spow(x, a), expected_spow, rtol=rtol, atol=0)
    np.testing.assert_allclose(abspow(x, a), expected_abspow, rtol=rtol, atol=0)
    traced = jnp.asarray(a)
    for f in (spow, abspow):
        constant_slope = jax.vmap(jax.grad(lambda y, f=f: f(y, a)))(jnp.asarray(x))
        traced_slope = jax.vmap(jax.grad(lambda y, f=f: f(y, traced)))(jnp.asarray(x))
        np.testing.assert_allclose(constant_slope, traced_slope, rtol=1e-13, atol=0)
    slope = np.abs(np.where(nonzero, x, 1.0)) ** (a - 1)
    np.testing.assert_allclose(
        jax.vmap(jax.grad(lambda y: spow(y, a)))(jnp.asarray(x))[nonzero], (a * slope)[nonzero], rtol=1e-13
    )
    assert spow(jnp.asarray(x, jnp.float32), a).dtype == jnp.float32
    assert abspow(jnp.asarray(x, jnp.float32), a).dtype == jnp.float32
