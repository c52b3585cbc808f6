"""The ladder of settling levels and what a trajectory's scan records about it.

The state's size n_k is its settling norm at t_k (``stabjax.norms.settling_norm``: ρ̄ by
default, or |x|_inf). For each level ε of a geometric ladder
ε_j = tol · 10^j (j = -BELOW_TOL … LEVELS_ABOVE-1, tol itself at index ``TOL_INDEX``) the
simulator keeps the last step above ε, so that the *exit time* t(ε), after which the
trajectory stays in the ε-ball until t1, is interpolated within that step (inf if still
outside at t1, 0 if never outside). ``_extrapolation`` takes the exit times to ε → 0,
``_estimate`` chooses the levels and phase interval it may use.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

LEVELS_ABOVE = 4  # tol, 10 tol, 100 tol, 1000 tol
BELOW_TOL = 4  # tol/10 … tol/10^4, used by the extrapolation only
LEVELS = LEVELS_ABOVE + BELOW_TOL
TOL_INDEX = BELOW_TOL
LEVEL_RATIO = 10.0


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
