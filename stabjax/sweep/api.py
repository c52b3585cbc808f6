"""Running a sweep end to end: ``run_sweep`` (a Dataset in memory) and ``sweep_to_file`` (resumable).

``run_sweep(spec)`` returns the ``xarray.Dataset`` described in ``docs/DATASET.md``;
``sweep_to_file(spec, out)`` writes it (resuming from ``OUT.partial/``), as
``stabjax sweep SPEC -o OUT`` does.
"""

from __future__ import annotations

from contextlib import nullcontext
from pathlib import Path

from ..output_files import DISK_MARGIN, DISK_SLACK, require_disk_space, writing_path
from .plan.memory import BYTES_PER_TRAJECTORY
from .plan.sweep_plan import SweepPlan, plan_sweep
from .run.checkpoint import Checkpoint, NoCheckpoint
from .run.execution import SweepResult, execute
from .run.executor import InProcess
from .run.sink import Sink
from .spec.sweep_spec import Spec, load_spec
from .store.dataset import build_dataset
from .store.files import check_output, is_zarr, open_result, replace_output, write_dataset
from .store.memory import MemorySink
from .store.partial import PartialDirectory


def _as_spec(spec) -> Spec:
    return spec if isinstance(spec, Spec) else load_spec(spec)


def run_sweep(spec, *, simulate=None, partial_dir=None, progress=None, after_chunk=None, client=None):
    """Run a sweep and return its Dataset (in memory).

    Args:
        spec: a :class:`Spec` or a spec file path.
        simulate: the simulator (default ``stabjax.simulate``); a stand-in speeds up unit tests
            (in-process only: a Dask cluster always runs ``stabjax.simulate``).
        partial_dir: where finished batches are kept for resuming (``None``: nowhere).
        progress: optional ``callable(done, total)`` in trajectories.
        after_chunk: optional ``callable(units_computed)`` after each computed chunk or point.
        client: a ``dask.distributed.Client`` whose workers compute the batches (default: this process).

    Returns:
        The ``xarray.Dataset`` of ``docs/DATASET.md``.
    """
    plan = plan_sweep(_as_spec(spec))
    result = run_plan(plan, MemorySink(plan), simulate, partial_dir, progress, after_chunk, client)
    return build_dataset(result)


def run_plan(
    plan: SweepPlan, sink: Sink, simulate=None, partial_dir=None, progress=None, after_chunk=None, client=None
) -> SweepResult:
    """``execute`` with the executor (here, or ``client``'s workers) and the checkpoint the arguments
    ask for: ``partial_dir`` opened here and released when it returns, an open ``Checkpoint`` whose
    caller releases it, or none."""
    if client is not None and simulate is not None:
        raise ValueError("simulate: a Dask cluster runs stabjax.simulate; pass simulate=None with client")
    if client is not None:
        from .run.distributed import DaskExecutor

        executor = DaskExecutor(plan, client)
    else:
        executor = InProcess(plan, simulate)
    owned = not isinstance(partial_dir, Checkpoint)
    if owned:
        checkpoint = PartialDirectory(partial_dir, plan.spec) if partial_dir is not None else NoCheckpoint()
    else:
        checkpoint = partial_dir
    with checkpoint if owned else nullcontext():
        return execute(
            plan, sink=sink, executor=executor, checkpoint=checkpoint, progress=progress, after_chunk=after_chunk
        )


def partial_path(out) -> Path:
    """Where unfinished chunks of a run writing ``out`` are kept."""
    out = Path(out)
    return out.with_name(out.name.rstrip("/") + ".partial")


def disk_needed(plan, partial: PartialDirectory) -> int:
    """Bytes a run still writes: the chunks left to compute and the results file, at the size per
    trajectory of the chunks already finished (their files; the field bound before the first)."""
    finished = partial.finished_bytes()
    done = [chunk for chunk in plan.chunks if chunk.name in finished]
    n_done = sum((c.points.stop - c.points.start) * (c.ics.stop - c.ics.start) for c in done)
    per_trajectory = float(BYTES_PER_TRAJECTORY)
    if n_done:
        per_trajectory = min(per_trajectory, sum(finished[chunk.name] for chunk in done) / n_done)
    left = plan.n_trajectories - n_done
    return int(per_trajectory * (left + plan.n_trajectories) * DISK_SLACK) + DISK_MARGIN


def sweep_to_file(
    spec, out, *, simulate=None, progress=None, after_chunk=None, restart=False, overwrite=False, client=None
):
    """Run (or resume) a sweep and write it to ``out``; returns the Dataset (lazy for Zarr).

    Finished chunks live in ``OUT.partial/`` until the final file has been written
    (to a temporary name, then renamed), so an interrupted run resumes where it stopped; its
    lock is held from the start until the output is in place. A ``.zarr`` output streams: each
    chunk is written into the store as it finishes and the measures are computed block by block,
    so memory is bounded by the chunk size; a NetCDF output is assembled in memory. A partial run
    from another spec or another stabjax source raises :class:`SpecError`; ``restart=True``
    discards it first (the files stabjax wrote there, once it holds the lock). An existing ``out``
    raises :class:`OutputExistsError` before anything runs, unless ``overwrite=True`` and it is a
    stabjax result. ``client``: a ``dask.distributed.Client`` whose workers compute the chunks.
    """
    check_output(out, overwrite)
    spec = _as_spec(spec)
    streaming = is_zarr(out)
    plan = plan_sweep(spec, streaming=streaming)
    run = dict(simulate=simulate, progress=progress, after_chunk=after_chunk, client=client)
    with PartialDirectory(partial_path(out), spec, restart=restart) as partial:
        require_disk_space(
            out,
            disk_needed(plan, partial),
            f"a sweep of {plan.n_trajectories} trajectories (the chunks left to run and the results file)",
        )
        if not streaming:
            dataset = build_dataset(run_plan(plan, MemorySink(plan), partial_dir=partial, **run))
            write_dataset(dataset, out, overwrite=overwrite)
        else:
            from .store.zarr_output import ZarrSink

            Path(out).parent.mkdir(parents=True, exist_ok=True)
            writing = writing_path(out)
            run_plan(plan, ZarrSink(plan, writing), partial_dir=partial, **run)
            replace_output(writing, out, overwrite)
        partial.remove()
    return open_result(out, load=False) if streaming else dataset
