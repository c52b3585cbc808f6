"""Settling time against one swept parameter: median, a quantile band, the theorem's region."""

from __future__ import annotations

import numpy as np

from . import _data
from ._style import THEORY_COLOUR, new_figure


def settling_quantiles(ds, parameter, quantiles=(0.1, 0.5, 0.9)):
    """Quantiles of the settling time over converged initial states, per value of ``parameter``.

    Returns an array of shape ``(len(quantiles), len(ds[parameter]))`` (NaN where nothing
    converged) and the number of converged points per value.
    """
    _data.require(ds, "settling_time")
    settling = ds["settling_time"]
    if "converged" in ds:
        settling = settling.where(ds["converged"] == 1)
    settling = settling.where(np.isfinite(settling))
    flat = settling.transpose(parameter, ...).values.reshape(ds.sizes[parameter], -1)
    counts = np.isfinite(flat).sum(axis=1)
    out = np.full((len(quantiles), flat.shape[0]), np.nan)
    for row, count in enumerate(counts):
        if count:
            out[:, row] = np.quantile(flat[row][np.isfinite(flat[row])], quantiles)
    return out, counts


def settling_curve(ds, *, parameter=None, sel=None, band=(0.1, 0.9), fig=None):
    """Median settling time against ``parameter`` with a quantile band (over converged points).

    The region of ``parameter`` where every checkable hypothesis of the theorem holds is
    shaded: from the law rebuilt on a fine grid when possible (its exact boundary), else
    from the dataset's ``theory_holds`` at the swept values. A second axis shows the
    fraction of initial states that converged (the median alone hides failures).

    Args:
        ds: a sweep dataset with at least one swept parameter.
        parameter: the swept parameter on the x axis (default: the first swept one).
        sel: values for the other swept parameters (default: their first values).
        band: the lower and upper quantile of the shaded band.
        fig: an existing figure (default: a new one).
    """
    swept = _data.swept_dims(ds)
    if not swept:
        raise ValueError("settling plot needs a swept parameter; this dataset sweeps none")
    parameter = parameter or swept[0]
    if parameter not in swept:
        raise ValueError(f"settling plot: {parameter!r} is not swept; swept parameters are {swept}")
    if not 0 < band[0] < 0.5 < band[1] < 1:
        raise ValueError(f"band must be two quantiles around the median, got {band}")
    compare = "law" in ds.dims and "law" not in (sel or {})
    ds, chosen = _data.select(ds, keep=[parameter] + (["law"] if compare else []), selection=sel)
    values = np.asarray(ds[parameter].values, dtype=float)
    fig = fig or new_figure()
    ax = fig.add_subplot()
    if compare:
        return _compare_laws(fig, ax, ds, parameter, values, band, chosen)
    (low, median, high), counts = settling_quantiles(ds, parameter, (band[0], 0.5, band[1]))
    _shade_theory(ax, ds, parameter, values, chosen_fixed(ds, parameter))
    ax.fill_between(values, low, high, color="C0", alpha=0.25, lw=0, label=f"{band[0]:.0%}–{band[1]:.0%} quantiles")
    ax.plot(values, median, "o-", color="C0", ms=3, label="median (converged points)")
    ax.set_xlabel(_data.axis_label(ds, parameter))
    ax.set_ylabel(f"settling time [{ds['settling_time'].attrs.get('units', 's')}]")
    if _is_log_spaced(values):
        ax.set_xscale("log")
    total = int(np.prod([ds.sizes[d] for d in _data.ic_dims(ds)]))
    twin = ax.twinx()
    twin.plot(values, counts / total, "--", color="0.35", lw=1, label="fraction converged")
    twin.set_ylabel("fraction converged [1]")
    twin.set_ylim(-0.02, 1.05)
    handles = ax.get_legend_handles_labels()
    handles_twin = twin.get_legend_handles_labels()
    ax.legend(handles[0] + handles_twin[0], handles[1] + handles_twin[1], fontsize="small", loc="best")
    title = ds.attrs.get("title") or f"{ds.attrs.get('law', '')} settling time"
    ax.set_title(f"{title}\n{total} initial states per point" + (f"; at {chosen}" if chosen else ""), fontsize="medium")
    return fig


