"""Homogeneity's exponent measured over a swept implementation axis: a dataset-level measure.

Where a sweep has a ``sample_period`` (or ``noise``) dimension with two values or more, the per-point
quantiles of the ultimate bound (``ultimate_bound_quantile``, :mod:`.loop`) are fitted along it as a
power law (``stabjax.scaling.fit_power_law``): ``ultimate_bound_exponent`` (``..._noise_exponent``)
with its 95% interval and the exponent homogeneity predicts, at every other point and quantile level.
Unlike the per-point measures it reads the finished per-point values, once, so the in-memory and the
Zarr paths (``store/``) compute it from the same arrays.
"""

from __future__ import annotations

import numpy as np

from ... import scaling
from ...laws import LAWS

#: the per-point variable the exponents are fitted to
SOURCE = "ultimate_bound_quantile"


def scaling_axes(spec) -> tuple:
    """The swept implementation axes of ``spec`` an exponent is fitted along (two values or more)."""
    swept = dict(spec.swept)
    return tuple(a for a in scaling.AXES if a in swept and len(swept[a]) >= 2)


def scaling_variables(plan, source, param_dims, coords) -> dict:
    """``name -> (dims, values, attrs)`` of the fitted and predicted exponents of ``plan``'s sweep.

    Args:
        plan: the sweep plan (its laws give the predicted exponents).
        source: ``(dims, values)`` of :data:`SOURCE`, or ``None`` (nothing is fitted).
        param_dims: the dataset's parameter dimensions, in order.
        coords: the dataset's coordinates (``name -> (dims, values, attrs)``).
    """
    import xarray as xr

    axes = scaling_axes(plan.spec)
    if source is None or not axes:
        return {}
    dims, values = source
    ds = xr.Dataset({SOURCE: (dims, values)}, coords={k: v for k, v in coords.items() if k in dims})
    out = {}
    for along in axes:
        predicted = _predicted(plan, along, param_dims)
        fitted = scaling.fit_scaling(ds, along=along, variable=SOURCE, predicted=predicted)
        for name, variable in fitted.data_vars.items():
            out[name] = (variable.dims, variable.values, dict(variable.attrs))
    return out


def _predicted(plan, along, param_dims):
    """The predicted exponent on the parameter dims without ``along``, with a trailing quantile axis."""
    spec = plan.spec
    norm = "max" if spec.integration.settling.norm == "max" else "homogeneous"
    noise_kind = str(spec.implementation.fixed.get("noise_kind", "uniform"))
    swept = dict(spec.swept)
    per_law = []
    for law_plan in plan.laws:
        law = LAWS[law_plan.name](**{p: np.asarray(v).reshape(law_plan.shape) for p, v in law_plan.values.items()})
        value = np.broadcast_to(np.asarray(scaling.predicted_exponent(law, along, norm, noise_kind)), law_plan.shape)
        shape = tuple(len(swept[p]) if p in law_plan.swept else 1 for p in spec.swept_names)
        target = tuple(len(swept[p]) for p in spec.swept_names)
        per_law.append(np.broadcast_to(value.reshape(shape), target))
    full = np.stack(per_law) if spec.law_dimension else per_law[0]
    return np.take(full, 0, axis=param_dims.index(along))[..., None]
