"""The signed power {x}^a = sign(x)|x|^a of the paper (macro ``\\pui``) and |x|^a.

Both are evaluated without NaN for every finite ``x`` and every real ``a`` and have
finite derivatives everywhere, so that laws built from them can be ``jit``-ed,
``vmap``-ed and differentiated (for example with respect to gains).

Values at 0: ``spow(0, a) = 0`` for every ``a`` and ``abspow(0, a) = 0`` for
``a > 0``, ``abspow(0, 0) = 1`` (so that |x1|^ν with ν = 0 reduces ``DI_modif_nu`` to
the double integrator).

Derivatives at 0: d/dx {x}^a is a|x|^(a-1), which is infinite at 0 for a < 1. stabjax
returns 1 at x = 0 when a = 1 and 0 otherwise (exact for a > 1; for a < 1 a finite
convention, since the true value is +inf). The derivative with respect to ``a`` is
{x}^a log|x|, which tends to 0 at x = 0 and is taken as 0 there.

Constant exponents: when ``a`` is a Python number (not an array or tracer) the power is
specialised at trace time, with the same values at 0 and the same derivative conventions:
a = 1 is x itself, 1/2 and 1/4 are square roots, 3/2 is |x|·sqrt|x|, an integer
2 ≤ n ≤ ``MAX_INTEGER_POWER`` is a few multiplies (repeated squaring), other values exp(a log|x|)
as for traced exponents (an exponent within 1e-12 of a special value counts as that value: the
unicycle's Newton power 1/q = l(1+κ2-ν)/(1+2κ2-ν) is 12.000000000000005 at κ2 = -0.2).
``simulate`` passes unbatched law parameters as Python numbers so that the laws' exponents reach
this path.
"""

import functools
import numbers

import jax
import jax.numpy as jnp

# Powers are evaluated as exp(a log|x|): XLA's CPU backend lowers x**a to a scalar libm call
# (about 38 ns per float64 element on the benchmark machine) but emits vectorized exp and log
# (about 11 ns together); the relative difference is ~|a log|x||·eps, below 1e-13 here.


def _power(magnitude, a):
    return jnp.exp(a * jnp.log(magnitude))


def _safe_abs(x):
    """|x|, with 0 replaced by 1 so that log and negative powers stay finite."""
    magnitude = jnp.abs(x)
    nonzero = magnitude > 0
    return nonzero, jnp.where(nonzero, magnitude, jnp.ones_like(magnitude))


def _abspow_value(x, a):
    nonzero, safe = _safe_abs(x)
    at_zero = jnp.where(a == 0, 1.0, 0.0).astype(safe.dtype)
    return jnp.where(nonzero, _power(safe, a), at_zero)


def _is_constant(a):
    return isinstance(a, numbers.Real) and not isinstance(a, bool) and not isinstance(a, jax.Array)


#: the largest integer exponent evaluated by multiplies (at most 2 log2 n of them) instead of exp·log
MAX_INTEGER_POWER = 16


def _special(a):
    """The special value ``a`` stands for (1e-12 tolerance), or ``None``."""
    for value in (0.0, 0.5, 0.25, 1.5):
        if abs(a - value) <= 1e-12:
            return value
    nearest = round(a)
    if 1 <= nearest <= MAX_INTEGER_POWER and abs(a - nearest) <= 1e-12:
        return float(nearest)
    return None


def special_exponent(a):
    """The special value (0, 1/2, 1/4, 3/2, an integer 1 … ``MAX_INTEGER_POWER``) that a compiled-in
    exponent ``a`` (a Python number) stands for, within 1e-12, or ``None`` (traced, or no special value).
    A caller that specialises on an exponent asks here, so it agrees with the powers' own rule."""
    return _special(a) if _is_constant(a) else None


def _is_integer_power(special) -> bool:
    return special is not None and special >= 2 and special == int(special)


def _constant_power(magnitude, a):
    """|x|^a for a Python number ``a``, on magnitudes that are > 0 or exactly 0 (then 0 for a > 0)."""
    special = _special(a)
    if special == 0.0:
        return jnp.ones_like(magnitude)
    if special == 1.0:
        return magnitude
    if special == 0.5:
        return jnp.sqrt(magnitude)
    if special == 0.25:
        return jnp.sqrt(jnp.sqrt(magnitude))
    if special == 1.5:
        return magnitude * jnp.sqrt(magnitude)
    if special is not None:
        return jax.lax.integer_pow(magnitude, int(special))
    return None


def _spow_constant_value(x, a):
    special = _special(a)
    if special == 1.0:
        return x
    if _is_integer_power(special):
        n = int(special)
        # odd powers keep the sign by themselves; even ones as x·|x|^(n-1)
        return jax.lax.integer_pow(x, n) if n % 2 else x * jax.lax.integer_pow(jnp.abs(x), n - 1)
    if special in (0.5, 0.25, 1.5):
        return jnp.sign(x) * _constant_power(jnp.abs(x), special)  # the power is 0 at 0
    nonzero, safe = _safe_abs(x)
    return jnp.where(nonzero, jnp.sign(x) * _power(safe, a), jnp.zeros_like(safe))


