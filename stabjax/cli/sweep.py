"""``stabjax sweep SPEC -o OUT``: run a sweep spec file, resumably, and write the dataset."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import click

from ._errors import translate_errors


def _check_output_folder(output: Path) -> None:
    """The output's folder can be created and written (``-o /proc/x.nc``): said before any work.

    Probed with a temporary file of our own in that folder (removed at once).
    """
    import tempfile

    folder = output.resolve().parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".stabjax-probe-"):
            pass
    except OSError as error:
        raise click.BadParameter(f"{output}: cannot write in {folder} ({error.strerror or error})",
                                 param_hint="-o/--output") from None


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "output", type=click.Path(), default=None,
              help="Output file: NetCDF (default, results/<spec name>.nc) or Zarr when it ends in .zarr.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary.")
@click.option("--restart", is_flag=True, help="Discard an unfinished run in OUT.partial/ instead of resuming it (needed when the "
                   "spec or the stabjax source changed since it started).")
@click.option("--check", is_flag=True, help="Only validate the spec and print the plan.")
@click.option("--overwrite", is_flag=True, help="Replace OUT if it exists and is a stabjax result (never another file).")
@translate_errors
def command(spec, output, quiet, restart, check, overwrite):
    """Run every parameter point × initial condition of the sweep described in SPEC.

    SPEC is a TOML file (see docs/sweeps.md and the examples in sweeps/). Results are
    computed in chunks kept in OUT.partial/; interrupt the run (Ctrl-C, kill) and run the
    same command again to continue from the finished chunks. The final file is written
    under a temporary name and renamed when complete. Exit status 2 on a bad spec.
    """
    from .. import sweep as sweep_lib

    loaded = sweep_lib.load_spec(spec)
    plan = sweep_lib.plan_sweep(loaded)
    output = Path(output) if output else Path("results") / (Path(spec).stem + ".nc")
    if check:
        click.echo(f"{spec}: valid; {len(plan.chunks)} chunks, {plan.n_trajectories} trajectories "
                   f"({sum(law.n_points for law in plan.laws)} parameter points x {len(plan.initial_conditions.x0)} "
                   "initial conditions)")
        return
    sweep_lib.check_output(output, overwrite)  # before any work
    _check_output_folder(output)
    partial = sweep_lib.partial_path(output)
    resuming = partial.exists() and not restart
    show = not quiet and sys.stderr.isatty()
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(total=plan.n_trajectories, unit="traj", desc=Path(spec).stem, file=sys.stderr,
                   dynamic_ncols=True)

    def progress(done, total):
        if bar is not None:
            bar.update(done - bar.n)

    try:
        with warnings.catch_warnings():
            if quiet:
                warnings.simplefilter("ignore")
            dataset = sweep_lib.sweep_to_file(loaded, output, progress=progress, restart=restart, overwrite=overwrite)
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        click.echo(f"\ninterrupted: finished chunks are kept in {partial}/; run the same command "
                   "again to resume", err=True)
        sys.exit(130)
    if bar is not None:
        bar.close()
    if not quiet:
        fraction = dataset["basin_fraction"]
        verb = "resumed and wrote" if resuming else "wrote"
        click.echo(f"{verb} {output}: {plan.n_trajectories} trajectories, basin fraction "
                   f"{float(fraction.min()):.3g} .. {float(fraction.max()):.3g} over "
                   f"{fraction.size} parameter point(s)")
