"""The labelled layer: a finished sweep as an ``xarray.Dataset`` (``docs/DATASET.md``)."""

from __future__ import annotations

import errno
import importlib.metadata
import json
import os
import shutil
from pathlib import Path

import numpy as np
import xarray as xr

from .._version import __version__
from ..laws import LAWS
from ..laws.base import parameter_long_name as generic_long_name
from ..norms import NORM_DESCRIPTIONS
from ..status import STATUS_MEANINGS, Status
from . import basin
from .runner import SweepResult
from .spec import build_system

_VARIABLES = {
    "settling_time": ("s", "settling time: first arrival at the origin, extrapolated to tolerance 0 within the "
                           "phase interval of the final descent (inf when not settled)"),
    "settling_time_error": ("s", "error estimate of the settling time"),
    "settling_time_at_tol": ("s", "last exit time from the tolerance ball: settled from then until the horizon"),
    "reexcited": ("1", "left the tolerance ball again after the first settling (1) or not (0)"),
    "tail_spans_switch": ("1", "the final descent could not be extrapolated within one phase interval (1): "
                               "time placed at the arrival phase or the latest exit, error bar to match"),
    "converged": ("1", "settled within tolerance by the horizon"),
    "status": ("1", "trajectory status"),
    "max_norm": ("1", "peak settling norm (attribute norm) along the trajectory"),
    "final_norm": ("1", "settling norm (attribute norm) of x(t1) at the horizon"),
    "floor": ("1", "chattering floor: peak settling norm over the last half period (last 10% of the horizon)"),
    "certified": ("1", "classification and settling time survive halving the step (-1: not checked)"),
    "settling_time_refined": ("s", "settling time at half the step (NaN: not checked)"),
    "status_refined": ("1", "trajectory status at half the step (-1: not checked)"),
}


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


def _settled_horizon(law_name, values, spec):
    """Horizon for ``settled_by_horizon_fraction``: the one the law's theorem promises (its class's
    ``promised_periods``: T for the unicycle, 2T for the slider), else the simulation horizon."""
    integration = spec.integration
    if "T" in values:
        promised = LAWS[law_name].promised_horizon(values["T"])
        if promised is not None:
            return promised
        if integration.periods is not None:
            return integration.periods * values["T"], f"{integration.periods:g} T (the horizon)"
    return np.full_like(next(iter(values.values())), integration.t1, dtype=float), "t1 (the horizon)"