def _compare_laws(fig, ax, ds, parameter, values, band, chosen):
    """One median and band per law; below them, a bar per law where its theorem holds."""
    laws = [str(v) for v in ds["law"].values]
    total = int(np.prod([ds.sizes[d] for d in _data.ic_dims(ds)]))
    twin = ax.twinx()
    for index, law in enumerate(laws):
        one = ds.isel(law=index)
        colour = f"C{index}"
        (low, median, high), counts = settling_quantiles(one, parameter, (band[0], 0.5, band[1]))
        ax.fill_between(values, low, high, color=colour, alpha=0.18, lw=0)
        ax.plot(values, median, "o-", color=colour, ms=3, label=f"{law}: median")
        twin.plot(values, counts / total, "--", color=colour, lw=1)
        if "theory_holds" in one:
            holds = np.asarray(one["theory_holds"].values == 1).ravel()
            edges = _cell_edges(values)
            for start, stop in _runs(holds):
                ax.axvspan(
                    edges[start],
                    edges[stop + 1],
                    ymin=0.01 + 0.025 * index,
                    ymax=0.03 + 0.025 * index,
                    color=colour,
                    lw=0,
                )
    ax.plot([], [], "--", color="0.35", label="fraction converged (right axis)")
    ax.fill_between([], [], [], color="0.5", alpha=0.3, label=f"{band[0]:.0%}–{band[1]:.0%} quantiles")
    ax.plot([], [], "s", color="0.3", label="bars at bottom: the law's theorem holds")
    ax.set_xlabel(_data.axis_label(ds, parameter))
    ax.set_ylabel(f"settling time [{ds['settling_time'].attrs.get('units', 's')}]")
    if _is_log_spaced(values):
        ax.set_xscale("log")
    twin.set_ylabel("fraction converged [1]")
    twin.set_ylim(-0.02, 1.05)
    ax.legend(fontsize="small", loc="best")
    title = ds.attrs.get("title") or "laws compared"
    ax.set_title(f"{title}\n{total} initial states per point" + (f"; at {chosen}" if chosen else ""), fontsize="medium")
    return fig


def chosen_fixed(ds, parameter):
    """The values the selection fixed (scalar swept coords left on ``ds``)."""
    return {d: float(ds[d].values) for d in ds.coords if ds[d].ndim == 0 and int(ds[d].attrs.get("swept", 0))}


def _shade_theory(ax, ds, parameter, values, fixed):
    fine = (
        np.geomspace(values.min(), values.max(), 2001)
        if _is_log_spaced(values)
        else np.linspace(values.min(), values.max(), 2001)
    )
    report = _data.theory_on_grid(ds, {parameter: fine}, fixed)
    label = "theorem's sufficient condition holds"
    if report is not None:
        holds = _data.holds_on_grid(report, fine.shape)
        for start, stop in _runs(holds):
            ax.axvspan(
                fine[start],
                fine[stop],
                facecolor="none",
                edgecolor=THEORY_COLOUR,
                hatch="\\\\",
                alpha=0.5,
                lw=0,
                label=label,
            )
            label = None
        for condition, margin in _data.varying_conditions(report, fine.shape):
            crossing = np.flatnonzero(np.diff(np.sign(margin)) != 0)
            for index in crossing:
                ax.axvline(fine[index], color=THEORY_COLOUR, lw=1)
                ax.annotate(
                    f"{condition.lhs_name} {condition.relation} {condition.rhs_name}",
                    (fine[index], 1.0),
                    xycoords=("data", "axes fraction"),
                    xytext=(3, -12),
                    textcoords="offset points",
                    fontsize="small",
                    color=THEORY_COLOUR,
                )
        return
    if "theory_holds" not in ds:
        return
    holds = np.asarray(ds["theory_holds"].values == 1).ravel()
    edges = _cell_edges(values)
    for start, stop in _runs(holds):
        ax.axvspan(
            edges[start],
            edges[stop + 1],
            facecolor="none",
            edgecolor=THEORY_COLOUR,
            hatch="\\\\",
            alpha=0.5,
            lw=0,
            label=label,
        )
        label = None


def _runs(mask):
    """``(start, stop)`` index pairs of the runs of True in a 1-D mask (inclusive)."""
    mask = np.asarray(mask, dtype=bool)
    padded = np.concatenate([[False], mask, [False]]).astype(int)
    changes = np.flatnonzero(np.diff(padded))
    return [(a, b - 1) for a, b in zip(changes[::2], changes[1::2], strict=False)]


def _cell_edges(values):
    mid = (values[1:] + values[:-1]) / 2
    first = values[0] - (mid[0] - values[0]) if values.size > 1 else values[0] - 0.5
    last = values[-1] + (values[-1] - mid[-1]) if values.size > 1 else values[-1] + 0.5
    return np.concatenate([[first], mid, [last]])


def _is_log_spaced(values):
    values = np.asarray(values, dtype=float)
    if values.size < 3 or np.any(values <= 0):
        return False
    ratios = values[1:] / values[:-1]
    if np.allclose(ratios, ratios[0], rtol=1e-3) and ratios[0] > 1.2:
        return True
    # hand-picked values spanning decades (k3 = 5, 50, 250, 1000) read better on a log axis,
    # unless they are evenly spaced
    steps = np.diff(values)
    evenly = np.allclose(steps, steps[0], rtol=1e-3)
    return bool(not evenly and np.all(ratios > 1) and values[-1] / values[0] >= 10)
