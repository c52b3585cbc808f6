"""Escalation in time: the trajectories still descending near tol at the horizon run on to ``max_periods``.

A periodic law's trajectory that was still coming down when the horizon ended (NOT_SETTLED, which
``settling.classify`` gives only where the final window's peak fell to less than half of the window
before it or stayed far out: not on a floor; or IN_TOL, inside tol but not arrived), near or inside
tol, is run again from its initial state over ``Horizon.max_periods`` periods, only those. A re-run
rather than a continuation of the state: the settling ladder, the first-settling candidates and the
window of the floor are carries of the whole run from t0, and the arrival time is measured from t0,
so a run from the start gives them as one run would (the extra cost is the first horizon again, for
few trajectories). Its metrics replace the short run's.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from ..settling import Status
from .pairs import block_for, run_rows

#: a trajectory not settled at the horizon is continued when its final norm is within this many tol
NEAR_TOL = 10.0


def still_descending(metrics, tol) -> np.ndarray:
    """Which pairs end the horizon still descending near tol (bool per pair; module docstring)."""
    status = np.asarray(metrics.status)
    final_norm = np.asarray(metrics.final_norm)
    open_ended = (status == Status.NOT_SETTLED) | (status == Status.IN_TOL)
    return open_ended & (final_norm <= NEAR_TOL * tol)


def extended_plan(plan, max_periods):
    """The step plan run on to ``max_periods`` periods from t0, or None when that is no longer."""
    if max_periods is None or not plan.periodic:
        return None
    n_half = round(2 * max_periods)
    if n_half <= plan.n_half_periods:
        return None
    return dataclasses.replace(plan, n_half_periods=n_half)


def continue_descending(run, plan, metrics, max_periods, tol, pair_param, pair_state):
    """Re-run the pairs still descending at the horizon over ``max_periods`` periods.

    Args:
        run: ``run(plan, pairs=(pair_param, pair_state), report=None)`` -> the metrics of those pairs.
        plan: the run's :class:`~stabjax.simulation.plan.StepPlan`.
        metrics: its metrics of every pair.
        max_periods: ``Horizon.max_periods`` (None: no continuation).
        tol: the settling tolerance.
        pair_param, pair_state: each pair's parameter point and initial state.

    Returns:
        ``(metrics, groups)``: the metrics with the continued pairs' rows from the longer run, and
        ``[(plan, member)]``, the plan each pair ran with (for certification's re-runs).
    """
    everyone = [(plan, np.ones(pair_param.size, bool))]
    longer = extended_plan(plan, max_periods)
    if longer is None:
        return metrics, everyone
    rows = np.flatnonzero(still_descending(metrics, tol))
    if rows.size == 0:
        return metrics, everyone
    continued = run_rows(run, longer, pair_param, pair_state, rows, block_for(rows.size, pair_param.size))
    metrics = jax.tree.map(lambda field: np.array(field), metrics)
    for name, field in zip(metrics._fields, continued, strict=True):
        getattr(metrics, name)[rows] = field
    member = np.zeros(pair_param.size, bool)
    member[rows] = True
    return metrics, [(plan, ~member), (longer, member)]
