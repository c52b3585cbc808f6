"""Per-trajectory metrics from settling carries: status, settling time and its error, flags, floor.

Two carries per trajectory: the *full* one, over the whole horizon, and the *first settling*
one (periodic laws; for autonomous laws the two are the same). The simulator keeps a copy of
the carry at each of the first ``SETTLING_CANDIDATES`` period ends where the settling norm is
within tol; afterwards the first of them at which the norm sat at the deepest ladder level
(tol·10^-4) or on the run's floor (``FLOOR_MARGIN`` × floor, the floor measured over the
final window) is the first settling. A period end within tol but above that was still
descending (a unicycle state whose (x2, x3) had not reached 0 when phase 1 ended, so that
phase 2 left x2 ~ 1e-7 for the next period). The settling time is extrapolated from the
first settling, so that a residual re-excited by a later phase 1 (the unicycle's x1 driven
by |x2|^ν from x2's floor) is not counted as a new arrival; the full carry gives
``settling_time_at_tol``, the time after which the trajectory stays within tol until t1, and
``reexcited`` flags trajectories that left the tol ball after their first settling.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .. import schema, settling
from ..status import Status

#: period ends within tol whose carries are kept as candidates for the first settling
SETTLING_CANDIDATES = 4


def no_candidates(carry, size):
    """``(slots, norms, count)`` with nothing kept; slots have a leading axis of ``SETTLING_CANDIDATES``."""
    slots = jax.tree.map(lambda a: jnp.zeros((SETTLING_CANDIDATES,) + jnp.shape(a), jnp.result_type(a)), carry)
    return (
        slots,
        jnp.zeros((SETTLING_CANDIDATES,) + jnp.shape(size), jnp.result_type(size)),
        jnp.zeros(jnp.shape(size), jnp.int32),
    )


def keep_candidate(kept, carry, size, tol, eligible=True):
    """At a period end: where ``size`` is within tol (and ``eligible``), copy ``carry`` into the next free slot.

    Works for one trajectory (``size`` a scalar) and for a batch laid out with the
    trajectories last (``size`` (B,), carry leaves (..., B)).
    """
    slots, sizes, count = kept
    newly = (size <= tol) & (count < SETTLING_CANDIDATES) & eligible
    slot = (
        jnp.arange(SETTLING_CANDIDATES).reshape((-1,) + (1,) * jnp.ndim(size)) == count
    ) & newly  # (K,) + size.shape

    def put(stored, now):
        mask = slot.reshape(slot.shape[:1] + (1,) * (jnp.ndim(now) - jnp.ndim(size)) + slot.shape[1:])
        return jnp.where(mask, now[None], stored)

    return jax.tree.map(put, slots, carry), jnp.where(slot, size, sizes), count + newly.astype(jnp.int32)


def choose_first_settling(candidates, sizes, count, levels, floor):
    """The first candidate at the deepest level or on the floor: ``(carry, its norm, found)`` (module docstring)."""
    deepest_level = levels[0]
    at_rest = (jnp.arange(SETTLING_CANDIDATES) < count) & (
        sizes <= jnp.maximum(deepest_level, settling.FLOOR_MARGIN * floor)
    )
    pick = jnp.argmax(at_rest)
    return jax.tree.map(lambda slots: slots[pick], candidates), sizes[pick], jnp.any(at_rest)


#: the metrics of one trajectory (a batch of them after ``vmap``): the ``in_batch`` fields of ``stabjax.schema``
Metrics = NamedTuple("Metrics", [(f.name, jnp.ndarray) for f in schema.batch_fields()])


def metrics_from_carry(
    full,
    x_final,
    final_size,
    levels,
    step,
    horizon,
    solver_ok=True,
    first=None,
    settled_once=False,
    interval=None,
    arrival_phase=None,
    tail_exponent=None,
) -> Metrics:
    """Settling estimate, status, flags and the metrics of one trajectory (fixed-step and reference paths).

    ``first``: the first-settling :class:`~stabjax.settling.SettlingCarry` (``None``: the full
    one), used where ``settled_once``. ``interval``: the phase interval length (T/2) of a
    periodic law, ``None`` for an autonomous one; ``arrival_phase``: the law's phase in which
    the state arrives at the origin (``TwoPhasePeriodicLaw.arrival_phase``), ``tail_exponent`` its
    ``tail_exponent()`` (see :func:`~stabjax.settling.settling_estimate`). ``solver_ok = False`` (a reference solve
    that failed) makes the trajectory NOT_SETTLED.
    """
    if first is None:
        first = full
    # the floor is the scheme's, measured over the final window of the whole run
    first = first._replace(window_first=full.window_first, window_second=full.window_second)
    settled_once = jnp.asarray(settled_once) & ~full.diverged
    carry = jax.tree.map(lambda a, b: jnp.where(settled_once, a, b), first, full)
    first_at_tol, settling_time, error, spans_switch = settling.settling_estimate(
        carry,
        levels,
        step,
        horizon=horizon,
        interval=interval,
        arrival_phase=arrival_phase,
        tail_exponent=tail_exponent,
    )
    last_at_tol = settling.exit_times(full, levels, step)[settling.TOL_INDEX]
    status = settling.classify(full, last_at_tol, floor_ceiling=levels[-1])
    status = jnp.where(settled_once, jnp.int8(Status.SETTLED), status)
    status = jnp.where(solver_ok, status, jnp.int8(Status.NOT_SETTLED)).astype(jnp.int8)
    converged = status == Status.SETTLED
    reexcited = settled_once & ~(last_at_tol <= first_at_tol + 0.5 * step)
    return Metrics(
        settling_time=jnp.where(converged, settling_time, jnp.inf),
        settling_time_error=jnp.where(converged, error, jnp.inf),
        settling_time_at_tol=jnp.where(converged, last_at_tol, jnp.inf),
        status=status,
        final_state=x_final,
        final_norm=final_size,
        max_norm=full.max_norm,
        floor=full.window_second,
        reexcited=(converged & reexcited).astype(jnp.int8),
        tail_spans_switch=(converged & spans_switch).astype(jnp.int8),
    )


def metrics_from_ladders(
    ladder,
    candidates,
    sizes,
    count,
    diverged,
    x_final,
    final_size,
    levels,
    step,
    horizon,
    interval,
    tail_exponent=None,
    arrival_phase=None,
) -> Metrics:
    """The metrics of one trajectory from the lean ladders a batched scan carries.

    ``candidates``: :class:`~stabjax.settling.LadderCarry` with a leading axis of
    ``SETTLING_CANDIDATES`` slots, ``sizes`` their norms, ``count`` how many are filled.
    """
    full = settling.settling_carry(ladder, final_size, levels, step, diverged)
    chosen, chosen_size, settled_once = choose_first_settling(candidates, sizes, count, levels, full.window_second)
    first = settling.settling_carry(chosen, chosen_size, levels, step, diverged)
    return metrics_from_carry(
        full,
        x_final,
        final_size,
        levels,
        step,
        horizon,
        first=first,
        settled_once=settled_once,
        interval=interval,
        arrival_phase=arrival_phase,
        tail_exponent=tail_exponent,
    )


def window_bounds(plan):
    """(first, second): steps k with first < k <= second are the final window's first half, k > second its second."""
    total, window = plan.start_step + plan.total_steps, plan.window  # k is absolute (from t0's step)
    return total - window, total - window // 2
