"""Basin fraction over two swept parameters, with its confidence and the theorem's boundary."""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.lines import Line2D

from . import _data
from ._style import THEORY_COLOUR, new_figure
from .settling import _is_log_spaced

#: top of the interval-width colour scale unless a width exceeds it: about the widest 95% Wilson
#: interval of 64 samples (0.24 at p = 1/2), so that a uniform small width is not drawn black
WIDTH_SCALE = 0.25


def basin_fraction_map(ds, *, x=None, y=None, sel=None, annotate=None, measure="basin", fig=None):
    """Heatmap of the basin fraction over two swept parameters, next to its 95% interval width.

    The sufficient-condition boundary of the law's theorem (for example k3 = h(l, κ2, ν, k2)
    for the unicycle, k4 = 2^{−2κ2} k3^{1/(1+κ2)} for the slider) is drawn on both panels
    as the zero level of lhs − rhs of each condition that changes verdict across the plane,
    evaluated on a fine grid by the law's own ``theory()`` (which calls ``stabjax.h``,
    ``stabjax.g``, ``stabjax.slider_k4_bound``). Without a rebuildable law it falls back to
    the dataset's ``theory_holds`` at the swept points.

    Args:
        ds: a sweep dataset with at least two swept parameters.
        x, y: the parameters on the axes (default: the first two swept).
        sel: values for the other swept parameters (default: their first values).
        annotate: write each cell's fraction in it (default: when the grid has ≤ 100 cells).
        measure: ``"basin"`` (converged by the simulation horizon) or ``"settled_by_horizon"``
            (settling time at most the dataset's ``settled_by_horizon``: T for the unicycle's
            thm:unicycle_LFTS_1, 2T for the slider).
        fig: an existing figure (default: a new one).
    """
    if measure not in _data.FRACTION_MEASURES:
        raise ValueError(f"measure must be one of {sorted(_data.FRACTION_MEASURES)}, got {measure!r}")
    measure_of, measure_label = _data.FRACTION_MEASURES[measure]
    swept = _data.swept_dims(ds)
    if len(swept) < 2:
        raise ValueError(f"basin-fraction map needs two swept parameters; this dataset sweeps {swept}")
    x = x or next(d for d in swept if d != y)
    y = y or next(d for d in swept if d != x)
    for name in (x, y):
        if name not in swept:
            raise ValueError(f"basin-fraction map: {name!r} is not swept; swept parameters are {swept}")
    if x == y:
        raise ValueError(f"basin-fraction map: x and y must differ, both are {x!r}")
    ds, chosen = _data.select(ds, keep=[x, y], selection=sel)
    fraction, lower, upper = (v.transpose(y, x) for v in measure_of(ds))
    if measure == "settled_by_horizon":
        measure_label += f" ({_horizon_text(ds)})"
    xs, ys = np.asarray(ds[x].values, float), np.asarray(ds[y].values, float)
    fig = fig or new_figure(11.0, 4.6)
    ax_fraction, ax_width = fig.subplots(1, 2, sharex=True, sharey=True)
    log_x, log_y = _is_log_spaced(xs), _is_log_spaced(ys)
    # explicit cell edges: geometric midpoints on log axes, so each cell is centred on its value
    x_edges, y_edges = _edges(xs, log_x), _edges(ys, log_y)
    image = ax_fraction.pcolormesh(x_edges, y_edges, fraction.values, cmap="magma", vmin=0, vmax=1)
    fig.colorbar(image, ax=ax_fraction).set_label(f"{measure_label} [1]")
    width = upper.values - lower.values
    image = ax_width.pcolormesh(
        x_edges, y_edges, width, cmap="Greys", vmin=0, vmax=max(float(np.nanmax(width)), WIDTH_SCALE)
    )
    fig.colorbar(image, ax=ax_width).set_label("width of 95% Wilson interval [1]")
    if annotate is None:
        annotate = xs.size * ys.size <= 100
    if annotate:
        # a cell narrower than about four characters (k3 = 1000 next to 1200 on a log axis) gets
        # its number written upwards, so that neighbouring numbers do not run into each other
        narrow = _nearest_neighbour_share(xs, x_edges, log_x) < 0.055
        for j, yv in enumerate(ys):
            for i, xv in enumerate(xs):
                value = fraction.values[j, i]
                ax_fraction.text(
                    xv,
                    yv,
                    f"{value:.2f}",
                    ha="center",
                    va="center",
                    fontsize=6,
                    rotation=90 if narrow[i] else 0,
                    color="black" if value > 0.5 else "white",
                )
    handles = _draw_boundary((ax_fraction, ax_width), ds, x, y, xs, ys, log_x, log_y)
    for ax in (ax_fraction, ax_width):
        ax.set_xlabel(_data.axis_label(ds, x))
        ax.set_ylabel(_data.axis_label(ds, y))
        if log_x:
            ax.set_xscale("log")
        if log_y:
            ax.set_yscale("log")
        ax.set_xlim(_span(xs, log_x))
        ax.set_ylim(_span(ys, log_y))
    if handles:
        ax_fraction.legend(handles=handles, fontsize="small", loc="upper left", framealpha=0.85)
    counts = np.asarray(_data.sampled_count(ds))
    n_ic = (
        f"{int(counts.min())}-{int(counts.max())} initial states per cell (sampled to a 95% half-width of "
        f"{ds.attrs['basin_halfwidth']:g})"
        if "n_sampled" in ds
        else f"{int(counts)} initial states per cell"
    )
    title = ds.attrs.get("title") or f"{ds.attrs.get('law', '')} basin fraction"
    fig.suptitle(
        textwrap.fill(f"{title}: {measure_label} over {n_ic}", 110) + (f"\nat {chosen}" if chosen else ""),
        fontsize="medium",
    )
    ax_fraction.set_title(measure_label, fontsize="small")
    ax_width.set_title("confidence: 95% interval width", fontsize="small")
    return fig


