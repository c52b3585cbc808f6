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
"""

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


@jax.custom_jvp
def spow(x, a):
    """Signed power {x}^a = sign(x)|x|^a (paper macro ``\\pui``, defined before ``thmcascaded``).

    Args:
        x: array of any shape.
        a: exponent, broadcastable against ``x``.

    Returns:
        ``sign(x) * |x|**a``, exactly 0 where ``x == 0``.
    """
    x, a = jnp.asarray(x), jnp.asarray(a)
    nonzero, safe = _safe_abs(x)
    return jnp.where(nonzero, jnp.sign(x) * _power(safe, a), jnp.zeros_like(safe * a))


@spow.defjvp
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
def abspow(x, a):
    """|x|^a, with |0|^a = 0 for a > 0 and |0|^0 = 1.

    Args:
        x: array of any shape.
        a: exponent, broadcastable against ``x``.
    """
    return _abspow_value(jnp.asarray(x), jnp.asarray(a))


@abspow.defjvp
def _abspow_jvp(primals, tangents):
    x, a = (jnp.asarray(p) for p in primals)
    dx, da = tangents
    nonzero, safe = _safe_abs(x)
    value = _abspow_value(x, a)
    d_dx = jnp.where(nonzero, a * jnp.sign(x) * _power(safe, a - 1), 0.0)
    d_da = jnp.where(nonzero, value * jnp.log(safe), 0.0)
    return value, d_dx * dx + d_da * da
