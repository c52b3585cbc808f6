"""The metrics of the implemented loop, carried per step: the ultimate bound, the practical settling time, the control.

Every run has them, with or without an :class:`~stabjax.Implementation` (``docs/numerics.md``, "The
implemented loop"):

- ``ultimate_bound``: the peak settling norm over the final window of :func:`bound_window` steps (a
  periodic law: the last period; an autonomous law: the last 10 % of the horizon, at least 10
  samples): the size of the cycle a sampled loop ends in;
- ``practical_settling_time``: the entry, for good, into ``PRACTICAL_FACTOR`` × ultimate bound. The
  level is known only at the end, so the scan keeps, for each of ``BINS_PER_OCTAVE`` logarithmic bins
  per octave of the norm, the last step at which the norm was in it (one scatter per step); at the end
  the time is that of the step after the last one in a bin above the level's: the exact entry time,
  to the step, into a level ℓ with level < ℓ <= 2^{1/BINS_PER_OCTAVE} level (norms below
  2^LOWEST_OCTAVE share the lowest bin: an ultimate bound of 0 gives the entry into 2^(LOWEST_OCTAVE+1/4));
- ``peak_control`` (max over time and inputs of |u|), ``control_effort`` (∫|u|² dt, |u| Euclidean) and
  ``control_variation`` (Σ_k |u_{k+1} - u_k|_1), from u at each step's start as the controller applies
  it (after saturation, before the disturbance). A held control is constant over each step, so the
  rectangle rule is its exact integral; a continuous-time control is integrated by the trapezoid rule
  over the step starts and the final state (second order where u is smooth; at a periodic law's switch
  the step after it carries the jump).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..implementation import BINS_PER_OCTAVE, PRACTICAL_FACTOR

#: the bins cover norms from 2^LOWEST_OCTAVE (below: the lowest bin) to 2^HIGHEST_OCTAVE (above: the highest)
LOWEST_OCTAVE = -72
HIGHEST_OCTAVE = 32
N_BINS = (HIGHEST_OCTAVE - LOWEST_OCTAVE) * BINS_PER_OCTAVE
#: an autonomous law's final window: at least this many samples of a sampled loop
WINDOW_SAMPLES = 10


class LoopRecords(NamedTuple):
    """What the scan carries for the loop metrics, trajectories last.

    Attributes:
        u_previous: the control of the previous step, (m, B).
        u_first: |u|² at the first step, (B,) (the trapezoid rule's end correction).
        peak, effort, variation: the running max |u_j|, Σ h|u|², Σ |Δu|_1, (B,).
        bound: the peak norm over the final window so far, (B,).
        last_in_bin: the last step at which the norm was in each bin, (B, N_BINS) int32 (-1: never).
    """

    u_previous: jax.Array
    u_first: jax.Array
    peak: jax.Array
    effort: jax.Array
    variation: jax.Array
    bound: jax.Array
    last_in_bin: jax.Array


def bound_window(plan, steps_per_sample=None) -> int:
    """Steps of the ultimate bound's final window (module docstring), at most the run."""
    total = plan.total_steps
    if plan.periodic:
        return min(total, 2 * plan.steps_per_phase)
    samples = WINDOW_SAMPLES * steps_per_sample if steps_per_sample else 0
    return min(total, max(2, total // 10, samples))


def bin_of(norm):
    """The bin of each norm (int32; 0 below the lowest, N_BINS - 1 above the highest)."""
    position = jnp.floor(jnp.log2(norm) * BINS_PER_OCTAVE) - LOWEST_OCTAVE * BINS_PER_OCTAVE
    position = jnp.where(jnp.isnan(position), N_BINS - 1, position)
    return jnp.clip(position, 0, N_BINS - 1).astype(jnp.int32)


def _record_bins(last_in_bin, bins, k):
    """``last_in_bin[b, bins[b]] = k`` for every trajectory b: a scatter batched over the trajectories (their
    rows contiguous: no transposes in the loop, and it shards with the batch)."""
    return jax.vmap(lambda row, j: row.at[j].set(k))(last_in_bin, bins)


def init_records(size0, k0, n_controls) -> LoopRecords:
    """The records at the start, the initial norm in its bin at step ``k0``."""
    batch = size0.shape[0]
    zeros = jnp.zeros_like(size0)
    last = _record_bins(jnp.full((batch, N_BINS), -1, jnp.int32), bin_of(size0), jnp.asarray(k0, jnp.int32))
    return LoopRecords(
        u_previous=jnp.zeros((n_controls, batch), size0.dtype),
        u_first=zeros,
        peak=zeros,
        effort=zeros,
        variation=zeros,
        bound=zeros,
        last_in_bin=last,
    )


def update_records(records: LoopRecords, u, h, k, start, new_size, in_window) -> LoopRecords:
    """Step k (from t_k to t_{k+1}) applied ``u`` (m, B) and left the norm ``new_size``."""
    squared = jnp.sum(u * u, axis=0)
    first = k == start
    change = jnp.where(first, 0.0, jnp.sum(jnp.abs(u - records.u_previous), axis=0))
    return LoopRecords(
        u_previous=u,
        u_first=jnp.where(first, squared, records.u_first),
        peak=jnp.maximum(records.peak, jnp.max(jnp.abs(u), axis=0)),
        effort=records.effort + h * squared,
        variation=records.variation + change,
        bound=jnp.where(in_window, jnp.maximum(records.bound, new_size), records.bound),
        last_in_bin=_record_bins(records.last_in_bin, bin_of(new_size), k + 1),
    )


def finish_records(records: LoopRecords, h, start, u_end=None) -> dict:
    """The five metrics of each trajectory, (B,) each.

    Args:
        records: the records at the end of the run.
        h: the step of each trajectory, (B,).
        start: the step at t0 (times are durations from t0).
        u_end: continuous-time control: u at the final state, (m, B) (the trapezoid rule's last point);
            ``None`` for a held control.
    """
    peak, effort, variation = records.peak, records.effort, records.variation
    if u_end is not None:
        squared = jnp.sum(u_end * u_end, axis=0)
        effort = effort + 0.5 * h * (squared - records.u_first)
        peak = jnp.maximum(peak, jnp.max(jnp.abs(u_end), axis=0))
        variation = variation + jnp.sum(jnp.abs(u_end - records.u_previous), axis=0)
    level = bin_of(PRACTICAL_FACTOR * records.bound)
    above = jnp.arange(N_BINS)[None, :] > level[:, None]  # every norm in these bins is above the level
    last = jnp.max(jnp.where(above, records.last_in_bin, -1), axis=1)
    practical = jnp.where(last >= start, (last + 1 - start).astype(h.dtype) * h, 0.0)
    return dict(
        ultimate_bound=records.bound,
        practical_settling_time=practical,
        peak_control=peak,
        control_effort=effort,
        control_variation=variation,
    )
