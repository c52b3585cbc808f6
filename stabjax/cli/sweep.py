"""``stabjax sweep SPEC -o OUT``: run a sweep spec file, resumably, and write the dataset."""

from __future__ import annotations

import signal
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
        raise click.BadParameter(
            f"{output}: cannot write in {folder} ({error.strerror or error})", param_hint="-o/--output"
        ) from None


def _start_cluster(connect, scheduler, workers):
    """``connect(...)``, where Ctrl-C closes what started and exits 130 with one line.

    A terminal's Ctrl-C reaches the whole process group. The local workers are spawned while
    SIGINT is ignored, so they inherit that (without it each would print a ``KeyboardInterrupt``
    traceback, and distributed turns the interrupted start into an ``AssertionError``); from
    then on a Ctrl-C is noted here and acted on once the start has finished or failed. The
    start runs in a thread because only the main thread may set signal handlers.
    """
    import multiprocessing
    import threading

    outcome, interrupted = {}, []

    def start():
        try:
            outcome["started"] = connect(scheduler=scheduler, workers=workers)
        except BaseException as error:  # raised again below, in the main thread
            outcome["error"] = error

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        thread = threading.Thread(target=start, name="stabjax-cluster-start", daemon=True)
        thread.start()
        while thread.is_alive() and workers and len(multiprocessing.active_children()) < workers:
            thread.join(0.02)  # until every worker process exists (spawned ignoring SIGINT)
        signal.signal(signal.SIGINT, lambda *_: interrupted.append(True))
        while thread.is_alive():
            thread.join(0.1)
    finally:
        signal.signal(signal.SIGINT, previous)
    if interrupted:
        _shut_down(*outcome.get("started", (None, None)))
        click.echo("interrupted while the Dask cluster started; nothing was computed", err=True)
        sys.exit(130)
    if "error" in outcome:
        raise outcome["error"]
    return outcome["started"]


def _shut_down(client, cluster) -> bool:
    """Close the client and the cluster it started; ``False`` when Ctrl-C cut that short."""
    try:
        for part in (client, cluster):
            if part is not None:
                part.close()
    except KeyboardInterrupt:
        return False
    return True


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option(
    "-o",
    "--output",
    "output",
    type=click.Path(),
    default=None,
    help="Output: NetCDF (default, results/<spec name>.nc; assembled in memory) or a Zarr store "
    "when it ends in .zarr (streamed chunk by chunk: for sweeps larger than memory).",
)
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary.")
@click.option(
    "--restart",
    is_flag=True,
    help="Discard an unfinished run in OUT.partial/ instead of resuming it (needed when the "
    "spec or the stabjax source changed since it started).",
)
@click.option(
    "--check",
    is_flag=True,
    help="Validate the spec and print the plan and its cost (trajectories, chunks, steps, "
    "memory, disk, and a wall time from a short calibration run here); simulate nothing else.",
)
@click.option(
    "--overwrite", is_flag=True, help="Replace OUT if it exists and is a stabjax result (never another file)."
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Run the batches (chunks, refinement levels, sampled batches) on a local Dask cluster of N "
    "worker processes (one task thread each, "
    "this machine's cores split between them).",
)
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="Run the batches on a running Dask cluster (dask scheduler / dask worker, dask-jobqueue, ...), "
    "e.g. tcp://host:8786; its workers need stabjax installed, not a shared disk.",
)
@translate_errors
def command(spec, output, quiet, restart, check, overwrite, workers, scheduler):
    """Run every parameter point × initial condition of the sweep described in SPEC.

    SPEC is a TOML file (see docs/sweeps.md and the examples in sweeps/). Results are
    computed in chunks kept in OUT.partial/; interrupt the run (Ctrl-C, kill) and run the
    same command again to continue from the finished chunks. The final file is written
    under a temporary name and renamed when complete. Exit status 2 on a bad spec.
    """
    from .. import sweep as sweep_lib

    if workers is not None and scheduler is not None:
        raise click.UsageError(
            "--workers and --scheduler: give one (workers start a local cluster, scheduler connects to a running one)"
        )
    output = Path(output) if output else Path("results") / (Path(spec).stem + ".nc")
    loaded = sweep_lib.load_spec(spec)
    plan = sweep_lib.plan_sweep(loaded, streaming=sweep_lib.is_zarr(output))
    if check:
        from ..sweep.plan.preflight import estimate
        from ..sweep.sampling.select import strategy_for

        click.echo(
            f"{spec}: valid; {sum(law.n_points for law in plan.laws)} parameter points x "
            f"{plan.initial_conditions.count} initial conditions"
        )
        click.echo(estimate(plan, streaming=sweep_lib.is_zarr(output)).describe(workers))
        tasks, what = strategy_for(plan).tasks(plan)
        click.echo(f"tasks: {tasks:,} simulate calls ({what}), each a Dask task with --workers/--scheduler")
        return
    sweep_lib.check_output(output, overwrite)  # before any work
    _check_output_folder(output)
    partial = sweep_lib.partial_path(output)
    resuming = partial.exists() and not restart
    client = cluster = None
    if workers is not None or scheduler is not None:
        from ..sweep.run.distributed import connect

        client, cluster = _start_cluster(connect, scheduler, workers)
        if not quiet:
            threads = client.nthreads()
            click.echo(
                f"dask: {len(threads)} worker(s), {sum(threads.values())} thread(s)"
                + (f" at {scheduler}" if scheduler else " on this machine"),
                err=True,
            )
    show = not quiet and sys.stderr.isatty()
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(
            total=plan.n_trajectories,
            unit="traj",
            desc=Path(spec).stem,
            file=sys.stderr,
            dynamic_ncols=True,
            unit_scale=True,
        )

    chunks_done = []

    def progress(done, total):  # called once per finished chunk or point, loaded or computed, here or on a worker
        chunks_done.append(1)
        if bar is not None:
            bar.update(done - bar.n)
            bar.set_postfix_str(f"chunk {len(chunks_done)}/{len(plan.chunks)}", refresh=False)

    try:
        with warnings.catch_warnings():
            if quiet:
                warnings.simplefilter("ignore")
            dataset = sweep_lib.sweep_to_file(
                loaded, output, progress=progress, restart=restart, overwrite=overwrite, client=client
            )
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        _shut_down(client, cluster)
        click.echo(
            f"\ninterrupted: finished chunks are kept in {partial}/; run the same command again to resume", err=True
        )
        sys.exit(130)
    except BaseException:
        _shut_down(client, cluster)
        raise
    if not _shut_down(client, cluster):  # Ctrl-C while the cluster stopped: the output is complete
        click.echo(f"interrupted while the cluster shut down; {output} is complete", err=True)
        sys.exit(0)
    if bar is not None:
        bar.close()
    if not quiet:
        fraction = dataset["basin_fraction"]
        verb = "resumed and wrote" if resuming else "wrote"
        click.echo(
            f"{verb} {output}: {plan.n_trajectories} trajectories, basin fraction "
            f"{float(fraction.min()):.3g} .. {float(fraction.max()):.3g} over "
            f"{fraction.size} parameter point(s)"
        )
