"""Shared figure conventions: headless figures, status colours, saving."""

from __future__ import annotations

import os

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

#: colours of the outcome categories (colour-blind-safe greys and reds, away from viridis)
CATEGORY_COLOURS = {
    "not settled": "#b0b0b0",
    "chattering": "#7570b3",
    "diverged": "#d62728",
}
UNCERTAIN_COLOUR = "#ff7f0e"
THEORY_COLOUR = "#2ca02c"
SETTLING_CMAP = "viridis"
FORMATS = (".png", ".pdf", ".svg")


def new_figure(width=6.4, height=4.8) -> Figure:
    """A figure on an Agg canvas, not attached to pyplot (no global state, no display needed)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path, dpi=150) -> str:
    """Write ``fig`` as PNG, PDF or SVG, chosen by the file name's extension."""
    path = os.fspath(path)
    extension = os.path.splitext(path)[1].lower()
    if extension not in FORMATS:
        raise ValueError(f"output file {path!r}: extension must be one of {', '.join(FORMATS)}")
    directory = os.path.dirname(path)
    if directory:
        os.makedirs(directory, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
