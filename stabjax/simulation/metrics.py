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
from ..laws import TwoPhasePeriodicLaw
from ..settling import LadderCarry, SettlingCarry, SettlingContext, Status

#: period ends within tol whose carries are kept as candidates for the first settling
SETTLING_CANDIDATES = 4


class Candidates(NamedTuple):
    """The first-settling candidates of a trajectory (or a batch): carries kept at period ends within tol.

    Attributes:
        slots: a carry (:class:`~stabjax.settling.LadderCarry` or ``SettlingCarry``) whose leaves
            have a leading axis of ``SETTLING_CANDIDATES`` slots.
        sizes: the settling norm at each kept period end, shape (SETTLING_CANDIDATES, ...).
        count: how many slots are filled (int32).
    """

    slots: LadderCarry | SettlingCarry
    sizes: jax.Array
    count: jax.Array


def no_candidates(carry, size) -> Candidates:
    """:class:`Candidates` with nothing kept, slots shaped like ``carry`` and ``size``."""
    slots = jax.tree.map(lambda a: jnp.zeros((SETTLING_CANDIDATES,) + jnp.shape(a), jnp.result_type(a)), carry)
    return Candidates(
        slots=slots,
        sizes=jnp.zeros((SETTLING_CANDIDATES,) + jnp.shape(size), jnp.result_type(size)),
        count=jnp.zeros(jnp.shape(size), jnp.int32),
    )


def keep_candidate(kept: Candidates, carry, size, tol, eligible=True) -> Candidates:
    """At a period end: where ``size`` is within tol (and ``eligible``), copy ``carry`` into the next free slot.

    Works for one trajectory (``size`` a scalar) and for a batch laid out with the
    trajectories last (``size`` (B,), carry leaves (..., B)).

    Args:
        kept: the candidates so far.
        carry: the carry at this period end.
        size: the settling norm at this period end.
        tol: the settling tolerance.
        eligible: whether the trajectory may keep a candidate here (e.g. not diverged).

    Returns:
        The updated :class:`Candidates`.
    """
    slots, sizes, count = kept
    newly = (size <= tol) & (count < SETTLING_CANDIDATES) & eligible
    slot = (
        jnp.arange(SETTLING_CANDIDATES).reshape((-1,) + (1,) * jnp.ndim(size)) == count
    ) & newly  # (K,) + size.shape

    def put(stored, now):
        mask = slot.reshape(slot.shape[:1] + (1,) * (jnp.ndim(now) - jnp.ndim(size)) + slot.shape[1:])
        return jnp.where(mask, now[None], stored)

    return Candidates(
        slots=jax.tree.map(put, slots, carry),
        sizes=jnp.where(slot, size, sizes),
        count=count + newly.astype(jnp.int32),
    )


def choose_first_settling(candidates: Candidates, levels, floor):
    """The first candidate at the deepest level or on the floor: ``(carry, its norm, found)`` (module docstring)."""
    sizes = candidates.sizes
    deepest_level = levels[0]
    at_rest = (jnp.arange(SETTLING_CANDIDATES) < candidates.count) & (
        sizes <= jnp.maximum(deepest_level, settling.FLOOR_MARGIN * floor)
    )
    pick = jnp.argmax(at_rest)
    return jax.tree.map(lambda slots: slots[pick], candidates.slots), sizes[pick], jnp.any(at_rest)


def arrival_phase_of(law, periodic: bool) -> int | None:
    """The phase in which a periodic law arrives at the origin (``TwoPhasePeriodicLaw.arrival_phase``).

    Args:
        law: the feedback law (its structure: batched leaves are fine).
        periodic: whether the run follows the law's phases (``StepPlan.periodic``).

    Returns:
        The 0-based phase, or ``None`` for a law run with one phase.
    """
    return law.arrival_phase if periodic and isinstance(law, TwoPhasePeriodicLaw) else None


#: the implemented loop's metrics (``loop_metrics``): NaN here, filled in by the fixed-step batch
LOOP_FIELDS = ("ultimate_bound", "practical_settling_time", "peak_control", "control_effort", "control_variation")

#: the metrics of one trajectory (a batch of them after ``vmap``): the ``in_batch`` fields of ``stabjax.schema``
Metrics = NamedTuple("Metrics", [(f.name, jnp.ndarray) for f in schema.batch_fields()])


def metrics_from_carry(
    full: SettlingCarry,
    x_final,
    final_size,
    context: SettlingContext,
    *,
    first: SettlingCarry | None = None,
    settled_once=False,
    solver_ok=True,
) -> Metrics:
    """Settling estimate, status, flags and the metrics of one trajectory (fixed-step and reference paths).

    Args:
        full: the trajectory's carry over the whole run.
        x_final: its final state, shape (n,).
        final_size: its settling norm at the end.
        context: the ladder, step, horizon and the law's phase structure
            (:class:`~stabjax.settling.SettlingContext`).
        first: the first-settling carry (``None``: the full one), used where ``settled_once``.
        settled_once: whether a first settling was found (periodic laws).
        solver_ok: ``False`` (a reference solve that failed) makes the trajectory NOT_SETTLED.

    Returns:
        The trajectory's :class:`Metrics`.
    """
    levels, step = context.levels, context.step
    if first is None:
        first = full
    # the floor is the scheme's, measured over the final window of the whole run
    first = first._replace(window_first=full.window_first, window_second=full.window_second)
    settled_once = jnp.asarray(settled_once) & ~full.diverged
    carry = jax.tree.map(lambda a, b: jnp.where(settled_once, a, b), first, full)
    first_at_tol, settling_time, error, spans_switch = settling.settling_estimate(carry, context)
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
        dwell_levels=jnp.where(
            converged, settling.dwell_levels(carry, levels, step, context.interval, context.n_phases), 0
        ).astype(jnp.int8),
        **{name: jnp.full_like(final_size, jnp.nan) for name in LOOP_FIELDS},
    )


class LadderRecords(NamedTuple):
    """What a batched scan leaves of one trajectory (a batch of them, trajectories first).

    Attributes:
        ladder: the lean carry over the whole run.
        candidates: the first-settling candidates (lean carries).
        diverged: whether the trajectory left the finite states or the blow-up bound.
        final_state: the state at the end, shape (n,).
        final_size: its settling norm.
    """

    ladder: LadderCarry
    candidates: Candidates
    diverged: jax.Array
    final_state: jax.Array
    final_size: jax.Array


def metrics_from_ladders(records: LadderRecords, context: SettlingContext) -> Metrics:
    """The metrics of one trajectory from the lean ladders a batched scan carries.

    Args:
        records: the trajectory's :class:`LadderRecords`.
        context: the ladder, step, horizon and the law's phase structure.

    Returns:
        The trajectory's :class:`Metrics`.
    """
    levels, step = context.levels, context.step
    full = settling.settling_carry(records.ladder, records.final_size, levels, step, records.diverged)
    chosen, chosen_size, settled_once = choose_first_settling(records.candidates, levels, full.window_second)
    first = settling.settling_carry(chosen, chosen_size, levels, step, records.diverged)
    return metrics_from_carry(
        full, records.final_state, records.final_size, context, first=first, settled_once=settled_once
    )


def window_bounds(plan):
    """(first, second): steps k with first < k <= second are the final window's first half, k > second its second."""
    total, window = plan.start_step + plan.total_steps, plan.window  # k is absolute (from t0's step)
    return total - window, total - window // 2
