"""Basin map on a 2-D slice of initial states: colour = settling time, other outcomes named."""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from . import _data
from ._style import CATEGORY_COLOURS, SETTLING_CMAP, UNCERTAIN_COLOUR, new_figure

_CATEGORIES = (
    ("not settled", (_data.NOT_SETTLED,)),
    ("chattering", (_data.CHATTERING,)),
    ("diverged", (_data.DIVERGED,)),
    ("in tol, not at origin", (_data.IN_TOL,)),
    ("boundary", (_data.BOUNDARY,)),
)


def _states(ds, x, y):
    dims = _data.ic_dims(ds)
    if ds.attrs.get("ic_kind") == "grid":
        grid = [d for d in dims if d != "state"]
        if len(grid) != 2:
            raise ValueError(f"basin map needs a 2-D grid of initial states; initial-condition dims are {grid}")
        x, y = x or grid[0], y or grid[1]
        if {x, y} != set(grid):
            raise ValueError(f"basin map: x and y must be the grid dims {grid}, got {x!r}, {y!r}")
        return "grid", x, y
    _data.require(ds, "initial_state")
    names = [str(s) for s in ds["state"].values]
    if len(names) < 2:
        raise ValueError(
            f"basin map needs two state components; this system has {len(names)} ({names[0]}): "
            "plot kind 'fraction' or 'settling' instead"
        )
    if x is None or y is None:
        # the two states that vary most across the samples
        spread = ds["initial_state"].std([d for d in ds["initial_state"].dims if d != "state"]).values
        order = [names[i] for i in np.argsort(-spread)]
        x, y = x or order[0], y or next(n for n in order if n != (x or order[0]))
    for name in (x, y):
        if name not in names:
            raise ValueError(f"basin map: state {name!r} not in the dataset's states {names}")
    return "scatter", x, y


