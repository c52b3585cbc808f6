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
Each (parameter point, level) is saved in ``OUT.partial/`` as it finishes, so a run resumes.
"""

from __future__ import annotations

import numpy as np

from ...laws import LAWS
from ..plan.fields import CERTIFY_FIELDS, FIELDS, encode_fields
from ..plan.initial_conditions import cell_centres
from ..plan.layout import pad_rows
from ..plan.sweep_plan import start_time
from ..spec.sweep_spec import build_system


def differs(status, settling_time, converged, period, rtol) -> np.ndarray:
    """Cells (of a 2-D level grid) with an edge neighbour that differs (see the module docstring)."""
    marked = np.zeros(status.shape, bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        settle_period = np.where(converged, np.floor(settling_time / period), -1) if period else None
        for axis in (0, 1):
            for shift in (1, -1):
                other = lambda a, shift=shift, axis=axis: np.roll(a, shift, axis=axis)  # noqa: E731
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


def refine_point(plan, law_index: int, point: int, simulate, partial=None) -> dict:
    """The fields of one parameter point on the effective grid, flattened (C order), plus
    ``refinement_level`` (int8) and ``n_simulated`` (a 0-d count)."""
    spec = plan.spec
    ic = spec.initial_conditions
    law_plan = plan.laws[law_index]
    params = {p: v[point : point + 1] for p, v in law_plan.values.items()}
    law = LAWS[law_plan.name](**params)
    system = build_system(spec, law_plan.name)
    ics = plan.initial_conditions
    first, second = (ics.state_names.index(c) for c in ic.coordinates)
    base = ics.rows(0, 1)[0]
    base[first] = base[second] = 0.0
    period = float(np.asarray(law.period).reshape(-1)[0]) if law.period is not None else None
    fields = FIELDS + (CERTIFY_FIELDS if spec.integration.certification is not None else ())

    def run(level, cells):
        """Simulate the centres of ``cells`` (K, 2) of ``level``; saved in the partial directory."""
        name = f"L{law_index}_P{point:05d}_refine{level:02d}"
        identity = f"{name}:{len(cells)} cells"
        arrays = partial.load(name, identity, fields) if partial is not None else None
        if arrays is None:
            shape = [n * 2**level for n in ic.resolution]
            a = cell_centres(*ic.ranges[0], shape[0])[cells[:, 0]]
            b = cell_centres(*ic.ranges[1], shape[1])[cells[:, 1]]
            x0 = np.broadcast_to(base, (len(cells), len(base))).copy()
            x0[:, first], x0[:, second] = a, b
            # padded to a power of two (repeating the last state): a few compiled shapes serve every level
            count = len(x0)
            bucket = max(256, 1 << (count - 1).bit_length())
            padded = pad_rows(x0, bucket)
            result = simulate(system, law, padded, **plan.simulate_kwargs(**start_time(law_plan, point)))
            arrays = encode_fields({f: np.asarray(getattr(result, f)).reshape(-1)[:count] for f in fields})
            if partial is not None:
                partial.save(name, identity, arrays)
        return arrays

    shape = tuple(ic.resolution)
    cells = np.stack(np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij"), -1).reshape(-1, 2)
    grid = {f: v.reshape(shape) for f, v in run(0, cells).items()}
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
            arrays = run(level + 1, children)
            for f, v in arrays.items():
                grid[f][children[:, 0], children[:, 1]] = v
            level_of[children[:, 0], children[:, 1]] = level + 1
            simulated += len(children)
    out = {f: v.reshape(-1) for f, v in grid.items()}
    out["refinement_level"] = level_of.reshape(-1)
    out["n_simulated"] = np.asarray(simulated)
    return out
