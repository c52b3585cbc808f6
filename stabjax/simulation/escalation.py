"""Certification by escalation: re-run the checked pairs at dt/2, and those that do not agree at dt/4, dt/8, ….

Level L compares the runs at dt/2**(L-1) and dt/2**L (``certify.compare_runs``); only the pairs that
did not agree at level L, and of which one run arrived (SETTLED), are run at level L + 1, up to
``Certification.levels``. A checked pair's
settling time, status and other metrics then come from the coarser run of the last pair it was
compared in (level 1: the run at dt itself), with that pair's step error in its bar, and the refined
fields from the finer one. A pair whose last two runs both settle, in different periods of a
periodic law, lies within the step's resolution of a jump of the settling-time function T(x0): it
becomes ``Status.BOUNDARY``, with both candidate times and an interval that holds them. So does a pair
whose plateau before the arrival still moves with the step at the finest level
(``certify.PLATEAU_MOVES``), its other candidate a period earlier.

The run at dt/2 is the discriminating run's too (``discriminate``): the pairs not checked whose
verdict needs dt/2 (``half_step_rows``) ride in the same call, so that no pair runs twice at dt/2.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from ..settling import Status
from .certify import ALLOWANCE_STEPS, certification_states, compare_runs
from .pairs import block_for, run_rows


class Certified(NamedTuple):
    """The outcome of certification over every pair (arrays of shape (pairs,)).

    Attributes:
        metrics: the metrics of every pair, a checked pair's rows from the coarser run of its last pair.
        certified: 1 / 0, -1 where not checked.
        level: the level that certified the pair, 0 where none did, -1 where not checked.
        cause: why the last pair did not agree (``certify.CAUSES``; 0: certified), -1 where not checked.
        refined_time, refined_status, refined_floor: the finer run of the last pair (NaN / -1 unchecked).
        step_error: ``STEP_ERROR_FACTOR`` |t(coarse) - t(fine)| of the last pair, where both settled.
        alternative: BOUNDARY pairs: the finer run's time (the other candidate); NaN elsewhere.
        lower, upper: BOUNDARY pairs: an interval that contains both candidates; NaN elsewhere.
        half_step: ``(ran, floor, final_norm)`` of the run at dt/2 (level 1) of every pair it ran,
            checked or in ``half_step_rows`` (NaN elsewhere), for the discriminating run.
    """

    metrics: object
    certified: np.ndarray
    level: np.ndarray
    cause: np.ndarray
    refined_time: np.ndarray
    refined_status: np.ndarray
    refined_floor: np.ndarray
    step_error: np.ndarray
    alternative: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    half_step: tuple


def _per_pair(values, pair_param, n_points):
    """A value per parameter point (array over points, or a scalar) as one per pair (float array)."""
    if values is None:
        return None
    values = np.asarray(values, dtype=float)
    if values.ndim == 0:
        return np.full(pair_param.shape, float(values))
    return np.broadcast_to(values.reshape(-1), (n_points,))[pair_param]


def _take(metrics, rows):
    return jax.tree.map(lambda field: np.asarray(field)[rows], metrics)


def certify_pairs(
    run, groups, metrics, certification, pair_param, pair_state, dt_values, n_states, period=None, half_step_rows=None
):
    """Certify the chosen pairs by escalation (module docstring).

    Args:
        run: ``run(plan, pairs=(pair_param, pair_state), report=None)`` -> the metrics of those pairs.
        groups: ``[(plan, member)]``: the :class:`~stabjax.simulation.plan.StepPlan` each pair was run
            with (``member``: bool over pairs; the pairs continued in time have their own plan).
        metrics: the run's metrics of every pair.
        certification: a :class:`stabjax.Certification` (which pairs, ``rtol``, ``levels``).
        pair_param, pair_state: each pair's parameter point and initial state.
        dt_values: the step (an array over the parameter points, or a float).
        n_states: initial states per parameter point.
        period: the law's period T (an array over the parameter points, or a float); None: autonomous.
        half_step_rows: bool over pairs, or None: pairs to run at dt/2 in the same call as the checked
            ones though not checked (the undecided floors of ``discriminate``).

    Returns:
        A :class:`Certified`.
    """
    total = pair_param.size
    n_points = total // n_states
    metrics = jax.tree.map(lambda field: np.array(field), metrics)  # rows are replaced below
    certified = np.full(total, -1, np.int8)
    level_of = np.full(total, -1, np.int8)
    cause = np.full(total, -1, np.int8)
    refined_status = np.full(total, -1, np.int8)
    refined_time, refined_floor, step_error, alternative, lower, upper = (np.full(total, np.nan) for _ in range(6))
    step = _per_pair(dt_values, pair_param, n_points)
    period = _per_pair(period, pair_param, n_points)
    half_ran = np.zeros(total, bool)
    half_floor, half_final = np.full(total, np.nan), np.full(total, np.nan)
    checked = certification_states(n_states, certification)[pair_state]
    chosen_all = np.flatnonzero(checked)
    riders = np.zeros(total, bool) if half_step_rows is None else np.asarray(half_step_rows, bool) & ~checked
    for plan, member in groups:
        pending = chosen_all[member[chosen_all]]
        coarse = _take(metrics, pending)
        level_plan = plan
        for level in range(1, certification.levels + 1):
            extra = np.flatnonzero(riders & member) if level == 1 else np.zeros(0, int)
            if pending.size + extra.size == 0:
                break
            level_plan = level_plan.refined()
            # one call at dt/2 for the checked pairs and the riders; the checked pairs' rows taken from it
            rows = np.union1d(pending, extra)
            ran = run_rows(run, level_plan, pair_param, pair_state, rows, block_for(rows.size, total))
            fine = _take(ran, np.searchsorted(rows, pending)) if extra.size else ran
            if level == 1:
                half_ran[rows] = True
                half_floor[rows], half_final[rows] = ran.floor, ran.final_norm
            if pending.size == 0:
                break
            h = step[pending] / 2 ** (level - 1)
            compared = compare_runs(coarse, fine, h, certification.rtol, None if period is None else period[pending])
            for name, field in zip(metrics._fields, coarse, strict=True):
                getattr(metrics, name)[pending] = field
            certified[pending] = compared.agree
            level_of[pending] = np.where(compared.agree, level, 0)
            cause[pending] = compared.cause
            refined_time[pending] = fine.settling_time
            refined_status[pending] = fine.status
            refined_floor[pending] = fine.floor
            step_error[pending] = compared.step_error
            if level == certification.levels:
                both = (np.asarray(coarse.status) == Status.SETTLED) & (np.asarray(fine.status) == Status.SETTLED)
                unresolved = ~compared.agree & (compared.flips | compared.plateau_moves) & both  # only if periodic
                if unresolved.any():
                    rows = pending[unresolved]
                    other = _other_candidate(_take(fine, unresolved), compared.flips[unresolved], period[rows])
                    _mark_boundary(
                        metrics, rows, _take(coarse, unresolved), other, h[unresolved], alternative, lower, upper
                    )
                    step_error[rows] = np.nan  # the bar is the interval, set by _mark_boundary
            # escalate where the question is an arrival's: a pair in which neither run arrives agrees on
            # membership, and its finer runs would cost 2**level the steps (the slider's 19 of 96 checked)
            arrives = (np.asarray(coarse.status) == Status.SETTLED) | (np.asarray(fine.status) == Status.SETTLED)
            keep = ~compared.agree & arrives
            pending, coarse = pending[keep], _take(fine, keep)
    return Certified(
        metrics,
        certified,
        level_of,
        cause,
        refined_time,
        refined_status,
        refined_floor,
        step_error,
        alternative,
        lower,
        upper,
        (half_ran, half_floor, half_final),
    )


def _other_candidate(fine, flipped, period):
    """The other candidate of BOUNDARY pairs.

    Args:
        fine: the finer run's metrics of those pairs.
        flipped: bool per pair: the settling period flipped (else the plateau still moves,
            ``certify.PLATEAU_MOVES``).
        period: the law's period T per pair.

    Returns:
        ``fine`` with its times replaced: the finer run's own where the period flipped; a period earlier,
        when the plateau would have been cleared, where it still moves (not before the start, 0).
    """
    time = np.asarray(fine.settling_time)
    return fine._replace(settling_time=np.where(flipped, time, np.maximum(time - period, 0.0)))


def _mark_boundary(metrics, rows, coarse, fine, h, alternative, lower, upper):
    """BOUNDARY: both candidates kept, the interval [min candidate - its bar, max candidate + its bar].

    Each candidate's bar is at least ``ALLOWANCE_STEPS`` of its run's steps (``h``, ``h/2``): no finer run
    agrees with it, so it has no step error of its own (the paper point's state 4 at h = T/8000: 3.0144 s
    with a 3 h bar, 3.01364 s in the reference, 3.04 h away).
    """
    if rows.size == 0:
        return
    times = np.stack([coarse.settling_time, fine.settling_time])
    allowance = ALLOWANCE_STEPS * np.asarray(h, dtype=float)
    errors = np.stack(
        [np.fmax(coarse.settling_time_error, allowance), np.fmax(fine.settling_time_error, allowance / 2)]
    )
    low = np.min(times - errors, axis=0)
    high = np.max(times + errors, axis=0)
    metrics.status[rows] = Status.BOUNDARY
    alternative[rows] = fine.settling_time
    lower[rows], upper[rows] = low, high
    # the reported time's own bar covers the other candidate too (t ± e holds both)
    metrics.settling_time_error[rows] = np.maximum(coarse.settling_time - low, high - coarse.settling_time)


def arrival_interval(status, time, error, at_tol, boundary_lower=None, boundary_upper=None):
    """``(lower, upper)``: an interval that contains the true arrival time, per trajectory.

    SETTLED: [t - e, t + e]; BOUNDARY: the interval of both candidates (``boundary_lower``,
    ``boundary_upper``); IN_TOL: [the entry into tol for good, NaN]; NaN elsewhere.
    """
    settled = status == Status.SETTLED
    with np.errstate(invalid="ignore"):
        lower = np.where(settled, time - error, np.nan)
        upper = np.where(settled, time + error, np.nan)
    lower = np.where(status == Status.IN_TOL, at_tol, lower)
    if boundary_lower is not None:
        boundary = status == Status.BOUNDARY
        lower = np.where(boundary, boundary_lower, lower)
        upper = np.where(boundary, boundary_upper, upper)
    return lower, upper
