"""Reading sweep datasets (``docs/DATASET.md``) for plotting: dims, selection, labels, theory.

Pure helpers: nothing here draws. Plot functions rely only on the dataset contract, plus
(optionally) the law rebuilt from the dataset's ``law`` and ``spec`` attributes to draw
the theorem's sufficient-condition boundary exactly rather than at grid points.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import xarray as xr

from ..laws import LAWS
from ..settling import Status
from ..sweep.measures.statistics import wilson_interval

#: status codes of ``stabjax.Status`` as written in the ``status`` variable
SETTLED, NOT_SETTLED, CHATTERING, DIVERGED, IN_TOL, BOUNDARY = (int(status) for status in Status)

PARAMETER_SYMBOLS = {
    "kappa": "κ",
    "kappa1": "κ1",
    "kappa2": "κ2",
    "nu": "ν",
    "mu": "μ",
}


def swept_dims(ds: xr.Dataset) -> list[str]:
    """The swept parameter dimensions, in dataset order (coordinate attr ``swept = 1``)."""
    return [d for d in ds.dims if d in ds.coords and int(ds[d].attrs.get("swept", 0)) == 1]


def parameter_dims(ds: xr.Dataset) -> list[str]:
    """Swept dimensions plus the categorical ``law`` dimension of a spec listing several laws."""
    return (["law"] if "law" in ds.dims else []) + swept_dims(ds)


def ic_dims(ds: xr.Dataset) -> list[str]:
    """The initial-condition dimensions (everything on ``settling_time`` that is not a parameter)."""
    if "settling_time" not in ds:
        raise ValueError("dataset has no variable 'settling_time' (see docs/DATASET.md)")
    swept = set(parameter_dims(ds))
    return [d for d in ds["settling_time"].dims if d not in swept]


def require(ds: xr.Dataset, *names: str) -> None:
    """Raise ``ValueError`` naming the first variable ``ds`` lacks."""
    for name in names:
        if name not in ds:
            raise ValueError(f"dataset has no variable {name!r} (see docs/DATASET.md); it has {sorted(ds.data_vars)}")


def parse_selection(items) -> dict:
    """``["k3=5", "T=2"]`` → ``{"k3": 5.0, "T": 2.0}`` (the CLI's ``--sel``)."""
    selection = {}
    for item in items or ():
        name, sep, value = str(item).partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--sel expects NAME=VALUE, got {item!r}")
        try:
            selection[name.strip()] = float(value)
        except ValueError:
            selection[name.strip()] = value.strip()  # a law name along the ``law`` dimension
    return selection


def select(ds: xr.Dataset, keep: list[str], selection: dict | None = None):
    """Reduce every swept dimension not in ``keep`` to one value.

    A dimension named in ``selection`` takes that swept value (up to a thousandth of the
    grid step, else ``ValueError``); the others take their first value.

    Returns:
        ``(reduced dataset, description)`` where the description (for titles) reads like
        ``"k3 = 5 (first value), T = 2"``.
    """
    selection = dict(selection or {})
    unknown = set(selection) - set(parameter_dims(ds))
    if unknown:
        raise ValueError(
            f"--sel: {sorted(unknown)} not swept in this dataset; swept dimensions are {parameter_dims(ds)}"
        )
    clash = set(selection) & set(keep)
    if clash:
        raise ValueError(f"--sel: {sorted(clash)} is an axis of this plot and cannot be fixed")
    parts, indexers = [], {}
    for dim in parameter_dims(ds):
        if dim in keep:
            continue
        if dim == "law":
            names = [str(v) for v in ds["law"].values]
            wanted = selection.get("law", names[0])
            if str(wanted) not in names:
                raise ValueError(f"--sel law={wanted}: not in this dataset; laws are {names}")
            indexers["law"] = names.index(str(wanted))
            parts.append(f"law = {wanted}" + ("" if "law" in selection or len(names) == 1 else " (first value)"))
            continue
        values = np.asarray(ds[dim].values, dtype=float)
        if dim in selection:
            if isinstance(selection[dim], str):
                raise ValueError(f"--sel {dim}={selection[dim]}: value is not a number")
            index = int(np.argmin(np.abs(values - selection[dim])))
            step = np.min(np.abs(np.diff(values))) if values.size > 1 else np.inf
            # a swept value up to rounding (typed on a command line), not merely the nearest one
            tolerance = max(1e-3 * step if np.isfinite(step) else 0.0, 1e-9 * max(1.0, abs(values[index])))
            if abs(values[index] - selection[dim]) > tolerance:
                raise ValueError(f"--sel {dim}={selection[dim]:g}: not a swept value; {dim} takes {_values(values)}")
            note = ""
        else:
            index, note = 0, " (first value)" if values.size > 1 else ""
        indexers[dim] = index
        parts.append(f"{symbol(dim)} = {values[index]:.4g}{note}")
    return ds.isel(indexers), ", ".join(parts)


def _values(values) -> str:
    return np.array2string(np.asarray(values), precision=4, threshold=8)


def symbol(name: str) -> str:
    return PARAMETER_SYMBOLS.get(name, name)


def axis_label(ds: xr.Dataset, name: str) -> str:
    """``"long name [units]"`` from a coordinate's or variable's attrs (units ``"1"`` kept, CF style)."""
    attrs = ds[name].attrs if name in ds.variables else {}
    long_name = attrs.get("long_name") or symbol(name)
    units = attrs.get("units", "1")
    return f"{long_name} [{units}]"


def sampled_count(ds: xr.Dataset):
    """Initial conditions each parameter point ran: ``n_sampled`` (sequential sampling), else all."""
    if "n_sampled" in ds:
        return ds["n_sampled"]
    return int(np.prod([ds.sizes[d] for d in ic_dims(ds)]))


def basin_fraction(ds: xr.Dataset):
    """``(fraction, lower, upper)`` on parameter dims: read from the dataset, else computed.

    Computed as the fraction of initial conditions with ``converged == 1`` and its 95%
    Wilson interval, when the dataset carries no ``basin_fraction``.
    """
    if "basin_fraction" in ds:
        fraction = ds["basin_fraction"]
        lower = ds.get("basin_fraction_lower")
        upper = ds.get("basin_fraction_upper")
        if lower is not None and upper is not None:
            return fraction, lower, upper
    require(ds, "converged")
    dims = ic_dims(ds)
    converged = ds["converged"] == 1
    trials = converged.count(dims)
    successes = converged.sum(dims)
    fraction = successes / trials
    low, high = wilson_interval(successes.values, trials.values)
    return fraction, fraction.copy(data=low), fraction.copy(data=high)


def settled_by_horizon_fraction(ds: xr.Dataset):
    """``(fraction, lower, upper)`` of initial conditions settled by the dataset's
    ``settled_by_horizon`` (T for the unicycle, 2T for the slider, else the horizon), with the
    95% Wilson interval of that count.

    Counted from ``converged`` and ``settling_time`` when ``settled_by_horizon`` is present,
    else read from ``settled_by_horizon_fraction`` (counts recovered as fraction × trials).
    """
    dims = ic_dims(ds)
    trials = sampled_count(ds)
    if "settled_by_horizon" in ds and "converged" in ds:
        settled = (ds["converged"] == 1) & (ds["settling_time"] <= ds["settled_by_horizon"])
        successes = settled.sum(dims)
    else:
        require(ds, "settled_by_horizon_fraction")
        successes = np.round(ds["settled_by_horizon_fraction"] * trials)
    fraction = successes / trials
    low, high = wilson_interval(successes.values, np.broadcast_to(np.asarray(trials), successes.shape))
    return fraction, fraction.copy(data=low), fraction.copy(data=high)


def in_tol_fraction(ds: xr.Dataset):
    """``(fraction, lower, upper)`` of initial conditions inside tol at the horizon but not at the origin
    (status in_tol): read from ``in_tol_fraction``, else counted from ``status``, with its Wilson interval."""
    if all(f"in_tol_fraction{end}" in ds for end in ("", "_lower", "_upper")):
        return ds["in_tol_fraction"], ds["in_tol_fraction_lower"], ds["in_tol_fraction_upper"]
    require(ds, "status")
    dims = ic_dims(ds)
    trials = sampled_count(ds)
    successes = (ds["status"] == IN_TOL).sum(dims)
    fraction = successes / trials
    low, high = wilson_interval(successes.values, np.broadcast_to(np.asarray(trials), successes.shape))
    return fraction, fraction.copy(data=low), fraction.copy(data=high)


#: gain-plane measures: name -> (function of the dataset, label)
FRACTION_MEASURES = {
    "basin": (basin_fraction, "basin fraction"),
    "in_tol": (in_tol_fraction, "share inside tol, not at the origin"),
    "settled_by_horizon": (settled_by_horizon_fraction, "share settled by the horizon"),
}


# --- the law and its theorem -----------------------------------------------------------


def _spec(ds: xr.Dataset) -> dict:
    text = ds.attrs.get("spec")
    if not text:
        return {}
    try:
        spec = json.loads(text) if isinstance(text, str) else dict(text)
    except (TypeError, ValueError):
        return {}
    return spec if isinstance(spec, dict) else {}


def _fixed_parameters(spec: dict, names: set) -> dict:
    """The law's fixed numeric parameters from a spec, wherever a table of them sits."""
    found = {}

    def visit(node, depth):
        if depth > 4 or not isinstance(node, dict):
            return
        for key, value in node.items():
            if key in names and isinstance(value, (int, float)) and not isinstance(value, bool):
                found.setdefault(key, float(value))
        for value in node.values():
            visit(value, depth + 1)

    # the sweep spec's own table first ([parameters], fixed values), then anywhere
    if isinstance(spec.get("parameters"), dict):
        visit(spec["parameters"], 0)
    visit(spec, 0)
    return found


def law_from_dataset(ds: xr.Dataset):
    """Rebuild the swept law with its parameters broadcast over the swept grid.

    Parameters come from the swept coordinates and, for fixed ones, from the spec stored
    in the ``spec`` attribute. Returns ``None`` (with a warning) when that is not possible.
    """
    name = ds.attrs.get("law")
    if "law" in ds.coords and ds["law"].ndim == 0:
        name = str(ds["law"].values)  # one law selected from a spec that lists several
    spec = _spec(ds)
    if not name and isinstance(spec.get("law"), dict):
        name = spec["law"].get("name")
    if not name and isinstance(spec.get("law"), str):
        name = spec["law"]
    if name not in LAWS:
        return None
    names = set(LAWS[name].parameter_names())
    parameters = _fixed_parameters(spec, names)
    for dim in swept_dims(ds):
        if dim in names:
            parameters[dim] = None  # filled by the caller's grid
    for coord_name, coord in ds.coords.items():
        # swept parameters a selection reduced to one value
        if coord.ndim == 0 and int(coord.attrs.get("swept", 0)) == 1 and coord_name in names:
            parameters[coord_name] = float(coord.values)
    missing = names - set(parameters)
    if missing:
        warnings.warn(f"cannot rebuild law {name!r} from the dataset: no value for {sorted(missing)}", stacklevel=2)
        return None
    return LAWS[name], {k: v for k, v in parameters.items() if v is not None}


def theory_on_grid(ds: xr.Dataset, axes: dict, fixed: dict | None = None):
    """The law's theorem report with ``axes`` (name → 1-D values) as an outer-product grid.

    ``fixed`` overrides parameters (the values a plot selected along other swept dims).
    Returns ``None`` when the law cannot be rebuilt. Grid arrays have shape
    ``tuple(len(v) for v in axes.values())`` in ``indexing="ij"`` order.
    """
    rebuilt = law_from_dataset(ds)
    if rebuilt is None:
        return None
    factory, parameters = rebuilt
    names = set(factory.parameter_names())  # an axis such as the start time t0 is not a law parameter
    parameters = {**parameters, **{k: v for k, v in (fixed or {}).items() if k in names}}
    grids = np.meshgrid(*[np.asarray(v, dtype=float) for v in axes.values()], indexing="ij")
    parameters.update({axis: grid for axis, grid in zip(axes, grids, strict=False) if axis in names})
    try:
        return factory(**parameters).theory()
    except ValueError:
        # a formula undefined somewhere on the fine grid: evaluate where it is defined
        return None


def varying_conditions(report, shape):
    """The conditions whose verdict changes across the grid: ``[(condition, margin)]``.

    ``margin = lhs - rhs`` (sign flipped for ``<``), broadcast to ``shape``; its zero
    level set is the condition's boundary.
    """
    out = []
    for condition in report.conditions:
        if condition.holds is None:
            continue
        holds = np.broadcast_to(np.asarray(condition.holds), shape)
        if holds.all() or not holds.any():
            continue
        lhs = np.broadcast_to(np.asarray(condition.lhs, dtype=float), shape)
        rhs = np.broadcast_to(np.asarray(condition.rhs, dtype=float), shape)
        sign = -1.0 if condition.relation.startswith("<") else 1.0
        out.append((condition, sign * (lhs - rhs)))
    return out


def holds_on_grid(report, shape):
    """Elementwise ``True`` where every checkable condition holds, broadcast to ``shape``."""
    holds = [np.asarray(c.holds, dtype=bool) for c in report.conditions if c.holds is not None]
    return np.logical_and.reduce([np.broadcast_to(h, shape) for h in holds] or [np.ones(shape, bool)])
