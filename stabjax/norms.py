"""Dilations and homogeneous norms: the one home of ``deflambdar``, ``defrhobar`` and the settling norm.

``dilate`` and ``homogeneous_norm`` work on numpy arrays (computed in numpy, e.g. the initial
conditions of a sweep) and on JAX arrays or tracers (computed in ``jax.numpy``). The settling
norm (:func:`settling_norm`) is the one the simulator measures ``tol``, ``floor`` and the
norms of a result in: ρ̄ with the law's settling weights (``"homogeneous"``) or |x|_inf
(``"max"``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .signed_power import abspow

#: settling norms of ``stabjax.simulate``
NORMS = ("homogeneous", "max")
#: what a result's (and a results file's) ``norm`` attribute says
NORM_DESCRIPTIONS = {
    "homogeneous": "rho_bar(x) = sum_i |x_i|^(1/r_i) (defrhobar), r = law.settling_weights() (first phase)",
    "max": "max_i |x_i|",
}


def check_norm(norm: str) -> str:
    """``norm`` itself, or ``ValueError`` naming the choices."""
    if norm not in NORMS:
        raise ValueError(f"norm must be one of {NORMS}, got {norm!r}")
    return norm


def _namespace(*arrays):
    """``jax.numpy`` when any argument is a JAX array or tracer, else ``numpy``."""
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def check_weights(weights, n=None, what="weights"):
    """The weights r as a float numpy array, or ``ValueError`` (each r_i finite and > 0, ``deflambdar``)."""
    array = np.asarray(weights, dtype=float)
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f"{what} must be a non-empty 1-d sequence of numbers, got shape {array.shape}")
    if not np.all(np.isfinite(array)) or not np.all(array > 0):
        raise ValueError(f"{what} must be finite and > 0 (deflambdar), got {array.tolist()}")
    if n is not None and array.size != n:
        raise ValueError(f"{what} has {array.size} entries but the state has {n} components")
    return array


def dilate(weights, lam, x):
    """The dilation Λ_r(λ, x) = (λ^{r_1} x_1, …, λ^{r_n} x_n) (``deflambdar``).

    Args:
        weights: the weights r, shape ``(n,)``, each > 0.
        lam: dilation factors λ > 0, broadcastable against ``x[..., 0]``.
        x: states, shape ``(..., n)``.

    Returns:
        Λ_r(λ, x), shape ``broadcast(lam, x[..., 0]) + (n,)``.
    """
    xp = _namespace(lam, x)
    x = xp.asarray(x, dtype=float) if xp is np else jnp.asarray(x)
    r = xp.asarray(check_weights(weights, x.shape[-1] if x.ndim else None), dtype=x.dtype)
    lam = xp.asarray(lam, dtype=x.dtype)
    return xp.expand_dims(lam, -1) ** r * x


def homogeneous_norm(weights, x):
    """The homogeneous "norm" ρ̄(x) = Σ_i |x_i|^{1/r_i} (``defrhobar``), r-homogeneous of degree 1.

    Args:
        weights: the weights r, shape ``(n,)``, each > 0.
        x: states, shape ``(..., n)``.

    Returns:
        ρ̄(x), shape ``x.shape[:-1]``.
    """
    xp = _namespace(x)
    x = xp.asarray(x, dtype=float) if xp is np else jnp.asarray(x)
    r = xp.asarray(check_weights(weights, x.shape[-1] if x.ndim else None), dtype=x.dtype)
    return xp.sum(xp.abs(x) ** (1.0 / r), axis=-1)


def settling_norm(x, weights, norm: str):
    """The size of a state used for settling: ρ̄(x) (``defrhobar``) with ``weights``, or |x|_inf.

    Traceable; ``weights`` may be traced (batched laws), so they are not validated here.
    """
    if norm == "max":
        return jnp.max(jnp.abs(x), axis=-1)
    return jnp.sum(abspow(x, 1.0 / weights), axis=-1)


def settling_norm_of_rows(x_rows, inverse_weights_rows, norm: str):
    """:func:`settling_norm` of every column of states laid out as rows (n, B), and max_i |x_i|.

    The second value is the divergence test's; for ``norm="max"`` the two are the same.
    """
    largest = jnp.max(jnp.abs(x_rows), axis=0)
    if norm == "max":
        return largest, largest
    return jnp.sum(abspow(x_rows, inverse_weights_rows), axis=0), largest
