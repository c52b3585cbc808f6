"""Certification: which pairs are checked, and when two runs of a trajectory at steps h and h/2 agree.

The runs and their escalation to finer steps are ``escalation``'s; this module holds the sample
and the rule that compares one coarse run with the finer one.

The sample is one of initial states, the same at every parameter point: ``Certification(sample=K)``
checks K of the N states (seeded, ``certified_states``); a sweep's chunk passes its states' place
in the sweep (``Certification.for_states``), so the sample is of the sweep's states, not the chunk's.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

#: certification also requires settling-time error estimates within this fraction of the time
CERTIFY_ERROR_RTOL = 0.1
#: the step's share of a checked settling time's error: this times |t(h) - t(h/2)|. For order p
#: the error of t(h) is 2^p/(2^p - 1) |t(h) - t(h/2)|: 2 at p = 1, 2.9 at p = 0.6. At the non-smooth
#: origin the observed order of settling times is about 1 for every method (RK4 included: 0.98 at
#: the paper's unicycle point), so 3 leaves room for an order down to 0.6
STEP_ERROR_FACTOR = 3.0
#: an arrival within a few tens of steps has an honest bar of a few steps (the periodic laws' ladder
#: gives 3 h, ``settling.PERIODIC_STEP_ERROR``): error estimates up to this many coarse steps pass
#: the narrowness test whatever ``CERTIFY_ERROR_RTOL`` of the time is
ALLOWANCE_STEPS = 4.0
#: … where the bar is the step's: it shrinks with it (3 h -> 1.5 h), to at most this share at h/2; an
#: extrapolation's bar does not (di_g2 at h = 0.25: 0.81 s at h and h/2 on 3.06 s, 4.10 s in truth)
STEP_BAR_SHRINK = 0.75
#: two settled runs whose times differ by more than this share of the period T arrive in different
#: periods (the settling period flips: T(x0) jumps by T across the boundaries of the refined map)
FLIP_SHARE = 0.25
#: a periodic law's pair in which both runs arrive and the finer left more ladder levels for good a
#: period before the final descent (``dwell_levels``): the plateau they dwelt on across a switch moves
#: with the step, so the step decides the period of arrival (a phase's sub-arrival O(h) late after its
#: switch). Measured at the paper point (60 states, h = T/1000, tol 1e-8): 8 arrivals a period late in
#: the reference, certified at h/2 before; their re-runs flip to its period at h/4 (4 states), h/8 (1),
#: h/32 (1) or not by h/32 (1). A residual of the true trajectory keeps its plateau at h/2
PLATEAU_MOVES = "plateau before the arrival moves with the step"
#: why a checked pair was not certified (``certify_cause``): the first that applies, in this order (the
#: index is the stored code: ``PLATEAU_MOVES``, added last, ranks after the period flip)
CAUSES = (
    "certified",
    "status differs",
    "settling period flips",
    "time outside the coarser interval",
    "wide bar",
    PLATEAU_MOVES,
)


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


class PairComparison(NamedTuple):
    """How a coarse run (step h) and the finer one (h/2) of the same pairs compare (arrays per pair).

    Attributes:
        agree: the pair is certified by these two runs (same status; where settled, the finer
            time inside the coarser run's interval and both error estimates narrow).
        flips: both settled, in different periods of a periodic law (gap > ``FLIP_SHARE`` T).
        plateau_moves: both settled, the finer run with more ``dwell_levels`` (``PLATEAU_MOVES``).
        step_error: ``STEP_ERROR_FACTOR`` |t(h) - t(h/2)| where both settled, else NaN.
        cause: the index in :data:`CAUSES` of why the pair did not agree (0: it did), int8.
    """

    agree: np.ndarray
    flips: np.ndarray
    plateau_moves: np.ndarray
    step_error: np.ndarray
    cause: np.ndarray


def compare_runs(coarse, fine, h, rtol, period=None) -> PairComparison:
    """Compare the metrics of the same pairs at step ``h`` (``coarse``) and ``h/2`` (``fine``).

    Args:
        coarse, fine: metrics (``settling_time``, ``settling_time_error``, ``status``, and ``dwell_levels``
            where ``period`` is given), arrays per pair.
        h: the coarse step, per pair or a float.
        rtol: the relative agreement the certification asks for.
        period: the law's period T per pair (or a float), None for an autonomous law.

    Returns:
        A :class:`PairComparison`. Honesty: the finer time lies inside the coarser run's interval
        t(h) ± max(its error estimate, ``rtol`` t, h/2). Narrowness: both error estimates within
        ``CERTIFY_ERROR_RTOL`` of the time, or within ``ALLOWANCE_STEPS`` coarse steps and shrinking
        with the step (the finer at most ``STEP_BAR_SHRINK`` of the coarser). A periodic law's pair
        whose plateau before the arrival moves with the step (``PLATEAU_MOVES``) does not agree. Agreement in
        time alone would not do: where the ladder could not extrapolate (error estimate as large as
        the tail) both runs report nearly the same exit time, and the shared bias goes unseen (di_g2
        at h = 0.25: 3.06 s at h and h/2, 4.10 s in truth, error estimate 0.81 s).
    """
    coarse_time, fine_time = np.asarray(coarse.settling_time), np.asarray(fine.settling_time)
    coarse_error, fine_error = np.asarray(coarse.settling_time_error), np.asarray(fine.settling_time_error)
    same_status = np.asarray(coarse.status) == np.asarray(fine.status)
    both_settled = np.isfinite(coarse_time) & np.isfinite(fine_time)
    gap = np.full(coarse_time.shape, np.inf)  # inf - inf would warn where neither settled
    np.subtract(coarse_time, fine_time, out=gap, where=both_settled)
    gap = np.abs(gap)
    with np.errstate(invalid="ignore"):  # error estimates are inf where a run did not settle
        interval = np.fmax(coarse_error, np.maximum(rtol * np.abs(fine_time), 0.5 * h))
        honest = gap <= interval
        relative_bar = CERTIFY_ERROR_RTOL * np.abs(fine_time)
        narrow = (coarse_error <= relative_bar) & (fine_error <= relative_bar)
        step_bar = (coarse_error <= ALLOWANCE_STEPS * h) & (fine_error <= STEP_BAR_SHRINK * coarse_error)
        narrow |= step_bar & (fine_error <= ALLOWANCE_STEPS * h)
    if period is None:
        flips = plateau_moves = np.zeros(coarse_time.shape, bool)
    else:
        flips = both_settled & (gap > FLIP_SHARE * np.asarray(period, dtype=float))
        # the plateau sinks at h/2: more levels left a period early (fewer: the finer run lost its usable
        # levels or its plateau, not the case of a late sub-arrival)
        plateau_moves = both_settled & (np.asarray(fine.dwell_levels) > np.asarray(coarse.dwell_levels))
    agree = same_status & np.where(both_settled, honest & narrow & ~plateau_moves, True)
    step_error = np.where(both_settled, STEP_ERROR_FACTOR * np.where(both_settled, gap, 0.0), np.nan)
    moves = CAUSES.index(PLATEAU_MOVES)
    cause = np.select([agree, ~same_status, flips, plateau_moves, ~honest], [0, 1, 2, moves, 3], default=4)
    return PairComparison(agree, flips, plateau_moves, step_error, cause.astype(np.int8))
