"""Adaptive refinement of a grid slice: simulate where the answer changes, fill the rest.

``[initial_conditions] kind = "grid", refine = K`` maps the slice at the effective resolution
``resolution · 2^K`` (cell centres, ``initial_conditions.slice_grid``) for each parameter point:

1. level 0: simulate the centres of the ``resolution`` coarse cells;
2. for each level ℓ = 0 … K-1, on the grid of level ℓ (``resolution · 2^ℓ`` cells, each holding the
   values of the finest simulated cell that covers it), mark a cell when one of its four edge
   neighbours differs from it in status, in the period in which it settles (⌊t/T⌋, periodic laws),
   or, both converged, in settling time by more than ``refine_time_rtol`` of the larger time; with
   ``refine_buffer = true`` mark the eight neighbours of a marked cell too; then simulate
   the centres of the four children of every marked cell (level ℓ + 1);
3. the map of level K: every cell holds the values of its finest simulated ancestor, and
   ``refinement_level`` says which level that was.

What it costs: the trajectories of level 0 plus four per marked cell and level (``n_simulated``).
What it can miss: a feature smaller than a coarse cell that does not touch a cell boundary where
the coarse values differ (an island of the basin inside a cell whose centre and neighbours agree).
Each (parameter point, level) is one batch, saved in ``OUT.partial/`` as it finishes, so a run
resumes; the points are independent units, so an executor may run many at once (Dask workers).
"""

from __future__ import annotations

import functools

import numpy as np

from ...laws import LAWS
from ..plan.initial_conditions import cell_centres
from ..plan.sweep_plan import SweepPlan
from .strategy import Batch, SamplingStrategy, Unit, point_chunk


def differs(status, settling_time, converged, period, rtol) -> np.ndarray:
    """Cells (of a 2-D level grid) with an edge neighbour that differs (see the module docstring)."""
    marked = np.zeros(status.shape, bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        settle_period = np.where(converged, np.floor(settling_time / period), -1) if period else None
        for axis in (0, 1):
            for shift in (1, -1):
                other = functools.partial(np.roll, shift=shift, axis=axis)
                valid = np.ones(status.shape, bool)
                edge = [slice(None)] * 2
                edge[axis] = 0 if shift == 1 else -1
                valid[tuple(edge)] = False  # np.roll wraps around: the boundary has no neighbour there
                change = status != other(status)
                if settle_period is not None:
                    change |= settle_period != other(settle_period)
                both = converged & other(converged)
                larger = np.maximum(settling_time, other(settling_time))
                change |= both & (np.abs(settling_time - other(settling_time)) > rtol * larger)
                marked |= change & valid
    return marked


def grow(marked) -> np.ndarray:
    """``marked`` and its eight neighbours: a boundary that passes between two cell centres without
    changing them is caught by the cells next to the one that saw it."""
    padded = np.pad(marked, 1)
    out = np.zeros_like(marked)
    for di in (0, 1, 2):
        for dj in (0, 1, 2):
            out |= padded[di : di + marked.shape[0], dj : dj + marked.shape[1]]
    return out


def _children(marked) -> np.ndarray:
    """Indices (i, j) at the next level of the four children of every marked cell."""
    i, j = np.nonzero(marked)
    return np.stack(
        [np.concatenate([2 * i + a for a in (0, 0, 1, 1)]), np.concatenate([2 * j + b for b in (0, 1, 0, 1)])], axis=-1
    )


class AdaptiveRefinement(SamplingStrategy):
    """Each parameter point refined level by level (the module docstring); one unit per point."""

    def __init__(self):
        self._simulated = None

    def units(self, plan: SweepPlan):
        self._simulated = [np.zeros(law.n_points, np.int64) for law in plan.laws]
        for law in plan.laws:
            for point in range(law.n_points):
                yield self._unit(plan, law.index, point)

    def _unit(self, plan, law_index, point) -> Unit:
        arrays = yield from refine_point(plan, law_index, point)
        self._simulated[law_index][point] = int(arrays.pop("n_simulated"))
        count = plan.initial_conditions.count
        return point_chunk(plan, law_index, point), {name: value.reshape(1, count) for name, value in arrays.items()}

    def tasks(self, plan: SweepPlan) -> tuple[int, str]:
        levels = plan.spec.initial_conditions.refine + 1
        return plan.n_points * levels, "at most one per parameter point and level"

    def n_simulated(self) -> list | None:
        return self._simulated


def refine_point(plan, law_index: int, point: int):
    """The fields of one parameter point on the effective grid, flattened (C order), plus
    ``refinement_level`` (int8) and ``n_simulated`` (a 0-d count): a generator that yields the
    batch of each level and is sent its arrays."""
    spec = plan.spec
    ic = spec.initial_conditions
    law_plan = plan.laws[law_index]
    params = {p: v[point : point + 1] for p, v in law_plan.values.items()}
    law = LAWS[law_plan.name](**params)
    ics = plan.initial_conditions
    first, second = (ics.state_names.index(c) for c in ic.coordinates)
    base = ics.rows(0, 1)[0]
    base[first] = base[second] = 0.0
    period = float(np.asarray(law.period).reshape(-1)[0]) if law.period is not None else None

    def run(level, cells):
        """The batch of the centres of ``cells`` (K, 2) of ``level``."""
        name = f"L{law_index}_P{point:05d}_refine{level:02d}"
        shape = [n * 2**level for n in ic.resolution]
        a = cell_centres(*ic.ranges[0], shape[0])[cells[:, 0]]
        b = cell_centres(*ic.ranges[1], shape[1])[cells[:, 1]]
        x0 = np.broadcast_to(base, (len(cells), len(base))).copy()
        x0[:, first], x0[:, second] = a, b
        # a cell's index: its place in its level's grid, after the cells of every coarser level
        offset = sum(ic.resolution[0] * ic.resolution[1] * 4**coarser for coarser in range(level))
        indices = offset + cells[:, 0] * shape[1] + cells[:, 1]
        # padded to a power of two (repeating the last state): a few compiled shapes serve every level
        bucket = max(256, 1 << (len(x0) - 1).bit_length())
        arrays = yield Batch(
            name,
            f"{name}:{len(cells)} cells",
            law_index,
            slice(point, point + 1),
            1,
            bucket,
            states=x0,
            indices=indices,
        )
        return {f: v.reshape(-1) for f, v in arrays.items()}

    shape = tuple(ic.resolution)
    cells = np.stack(np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij"), -1).reshape(-1, 2)
    grid = {f: v.reshape(shape) for f, v in (yield from run(0, cells)).items()}
    level_of = np.zeros(shape, np.int8)
    simulated = len(cells)
    for level in range(ic.refine):
        marked = differs(
            grid["status"], grid["settling_time"], grid["converged"].astype(bool), period, ic.refine_time_rtol
        )
        if ic.refine_buffer:
            marked = grow(marked)
        grid = {f: np.repeat(np.repeat(v, 2, axis=0), 2, axis=1) for f, v in grid.items()}
        level_of = np.repeat(np.repeat(level_of, 2, axis=0), 2, axis=1)
        children = _children(marked)
        if len(children):
            arrays = yield from run(level + 1, children)
            for f, v in arrays.items():
                grid[f][children[:, 0], children[:, 1]] = v
            level_of[children[:, 0], children[:, 1]] = level + 1
            simulated += len(children)
    out = {f: v.reshape(-1) for f, v in grid.items()}
    out["refinement_level"] = level_of.reshape(-1)
    out["n_simulated"] = np.asarray(simulated)
    return out
