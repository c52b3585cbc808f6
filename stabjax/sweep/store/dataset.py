"""The labelled layer: a finished sweep as an ``xarray.Dataset`` (``docs/DATASET.md``)."""

from __future__ import annotations

import importlib.metadata
import json

import numpy as np
import xarray as xr

from ... import schema
from ..._version import __version__
from ...laws import LAWS
from ...laws.base import parameter_long_name as generic_long_name
from ...options import certification_attrs
from ..measures.base import Context, evaluate
from ..measures.counts import settled_horizon
from ..measures.registry import measures_for
from ..measures.scaling import SOURCE, scaling_variables
from ..plan.fields import fields_of
from ..run.execution import SweepResult
from ..spec.implementation_spec import dimension_attrs
from ..spec.names import law_provenance
from ..spec.sweep_spec import build_system

N_SIMULATED_ATTRS = {"units": "1", "long_name": "trajectories simulated at this parameter point (adaptive refinement)"}


def parameter_long_name(name: str, laws=()) -> str:
    """The long name of a swept parameter, from the first of ``laws`` that has it (the law class's own)."""
    for law in laws:
        if name in LAWS[law].parameter_names():
            return LAWS[law].parameter_long_name(name)
    return generic_long_name(name)


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def parameter_layout(plan):
    """``(param_dims, full)``: the parameter dimensions of the dataset, and ``full(per_law,
    trailing_shape=())`` that broadcasts per-law arrays (law.shape + trailing) onto them."""
    spec = plan.spec
    swept = dict(spec.swept)
    param_dims = (("law",) if spec.law_dimension else ()) + spec.swept_names

    def full(per_law_arrays, trailing_shape=()):
        stacked = []
        for law_plan, array in zip(plan.laws, per_law_arrays, strict=False):
            shape = tuple(len(swept[p]) if p in law_plan.swept else 1 for p in spec.swept_names)
            array = np.asarray(array).reshape(shape + tuple(trailing_shape))
            target = tuple(len(swept[p]) for p in spec.swept_names) + tuple(trailing_shape)
            stacked.append(np.broadcast_to(array, target))
        return np.stack(stacked) if spec.law_dimension else stacked[0]

    return param_dims, full


INITIAL_STATE_ATTRS = {"units": "1", "long_name": "initial state x(0)"}


def build_dataset(result: SweepResult) -> xr.Dataset:
    """Assemble the labelled dataset of a finished sweep whose fields are in memory."""
    plan = result.plan
    ics = plan.initial_conditions
    param_dims, full = parameter_layout(plan)
    data_vars = {}
    for name in result.fields[0]:
        values = full([fields_of_law[name] for fields_of_law in result.fields], ics.shape)
        data_vars[name] = (param_dims + ics.dims, values, schema.field(name).attrs())
    data_vars["initial_state"] = (ics.dims + ("state",), ics.grid_shaped, INITIAL_STATE_ATTRS)
    data_vars.update(parameter_variables(plan, result.bisection))
    if result.n_simulated is not None:
        data_vars["n_simulated"] = (param_dims, full(result.n_simulated), N_SIMULATED_ATTRS)
    horizon = data_vars["settled_by_horizon"][1]
    n_points, n_ics = horizon.size, ics.count
    trajectories = {name: data_vars[name][1].reshape(n_points, n_ics) for name in result.fields[0]}
    values = evaluate(  # every initial condition in one block
        plan_measures(plan), measure_context(plan, horizon), lambda names: [{n: trajectories[n] for n in names}]
    )
    for measure, output, dims, extra in measure_layout(plan):
        data_vars[output.name] = (dims, values[output.name].reshape(horizon.shape + extra), measure.attrs(output, plan))
    data_vars.update(worst_over_start_times(plan, data_vars))
    source = data_vars[SOURCE][:2] if SOURCE in data_vars else None
    data_vars.update(scaling_variables(plan, source, param_dims, coordinates(plan)))
    attrs = _global_attrs(plan, result.created, result.device)
    if result.n_simulated is not None:
        attrs["n_simulated"] = int(sum(int(np.sum(n)) for n in result.n_simulated))
    return xr.Dataset(data_vars, coords=coordinates(plan), attrs=attrs)


#: the worst case over swept start times t0: (source variable, reduction, long name)
WORST_OVER_T0 = {
    "settling_time_worst_t0": (
        "settling_time",
        "max",
        "largest settling time over the start times t0 (inf: not settled from some t0)",
    ),
    "basin_fraction_worst_t0": ("basin_fraction", "min", "smallest basin fraction over the start times t0"),
    "settled_by_horizon_fraction_worst_t0": (
        "settled_by_horizon_fraction",
        "min",
        "smallest share settled by the horizon over the start times t0",
    ),
}


