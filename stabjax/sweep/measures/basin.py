"""Derived basin measures, as pure functions of numpy arrays.

Initial-condition axes are the trailing ``n_ic_axes`` axes of every array.
"""

from __future__ import annotations

import numpy as np

#: two-sided 95% normal quantile, Φ^{-1}(0.975)
Z_95 = 1.959963984540054


def wilson_interval(successes, trials, z=Z_95):
    """Wilson score interval for a binomial proportion (Wilson 1927).

    centre = (p̂ + z²/2n) / (1 + z²/n), half-width = z √(p̂(1-p̂)/n + z²/4n²) / (1 + z²/n).
    Returns ``(lower, upper)``; NaN where ``trials`` is 0.
    """
    successes = np.asarray(successes, float)
    trials = np.asarray(trials, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = successes / trials
        denominator = 1.0 + z**2 / trials
        centre = (p + z**2 / (2.0 * trials)) / denominator
        half = z * np.sqrt(p * (1.0 - p) / trials + z**2 / (4.0 * trials**2)) / denominator
    return np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)


def _ic_axes(array, n_ic_axes):
    return tuple(range(np.ndim(array) - n_ic_axes, np.ndim(array)))


def basin_fraction(converged, n_ic_axes, trials=None):
    """Fraction of converged initial conditions and its 95% Wilson interval: ``(fraction, lower, upper)``.

    ``trials``: the initial conditions each point ran (sequential sampling), default all of them.
    """
    converged = np.asarray(converged, bool)
    axes = _ic_axes(converged, n_ic_axes)
    if trials is None:
        trials = np.prod([converged.shape[a] for a in axes])
    successes = converged.sum(axis=axes)
    lower, upper = wilson_interval(successes, trials)
    return successes / trials, lower, upper


def settled_by_fraction(settling_time, converged, horizon, n_ic_axes, trials=None):
    """Fraction of all initial conditions that converged with settling time <= ``horizon``.

    ``horizon`` broadcasts against the parameter axes (for example T or 2T per point);
    ``trials`` as in :func:`basin_fraction`.
    """
    settling_time = np.asarray(settling_time, float)
    horizon = np.asarray(horizon, float)
    horizon = horizon.reshape(horizon.shape + (1,) * n_ic_axes)
    settled = np.asarray(converged, bool) & (settling_time <= horizon)
    if trials is not None:
        return settled.sum(axis=_ic_axes(settled, n_ic_axes)) / trials
    return settled.mean(axis=_ic_axes(settled, n_ic_axes))


def certified_share(certified, n_ic_axes):
    """Share of the checked trajectories (``certified`` >= 0) that are certified (== 1); NaN where none was checked."""
    certified = np.asarray(certified)
    axes = _ic_axes(certified, n_ic_axes)
    checked = (certified >= 0).sum(axis=axes)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (certified == 1).sum(axis=axes) / checked


def settling_time_quantiles(settling_time, converged, quantiles, n_ic_axes):
    """Quantiles of the settling time over converged points; quantile axis last; NaN where none converged."""
    settling_time = np.where(np.asarray(converged, bool), np.asarray(settling_time, float), np.nan)
    axes = _ic_axes(settling_time, n_ic_axes)
    p_shape = settling_time.shape[: settling_time.ndim - n_ic_axes]
    flat = settling_time.reshape(p_shape + (-1,))
    out = np.full(p_shape + (len(quantiles),), np.nan)
    has_any = np.any(~np.isnan(flat), axis=-1)
    if np.any(has_any):
        out[has_any] = np.nanquantile(flat[has_any], quantiles, axis=-1).T
    del axes
    return out


def quantile_interval_ranks(count, quantile, level=0.95):
    """0-based ranks ``(a, b)`` of the distribution-free interval [v_(a), v_(b)] for the ``quantile``
    of a continuous distribution from ``count`` sorted samples v: the number K of samples below the
    quantile is Binomial(count, quantile), and P(v_(a) <= ξ_q <= v_(b)) = F(b) - F(a) >= ``level``
    with a = F⁻¹((1-level)/2) - 1 and b = F⁻¹((1+level)/2). A rank outside 0 … count-1 (too few
    samples for that level) is returned as -1 or ``count``."""
    from scipy.stats import binom

    count = np.asarray(count)
    quantile = np.asarray(quantile, float)
    low = np.asarray(binom.ppf((1 - level) / 2, count, quantile)).astype(np.int64) - 1
    high = np.asarray(binom.ppf((1 + level) / 2, count, quantile)).astype(np.int64)
    return np.maximum(low, -1), np.minimum(high, count)


def settling_time_quantile_intervals(settling_time, converged, quantiles, n_ic_axes, level=0.95):
    """Distribution-free ``level`` confidence intervals of the settling-time quantiles (order statistics,
    ``quantile_interval_ranks``) over converged points: ``(lower, upper)``, quantile axis last; NaN where
    there are too few converged points for that level."""
    settling_time = np.where(np.asarray(converged, bool), np.asarray(settling_time, float), np.nan)
    p_shape = settling_time.shape[: settling_time.ndim - n_ic_axes]
    flat = np.sort(settling_time.reshape(p_shape + (-1,)), axis=-1)  # NaN sort last
    counts = np.sum(~np.isnan(flat), axis=-1)
    quantiles = np.asarray(quantiles, float)
    lower = np.full(p_shape + (len(quantiles),), np.nan)
    upper = np.full(p_shape + (len(quantiles),), np.nan)
    for index in np.ndindex(p_shape):
        a, b = quantile_interval_ranks(counts[index], quantiles)
        values = flat[index]
        lower[index] = np.where(a >= 0, values[np.clip(a, 0, None)], np.nan)
        upper[index] = np.where(b < counts[index], values[np.clip(b, 0, max(counts[index] - 1, 0))], np.nan)
    return lower, upper


def basin_radius_from_grid(converged, radii):
    """Largest sampled radius ρ_k such that every radius ρ_j <= ρ_k converges (0 when the first fails).

    ``converged`` has the radius axis last; ``radii`` is sorted increasing. Also returns the
    first failing radius (``inf`` when none fails): together they bracket the basin radius.
    """
    converged = np.asarray(converged, bool)
    radii = np.asarray(radii, float)
    # index of the first non-converged radius (len(radii) when all converge)
    first_fail = np.where(np.all(converged, axis=-1), len(radii), np.argmin(converged, axis=-1))
    padded = np.concatenate([[0.0], radii])
    lower = padded[first_fail]
    upper = np.concatenate([radii, [np.inf]])[first_fail]
    return lower, upper


def bisection_step(lower, upper, converged_at_mid):
    """One bisection update of brackets [lower, upper] given convergence at the midpoints."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    active = np.isfinite(upper)
    mid = 0.5 * (lower + upper)
    converged_at_mid = np.asarray(converged_at_mid, bool)
    new_lower = np.where(active & converged_at_mid, mid, lower)
    new_upper = np.where(active & ~converged_at_mid, mid, upper)
    return new_lower, new_upper
