"""A Zarr results store written as the sweep runs: memory bounded by a chunk, not by the sweep.

``ZarrSink`` lays the whole dataset out first (the same variables, dimensions and attributes as
``dataset.build_dataset``; arrays that the run fills are declared lazily, with Zarr chunks that
match the sweep's chunks), writes each finished chunk into its region (``runner`` makes every
chunk a box of the layout), then computes the derived measures block by block, reading back
the per-trajectory variables: a block of parameter points with all their initial conditions
when it fits in ``measure_budget`` values, else one point at a time, its initial conditions in
as many blocks as the budget needs. The measures (``measures``) run the same code on one block
or many, so the result is the file the in-memory path writes, variable for variable.
"""

from __future__ import annotations

import warnings

import numpy as np
import xarray as xr

from ... import schema
from ..measures.base import evaluate
from ..measures.scaling import SOURCE, scaling_variables
from ..plan.fields import fields_of
from ..plan.layout import box_index, box_shape, flat_boxes
from ..run.sink import Sink
from .dataset import (
    INITIAL_STATE_ATTRS,
    N_SIMULATED_ATTRS,
    WORST_OVER_T0,
    _global_attrs,
    coordinates,
    measure_context,
    measure_layout,
    parameter_layout,
    parameter_variables,
    plan_measures,
)
from .files import mark_complete

#: values of one per-trajectory variable that a block of the measure pass may read at once
MEASURE_BUDGET = 2**22


