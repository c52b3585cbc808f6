"""Figures from sweep datasets (``docs/DATASET.md``) and trajectories (``stabjax.trajectory``).

Every function returns a ``matplotlib.figure.Figure`` built without pyplot (headless,
no global state); :func:`save_figure` writes PNG, PDF or SVG.

Kinds (``stabjax plot OUT --kind ...``):
    ``basin``     :func:`basin_map`, settling time on a 2-D slice of initial states;
    ``settling``  :func:`settling_curve`, settling time against one swept parameter;
    ``fraction``  :func:`basin_fraction_map`, basin fraction over two swept parameters;
    ``scaling``   :func:`scaling_plot`, a loop metric against the sample period or noise, log-log,
                  with the fitted and the predicted exponent;
    ``pareto``    :func:`pareto_plot`, settling time against peak control over the gains;
and :func:`trajectory_plot` for trajectories.
"""

from __future__ import annotations

from . import _data
from ._style import save_figure
from .basin import basin_map
from .gain_plane import basin_fraction_map
from .pareto import pareto_front, pareto_plot
from .scaling import scaling_plot
from .settling import settling_curve, settling_quantiles
from .trajectory import trajectory_plot

KINDS = {
    "basin": basin_map,
    "settling": settling_curve,
    "fraction": basin_fraction_map,
    "scaling": scaling_plot,
    "pareto": pareto_plot,
}


def choose_kind(ds) -> str:
    """The default plot kind for a dataset's dimensions.

    Two or more swept parameters → ``fraction``; otherwise a grid of initial states →
    ``basin``; otherwise one swept parameter → ``settling``; otherwise ``basin`` (scatter).
    """
    swept = _data.swept_dims(ds)
    if "law" in ds.dims and len(swept) == 1:
        return "settling"  # laws compared along one parameter
    if len(swept) >= 2:
        return "fraction"
    if ds.attrs.get("ic_kind") == "grid":
        return "basin"
    if len(swept) == 1:
        return "settling"
    return "basin"


def plot(ds, kind=None, *, sel=None, **options):
    """Draw ``ds`` as ``kind`` (default :func:`choose_kind`); returns the figure."""
    kind = kind or choose_kind(ds)
    if kind not in KINDS:
        raise ValueError(f"unknown plot kind {kind!r}; kinds are {sorted(KINDS)}")
    return KINDS[kind](ds, sel=sel, **options)


__all__ = [
    "KINDS",
    "basin_fraction_map",
    "basin_map",
    "choose_kind",
    "pareto_front",
    "pareto_plot",
    "plot",
    "save_figure",
    "scaling_plot",
    "settling_curve",
    "settling_quantiles",
    "trajectory_plot",
]
