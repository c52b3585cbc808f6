"""Shared figure conventions: headless figures, status colours, saving."""

from __future__ import annotations

import os

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..output_files import figure_metadata, is_stabjax_figure, write_output

#: colours of the outcome categories (colour-blind-safe greys and reds, away from viridis)
CATEGORY_COLOURS = {
    "not settled": "#b0b0b0",
    "chattering": "#7570b3",
    "diverged": "#d62728",
    "in tol, not at origin": "#e7298a",
    "boundary": "#a6761d",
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


#: what an existing file at a figure's path may be, for ``save_figure(replace=...)``
REPLACE = {"any": None, "stabjax": is_stabjax_figure, "never": None}


def save_figure(fig: Figure, path, dpi=150, replace: str = "any") -> str:
    """Write ``fig`` as PNG, PDF or SVG, chosen by the file name's extension.

    Args:
        fig: the figure.
        path: its file; written under a temporary name and renamed, with stabjax's creator metadata
            (``output_files.figure_metadata``); a symbolic link there is refused.
        dpi: resolution of a PNG.
        replace: an existing file at ``path``: ``"any"`` is replaced, ``"stabjax"`` only when stabjax
            wrote it (``stabjax plot --overwrite``), ``"never"`` is refused (``stabjax plot``).

    Returns:
        ``path`` as a string.
    """
    path = os.fspath(path)
    extension = os.path.splitext(path)[1].lower()
    if extension not in FORMATS:
        raise ValueError(f"output file {path!r}: extension must be one of {', '.join(FORMATS)}")
    if replace not in REPLACE:
        raise ValueError(f"replace: one of {', '.join(map(repr, REPLACE))}, got {replace!r}")

    def write(written):
        fig.savefig(written, format=extension[1:], dpi=dpi, metadata=figure_metadata(extension))

    write_output(path, write, overwrite=replace != "never", is_ours=REPLACE[replace], what="figure")
    return path
