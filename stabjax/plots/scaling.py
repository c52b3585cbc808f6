"""The ultimate bound against the sample period (or the noise) on log-log axes, with homogeneity's slope.

The per-point median of a loop metric (``ultimate_bound`` by default) is drawn against one swept
implementation number, one curve per value of a second swept dimension (``hue``); each curve carries
the fitted power law (``stabjax.scaling.fit_power_law``) and, dashed, the slope homogeneity predicts
(``stabjax.scaling.predicted_exponent``, for the ultimate bound), anchored at the curve's geometric centre.
"""

from __future__ import annotations

import textwrap

import numpy as np

from .. import scaling
from . import _data
from ._style import THEORY_COLOUR, new_figure


def point_median(ds, field):
    """The median of a per-trajectory ``field`` over the initial conditions, on the parameter dims.

    ``{field}_quantile`` at level 0.5 where the dataset has it (the sweep's measure), else the median
    of the finite values of trajectories that did not diverge.
    """
    quantiles = f"{field}_quantile"
    if quantiles in ds and "quantile" in ds[quantiles].dims:
        levels = np.asarray(ds["quantile"].values, float)
        if np.any(np.isclose(levels, 0.5)):
            return ds[quantiles].isel(quantile=int(np.argmin(np.abs(levels - 0.5))))
    _data.require(ds, field)
    values = ds[field]
    if "status" in ds:
        values = values.where(ds["status"] != _data.DIVERGED)
    values = values.where(np.isfinite(values))
    return values.median(dim=_data.ic_dims(ds), skipna=True)


def scaling_plot(ds, *, x="sample_period", y="ultimate_bound", hue=None, sel=None, fig=None):
    """Median ``y`` against ``x`` on log-log axes, with the fitted and the predicted slope.

    Args:
        ds: a sweep dataset with ``x`` swept (``sample_period`` or ``noise``).
        x: the swept dimension on the x axis.
        y: the per-trajectory field whose median is drawn.
        hue: a second swept dimension, one curve per value (default: ``law`` or the only other
            swept one, if any).
        sel: values of the remaining swept dimensions (default: their first values).
        fig: an existing figure (default: a new one).

    The predicted slope is drawn for the ultimate bound without noise (along Ts), and along the
    noise as the dilation's (which holds with Ts scaled as σ^{-κ}).
    """
    swept = _data.parameter_dims(ds)
    if x not in swept:
        raise ValueError(f"scaling plot: {x!r} is not swept; swept dimensions are {swept}")
    others = [d for d in swept if d != x and d not in (sel or {})]
    if hue is None and len(others) == 1:
        hue = others[0]
    keep = [x] + ([hue] if hue else [])
    ds, chosen = _data.select(ds, keep=keep, selection=sel)
    median = point_median(ds, y)
    xs = np.asarray(ds[x].values, float)
    fig = fig or new_figure()
    ax = fig.add_subplot()
    hue_values = list(ds[hue].values) if hue else [None]
    for index, value in enumerate(hue_values):
        one = ds if value is None else ds.isel({hue: index})
        curve = np.asarray((median if value is None else median.isel({hue: index})).transpose(x).values, float)
        colour = f"C{index}"
        label = "" if value is None else f"{_data.symbol(hue)} = {_format(value)}: "
        shown = (xs > 0) & np.isfinite(curve) & (curve > 0)
        if not shown.any():
            continue
        ax.plot(xs[shown], curve[shown], "o", color=colour, ms=4)
        fit = scaling.fit_power_law(xs, curve)
        if np.isfinite(fit.exponent):
            line = fit.prefactor * xs[shown] ** fit.exponent
            interval = "" if not np.isfinite(fit.lower) else f" [{fit.lower:.3g}, {fit.upper:.3g}]"
            ax.plot(xs[shown], line, "-", color=colour, lw=1.2, label=f"{label}fitted p = {fit.exponent:.3g}{interval}")
        predicted = _predicted(one, x) if y == "ultimate_bound" and (x == "noise" or not _noisy(one)) else None
        if predicted is not None and np.isfinite(predicted):
            centre_x = np.exp(np.log(xs[shown]).mean())
            centre_y = np.exp(np.log(curve[shown]).mean())
            ax.plot(
                xs[shown],
                centre_y * (xs[shown] / centre_x) ** predicted,
                "--",
                color=THEORY_COLOUR if value is None else colour,
                lw=1,
                label=f"{label}homogeneity{' (Ts ~ σ^-κ)' if x == 'noise' else ''}: p = {predicted:.3g}",
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(_data.axis_label(ds, x))
    units = ds[y].attrs.get("units", "1") if y in ds else "1"
    ax.set_ylabel(f"median {y.replace('_', ' ')} [{units}]")
    ax.legend(fontsize="small", loc="best")
    title = ds.attrs.get("title") or f"{ds.attrs.get('law', '')} {y}"
    ax.set_title(
        f"{textwrap.fill(title, 70)}\n{y.replace('_', ' ')} ~ {x.replace('_', ' ')}^p"
        + (f"; at {chosen}" if chosen else ""),
        fontsize="medium",
    )
    return fig


def _noisy(ds) -> bool:
    """Whether the curve's loop has measurement noise (its slope along Ts is then not the dilation's)."""
    if "noise" in ds.coords and ds["noise"].ndim == 0:
        return float(ds["noise"].values) > 0
    value = ds.attrs.get("implementation_noise")
    try:
        return value is not None and float(np.max(np.asarray(value, float))) > 0
    except (TypeError, ValueError):
        return False


def _predicted(ds, along):
    """The dataset's ``..._predicted`` exponent if written, else from the law rebuilt from the dataset."""
    name = scaling.exponent_name("ultimate_bound", along) + "_predicted"
    if name in ds:
        values = np.asarray(ds[name].values, float).ravel()
        return float(values[0]) if values.size else None
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a law that cannot be rebuilt: no predicted slope drawn
        found = _data.law_from_dataset(ds)
    if found is None:
        return None
    law_class, parameters = found
    try:
        law = law_class(**parameters)
    except (TypeError, ValueError):  # a law parameter still swept along the curve
        return None
    kind = str(ds.attrs.get("implementation_noise_kind", "uniform"))
    norm = str(ds.attrs.get("norm", "homogeneous"))
    value = np.asarray(scaling.predicted_exponent(law, along, "max" if norm == "max" else "homogeneous", kind))
    return float(value.ravel()[0])


def _format(value):
    try:
        return f"{float(value):.3g}"
    except (TypeError, ValueError):
        return str(value)
