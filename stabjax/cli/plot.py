"""``stabjax plot RESULT -o FILE``: draw a sweep result (``docs/DATASET.md``)."""

from __future__ import annotations

import os

import click

from ..output_files import check_output, is_stabjax_figure
from ._errors import translate_errors


def open_dataset(path):
    """Open a sweep result (``stabjax.sweep.open_result``: a clear error naming a file that is not one)."""
    from ..sweep import open_result

    return open_result(path)


@click.command()
@click.argument("result", type=click.Path(dir_okay=True))
@click.option(
    "--kind",
    type=click.Choice(["basin", "settling", "fraction", "scaling", "pareto"]),
    default=None,
    help="Plot kind (default: chosen from the dataset's dimensions).",
)
@click.option(
    "--sel",
    "selection",
    multiple=True,
    metavar="NAME=VALUE",
    help="Fix a swept parameter not on the axes (repeatable; default: its first value).",
)
@click.option(
    "-x",
    "x",
    default=None,
    help="Quantity on the x axis (a state for basin, a parameter for settling and fraction, sample_period or "
    "noise for scaling, a control metric for pareto).",
)
@click.option(
    "-y",
    "y",
    default=None,
    help="Quantity on the y axis (basin and fraction; the loop metric for scaling, the time for pareto).",
)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Output file: .png, .pdf or .svg.")
@click.option("--dpi", default=150, show_default=True, type=click.IntRange(30, 1200))
@click.option(
    "--overwrite", is_flag=True, help="Replace the output file if it exists and stabjax wrote it (never another file)."
)
@translate_errors
def command(result, kind, selection, x, y, output, dpi, overwrite):
    """Draw the sweep result RESULT (NetCDF or Zarr) into a PNG, PDF or SVG file."""
    from .. import plots
    from ..plots._data import parse_selection

    if os.path.splitext(output)[1].lower() not in plots._style.FORMATS:
        raise click.BadParameter("extension must be .png, .pdf or .svg", param_hint="-o/--output")
    sel = parse_selection(selection)
    replace = "stabjax" if overwrite else "never"
    check_output(output, overwrite, is_stabjax_figure, "figure")  # before any work
    ds = open_dataset(result)
    kind = kind or plots.choose_kind(ds)
    options = {}
    if kind == "settling":
        if y is not None:
            raise ValueError("-y: the settling plot has the settling time on its y axis")
        options["parameter"] = x
    elif kind in ("scaling", "pareto"):
        options.update({k: v for k, v in (("x", x), ("y", y)) if v is not None})
    else:
        options.update(x=x, y=y)
    fig = plots.plot(ds, kind, sel=sel, **options)
    plots.save_figure(fig, output, dpi=dpi, replace=replace)
    click.echo(f"{kind} plot of {result} -> {output}")
