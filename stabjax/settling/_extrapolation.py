"""Exit times of a ladder of levels ε_j, extrapolated to ε → 0.

For a closed loop that is homogeneous of degree κ < 0 near the origin, the time still needed
from the ε-ball to the origin scales as ε^p (p = -κ/r for the coordinate that dominates the
norm), so t(ε) = T - C ε^p. With κ near 0 this tail is not negligible even at ε = 1e-8. Three
exit times at ratio 10 determine T, C and p; the Aitken Δ² formula gives
T = t0 + (t0 - t1) ρ/(1 - ρ) with ρ = (t0 - t1)/(t1 - t2). A second estimate from the next three
levels measures how far the trajectory is from that asymptotic regime; their difference is the
reported error estimate. Where the law gives p (``TwoPhasePeriodicLaw.tail_exponent``), two
levels suffice. When the trajectory spirals into the origin (the double integrator laws of
``thmG1``) t(ε) is a staircase (T - t(ε) = ε^p P(log ε), P log-periodic), Aitken is not exact,
and its error is a fraction of the remaining tail T - t(ε).
"""

from __future__ import annotations

import jax.numpy as jnp

from ._ladder import LEVEL_RATIO, TOL_INDEX

#: the error estimate is this times the disagreement of two neighbouring Aitken estimates
ERROR_SAFETY = 2.0
#: relative uncertainty allowed for a law's known tail exponent (``tail_exponent``): its error bar
#: is the spread of the estimate over p (1 ± this)
TAIL_EXPONENT_RTOL = 0.1
#: decay exponents p used by the power-law interpolation are clipped to this range
MIN_EXPONENT, MAX_EXPONENT = 0.01, 4.0


def at_least(estimate, error, lower_bound):
    """An estimate below ``lower_bound`` (a known exit time) raised to it, the gap added to its error."""
    error = jnp.where(estimate < lower_bound, jnp.maximum(error, lower_bound - estimate), error)
    return jnp.maximum(estimate, lower_bound), error


def _aitken(t0, t1, t2):
    """T = t0 + (t0-t1) ρ/(1-ρ), ρ = (t0-t1)/(t1-t2); valid when 0 < ρ < 1."""
    d01, d12 = t0 - t1, t1 - t2
    ratio = d01 / jnp.where(d12 > 0, d12, 1.0)
    valid = (d12 > 0) & (d01 > 0) & (ratio < 1.0) & jnp.isfinite(t0) & jnp.isfinite(t2)
    safe_ratio = jnp.where(valid, ratio, 0.0)
    return jnp.where(valid, t0 + d01 * safe_ratio / (1.0 - safe_ratio), t0), valid


def _lowest_usable(usable, start_ok):
    """Index of the lowest level j with usable[j … j+2] (and start_ok[j]); TOL_INDEX if none."""
    count = usable.shape[0]
    run = usable[:-2] & usable[1:-1] & usable[2:] & start_ok[:-2]
    index = jnp.arange(count - 2)
    return jnp.min(jnp.where(run, index, count)), jnp.any(run)


def _triple_ok(times, min_gap):
    """Valid Aitken triple at j (gaps decrease geometrically) whose lowest gap spans min_gap."""
    _, valid_all = _aitken(times[:-2], times[1:-1], times[2:])
    ok = valid_all & (times[:-2] - times[1:-1] >= min_gap)
    return jnp.concatenate([ok, jnp.zeros(2, bool)])


def _known_exponent_estimate(times, pair_ok, exponent):
    """T* = t_j + (t_j - t_{j+1}) r/(1 - r), r = LEVEL_RATIO^-p: the Aitken formula with a known ratio."""
    ratio = LEVEL_RATIO ** (-jnp.asarray(exponent, times.dtype))
    estimate = times[:-1] + (times[:-1] - times[1:]) * ratio / (1.0 - ratio)
    return jnp.where(pair_ok, estimate, jnp.inf)