def build_dataset(result: SweepResult) -> xr.Dataset:
    """Assemble the labelled dataset of a finished sweep."""
    plan = result.plan
    spec = plan.spec
    ics = plan.initial_conditions
    swept = dict(spec.swept)
    param_dims = (("law",) if spec.law_dimension else ()) + spec.swept_names
    ic_dims = ics.dims
    n_ic = len(ic_dims)

    def full(per_law_arrays, trailing_dims=(), trailing_shape=(), fill=None):
        """Broadcast per-law arrays (law.shape + trailing) onto the full parameter grid."""
        stacked = []
        for law_plan, array in zip(plan.laws, per_law_arrays):
            array = np.asarray(array)
            shape = []
            for p in spec.swept_names:
                shape.append(len(swept[p]) if p in law_plan.swept else 1)
            array = array.reshape(tuple(shape) + tuple(trailing_shape))
            target = tuple(len(swept[p]) for p in spec.swept_names) + tuple(trailing_shape)
            stacked.append(np.broadcast_to(array, target))
        out = np.stack(stacked) if spec.law_dimension else stacked[0]
        return out

    data_vars = {}
    fields = result.fields[0].keys()
    for name in fields:
        per_law = [fields_of_law[name] for fields_of_law in result.fields]
        values = full(per_law, ic_dims, ics.shape)
        if name == "certified":
            refined = full([f["settling_time_refined"] for f in result.fields], ic_dims, ics.shape)
            values = np.where(np.isnan(refined), -1, values).astype(np.int8)
        elif name == "status_refined":
            refined = full([f["settling_time_refined"] for f in result.fields], ic_dims, ics.shape)
            values = np.where(np.isnan(refined), -1, values).astype(np.int8)
        elif name in ("converged", "status"):
            values = values.astype(np.int8)
        units, long_name = _VARIABLES[name]
        attrs = {"units": units, "long_name": long_name}
        if name in ("status", "status_refined"):
            attrs.update(flag_values=np.array([int(s) for s in Status], dtype=np.int8), flag_meanings=STATUS_MEANINGS)
        data_vars[name] = (param_dims + ic_dims, values, attrs)

    data_vars["initial_state"] = (
        ic_dims + ("state",), ics.grid_shaped, {"units": "1", "long_name": "initial state x(0)"})

    # theorem conditions, per parameter point
    data_vars.update(_conditions(plan, full, param_dims))

    # derived basin measures
    converged = data_vars["converged"][1].astype(bool)
    settling = data_vars["settling_time"][1]
    fraction, lower, upper = basin.basin_fraction(converged, n_ic)
    data_vars["basin_fraction"] = (param_dims, fraction, {"units": "1", "long_name": "basin fraction: share of initial conditions that converge"})
    data_vars["basin_fraction_lower"] = (param_dims, lower, {"units": "1", "long_name": "basin fraction, lower end of the 95% Wilson interval"})
    data_vars["basin_fraction_upper"] = (param_dims, upper, {"units": "1", "long_name": "basin fraction, upper end of the 95% Wilson interval"})
    horizons, descriptions = zip(*(_settled_horizon(law.name, law.values, spec) for law in plan.laws))
    horizon = full(horizons)
    data_vars["settled_by_horizon_fraction"] = (
        param_dims, basin.settled_by_fraction(settling, converged, horizon, n_ic),
        {"units": "1", "long_name": "share of initial conditions settled by the horizon",
         "horizon": "; ".join(f"{law}: {d}" for law, d in zip(spec.laws, descriptions)) if spec.law_dimension else descriptions[0]})
    data_vars["settled_by_horizon"] = (param_dims, horizon, {"units": "s", "long_name": "horizon of settled_by_horizon_fraction"})
    if "certified" in data_vars:
        certified = data_vars["certified"][1]
        checked = (certified >= 0).sum(axis=tuple(range(-n_ic, 0)))
        with np.errstate(invalid="ignore", divide="ignore"):
            share = (certified == 1).sum(axis=tuple(range(-n_ic, 0))) / checked
        data_vars["certified_fraction"] = (param_dims, share, {"units": "1", "long_name": "share of checked trajectories certified at dt/2"})
    quantiles = np.asarray(spec.quantiles, float)
    if len(quantiles):
        data_vars["settling_time_quantile"] = (
            param_dims + ("quantile",), basin.settling_time_quantiles(settling, converged, quantiles, n_ic),
            {"units": "s", "long_name": "settling-time quantile over converged initial conditions"})
    if ics.kind == "rays":
        data_vars["basin_radius"] = (
            param_dims + ("direction",), full([b[0] for b in result.bisection], ("direction",), (len(ics.directions),)),
            {"units": "1", "long_name": "basin radius along the ray: largest homogeneous radius below which every sampled point converges",
             "bisection_steps": spec.initial_conditions.bisection_steps})
        data_vars["basin_radius_upper"] = (
            param_dims + ("direction",), full([b[1] for b in result.bisection], ("direction",), (len(ics.directions),)),
            {"units": "1", "long_name": "smallest sampled homogeneous radius that fails to converge (inf: none failed)"})
        data_vars["direction_vector"] = (
            ("direction", "state"), ics.directions, {"units": "1", "long_name": "unit direction d (homogeneous norm 1); x0 = dilation(radius, d)"})

    coords = {}
    if spec.law_dimension:
        coords["law"] = ("law", np.array(spec.laws, dtype=object), {"long_name": "feedback law"})
    for p in spec.swept_names:
        coords[p] = (p, swept[p], {"long_name": parameter_long_name(p, spec.laws), "units": "s" if p == "T" else "1", "swept": 1})
    for d in ic_dims:
        attrs = {"units": "1"}
        if d in ics.state_names:
            attrs["long_name"] = f"initial {d}"
        elif d == "radius":
            attrs["long_name"] = "homogeneous radius of the initial state"
        else:
            attrs["long_name"] = f"{d} index"
        coords[d] = (d, ics.coords[d], attrs)
    coords["state"] = ("state", np.array(ics.state_names, dtype=object), {"long_name": "state component"})
    if len(quantiles):
        coords["quantile"] = ("quantile", quantiles, {"units": "1", "long_name": "quantile level"})

    dataset = xr.Dataset(data_vars, coords=coords, attrs=_global_attrs(result))
    return dataset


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
        for law_plan, report in zip(plan.laws, reports):
            shape = law_plan.shape
            found = [c for c in report.conditions if c.name == name]
            if not found:
                holds.append(np.full(shape, -1, np.int8))
                rhs.append(np.full(shape, np.nan))
                continue
            c = found[0]
            holds.append(np.full(shape, -1, np.int8) if c.holds is None
                         else np.broadcast_to(np.asarray(c.holds, np.int8), shape))
            rhs_value = np.full(shape, np.nan) if c.rhs is None else np.broadcast_to(np.asarray(c.rhs, float), shape)
            has_rhs |= c.rhs is not None and np.ndim(c.rhs) > 0 and np.ptp(rhs_value) > 0
            rhs.append(rhs_value)
            labels.append(f"{report.law}: {c.label}" if spec.law_dimension else c.label)
            texts.append(f"{c.lhs_name} {c.relation} {c.rhs_name}" + (f" ({c.note})" if c.note else ""))
        attrs = {"units": "1", "long_name": "; ".join(dict.fromkeys(texts)), "label": "; ".join(labels),
                 "flag_values": np.array([-1, 0, 1], np.int8), "flag_meanings": "unknown fails holds"}
        out[f"condition_{name}"] = (param_dims, full(holds).astype(np.int8), attrs)
        if has_rhs:
            out[f"condition_{name}_rhs"] = (param_dims, full(rhs), {"units": "1", "long_name": f"right-hand side of {attrs['long_name']}"})
    holds_all = [np.broadcast_to(np.asarray(r.holds, np.int8), lp.shape) for r, lp in zip(reports, plan.laws)]
    out["theory_holds"] = (param_dims, full(holds_all).astype(np.int8),
                           {"units": "1", "long_name": "every checkable hypothesis of the theorem holds"})
    return out