def basin_map(ds, *, x=None, y=None, sel=None, fig=None):
    """Basin map: settling time in colour; not settled, chattering, diverged, in tol (not at the origin by the
    horizon: no arrival time, so no colour of the settling scale), boundary (arrives, settling period
    undecided between two candidates) and uncertain marked.

    Args:
        ds: a sweep dataset (``docs/DATASET.md``). A grid of initial states gives a
            ``pcolormesh``; samples or rays give a scatter of two initial-state components.
        x, y: the states on the axes (default: the grid dims, or the two that vary most).
        sel: ``{parameter: value}`` for swept parameters (others take their first value;
            the title says which).
        fig: an existing figure to draw on (default: a new one).

    Returns:
        The ``matplotlib.figure.Figure``.
    """
    mode, x, y = _states(ds, x, y)
    ds, chosen = _data.select(ds, keep=[], selection=sel)
    _data.require(ds, "settling_time", "status")
    fig = fig or new_figure()
    ax = fig.add_subplot()
    status = ds["status"]
    settled = status == _data.SETTLED
    settling = ds["settling_time"].where(settled & np.isfinite(ds["settling_time"]))
    finite = settling.values[np.isfinite(settling.values)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if vmax <= vmin:
        vmax = vmin + 1.0
    category = xr_category(status)
    if "sampled" in ds:  # sequential sampling: states this point did not run are neither drawn nor counted
        category = category.where(ds["sampled"] == 1, -1)
    uncertain = (ds["certified"] == 0) if "certified" in ds else None
    handles = []
    if mode == "grid":
        xs, ys = ds[x].values, ds[y].values
        image = ax.pcolormesh(
            xs, ys, settling.transpose(y, x).values, cmap=SETTLING_CMAP, vmin=vmin, vmax=vmax, shading="nearest"
        )
        codes = category.transpose(y, x).values.astype(float)
        codes[codes == 0] = np.nan
        ax.pcolormesh(
            xs,
            ys,
            codes,
            cmap=ListedColormap([CATEGORY_COLOURS[name] for name, _ in _CATEGORIES]),
            vmin=0.5,
            vmax=len(_CATEGORIES) + 0.5,
            shading="nearest",
        )
        if uncertain is not None:
            gx, gy = np.meshgrid(xs, ys)
            mask = uncertain.transpose(y, x).values
            ax.plot(gx[mask], gy[mask], "x", color=UNCERTAIN_COLOUR, ms=4, mew=1.0, ls="none")
        if "refinement_level" in ds:  # adaptive refinement: where each level begins, as thin contours
            level = ds["refinement_level"].transpose(y, x).values
            top = int(level.max())
            if top > 0:
                ax.contour(xs, ys, level, levels=np.arange(top) + 0.5, colors="0.35", linewidths=0.4)
                handles.append(
                    Line2D(
                        [],
                        [],
                        color="0.35",
                        lw=0.6,
                        label=f"refinement levels 0-{top} ({int(ds.attrs.get('n_simulated', 0))} simulated)",
                    )
                )
        ax.set_xlim(_edges(xs)), ax.set_ylim(_edges(ys))
    else:
        px = ds["initial_state"].sel(state=x).values.ravel()
        py = ds["initial_state"].sel(state=y).values.ravel()
        codes = category.values.ravel()

        image = ax.scatter(
            px[codes == 0],
            py[codes == 0],
            c=settling.values.ravel()[codes == 0],
            cmap=SETTLING_CMAP,
            vmin=vmin,
            vmax=vmax,
            s=9,
        )
        for index, (name, _) in enumerate(_CATEGORIES, start=1):
            ax.scatter(px[codes == index], py[codes == index], color=CATEGORY_COLOURS[name], s=9)
        if uncertain is not None:
            mask = uncertain.values.ravel()
            ax.plot(px[mask], py[mask], "x", color=UNCERTAIN_COLOUR, ms=4, ls="none")
    present = category.values
    for index, (name, _) in enumerate(_CATEGORIES, start=1):
        count = int((present == index).sum())
        if count:
            handles.append(Patch(color=CATEGORY_COLOURS[name], label=f"{name} ({count})"))
    if uncertain is not None and int(uncertain.sum()):
        handles.append(
            Line2D(
                [],
                [],
                marker="x",
                color=UNCERTAIN_COLOUR,
                ls="none",
                label=f"uncertain: fails dt/2 check ({int(uncertain.sum())})",
            )
        )
    colorbar = fig.colorbar(image, ax=ax)
    colorbar.set_label(_settling_label(ds))
    ax.set_xlabel(_state_label(ds, x, mode))
    ax.set_ylabel(_state_label(ds, y, mode))
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize="small", framealpha=0.85)
    n_settled = int((present == 0).sum())
    title = ds.attrs.get("title") or f"{ds.attrs.get('law', '')} basin map"
    n_arrived = n_settled + int((present == len(_CATEGORIES)).sum())  # settled and boundary arrive
    subtitle = f"arrived {n_arrived}/{int((present >= 0).sum())}" + (f"; at {chosen}" if chosen else "")
    ax.set_title(f"{textwrap.fill(title, 70)}\n{subtitle}", fontsize="medium")
    return fig


def _state_label(ds, name, mode):
    if mode == "grid":
        return _data.axis_label(ds, name)
    units = ds["initial_state"].attrs.get("units", "1")
    return f"initial {name} [{units}]"


def _settling_label(ds):
    units = ds["settling_time"].attrs.get("units", "s")
    return f"settling time [{units}]"


def xr_category(status):
    """0 settled, then the categories in legend order (1 not settled … 5 boundary), as an int array."""
    codes = np.zeros(status.shape, dtype=int)
    for index, (_, values) in enumerate(_CATEGORIES, start=1):
        codes[np.isin(status.values, values)] = index
    return status.copy(data=codes)


def _edges(values):
    values = np.asarray(values, dtype=float)
    step = np.min(np.diff(values)) if values.size > 1 else 1.0
    return values[0] - step / 2, values[-1] + step / 2
