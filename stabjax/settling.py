"""On-the-fly settling metrics of one trajectory, and the extrapolated settling time.

The state's size n_k is its settling norm at t_k (``stabjax.norms.settling_norm``: ρ̄ by
default, or |x|_inf). For each level ε of a geometric ladder
ε_j = tol · 10^j (j = -BELOW_TOL … LEVELS_ABOVE-1, tol itself at index ``TOL_INDEX``) the
simulator keeps the last step above ε, so that the *exit time* t(ε), after which the
trajectory stays in the ε-ball until t1, is interpolated within that step (inf if still
outside at t1, 0 if never outside).

Why a ladder: for a closed loop that is homogeneous of degree κ < 0 near the origin, the
time still needed from the ε-ball to the origin scales as ε^p (p = -κ/r for the
coordinate that dominates the max-norm), so t(ε) = T - C ε^p. With κ near 0 this tail is
not negligible even at ε = 1e-8. Three exit times at ratio 10 determine T, C and p; the
Aitken Δ² formula gives T = t0 + (t0 - t1) ρ/(1 - ρ) with ρ = (t0 - t1)/(t1 - t2). A second
estimate from the next three levels measures how far the trajectory is from that
asymptotic regime; their difference is the reported error estimate.

The ladder reaches below tol: the classification (settled or not) uses tol, but the
extrapolation uses the lowest three consecutive levels that lie well above the residual
floor the integrator leaves (``FLOOR_MARGIN`` times the peak norm over the final window)
and above rounding, and whose exit times are at least ``GAP_STEPS`` steps apart (a level
crossed within a few steps of the next one says more about the step than the tail). Deeper levels leave a shorter tail to extrapolate, which matters when
the trajectory spirals into the origin (the double integrator laws of ``thmG1``): then
t(ε) is a staircase (T - t(ε) = ε^p P(log ε), P log-periodic), Aitken is not exact, and
its error is a fraction of the remaining tail T - t(ε).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .status import Status

LEVELS_ABOVE = 4  # tol, 10 tol, 100 tol, 1000 tol
BELOW_TOL = 4  # tol/10 … tol/10^4, used by the extrapolation only
LEVELS = LEVELS_ABOVE + BELOW_TOL
TOL_INDEX = BELOW_TOL
LEVEL_RATIO = 10.0
#: a level takes part in the extrapolation only if it is this many times above the floor
FLOOR_MARGIN = 100.0
#: … and this many machine epsilons (relative to the peak norm) above rounding
ROUNDING_MARGIN = 1e2
#: … and the lowest gap of an Aitken triple, t(ε_j) - t(ε_{j+1}), must span this many steps
#: (deep levels crossed within a few steps carry interpolation and step errors, not the tail)
GAP_STEPS = 10
#: the error estimate is this times the disagreement of two neighbouring Aitken estimates
ERROR_SAFETY = 2.0
#: smallest error estimate, in steps h (see :func:`settling_estimate`)
STEP_ERROR = 0.01
#: … for the periodic laws, whose arrival at the origin after a switch is first order in h for
#: every method (measured: 2.0 h for semi-implicit Euler at the stiff unicycle point at h = 2.5e-4
#: and 1.25e-4, at most 0.8 h at the paper's figure point; docs/numerics.md)
PERIODIC_STEP_ERROR = 3.0
#: decay exponents p used by the power-law interpolation are clipped to this range
MIN_EXPONENT, MAX_EXPONENT = 0.01, 4.0


class SettlingCarry(NamedTuple):
    """What the scan carries per trajectory (no stored trajectory)."""

    t_above: jnp.ndarray  # (LEVELS,) time of the last step outside each level
    n_above: jnp.ndarray  # (LEVELS,) norm at that step
    n_after: jnp.ndarray  # (LEVELS,) norm at the step after it
    ever_above: jnp.ndarray  # (LEVELS,) bool
    pending: jnp.ndarray  # (LEVELS,) bool: the latest step was outside
    max_norm: jnp.ndarray
    window_first: jnp.ndarray  # peak norm over the first half of the final window
    window_second: jnp.ndarray  # peak norm over its second half (the floor)
    diverged: jnp.ndarray
    n_end: jnp.ndarray  # (LEVELS,) norm at the end of the phase interval of each level's exit


def levels_for(tol):
    """The ladder tol·10^j, j = -BELOW_TOL … LEVELS_ABOVE-1 (tol at index TOL_INDEX)."""
    return tol * LEVEL_RATIO ** (jnp.arange(LEVELS, dtype=jnp.result_type(tol)) - BELOW_TOL)


def init_carry(norm0, levels):
    above = norm0 > levels
    zeros = jnp.zeros_like(levels)
    return SettlingCarry(
        t_above=zeros,
        n_above=jnp.where(above, norm0, zeros),
        n_after=zeros,
        ever_above=above,
        pending=above,
        max_norm=norm0,
        window_first=jnp.zeros_like(norm0),
        window_second=jnp.zeros_like(norm0),
        diverged=~jnp.isfinite(norm0),
        n_end=zeros,
    )


def update_carry(carry: SettlingCarry, t, norm, levels, in_first_half, in_second_half):
    """Account for the state at time t whose settling norm is ``norm``."""
    above = norm > levels
    return SettlingCarry(
        t_above=jnp.where(above, t, carry.t_above),
        n_above=jnp.where(above, norm, carry.n_above),
        n_after=jnp.where(carry.pending & ~above, norm, carry.n_after),
        ever_above=carry.ever_above | above,
        pending=above,
        max_norm=jnp.maximum(carry.max_norm, norm),
        window_first=jnp.where(in_first_half, jnp.maximum(carry.window_first, norm), carry.window_first),
        window_second=jnp.where(in_second_half, jnp.maximum(carry.window_second, norm), carry.window_second),
        diverged=carry.diverged,
        n_end=carry.n_end,
    )


class LadderCarry(NamedTuple):
    """The lean form of :class:`SettlingCarry` that a batched scan carries (levels first).

    Only what a step can change: a level's record (the step before its latest exit and the
    norms on both sides of that exit) is written when the norm drops through it. Whether a
    level was ever exceeded (``max_norm`` above it) and whether the trajectory is outside it
    at the end (the last norm above it) follow afterwards, see :func:`settling_carry`.
    """

    step_above: jnp.ndarray  # (LEVELS, ...) int32: the last step outside, before the latest exit
    n_above: jnp.ndarray  # (LEVELS, ...) norm at that step
    n_after: jnp.ndarray  # (LEVELS, ...) norm at the step after it
    max_norm: jnp.ndarray
    window_first: jnp.ndarray
    window_second: jnp.ndarray
    n_end: jnp.ndarray  # (LEVELS, ...) norm at the end of the phase interval of the latest exit


def init_ladder(norm0, levels):
    """:class:`LadderCarry` at step 0; ``levels`` broadcast against ``norm0`` (e.g. (LEVELS, 1))."""
    above = norm0 > levels
    zeros = jnp.zeros(above.shape, norm0.dtype)
    return LadderCarry(
        step_above=jnp.zeros(above.shape, jnp.int32),
        n_above=jnp.where(above, norm0, zeros),
        n_after=zeros,
        max_norm=norm0,
        window_first=jnp.zeros_like(norm0),
        window_second=jnp.zeros_like(norm0),
        n_end=zeros,
    )


def update_ladder(carry: LadderCarry, k, previous, norm, levels, in_first_half, in_second_half):
    """Step k: the norm went from ``previous`` to ``norm`` (the same records as :func:`update_carry`)."""
    exited = (previous > levels) & (norm <= levels)
    return LadderCarry(
        step_above=jnp.where(exited, k - 1, carry.step_above),
        n_above=jnp.where(exited, previous, carry.n_above),
        n_after=jnp.where(exited, norm, carry.n_after),
        max_norm=jnp.maximum(carry.max_norm, norm),
        window_first=jnp.where(in_first_half, jnp.maximum(carry.window_first, norm), carry.window_first),
        window_second=jnp.where(in_second_half, jnp.maximum(carry.window_second, norm), carry.window_second),
        n_end=carry.n_end,
    )


def close_interval(carry, exited_in_interval, norm):
    """At the end of a phase interval: record ``norm`` for the levels whose latest exit lies in it.

    ``exited_in_interval``: per level, whether its latest exit happened since the interval
    started (``step_above >= k - steps`` in a :class:`LadderCarry`, ``t_above`` past the
    interval start in a :class:`SettlingCarry`). Whether the norm stalled above the floor by
    the end of the tail's interval tells a descent that arrived there from one whose last
    coordinate is left to the next phase (:func:`settling_estimate`).
    """
    return carry._replace(n_end=jnp.where(exited_in_interval, norm, carry.n_end))


def settling_carry(ladder: LadderCarry, last_norm, levels, h, diverged) -> SettlingCarry:
    """The :class:`SettlingCarry` of one trajectory from its :class:`LadderCarry` and last norm.

    Equal to the one :func:`update_carry` builds step by step wherever it is used: the
    records of a level the trajectory is outside of at the end are never read (its exit
    time is inf).
    """
    return SettlingCarry(
        t_above=ladder.step_above.astype(h.dtype) * h,
        n_above=ladder.n_above,
        n_after=ladder.n_after,
        ever_above=ladder.max_norm > levels,
        pending=last_norm > levels,
        max_norm=ladder.max_norm,
        window_first=ladder.window_first,
        window_second=ladder.window_second,
        diverged=diverged,
        n_end=ladder.n_end,
    )


def exit_times(carry: SettlingCarry, levels, h, power=1.0):
    """t(ε_j) for every level: inf while outside at t1, 0 if never outside.

    Within the crossing step, n^power is interpolated linearly in t (power = 1: the norm
    itself). Near a finite-time settling the norm decays as (T - t)^{1/p}, so with
    power = p the interpolation is exact for that decay (see :func:`settling_estimate`).
    """
    power = jnp.asarray(power, levels.dtype)
    above, after, level = carry.n_above**power, carry.n_after**power, levels**power
    drop = jnp.maximum(above - after, jnp.finfo(levels.dtype).tiny)
    fraction = jnp.clip((above - level) / drop, 0.0, 1.0)
    crossing = carry.t_above + h * fraction
    return jnp.where(carry.pending, jnp.inf, jnp.where(carry.ever_above, crossing, 0.0))


def _aitken(t0, t1, t2):
    """T = t0 + (t0-t1) ρ/(1-ρ), ρ = (t0-t1)/(t1-t2); valid when 0 < ρ < 1."""
    d01, d12 = t0 - t1, t1 - t2
    ratio = d01 / jnp.where(d12 > 0, d12, 1.0)
    valid = (d12 > 0) & (d01 > 0) & (ratio < 1.0) & jnp.isfinite(t0) & jnp.isfinite(t2)
    safe_ratio = jnp.where(valid, ratio, 0.0)
    return jnp.where(valid, t0 + d01 * safe_ratio / (1.0 - safe_ratio), t0), valid


def usable_levels(carry: SettlingCarry, levels):
    """Which levels the extrapolation may use: above the floor and rounding, crossed once."""
    eps = jnp.finfo(levels.dtype).eps
    above_floor = levels > FLOOR_MARGIN * carry.window_second
    above_rounding = levels > ROUNDING_MARGIN * eps * carry.max_norm
    return above_floor & above_rounding & carry.ever_above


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


def extrapolated_settling_time(times, usable=None, min_gap=0.0, lower_bound=0.0, tail_fallback=False):
    """Extrapolate exit times t(ε_j) to ε → 0: (settling time, error estimate).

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
    error = jnp.where(estimate < lower_bound, jnp.maximum(error, lower_bound - estimate), error)
    estimate = jnp.maximum(estimate, lower_bound)
    settled = jnp.isfinite(t0)
    return jnp.where(settled, estimate, jnp.inf), jnp.where(settled, error, jnp.inf)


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