def worst_over_start_times(plan, data_vars) -> dict:
    """The worst case over a swept t0 of the settling time (per initial condition) and of the fractions."""
    param_dims, _ = parameter_layout(plan)
    if "t0" not in param_dims:
        return {}
    out = {}
    for name, (source, reduction, long_name) in WORST_OVER_T0.items():
        dims, values, attrs = data_vars[source]
        axis = dims.index("t0")
        reduce = np.max if reduction == "max" else np.min
        out[name] = (
            dims[:axis] + dims[axis + 1 :],
            reduce(values, axis=axis),
            {"units": attrs["units"], "long_name": long_name},
        )
    return out


def parameter_variables(plan, bisection) -> dict:
    """Variables on the parameter dimensions only: the theorem's conditions, the horizon of
    ``settled_by_horizon_fraction`` and, for rays, the bisected basin radius."""
    spec = plan.spec
    ics = plan.initial_conditions
    param_dims, full = parameter_layout(plan)
    data_vars = dict(_conditions(plan, full, param_dims))
    horizons = [settled_horizon(law.name, law.values, spec)[0] for law in plan.laws]
    data_vars["settled_by_horizon"] = (
        param_dims,
        full(horizons),
        {"units": "s", "long_name": "horizon of settled_by_horizon_fraction"},
    )
    if ics.kind == "rays" and bisection is not None and bisection[0] is not None:
        directions = (len(ics.directions),)
        data_vars["basin_radius"] = (
            param_dims + ("direction",),
            full([b[0] for b in bisection], directions),
            {
                "units": "1",
                "long_name": "basin radius along the ray: largest homogeneous radius below which every "
                "sampled point converges",
                "bisection_steps": spec.initial_conditions.bisection_steps,
            },
        )
        data_vars["basin_radius_upper"] = (
            param_dims + ("direction",),
            full([b[1] for b in bisection], directions),
            {
                "units": "1",
                "long_name": "smallest sampled homogeneous radius that fails to converge (inf: none failed)",
            },
        )
        data_vars["direction_vector"] = (
            ("direction", "state"),
            ics.directions,
            {"units": "1", "long_name": "unit direction d (homogeneous norm 1); x0 = dilation(radius, d)"},
        )
    return data_vars


def plan_measures(plan) -> tuple:
    """The measures the sweep of ``plan`` writes (``measures.measures_for``)."""
    return measures_for(plan.spec, fields_of(plan))


def measure_context(plan, horizon) -> Context:
    """The measures' context for the parameter points whose ``settled_by_horizon`` is ``horizon``."""
    horizon = np.asarray(horizon)
    points = {"settled_by_horizon": horizon.reshape(-1)}
    return Context(plan.spec, int(horizon.size), plan.initial_conditions.count, fields_of(plan), points)


def measure_layout(plan) -> list:
    """``(measure, output, dims, added shape)`` of every measure output, in order."""
    param_dims, _ = parameter_layout(plan)
    layout = []
    for measure in plan_measures(plan):
        sizes = measure.sizes(plan.spec)
        for output in measure.outputs:
            layout.append((measure, output, param_dims + output.dims, tuple(sizes[d] for d in output.dims)))
    return layout


def coordinates(plan) -> dict:
    spec = plan.spec
    ics = plan.initial_conditions
    swept = dict(spec.swept)
    coords = {}
    if spec.law_dimension:
        coords["law"] = ("law", np.array(spec.laws, dtype=object), {"long_name": "feedback law"})
    for p in spec.swept_names:
        attrs = dimension_attrs(p) if p in spec.implementation.swept else None
        if attrs is None:
            attrs = {"long_name": parameter_long_name(p, spec.laws), "units": "s" if p in ("T", "t0") else "1"}
        coords[p] = (p, swept[p], {**attrs, "swept": 1})
    for d in ics.dims:
        attrs = {"units": "1"}
        if d in ics.state_names:
            attrs["long_name"] = f"initial {d}"
        elif d == "radius":
            attrs["long_name"] = "homogeneous radius of the initial state"
        else:
            attrs["long_name"] = f"{d} index"
        coords[d] = (d, ics.coords[d], attrs)
    coords["state"] = ("state", np.array(ics.state_names, dtype=object), {"long_name": "state component"})
    if len(spec.quantiles):
        coords["quantile"] = (
            "quantile",
            np.asarray(spec.quantiles, float),
            {"units": "1", "long_name": "quantile level"},
        )
    return coords


