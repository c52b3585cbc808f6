"""Sampling until the confidence asked for: random initial conditions drawn in batches per parameter
point until the Wilson 95 % interval of the basin fraction is as narrow as ``[measures]
basin_halfwidth``, or the count of ``[initial_conditions]`` is reached.

Every point draws the same stream of states (``initial_conditions.rows``: batch b is rows
b·B … (b+1)·B - 1 of the seeded sample), so a point's result depends only on the seed and the
batch size, not on chunks or workers. The dataset keeps the ``sample`` dimension of the full
count; ``sampled`` (int8) says which states a point ran, ``n_sampled`` how many; the states it did
not run hold the "not sampled" values (status -1, NaN times, converged 0, certified -1), and the
measures count only the sampled ones. Each (point, batch) is one batch of work, saved in
``OUT.partial/`` as it finishes; the points are independent units, so an executor may run many at once.
"""

from __future__ import annotations

import numpy as np

from ... import schema
from ..measures.statistics import wilson_interval
from ..plan.fields import simulated_fields
from ..plan.sweep_plan import SweepPlan
from .strategy import Batch, SamplingStrategy, Unit, point_chunk


def halfwidth(successes: int, trials: int) -> float:
    lower, upper = wilson_interval(successes, trials)
    return float(upper - lower) / 2


class SequentialSampling(SamplingStrategy):
    """Each parameter point sampled batch by batch until its half-width (module docstring); one unit per point."""

    def units(self, plan: SweepPlan):
        for law in plan.laws:
            for point in range(law.n_points):
                yield sample_point(plan, law.index, point)

    def tasks(self, plan: SweepPlan) -> tuple[int, str]:
        batches = -(-plan.initial_conditions.count // plan.spec.sampling_batch)
        return plan.n_points * batches, "at most one per parameter point and batch of states"


def sample_point(plan, law_index: int, point: int) -> Unit:
    """The fields of one parameter point over the full ``sample`` dimension, with ``sampled``."""
    spec = plan.spec
    count = plan.initial_conditions.count
    batch = spec.sampling_batch
    fields = simulated_fields(plan)
    out = {f: schema.field(f).fill(count) for f in fields}  # a state not sampled: the fill values
    sampled = np.zeros(count, np.int8)
    converged = trials = 0
    for number, start in enumerate(range(0, count, batch)):
        stop = min(start + batch, count)
        name = f"L{law_index}_P{point:05d}_batch{number:05d}"
        arrays = yield Batch(
            name, f"{name}:states {start}-{stop}", law_index, slice(point, point + 1), 1, batch, ics=slice(start, stop)
        )
        for f in fields:
            out[f][start:stop] = arrays[f].reshape(-1)
        sampled[start:stop] = 1
        converged += int(np.sum(arrays["converged"]))
        trials += stop - start
        if halfwidth(converged, trials) <= spec.basin_halfwidth:
            break
    out["sampled"] = sampled
    return point_chunk(plan, law_index, point), {name: value.reshape(1, count) for name, value in out.items()}
