"""Settling time against peak control over the gains: what each gain point costs, and the front.

Each swept parameter point is one marker at (median peak control, median settling time) over its
initial conditions; the points no other point beats in both (the Pareto front: smaller time and
smaller peak control) are joined and labelled with their gains.
"""

from __future__ import annotations

import textwrap

import numpy as np

from . import _data
from ._style import new_figure
from .scaling import point_median


def pareto_front(cost, time) -> np.ndarray:
    """Indices of the points no other point dominates (≤ in both, < in one), by increasing cost.

    Args:
        cost: one value per point (e.g. the peak control).
        time: one value per point (e.g. the settling time); non-finite points are left out.
    """
    cost, time = np.asarray(cost, float).ravel(), np.asarray(time, float).ravel()
    finite = np.flatnonzero(np.isfinite(cost) & np.isfinite(time))
    order = finite[np.lexsort((time[finite], cost[finite]))]
    front, best = [], np.inf
    for index in order:
        if time[index] < best:
            front.append(index)
            best = time[index]
    return np.asarray(front, dtype=int)


def pareto_plot(ds, *, x="peak_control", y=None, sel=None, fig=None):
    """Median ``y`` (settling time) against median ``x`` (peak control), one marker per gain point.

    Args:
        ds: a sweep dataset with at least one swept parameter.
        x: the per-trajectory control metric on the x axis (``peak_control``, ``control_effort``,
            ``control_variation``).
        y: the time on the y axis: ``practical_settling_time`` where the dataset has an implementation
            (a sampled loop ends in a cycle, not at the origin), else ``settling_time``.
        sel: values of swept dimensions to hold fixed (default: every swept dimension is a gain axis).
        fig: an existing figure (default: a new one).
    """
    if not _data.parameter_dims(ds):
        raise ValueError("pareto plot needs swept gains; this dataset sweeps none")
    if y is None:
        implemented = any(str(k).startswith("implementation_") for k in ds.attrs)
        y = "practical_settling_time" if implemented and "practical_settling_time" in ds else "settling_time"
    gains = [d for d in _data.parameter_dims(ds) if d not in (sel or {})]
    ds, chosen = _data.select(ds, keep=gains, selection=sel)
    cost = point_median(ds, x).transpose(*gains)
    time = point_median(ds, y).transpose(*gains)
    cost_values, time_values = np.asarray(cost.values, float).ravel(), np.asarray(time.values, float).ravel()
    grid = np.stack(np.meshgrid(*[ds[g].values for g in gains], indexing="ij"), axis=-1).reshape(-1, len(gains))
    fig = fig or new_figure()
    ax = fig.add_subplot()
    colour_by = gains[0]
    colours = np.asarray(ds[colour_by].values)
    colour_index = np.searchsorted(np.unique(colours), grid[:, 0]) if colours.dtype.kind in "fi" else None
    scatter = ax.scatter(
        cost_values, time_values, c=colour_index if colour_index is not None else "C0", cmap="viridis", s=22, zorder=2
    )
    front = pareto_front(cost_values, time_values)
    if front.size:
        ax.plot(cost_values[front], time_values[front], "-", color="0.3", lw=1, zorder=1, label="Pareto front")
        for index in front:
            text = ", ".join(f"{_data.symbol(g)}={_format(v)}" for g, v in zip(gains, grid[index], strict=True))
            ax.annotate(
                text,
                (cost_values[index], time_values[index]),
                xytext=(4, 3),
                textcoords="offset points",
                fontsize="x-small",
            )
    if colour_index is not None and np.unique(colours).size > 1:
        bar = fig.colorbar(scatter, ax=ax, ticks=range(np.unique(colours).size))
        bar.ax.set_yticklabels([_format(v) for v in np.unique(colours)])
        bar.set_label(_data.axis_label(ds, colour_by))
    if np.all(cost_values[np.isfinite(cost_values)] > 0):
        ax.set_xscale("log")
    ax.set_xlabel(f"median {x.replace('_', ' ')} [{ds[x].attrs.get('units', '1')}]")
    ax.set_ylabel(f"median {y.replace('_', ' ')} [{ds[y].attrs.get('units', 's')}]")
    ax.legend(fontsize="small", loc="best")
    title = ds.attrs.get("title") or f"{ds.attrs.get('law', '')}: time against control"
    ax.set_title(
        f"{textwrap.fill(title, 70)}\nover {' × '.join(gains)}" + (f"; at {chosen}" if chosen else ""),
        fontsize="medium",
    )
    return fig


def _format(value):
    try:
        return f"{float(value):.3g}"
    except (TypeError, ValueError):
        return str(value)