def _horizon_text(ds):
    """'t <= T' style text of the settled-by horizon (its ``horizon`` attribute, else seconds)."""
    described = ds["settled_by_horizon_fraction"].attrs.get("horizon") if "settled_by_horizon_fraction" in ds else None
    if described:
        return f"by {described}"
    if "settled_by_horizon" in ds:
        return f"by t = {float(np.max(ds['settled_by_horizon'])):g} s"
    return "by the horizon"


def _draw_boundary(axes, ds, x, y, xs, ys, log_x, log_y):
    fine_x = _fine(xs, log_x)
    fine_y = _fine(ys, log_y)
    from .settling import chosen_fixed

    report = _data.theory_on_grid(ds, {x: fine_x, y: fine_y}, chosen_fixed(ds, x))
    if report is None:
        # the law is undefined half a cell beyond the swept values (κ2 = -0.25 for the unicycle
        # at ν = 0.5): draw the exact boundary over the swept range itself
        fine_x, fine_y = _fine(xs, log_x, beyond=False), _fine(ys, log_y, beyond=False)
        report = _data.theory_on_grid(ds, {x: fine_x, y: fine_y}, chosen_fixed(ds, x))
    handles = []
    if report is not None:
        shape = (fine_x.size, fine_y.size)
        styles = ["-", "--", ":", "-."]
        for index, (condition, margin) in enumerate(_data.varying_conditions(report, shape)):
            style = styles[index % len(styles)]
            for ax in axes:
                ax.contour(
                    fine_x, fine_y, margin.T, levels=[0.0], colors=[THEORY_COLOUR], linewidths=1.8, linestyles=[style]
                )
            handles.append(
                Line2D(
                    [],
                    [],
                    color=THEORY_COLOUR,
                    ls=style,
                    lw=1.8,
                    label=f"{condition.lhs_name} = {condition.rhs_name} ({condition.label})",
                )
            )
        holds = _data.holds_on_grid(report, shape)
        if holds.any() and not holds.all():
            for ax in axes:
                region = ax.contourf(
                    fine_x, fine_y, holds.T.astype(float), levels=[0.5, 1.5], colors="none", hatches=["//"]
                )
                if hasattr(region, "set_hatchcolor"):
                    region.set_hatchcolor("0.55")  # visible on black and on pale cells
            handles.append(_hatch_handle())
        return handles
    if "theory_holds" in ds:
        holds = ds["theory_holds"].transpose(y, x).values == 1
        if holds.any() and not holds.all():
            for ax in axes:
                ax.contour(xs, ys, holds.astype(float), levels=[0.5], colors=[THEORY_COLOUR], linewidths=1.8)
            handles.append(
                Line2D([], [], color=THEORY_COLOUR, lw=1.8, label="sufficient condition boundary (grid points)")
            )
    return handles


def _hatch_handle():
    from matplotlib.patches import Patch

    return Patch(facecolor="none", edgecolor="0.55", hatch="//", label="theorem's conditions hold")


def _fine(values, log, beyond=True):
    """400 points across the drawn span (half a cell beyond the swept values unless not
    ``beyond``), kept positive."""
    low, high = _span(values, log) if beyond else (float(np.min(values)), float(np.max(values)))
    if np.all(values > 0):
        low = max(low, values.min() / 2)
    return np.geomspace(low, high, 400) if log else np.linspace(low, high, 400)


def _edges(values, log):
    """Cell edges around ``values``: midpoints (geometric when ``log``), extended half a cell."""
    if values.size < 2:
        return np.array([values[0] - 0.5, values[0] + 0.5])
    if log:
        return np.exp(_edges(np.log(values), False))
    mid = (values[1:] + values[:-1]) / 2
    return np.concatenate([[2 * values[0] - mid[0]], mid, [2 * values[-1] - mid[-1]]])


def _nearest_neighbour_share(values, edges, log):
    """Distance from each cell centre to the nearest other centre, as a share of the axis."""
    to_axis = np.log if log else (lambda v: np.asarray(v, float))
    centres, edges = to_axis(values), to_axis(edges)
    if centres.size < 2:
        return np.ones(centres.size)
    gaps = np.diff(centres)
    nearest = np.minimum(np.concatenate([[np.inf], gaps]), np.concatenate([gaps, [np.inf]]))
    return nearest / (edges[-1] - edges[0])


def _span(values, log):
    edges = _edges(values, log)
    return edges[0], edges[-1]