def _abspow_constant_value(x, a):
    special = _special(a)
    if special == 0.0:
        return jnp.ones_like(x)  # |0|^0 = 1
    if _is_integer_power(special) and int(special) % 2 == 0:
        return jax.lax.integer_pow(x, int(special))
    if special is not None:
        return _constant_power(jnp.abs(x), special)  # 0 at 0 for a > 0
    nonzero, safe = _safe_abs(x)
    return jnp.where(nonzero, _power(safe, a), jnp.zeros_like(safe))


def _constant_derivative_power(safe, a):
    """|x|^(a-1) on nonzero magnitudes (``safe`` > 0), for the derivative in x."""
    power = _constant_power(safe, a - 1)
    return _power(safe, a - 1) if power is None else power


@functools.partial(jax.custom_jvp, nondiff_argnums=(1,))
def _spow_constant(x, a):
    return _spow_constant_value(x, a)


@_spow_constant.defjvp
def _spow_constant_jvp(a, primals, tangents):
    (x,), (dx,) = primals, tangents
    nonzero, safe = _safe_abs(x)
    slope_at_zero = 1.0 if _special(a) == 1.0 else 0.0
    d_dx = jnp.where(nonzero, a * _constant_derivative_power(safe, a), slope_at_zero)
    return _spow_constant_value(x, a), d_dx * dx


@functools.partial(jax.custom_jvp, nondiff_argnums=(1,))
def _abspow_constant(x, a):
    return _abspow_constant_value(x, a)


@_abspow_constant.defjvp
def _abspow_constant_jvp(a, primals, tangents):
    (x,), (dx,) = primals, tangents
    nonzero, safe = _safe_abs(x)
    d_dx = jnp.where(nonzero, a * jnp.sign(x) * _constant_derivative_power(safe, a), 0.0)
    return _abspow_constant_value(x, a), d_dx * dx


def spow(x, a):
    """Signed power {x}^a = sign(x)|x|^a (paper macro ``\\pui``, defined before ``thmcascaded``).

    Args:
        x: array of any shape.
        a: exponent, broadcastable against ``x``; a Python number is specialised at trace
            time (see the module docstring).

    Returns:
        ``sign(x) * |x|**a``, exactly 0 where ``x == 0``.
    """
    if _is_constant(a):
        return _spow_constant(_as_float_array(x), float(a))
    return _spow_traced(x, a)


def abspow(x, a):
    """|x|^a, with |0|^a = 0 for a > 0 and |0|^0 = 1.

    Args:
        x: array of any shape.
        a: exponent, broadcastable against ``x``; a Python number is specialised at trace
            time (see the module docstring).
    """
    if _is_constant(a):
        return _abspow_constant(_as_float_array(x), float(a))
    return _abspow_traced(x, a)


def _as_float_array(x):
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.inexact) else x.astype(jnp.result_type(float))


@jax.custom_jvp
def _spow_traced(x, a):
    """:func:`spow` for an array (or traced) exponent."""
    x, a = jnp.asarray(x), jnp.asarray(a)
    nonzero, safe = _safe_abs(x)
    return jnp.where(nonzero, jnp.sign(x) * _power(safe, a), jnp.zeros_like(safe * a))


@_spow_traced.defjvp
def _spow_jvp(primals, tangents):
    x, a = (jnp.asarray(p) for p in primals)
    dx, da = tangents
    nonzero, safe = _safe_abs(x)
    value = jnp.where(nonzero, jnp.sign(x) * _power(safe, a), jnp.zeros_like(safe * a))
    slope_at_zero = jnp.where(a == 1, 1.0, 0.0)
    d_dx = jnp.where(nonzero, a * _power(safe, a - 1), slope_at_zero)
    d_da = jnp.where(nonzero, value * jnp.log(safe), 0.0)
    return value, d_dx * dx + d_da * da


@jax.custom_jvp
def _abspow_traced(x, a):
    """:func:`abspow` for an array (or traced) exponent."""
    return _abspow_value(jnp.asarray(x), jnp.asarray(a))


@_abspow_traced.defjvp
def _abspow_jvp(primals, tangents):
    x, a = (jnp.asarray(p) for p in primals)
    dx, da = tangents
    nonzero, safe = _safe_abs(x)
    value = _abspow_value(x, a)
    d_dx = jnp.where(nonzero, a * jnp.sign(x) * _power(safe, a - 1), 0.0)
    d_da = jnp.where(nonzero, value * jnp.log(safe), 0.0)
    return value, d_dx * dx + d_da * da