class ZarrSink(Sink):
    """Stream a sweep into the Zarr store at ``path`` (a temporary name; the caller renames it)."""

    def __init__(self, plan, path, measure_budget: int | None = None):
        self.plan = plan
        self.path = str(path)
        self.measure_budget = int(MEASURE_BUDGET if measure_budget is None else measure_budget)
        self.group = None
        spec = plan.spec
        self.param_dims, _ = parameter_layout(plan)
        self.param_shape = ((len(spec.laws),) if spec.law_dimension else ()) + tuple(
            len(dict(spec.swept)[p]) for p in spec.swept_names
        )
        self.ic_shape = plan.initial_conditions.shape
        self.fields = fields_of(plan)
        self.converged_rays = {}  # law -> (P, N) converged, kept for the ray bisection only

    # -- layout -------------------------------------------------------------------------
    def open(self, created: str, device: str) -> None:
        try:
            import dask.array as da
            import zarr
        except ModuleNotFoundError as error:
            raise ModuleNotFoundError(
                f"a .zarr output needs zarr and dask ({error.name} is missing): "
                "pip install 'stabjax[zarr]', or write a .nc output"
            ) from None

        plan = self.plan
        ics = plan.initial_conditions
        dims = self.param_dims + ics.dims
        shape = self.param_shape + self.ic_shape
        chunks = self._zarr_chunks()
        lazy = {
            name: (dims, da.zeros(shape, dtype=schema.dtype_of(name), chunks=chunks), schema.field(name).attrs())
            for name in self.fields
        }
        n = ics.n_states
        lazy["initial_state"] = (
            ics.dims + ("state",),
            da.zeros(self.ic_shape + (n,), chunks=chunks[len(self.param_shape) :] + (n,)),
            INITIAL_STATE_ATTRS,
        )
        if "t0" in self.param_dims:  # the worst case over the start times
            t0_axis = self.param_dims.index("t0")
            for name, (source, _, long_name) in WORST_OVER_T0.items():
                units = "s" if source == "settling_time" else "1"
                if source == "settling_time":
                    dims_w = dims[:t0_axis] + dims[t0_axis + 1 :]
                    shape_w = shape[:t0_axis] + shape[t0_axis + 1 :]
                    chunks_w = chunks[:t0_axis] + chunks[t0_axis + 1 :]
                    lazy[name] = (dims_w, da.zeros(shape_w, chunks=chunks_w), {"units": units, "long_name": long_name})
                else:
                    dims_w = self.param_dims[:t0_axis] + self.param_dims[t0_axis + 1 :]
                    shape_w = self.param_shape[:t0_axis] + self.param_shape[t0_axis + 1 :]
                    lazy[name] = (dims_w, da.full(shape_w, np.nan), {"units": units, "long_name": long_name})
        if plan.spec.initial_conditions.refine:
            lazy["n_simulated"] = (self.param_dims, da.zeros(self.param_shape, dtype=np.int64), N_SIMULATED_ATTRS)
        for measure, output, output_dims, extra in measure_layout(plan):
            fill = np.nan if output.dtype == "float64" else 0
            lazy[output.name] = (
                output_dims,
                da.full(self.param_shape + extra, fill, dtype=output.dtype),
                measure.attrs(output, plan),
            )
        attrs = _global_attrs(plan, created, device)
        # an integer cell no chunk has written reads as its field's fill value (status, certified: -1,
        # "not computed"), not as a status or a check
        not_computed = {
            name: {"fill_value": int(schema.field(name).fill_value)}
            for name in self.fields
            if np.dtype(schema.dtype_of(name)).kind == "i"
        }
        xr.Dataset(lazy, coords=coordinates(plan), attrs=attrs).to_zarr(
            self.path, mode="w", compute=False, consolidated=False, encoding=not_computed
        )
        small = parameter_variables(plan, None)
        # every to_zarr call writes the group's attributes: each one carries them
        xr.Dataset(small, coords=coordinates(plan), attrs=attrs).to_zarr(self.path, mode="a", consolidated=False)
        self.attrs = attrs
        self.group = zarr.open_group(self.path, mode="r+")

    def _zarr_chunks(self) -> tuple:
        """Zarr chunks of the per-trajectory variables: the extent of the sweep's first chunk."""
        plan = self.plan
        chunk = plan.chunks[0]
        region, _ = self._region_and_shape(chunk)
        return tuple(max(1, s.stop - s.start) for s in region)

    def _region_and_shape(self, chunk) -> tuple:
        """``(region, shape)``: the chunk's slices in the dataset layout (swept dimensions a law lacks:
        all of them), and the shape its (points, ics) arrays take in
        them before broadcasting (1 along the law dimension and the swept dimensions the law lacks)."""
        plan = self.plan
        law_plan = plan.laws[chunk.law]
        spec = plan.spec
        own = iter(box_index(law_plan.shape, chunk.points.start, chunk.points.stop))
        region = [slice(chunk.law, chunk.law + 1)] if spec.law_dimension else []
        shape = [1] if spec.law_dimension else []
        for p in spec.swept_names:
            if p in law_plan.swept:
                region.append(next(own))
                shape.append(region[-1].stop - region[-1].start)
            else:
                region.append(slice(0, len(dict(spec.swept)[p])))
                shape.append(1)
        ics = box_index(self.ic_shape, chunk.ics.start, chunk.ics.stop)
        return tuple(region) + ics, tuple(shape) + box_shape(ics)

    # -- chunks -------------------------------------------------------------------------
    def add(self, chunk, arrays: dict) -> None:
        plan = self.plan
        law_plan = plan.laws[chunk.law]
        region, own_shape = self._region_and_shape(chunk)
        target = box_shape(region)
        for name in self.fields:
            self.group[name][region] = np.broadcast_to(np.asarray(arrays[name]).reshape(own_shape), target)
        if chunk.law == 0 and chunk.points.start == 0:
            states = plan.initial_conditions.rows(chunk.ics.start, chunk.ics.stop)
            ic_region = region[len(self.param_dims) :]
            self.group["initial_state"][ic_region + (slice(None),)] = states.reshape(box_shape(ic_region) + (-1,))
        if plan.initial_conditions.kind == "rays":
            store = self.converged_rays.setdefault(
                chunk.law, np.zeros((law_plan.n_points, plan.initial_conditions.count), np.int8)
            )
            store[chunk.points, chunk.ics] = arrays["converged"]

    def converged(self, law_index: int) -> np.ndarray:
        return self.converged_rays[law_index]

    # -- measures -----------------------------------------------------------------------
    def finish(self, result) -> None:
        """Write the ray brackets and the derived measures, then consolidate the metadata."""
        import zarr

        plan = self.plan
        bisection, n_simulated = result.bisection, result.n_simulated
        if plan.initial_conditions.kind == "rays":
            rays = {
                k: v
                for k, v in parameter_variables(plan, bisection).items()
                if k in ("basin_radius", "basin_radius_upper", "direction_vector")
            }
            xr.Dataset(rays, coords=coordinates(plan), attrs=self.attrs).to_zarr(
                self.path, mode="a", consolidated=False
            )
        if n_simulated is not None:
            _, full = parameter_layout(plan)
            self.group["n_simulated"][...] = full(n_simulated)
            self.group.attrs["n_simulated"] = int(sum(int(np.sum(n)) for n in n_simulated))
        horizon = np.asarray(self.group["settled_by_horizon"][...])
        measures = plan_measures(plan)
        layout = measure_layout(plan)
        n_ics = plan.initial_conditions.count
        ic_boxes = [box_index(self.ic_shape, a, b) for a, b in flat_boxes(self.ic_shape, self.measure_budget)]
        for start, stop in flat_boxes(self.param_shape, max(1, self.measure_budget // n_ics)):
            region = box_index(self.param_shape, start, stop)
            values = evaluate(measures, measure_context(plan, horizon[region]), self._blocks(region, ic_boxes))
            for _, output, _, extra in layout:
                self.group[output.name][region] = values[output.name].reshape(box_shape(region) + extra)
        if "t0" in self.param_dims:
            self._worst_over_start_times()
        self._scaling_exponents(layout)
        mark_complete(self.group)  # last: a store without it is refused by open_result
        with warnings.catch_warnings():
            # zarr 3 says on every consolidation that consolidated metadata is not yet in the v3
            # spec; the store keeps it (xarray's open_zarr reads it in one go, and warns without it)
            warnings.filterwarnings("ignore", "Consolidated metadata is currently not part", UserWarning)
            zarr.consolidate_metadata(self.path)

    def _scaling_exponents(self, layout) -> None:
        """The fitted exponents over a swept sample period or noise (``measures.scaling``): small, written last."""
        dims = {output.name: output_dims for _, output, output_dims, _ in layout}
        source = (dims[SOURCE], np.asarray(self.group[SOURCE][...])) if SOURCE in dims else None
        fits = scaling_variables(self.plan, source, self.param_dims, coordinates(self.plan))
        if fits:
            xr.Dataset(fits, coords=coordinates(self.plan), attrs=self.attrs).to_zarr(
                self.path, mode="a", consolidated=False
            )

    def _worst_over_start_times(self) -> None:
        axis = self.param_dims.index("t0")
        for name, (source, reduction, _) in WORST_OVER_T0.items():
            reduce = np.max if reduction == "max" else np.min
            if source != "settling_time":
                self.group[name][...] = reduce(np.asarray(self.group[source][...]), axis=axis)
                continue
            full_params = tuple(slice(0, n) for n in self.param_shape)
            kept = full_params[:axis] + full_params[axis + 1 :]
            points = max(1, int(np.prod(self.param_shape, dtype=np.int64)))
            for a, b in flat_boxes(self.ic_shape, max(1, self.measure_budget // points)):
                box = box_index(self.ic_shape, a, b)
                self.group[name][kept + box] = reduce(self._read(source, full_params + box), axis=axis)

    def _read(self, name, region):
        return np.asarray(self.group[name][region])

    def _blocks(self, region, ic_boxes):
        """``blocks(names)`` for ``evaluate``: the fields of the points of ``region``, (points, states)
        arrays, one per box of ``ic_boxes``; a single box is read once for every pass."""
        n_points = int(np.prod(box_shape(region), dtype=np.int64))
        kept = {}

        def read(name, box):
            return self._read(name, region + box).reshape(n_points, -1)

        def blocks(names):
            if len(ic_boxes) == 1:
                kept.update({n: read(n, ic_boxes[0]) for n in names if n not in kept})
                yield {n: kept[n] for n in names}
                return
            for box in ic_boxes:
                yield {n: read(n, box) for n in names}

        return blocks
