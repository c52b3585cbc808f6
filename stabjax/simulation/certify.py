"""Certification: re-run (all or a sample of) the pairs at dt/2 and compare with the run at dt.

The sample is one of initial states, the same at every parameter point: ``Certification(sample=K)``
checks K of the N states (seeded, ``certified_states``); a sweep's chunk passes its states' place
in the sweep (``Certification.for_states``), so the sample is of the sweep's states, not the chunk's.
"""

from __future__ import annotations

import functools

import jax
import numpy as np

#: certification also requires settling-time error estimates within this fraction of the time
CERTIFY_ERROR_RTOL = 0.1
#: the step's share of a checked settling time's error: this times |t(h) - t(h/2)|. For order p
#: the error of t(h) is 2^p/(2^p - 1) |t(h) - t(h/2)|: 2 at p = 1, 2.9 at p = 0.6. At the non-smooth
#: origin the observed order of settling times is about 1 for every method (RK4 included: 0.98 at
#: the paper's unicycle point), so 3 leaves room for an order down to 0.6
STEP_ERROR_FACTOR = 3.0


@functools.lru_cache(maxsize=8)
def _sample(population: int, size: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(population, size=size, replace=False))


def certified_states(indices, population: int, size: int, seed: int) -> np.ndarray:
    """Whether each initial-state index in ``indices`` is in the certification sample (bool array).

    Args:
        indices: initial-state indices (any shape).
        population: the number of initial states the sample is drawn from.
        size: the sample size (all states when ``size >= population``).
        seed: the seed of the PCG64 stream that draws it.

    Returns:
        A bool array shaped like ``indices``: ``size`` of the indices ``0 … population - 1``,
        drawn without replacement, a function of the index alone, so any split of the states
        into chunks (or workers) checks the same ones. Indices outside the population are not checked.
    """
    indices = np.asarray(indices)
    inside = (indices >= 0) & (indices < population)
    if size >= population:
        return inside
    return inside & np.isin(indices, _sample(int(population), int(size), int(seed)))


def certification_states(n_states: int, certification) -> np.ndarray:
    """The initial states of this call to re-run at every parameter point (bool, ``(n_states,)``).

    Every state, or the sampled ones: this call's states are the indices ``offset …`` of the
    certification's ``population`` (default: just these ``n_states``).
    """
    if certification.sample is None:
        return np.ones(n_states, bool)
    population = n_states if certification.population is None else certification.population
    indices = certification.offset + np.arange(n_states)
    return certified_states(indices, population, certification.sample, certification.seed)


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
    chosen = np.flatnonzero(certification_states(n_states, certification)[pair_state])
    if chosen.size == 0:
        nothing = np.full(total, np.nan)
        return np.full(total, -1, np.int8), nothing, np.full(total, -1, np.int8), nothing.copy(), nothing.copy()
    # a share of a larger population varies in count from call to call: run it in power-of-two
    # blocks, so that a sweep's chunks compile few shapes
    block = chosen.size if certification.population is None else min(total, 1 << (chosen.size - 1).bit_length())
    padded = np.resize(chosen, block)
    refined = run(plan.refined(), pairs=(pair_param[padded], pair_state[padded]), report=None)
    refined = jax.tree.map(lambda field: np.asarray(field)[: chosen.size], refined)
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