def _global_attrs(result: SweepResult) -> dict:
    plan = result.plan
    spec = plan.spec
    integration = spec.integration
    ics = plan.initial_conditions

    attrs = {
        "title": spec.title or f"stabjax sweep of {', '.join(spec.laws)}",
        "system": ", ".join(dict.fromkeys(build_system(spec, law).name for law in spec.laws)),
        "law": ", ".join(spec.laws),
        "spec": spec.to_json(),
        "spec_file": spec.source,
        "stabjax_version": __version__,
        "jax_version": _version("jax"),
        "diffrax_version": _version("diffrax"),
        "device": result.device,
        "created": result.created,
        "method": integration.method,
        "horizon": f"{integration.periods:g} periods" if integration.periods is not None else f"t1 = {integration.t1:g} s",
        "tol": plan.tol,
        "tol_rule": "given in the spec" if integration.tol is not None
        else "auto: max(default, 10 x a priori residual h^(r_i/-kappa)) over the sweep",
        "norm": NORM_DESCRIPTIONS[integration.norm],
        "dtype": integration.dtype,
        "certify": json.dumps(integration.certify),
        "ic_kind": "samples" if ics.kind == "samples" else ics.kind,
        "Conventions": "CF-1.10",
        "history": f"{result.created} stabjax sweep {spec.source}",
    }
    for key in ("steps_per_half_period", "dt", "steps"):
        if getattr(integration, key) is not None:
            attrs[key] = getattr(integration, key)
    if ics.kind == "grid":
        attrs["ic_fixed"] = json.dumps(ics.fixed, sort_keys=True)
    if ics.weights is not None:
        attrs["ic_weights"] = json.dumps(list(ics.weights))
    if spec.initial_conditions.kind in ("box", "ball"):
        attrs["ic_sampling"] = spec.initial_conditions.kind
    return attrs


