"""The discriminating run: dt/2 for exactly the trajectories whose verdict a single step cannot decide.

A trajectory inside tol at the horizon has arrived only if its floor is the step's
(``settling._verdict``): far below tol, or shrinking at dt/2 as the scheme predicts. Those with a floor
nearer tol are re-run at dt/2, only those, and in certification's dt/2 call where there is one
(``escalation.certify_pairs(half_step_rows=...)``: one run at dt/2 per pair, not two); they become
:attr:`~stabjax.Status.IN_TOL` where the floor does not shrink. Their arrival time is then unknown:
NaN, with the entry into tol for good as ``settling_time_lower``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..settling import Status, descended_in_window, floor_verdict, ratio, undecided
from .pairs import block_for, run_rows

#: share of trajectories the discriminating run needs, the largest measured on the shipped specs (64
#: states at every point, no certification): unicycle_t0 1.0, unicycle_paper_refined 0.97 (coarse
#: level), unicycle_gains 0.71, unicycle_paper 0.53, double_integrator 0.44, slider 0.33.
#: ``--check`` counts it for the trajectories certification does not re-run (sweep/plan/preflight.py)
SHIPPED_SHARE = 1.0


class Verdict(NamedTuple):
    """The step's-floor verdict of every pair (flat arrays, one entry per pair).

    Attributes:
        status: the statuses after the rule (int8).
        floor_ratio: floor(h/2)/floor(h), NaN where not needed.
        final_norm_ratio: the same ratio of the norms at the horizon, NaN where not measured.
        rerun: how many pairs this call ran at dt/2.
        shared: how many pairs' dt/2 values came from certification's run at dt/2 instead.
    """

    status: np.ndarray
    floor_ratio: np.ndarray
    final_norm_ratio: np.ndarray
    rerun: int
    shared: int = 0


def undecided_rows(metrics, tol) -> np.ndarray:
    """The pairs whose verdict needs the run at dt/2 (bool): inside tol, floor too near it (``settling.undecided``)."""
    return undecided(np.asarray(metrics.status), metrics.floor, metrics.final_norm, tol)


def discriminate(
    run, groups, metrics, tol, threshold, pair_param, pair_state, refined_floor=None, half_step=None
) -> Verdict:
    """The step's-floor verdict of every pair, re-running at dt/2 the undecided ones not yet run there.

    Where certification ran a pair at dt/2 its floor is reused; the pair is re-run here only if that
    floor did not shrink and the descent went on inside the window (``descended_in_window``: its
    norm at the horizon, which certification does not return, decides then).

    Args:
        run: ``run(plan, pairs=(pair_param, pair_state), report=None)`` -> the metrics of those pairs.
        groups: ``[(plan, member)]``, the step plan each pair ran with (``continuation``), refined here to dt/2.
        metrics: the run's metrics of every pair (``status``, ``floor``, ``final_norm``).
        tol: the settling tolerance.
        threshold: each pair's largest floor ratio that is the step's (``settling.ratio_threshold`` of
            its parameter point).
        pair_param, pair_state: each pair's parameter point and initial state.
        refined_floor: each pair's floor at dt/2 where certification ran it (NaN elsewhere), or ``None``.
        half_step: ``(ran, floor, final_norm)`` of certification's run at dt/2 (``Certified.half_step``),
            or ``None``: the pairs it ran are not run again; their values are that run's.

    Returns:
        The :class:`Verdict`.
    """
    status = np.asarray(metrics.status)
    floor = np.asarray(metrics.floor, float)
    final = np.asarray(metrics.final_norm, float)
    total = status.size
    threshold = np.broadcast_to(np.asarray(threshold, float), (total,))
    known = np.full(total, np.nan) if refined_floor is None else np.asarray(refined_floor, float).reshape(total)
    refined_final = np.full(total, np.nan)
    need = undecided(status, floor, final, tol)
    unresolved = ~(ratio(floor, known) <= threshold) & descended_in_window(floor, final)
    wanted = need & (np.isnan(known) | unresolved)
    known = known.copy()
    ran = np.zeros(total, bool) if half_step is None else np.asarray(half_step[0], bool)
    shared = np.flatnonzero(wanted & ran)
    if shared.size:
        _keep(known, refined_final, shared, np.asarray(half_step[1])[shared], np.asarray(half_step[2])[shared])
    rerun = 0
    for plan, member in groups:
        todo = np.flatnonzero(wanted & ~ran & member)
        if not todo.size:
            continue
        rerun += todo.size
        refined = run_rows(run, plan.refined(), pair_param, pair_state, todo, block_for(todo.size, total))
        _keep(known, refined_final, todo, refined.floor, refined.final_norm)
    floor_ratio = np.where(need, ratio(floor, known), np.nan)
    final_ratio = np.where(need & descended_in_window(floor, final), ratio(final, refined_final), np.nan)
    verdict = floor_verdict(status, need, floor_ratio, final_ratio, threshold)
    return Verdict(verdict, floor_ratio, final_ratio, rerun, shared.size)


def _keep(known, refined_final, rows, floor, final_norm):
    """Store the dt/2 run's values of ``rows``; a floor certification measured is kept (the finest pair's)."""
    fresh = np.isnan(known[rows])
    known[rows[fresh]] = np.asarray(floor)[fresh]
    refined_final[rows] = final_norm


def held_in_certification(status, certified, refined_time, refined_status):
    """Certification's outputs once the verdict has made pairs IN_TOL: the run at dt/2 saw the same floor,
    so its status is IN_TOL too (no arrival: time inf); certified where both runs agree.

    Args:
        status: the statuses after the verdict.
        certified, refined_time, refined_status: certification's outputs (``-1``/NaN where unchecked).

    Returns:
        ``(certified, refined time, refined status)``, updated where the pair is IN_TOL and was checked.
    """
    held = (status == Status.IN_TOL) & (refined_status == Status.SETTLED)
    refined_status = np.where(held, np.int8(Status.IN_TOL), refined_status).astype(np.int8)
    refined_time = np.where(held, np.inf, refined_time)
    checked = certified >= 0
    now = (status == refined_status).astype(np.int8)
    certified = np.where(checked & (status == Status.IN_TOL), now, certified).astype(np.int8)
    return certified, refined_time, refined_status