def tail_interval_levels(carry: SettlingCarry, usable, h, interval):
    """The usable levels whose exits lie in the same phase interval as the deepest usable exit.

    A periodic law's closed loop changes at every switch kT, kT + T/2 (phase 1 steers the
    underactuated part, phase 2 the rest), so exit times on either side of a switch do not
    follow one power law t(ε) = T* - C ε^p: the final descent to the origin is the tail, and
    it lives in one interval. Returns ``(restricted usable levels, index of that interval)``;
    with ``interval = None`` (autonomous laws: one phase) the levels are returned unchanged.
    """
    if interval is None:
        return usable, jnp.zeros((), jnp.int32)
    index = jnp.floor((carry.t_above + 0.5 * h) / interval)
    deepest = jnp.argmax(usable)  # the lowest usable level (levels are in increasing order)
    return usable & (index == index[deepest]), index[deepest].astype(jnp.int32)


def settling_estimate(carry: SettlingCarry, levels, h, passes=2, horizon=None, interval=None,
                      arrival_phase=None, n_phases=2):
    """(time at tol, extrapolated settling time, its error estimate, tail spans a switch).

    Periodic laws (``interval``: the length T/2 of their phase intervals; ``None`` for
    autonomous laws) arrive at the origin in their ``arrival_phase`` (phase 2 of the paper's
    laws: phase 1 steers the underactuated part and leaves x1 to phase 2). The extrapolation
    uses only the levels exited within the interval of the final descent
    (:func:`tail_interval_levels`). The time is not extrapolated across a switch; instead
    the flag is set and:

    - the final descent ended in another phase (the remaining coordinates contribute less
      than the deepest usable level, so their arrival leaves no trace on the ladder): the
      arrival is taken at the start of the next arrival-phase interval or the latest known
      exit if later, its error the time from that start (at least one step);
    - a single level was exited in the tail's interval: that exit, its error the time the
      tail has spent in the interval.
    """
    times = exit_times(carry, levels, h)
    time_at_tol = times[TOL_INDEX]
    usable, tail_index = tail_interval_levels(carry, usable_levels(carry, levels) & jnp.isfinite(times), h, interval)
    for _ in range(passes - 1):
        times = exit_times(carry, levels, h, decay_exponent(times, usable, GAP_STEPS * h))
    # the state reaches the origin only after leaving every ball for good: the exit time at tol
    # (the crossing that makes it settled) and at every usable level is a lower bound. A window
    # above later exits (the unicycle's upper levels crossed in phase 1, tol only when x1
    # reaches 0 in phase 2) is raised to it. Deeper levels are not trusted for this: near the
    # floor a 2-cycle straddling a level, or a reference solver's own residual, delays its exit
    trusted = usable & jnp.isfinite(times)
    latest_exit = jnp.maximum(time_at_tol, jnp.max(jnp.where(trusted, times, 0.0)))
    settling_time, error = extrapolated_settling_time(times, usable, GAP_STEPS * h, latest_exit,
                                                      tail_fallback=interval is not None)
    # the ladder measures the tail, not the integrator's own error; a floor of STEP_ERROR
    # steps keeps the estimate honest where the ladder is geometric to many digits (the DI
    # laws in the homogeneous norm: ladder 1.7e-7, actual RK4 error 9.4e-7 at h = 1e-3)
    error = jnp.maximum(error, STEP_ERROR * h)
    spans_switch = jnp.bool_(False)
    if interval is not None:
        error = jnp.maximum(error, PERIODIC_STEP_ERROR * h)
        found = jnp.any(usable)
        single = found & (jnp.sum(usable) < 2)
        interval_start = tail_index.astype(h.dtype) * interval
        settling_time = jnp.where(single, latest_exit, settling_time)
        error = jnp.where(single, jnp.maximum(error, latest_exit - interval_start), error)
        spans_switch = single
        if arrival_phase is not None:
            # the descent ended in a phase that leaves a coordinate to the arrival phase (x1 of the
            # unicycle, whose share of ρ̄ can be below every level) when the norm sat above the
            # floor at the end of that interval; at the floor, it arrived there (x1 = 0 already)
            deepest = jnp.argmax(usable)
            stalled = carry.n_end[deepest] > FLOOR_MARGIN * carry.window_second
            wrong_phase = found & (tail_index % n_phases != arrival_phase) & stalled
            ahead = (arrival_phase - tail_index) % n_phases
            arrival_start = (tail_index + ahead).astype(h.dtype) * interval
            # not before a known exit (tol's, crossed as x1 leaves the ball in phase 2)
            arrival = jnp.maximum(arrival_start, latest_exit)
            settling_time = jnp.where(wrong_phase, arrival, settling_time)
            error = jnp.where(wrong_phase, jnp.maximum(h, arrival - arrival_start), error)
            spans_switch = spans_switch | wrong_phase
    if horizon is not None:
        beyond = jnp.isfinite(settling_time) & (settling_time > horizon)
        error = jnp.where(beyond, jnp.maximum(error, settling_time - horizon), error)
        settling_time = jnp.where(beyond, horizon, settling_time)
    return time_at_tol, settling_time, error, spans_switch



def classify(carry: SettlingCarry, time_at_tol, chatter_ratio=0.1, decrease_ratio=0.5):
    """The :class:`Status` of a trajectory, as an int8 array (no exceptions inside jit).

    CHATTERING: not settled, the peak over the second half of the final window is not below
    ``decrease_ratio`` times the peak over its first half, and it is below
    ``chatter_ratio`` times the trajectory's peak: a small floor that no longer decreases,
    typically the 2-cycle an explicit scheme leaves near a non-Lipschitz origin. Step
    refinement (``certify``) tells a numerical floor (shrinks with h) from a real one.
    """
    settled = jnp.isfinite(time_at_tol)
    stalled = (carry.window_second >= decrease_ratio * carry.window_first) & (
        carry.window_second <= chatter_ratio * carry.max_norm
    )
    status = jnp.where(
        carry.diverged,
        Status.DIVERGED,
        jnp.where(settled, Status.SETTLED, jnp.where(stalled, Status.CHATTERING, Status.NOT_SETTLED)),
    )
    return status.astype(jnp.int8)