def _conditions(plan, full, param_dims):
    """``condition_<name>`` (int8 0/1, -1 unknown or not a hypothesis of that law), ``_rhs``, ``theory_holds``."""
    spec = plan.spec
    reports = []
    for law_plan in plan.laws:
        law = LAWS[law_plan.name](**{p: np.asarray(v).reshape(law_plan.shape) for p, v in law_plan.values.items()})
        reports.append(law.theory())
    names = []
    for report in reports:
        names += [c.name for c in report.conditions if c.name not in names]
    out = {}
    for name in names:
        holds, rhs, labels, texts, has_rhs = [], [], [], [], False
        for law_plan, report in zip(plan.laws, reports, strict=False):
            shape = law_plan.shape
            found = [c for c in report.conditions if c.name == name]
            if not found:
                holds.append(np.full(shape, -1, np.int8))
                rhs.append(np.full(shape, np.nan))
                continue
            c = found[0]
            holds.append(
                np.full(shape, -1, np.int8) if c.holds is None else np.broadcast_to(np.asarray(c.holds, np.int8), shape)
            )
            rhs_value = np.full(shape, np.nan) if c.rhs is None else np.broadcast_to(np.asarray(c.rhs, float), shape)
            has_rhs |= c.rhs is not None and np.ndim(c.rhs) > 0 and np.ptp(rhs_value) > 0
            rhs.append(rhs_value)
            labels.append(f"{report.law}: {c.label}" if spec.law_dimension else c.label)
            texts.append(f"{c.lhs_name} {c.relation} {c.rhs_name}" + (f" ({c.note})" if c.note else ""))
        attrs = {
            "units": "1",
            "long_name": "; ".join(dict.fromkeys(texts)),
            "label": "; ".join(labels),
            "flag_values": np.array([-1, 0, 1], np.int8),
            "flag_meanings": "unknown fails holds",
        }
        out[f"condition_{name}"] = (param_dims, full(holds).astype(np.int8), attrs)
        if has_rhs:
            out[f"condition_{name}_rhs"] = (
                param_dims,
                full(rhs),
                {"units": "1", "long_name": f"right-hand side of {attrs['long_name']}"},
            )
    holds_all = [
        np.broadcast_to(np.asarray(r.holds, np.int8), lp.shape) for r, lp in zip(reports, plan.laws, strict=False)
    ]
    out["theory_holds"] = (
        param_dims,
        full(holds_all).astype(np.int8),
        {"units": "1", "long_name": "every checkable hypothesis of the theorem holds"},
    )
    return out


def _global_attrs(plan, created: str, device: str) -> dict:
    spec = plan.spec
    integration = spec.integration
    ics = plan.initial_conditions

    attrs = {
        "title": spec.title or f"stabjax sweep of {', '.join(spec.laws)}",
        "system": ", ".join(dict.fromkeys(build_system(spec, law).name for law in spec.laws)),
        "law": ", ".join(spec.laws),
        **law_provenance(spec),  # laws from outside stabjax: import path and module digest
        "spec": spec.to_json(),
        "spec_file": spec.source,
        "stabjax_version": __version__,
        "jax_version": _version("jax"),
        "diffrax_version": _version("diffrax"),
        "device": device,
        "created": created,
        **plan.method_attrs(),
        **integration.horizon.attrs(),
        **integration.step.attrs(),
        **integration.settling.with_tol(plan.tol).attrs(),
        "tol_rule": "given in the spec"
        if integration.settling.tol is not None
        else "auto: the default, raised to 10 x the a priori residual h^(r_i/-kappa) where the scheme leaves "
        "an explicit floor, max over the sweep",
        "dtype": integration.dtype,
        **certification_attrs(integration.certification),
        **spec.implementation.attrs(spec.fixed_and_first()),
        "ic_kind": "samples" if ics.kind == "samples" else ics.kind,
        "Conventions": "CF-1.10",
        "history": f"{created} stabjax sweep {spec.source}",
    }
    if ics.kind == "grid":
        attrs["ic_fixed"] = json.dumps(ics.fixed, sort_keys=True)
    if ics.weights is not None:
        attrs["ic_weights"] = json.dumps(list(ics.weights))
    if spec.initial_conditions.kind in ("box", "ball"):
        attrs["ic_sampling"] = spec.initial_conditions.kind
    if spec.basin_halfwidth:
        attrs["basin_halfwidth"] = spec.basin_halfwidth
        attrs["sampling"] = (
            f"sequential: batches of {spec.sampling_batch} states per point until the Wilson 95% "
            f"half-width of the basin fraction is <= {spec.basin_halfwidth:g} or the count runs out "
            "(stabjax/sweep/sampling/sequential.py)"
        )
    if spec.initial_conditions.refine:
        ic = spec.initial_conditions
        attrs["refine"] = ic.refine
        attrs["refine_rule"] = (
            f"cell centres of {ic.resolution[0]} x {ic.resolution[1]} coarse cells, {ic.refine} times "
            "split where an edge neighbour differs in status, settling period floor(t/T) or "
            f"settling time by more than {ic.refine_time_rtol:g} of the larger"
            + (", and the eight neighbours of a split cell" if ic.refine_buffer else "")
            + " (stabjax/sweep/sampling/refine.py)"
        )
    return attrs
