"""On-the-fly settling metrics of one trajectory, and the extrapolated settling time.

The state's size is n_k = |x(t_k)|_inf. For each level ε of a geometric ladder
ε_j = tol · 10^j (j = 0 … LEVELS-1) the simulator keeps the last step above ε, so that
the *exit time* t(ε), after which the trajectory stays in the ε-ball until t1, is the
linear interpolation t_{k*} + h (n_{k*} - ε)/(n_{k*} - n_{k*+1}) (inf if still outside at
t1, 0 if never outside).

Why a ladder: for a closed loop that is homogeneous of degree κ < 0 near the origin, the
time still needed from the ε-ball to the origin scales as ε^p (p = -κ/r for the
coordinate that dominates the max-norm), so t(ε) = T - C ε^p. With κ near 0 this tail is
not negligible even at ε = 1e-8. Three exit times at ratio 10 determine T, C and p; the
Aitken Δ² formula gives T = t0 + (t0 - t1) ρ/(1 - ρ) with ρ = (t0 - t1)/(t1 - t2). A second
estimate from levels (1, 2, 3) measures how far the trajectory is from that asymptotic
regime; their difference is the reported error estimate.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax.numpy as jnp

LEVELS = 4
LEVEL_RATIO = 10.0


class Status(enum.IntEnum):
    """Outcome of one trajectory."""

    SETTLED = 0  #: within tolerance from some time on until t1
    NOT_SETTLED = 1  #: outside the tolerance ball at t1 and not on a numerical floor
    CHATTERING = 2  #: stuck above tolerance on a small floor that no longer decreases
    DIVERGED = 3  #: non-finite state or beyond the blow-up bound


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


def levels_for(tol):
    return tol * LEVEL_RATIO ** jnp.arange(LEVELS, dtype=jnp.result_type(tol))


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
    )


def update_carry(carry: SettlingCarry, t, norm, levels, in_first_half, in_second_half):
    """Account for the state at time t with |x|_inf = norm."""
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
    )


def exit_times(carry: SettlingCarry, levels, h):
    """t(ε_j) for every level: inf while outside at t1, 0 if never outside."""
    drop = jnp.maximum(carry.n_above - carry.n_after, jnp.finfo(levels.dtype).tiny)
    fraction = jnp.clip((carry.n_above - levels) / drop, 0.0, 1.0)
    crossing = carry.t_above + h * fraction
    return jnp.where(carry.pending, jnp.inf, jnp.where(carry.ever_above, crossing, 0.0))


def _aitken(t0, t1, t2):
    """T = t0 + (t0-t1) ρ/(1-ρ), ρ = (t0-t1)/(t1-t2); valid when 0 < ρ < 1."""
    d01, d12 = t0 - t1, t1 - t2
    ratio = d01 / jnp.where(d12 > 0, d12, 1.0)
    valid = (d12 > 0) & (d01 > 0) & (ratio < 1.0) & jnp.isfinite(t2)
    safe_ratio = jnp.where(valid, ratio, 0.0)
    return jnp.where(valid, t0 + d01 * safe_ratio / (1.0 - safe_ratio), t0), valid


def extrapolated_settling_time(times):
    """Extrapolate exit times t(ε_j) to ε → 0: (settling time, error estimate).

    Falls back to the exit time at tolerance, with error |t(tol) - t(10 tol)|, where the
    ladder is not in the asymptotic regime (the Aitken ratio is outside (0, 1)).
    """
    t0, t1, t2, t3 = times[0], times[1], times[2], times[3]
    first, first_valid = _aitken(t0, t1, t2)
    second, second_valid = _aitken(t1, t2, t3)
    fallback_error = jnp.abs(t0 - t1)
    error = jnp.where(
        first_valid & second_valid,
        jnp.abs(first - second),
        jnp.where(first_valid, jnp.abs(first - t0), fallback_error),
    )
    settled = jnp.isfinite(t0)
    return jnp.where(settled, first, jnp.inf), jnp.where(settled, error, jnp.inf)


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
