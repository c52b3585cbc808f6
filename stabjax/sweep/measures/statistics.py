"""Confidence intervals for the measures: Wilson's for a proportion, order statistics for a quantile."""

from __future__ import annotations

import numpy as np

#: two-sided 95% normal quantile, Φ^{-1}(0.975)
Z_95 = 1.959963984540054


def wilson_interval(successes, trials, z=Z_95):
    """Wilson score interval for a binomial proportion (Wilson 1927).

    centre = (p̂ + z²/2n) / (1 + z²/n), half-width = z √(p̂(1-p̂)/n + z²/4n²) / (1 + z²/n).

    Args:
        successes: counts of successes.
        trials: counts of trials (broadcast against ``successes``).
        z: the normal quantile of the level.

    Returns:
        ``(lower, upper)``; NaN where ``trials`` is 0.
    """
    successes = np.asarray(successes, float)
    trials = np.asarray(trials, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = successes / trials
        denominator = 1.0 + z**2 / trials
        centre = (p + z**2 / (2.0 * trials)) / denominator
        half = z * np.sqrt(p * (1.0 - p) / trials + z**2 / (4.0 * trials**2)) / denominator
    return np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)


def quantile_interval_ranks(count, quantile, level=0.95):
    """0-based ranks of the distribution-free interval [v_(a), v_(b)] for a quantile.

    From ``count`` sorted samples v of a continuous distribution, the number K of samples below the
    quantile ξ_q is Binomial(count, q), and P(v_(a) <= ξ_q <= v_(b)) = F(b) - F(a) >= ``level`` with
    a = F⁻¹((1-level)/2) - 1 and b = F⁻¹((1+level)/2).

    Args:
        count: number of samples (broadcasts against ``quantile``).
        quantile: quantile levels q.
        level: confidence level.

    Returns:
        ``(a, b)``; a rank outside 0 … count-1 (too few samples for that level) is -1 or ``count``.
    """
    from scipy.stats import binom

    count = np.asarray(count)
    quantile = np.asarray(quantile, float)
    low = np.asarray(binom.ppf((1 - level) / 2, count, quantile)).astype(np.int64) - 1
    high = np.asarray(binom.ppf((1 + level) / 2, count, quantile)).astype(np.int64)
    return np.maximum(low, -1), np.minimum(high, count)