# -- files -----------------------------------------------------------------------------
def is_zarr(path) -> bool:
    return str(path).rstrip("/").endswith(".zarr")


class OutputExistsError(ValueError):
    """The output path exists and may not be replaced (names the path and what to do)."""


def is_stabjax_result(path) -> bool:
    """Whether ``path`` holds a results file stabjax wrote (its ``stabjax_version`` attribute)."""
    path = Path(path)
    try:
        if is_zarr(path):
            with xr.open_zarr(path) as dataset:
                return "stabjax_version" in dataset.attrs
        if not path.is_file():
            return False
        with xr.open_dataset(path, engine="h5netcdf") as dataset:
            return "stabjax_version" in dataset.attrs
    except Exception:  # noqa: BLE001 - anything unreadable is not ours
        return False


#: results file suffixes: NetCDF (h5netcdf) and Zarr
OUTPUT_SUFFIXES = (".nc", ".zarr")


def check_output(path, overwrite: bool = False) -> None:
    """Refuse an output of another format, an existing one unless ``overwrite``, and never one stabjax did not write."""
    path = Path(path)
    if Path(str(path).rstrip("/")).suffix not in OUTPUT_SUFFIXES:
        raise OutputExistsError(f"output {path}: the name must end in .nc (NetCDF) or .zarr (Zarr), "
                                f"got {Path(str(path).rstrip('/')).suffix or 'no suffix'!r}")
    if not path.exists():
        return
    if not overwrite:
        raise OutputExistsError(f"output {path} exists; choose another output or pass --overwrite "
                                "(library: overwrite=True) to replace a stabjax result")
    if not is_stabjax_result(path):
        raise OutputExistsError(f"output {path} exists and is not a stabjax result file; stabjax never "
                                "replaces what it did not write: choose another output")


def require_disk_space(path, needed: int, what: str) -> None:
    """``OSError`` (ENOSPC, naming ``path``) when the folder of ``path`` has less than ``needed`` bytes free.

    Checked before writing: HDF5 does not always survive a full disk (a segfault in the final write
    was seen), so stabjax refuses before it starts rather than hoping the library fails cleanly.
    """
    folder = Path(path).parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if free < needed:
        raise OSError(errno.ENOSPC, f"not enough disk space for {what}: about {needed / 2**20:.1f} MiB "
                      f"needed, {free / 2**20:.1f} MiB free in {folder}", str(path))


#: slack on a size estimate before writing (HDF5/Zarr metadata, attributes, coordinates)
DISK_SLACK = 1.2
DISK_MARGIN = 16 * 2**20


def write_dataset(dataset: xr.Dataset, path, overwrite: bool = False):
    """Write to a temporary name next to ``path``, then rename (a partial file never looks complete).

    An existing ``path`` is replaced only with ``overwrite`` and only when it is a stabjax result
    (:func:`check_output`); a foreign file or folder is never touched.
    """
    path = Path(path)
    check_output(path, overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.writing")
    require_disk_space(path, int(dataset.nbytes * DISK_SLACK) + DISK_MARGIN, "the results file")
    if tmp.exists():  # a previous write of ours that was interrupted
        shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()
    if is_zarr(path):
        dataset.to_zarr(tmp, mode="w")
        check_output(path, overwrite)
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    else:
        dataset.to_netcdf(tmp, engine="h5netcdf")
        check_output(path, overwrite)
        os.replace(tmp, path)


def open_result(path) -> xr.Dataset:
    """Read a sweep result written by ``stabjax sweep`` (NetCDF or Zarr), loaded into memory."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(path)
    if not is_zarr(path) and path.is_dir():
        raise ValueError(f"{path}: a folder, not a results file (NetCDF .nc, or a Zarr store ending in .zarr)")
    try:
        if is_zarr(path):
            return xr.open_zarr(path).load()
        with xr.open_dataset(path, engine="h5netcdf") as dataset:
            return dataset.load()
    except Exception as error:  # noqa: BLE001 - whatever the engines raise, the user needs the file named
        raise ValueError(f"{path}: not a readable stabjax results file ({type(error).__name__}: {error})") from None