def known_exponent_settling_time(times, usable, min_gap, exponent):
    """(estimate, error, found) from the deepest usable pair of levels and a known tail exponent p.

    Where the ladder has no window of two agreeing Aitken estimates (a tail interval with two or
    three usable levels: the unicycle's phase-2 descent of x1 above a floor near tol/10), the
    law's homogeneity gives the ratio of successive exit-time gaps, 10^-p (``tail_exponent``). The
    error is ``ERROR_SAFETY`` times the larger of the estimate's spread over p (1 ± TAIL_EXPONENT_RTOL)
    and its disagreement with the next pair up.
    """
    finite = usable & jnp.isfinite(times) & (times > 0)
    gaps = times[:-1] - times[1:]
    pair_ok = finite[:-1] & finite[1:] & (gaps >= jnp.maximum(min_gap, jnp.finfo(times.dtype).tiny))
    estimates = _known_exponent_estimate(times, pair_ok, exponent)
    deepest = jnp.argmax(pair_ok)
    found = jnp.any(pair_ok) & jnp.isfinite(exponent)  # NaN: no known exponent for this trajectory
    low = _known_exponent_estimate(times, pair_ok, exponent * (1 - TAIL_EXPONENT_RTOL))[deepest]
    high = _known_exponent_estimate(times, pair_ok, exponent * (1 + TAIL_EXPONENT_RTOL))[deepest]
    estimate = estimates[deepest]
    above = jnp.minimum(deepest + 1, estimates.shape[0] - 1)
    disagreement = jnp.where(pair_ok[above] & (above > deepest), jnp.abs(estimates[above] - estimate), 0.0)
    error = ERROR_SAFETY * jnp.maximum(0.5 * jnp.abs(low - high), disagreement)
    return estimate, error, found


def extrapolated_settling_time(times, usable=None, min_gap=0.0, lower_bound=0.0, tail_fallback=False):
    """Extrapolate exit times t(ε_j) to ε → 0: (settling time, error estimate, a window was found).

    Every usable window of four consecutive levels j … j+3 gives two Aitken estimates,
    A_j from levels j … j+2 and A_{j+1} from j+1 … j+3; the window where they agree best
    is chosen, the settling time is A_j and the error estimate ``ERROR_SAFETY`` |A_j - A_{j+1}|.
    Choosing by agreement (rather than always the deepest levels) keeps the monotone tails,
    where the ladder is geometric to many digits, on their best levels, and the spiralling
    ones (a staircase t(ε)) on the levels where the staircase happens to look geometric.
    Without such a window: the lowest valid triple with its whole Aitken correction as the
    error, else the exit time at tolerance with error |t(tol) - t(10 tol)|. With
    ``tail_fallback`` (the usable levels are those of one phase interval, whose tail may be a
    few steps long) the last fallback is instead the deepest usable exit, with the time the
    usable levels span as its error. An estimate below ``lower_bound`` (a known exit time) is
    raised to it, the gap added to the error.
    """
    count = times.shape[0]
    if usable is None:
        usable = jnp.ones(count, bool)
    usable = usable & jnp.isfinite(times) & (times > 0)
    aitken_all, _ = _aitken(times[:-2], times[1:-1], times[2:])
    triple = _triple_ok(times, min_gap)[:-2] & usable[:-2] & usable[1:-1] & usable[2:]
    window = triple[:-1] & triple[1:]
    disagreement = jnp.abs(aitken_all[:-1] - aitken_all[1:])
    best = jnp.argmin(jnp.where(window, disagreement, jnp.inf))
    has_window = jnp.any(window)
    lowest = jnp.argmax(triple)
    has_triple = jnp.any(triple)
    t0, t1 = times[TOL_INDEX], times[TOL_INDEX + 1]
    last_estimate, last_error = t0, jnp.abs(t0 - t1)
    if tail_fallback:
        in_tail = usable & jnp.isfinite(times)
        deepest = jnp.max(jnp.where(in_tail, times, -jnp.inf))
        earliest = jnp.min(jnp.where(in_tail, times, jnp.inf))
        found = jnp.any(in_tail)
        last_estimate = jnp.where(found, deepest, t0)
        last_error = jnp.where(found, deepest - earliest, last_error)
    estimate = jnp.where(has_window, aitken_all[best], jnp.where(has_triple, aitken_all[lowest], last_estimate))
    error = jnp.where(
        has_window,
        ERROR_SAFETY * disagreement[best],
        jnp.where(has_triple, jnp.abs(aitken_all[lowest] - times[lowest]), last_error),
    )
    estimate, error = at_least(estimate, error, lower_bound)
    settled = jnp.isfinite(t0)
    return jnp.where(settled, estimate, jnp.inf), jnp.where(settled, error, jnp.inf), has_window


def decay_exponent(times, usable, min_gap=0.0, default=1.0):
    """p in t(ε) = T - C ε^p, from the ratio of successive exit-time gaps (LEVEL_RATIO^{-p}).

    Measured on the lowest usable triple; ``default`` where there is none.
    """
    usable = usable & jnp.isfinite(times) & (times > 0)
    start, found = _lowest_usable(usable, _triple_ok(times, min_gap))
    start = jnp.minimum(start, times.shape[0] - 3)
    d01 = times[start] - times[start + 1]
    d12 = times[start + 1] - times[start + 2]
    ratio = d01 / jnp.where(d12 > 0, d12, 1.0)
    exponent = -jnp.log(jnp.where(found, ratio, 0.5)) / jnp.log(LEVEL_RATIO)
    return jnp.where(found, jnp.clip(exponent, MIN_EXPONENT, MAX_EXPONENT), default)
