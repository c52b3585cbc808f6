"""Certification: re-run (all or a sample of) the pairs at dt/2 and compare with the run at dt."""

from __future__ import annotations

import numpy as np

#: certification also requires settling-time error estimates within this fraction of the time
CERTIFY_ERROR_RTOL = 0.1
#: the step's share of a checked settling time's error: this times |t(h) - t(h/2)|. For order p
#: the error of t(h) is 2^p/(2^p - 1) |t(h) - t(h/2)|: 2 at p = 1, 2.9 at p = 0.6. At the non-smooth
#: origin the observed order of settling times is about 1 for every method (RK4 included: 0.98 at
#: the paper's unicycle point), so 3 leaves room for an order down to 0.6
STEP_ERROR_FACTOR = 3.0


def certification_sample(total: int, certify, seed: int) -> np.ndarray:
    """The pair indices to re-run: all (``certify=True``) or a seeded sample of ``certify`` of them."""
    if certify is True:
        return np.arange(total)
    if not (isinstance(certify, (int, np.integer)) and not isinstance(certify, bool) and certify >= 1):
        raise ValueError(f"certify must be True, False or a positive sample size, got {certify!r}")
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(total, size=min(int(certify), total), replace=False))


def certify_pairs(run, plan, metrics, certification, pair_param, pair_state, dt_values, n_states):
    """Re-run the chosen pairs at dt/2.

    Args:
        run: ``run(plan, pairs=(pair_param, pair_state), report=None)`` -> the metrics of those pairs.
        plan: the coarse run's :class:`~stabjax.simulation.plan.StepPlan` (refined here to dt/2).
        metrics: the coarse run's metrics of every pair.
        certification: a :class:`stabjax.Certification` (which pairs, ``rtol``, ``seed``).
        pair_param, pair_state: each pair's parameter point and initial state.
        dt_values: the step (an array over the parameter points, or a float).
        n_states: initial states per parameter point.

    Returns:
        ``(certified, refined time, refined status, refined floor, step error)``.

    A pair is certified when both runs have the same status and, where both settled, their
    settling times agree (relative ``rtol``, or within half a coarse step) and both error
    estimates are within ``CERTIFY_ERROR_RTOL`` of the time (or half a step). Unchecked
    pairs get -1 / NaN. ``step error`` is ``STEP_ERROR_FACTOR`` |t(h) - t(h/2)| where both
    runs settled (NaN elsewhere): the part of the coarse time's error the ladder cannot see.
    """
    total = pair_param.size
    rtol = certification.rtol
    chosen = certification_sample(total, certification.certify, certification.seed)
    refined = run(plan.refined(), pairs=(pair_param[chosen], pair_state[chosen]), report=None)
    coarse_time = np.asarray(metrics.settling_time)[chosen]
    coarse_status = np.asarray(metrics.status)[chosen]
    step = np.broadcast_to(np.asarray(dt_values, dtype=float), (total // n_states,)) if np.ndim(dt_values) else None
    h = step[pair_param[chosen]] if step is not None else float(dt_values)
    same_status = coarse_status == refined.status
    both_settled = np.isfinite(coarse_time) & np.isfinite(refined.settling_time)
    time_gap = np.full(coarse_time.shape, np.inf)  # inf - inf would warn where neither settled
    np.subtract(coarse_time, refined.settling_time, out=time_gap, where=both_settled)
    time_gap = np.abs(time_gap)
    allowed = np.maximum(rtol * np.abs(refined.settling_time), 0.5 * h)
    # agreement is not enough: where the ladder could not extrapolate (error estimate as large
    # as the tail) both runs report nearly the same exit time, and the shared bias goes unseen
    # (di_g2 at h = 0.25: 3.06 s at h and h/2, 4.10 s in truth, error estimate 0.81 s)
    coarse_error = np.asarray(metrics.settling_time_error)[chosen]
    error_allowed = np.maximum(CERTIFY_ERROR_RTOL * np.abs(refined.settling_time), 0.5 * h)
    resolved = (coarse_error <= error_allowed) & (refined.settling_time_error <= error_allowed)
    time_ok = np.where(both_settled, (time_gap <= allowed) & resolved, True)
    certified = np.full(total, -1, dtype=np.int8)
    certified[chosen] = (same_status & time_ok).astype(np.int8)
    refined_time = np.full(total, np.nan)
    refined_time[chosen] = refined.settling_time
    refined_status = np.full(total, -1, dtype=np.int8)
    refined_status[chosen] = refined.status
    refined_floor = np.full(total, np.nan)
    refined_floor[chosen] = refined.floor
    step_error = np.full(total, np.nan)
    step_error[chosen] = np.where(both_settled, STEP_ERROR_FACTOR * time_gap, np.nan)
    return certified, refined_time, refined_status, refined_floor, step_error
