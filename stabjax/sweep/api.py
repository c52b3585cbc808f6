"""Running a sweep end to end: ``run_sweep`` (a Dataset in memory) and ``sweep_to_file`` (resumable).

``run_sweep(spec)`` returns the ``xarray.Dataset`` described in ``docs/DATASET.md``;
``sweep_to_file(spec, out)`` writes it (resuming from ``OUT.partial/``), as
``stabjax sweep SPEC -o OUT`` does.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from .plan.memory import BYTES_PER_TRAJECTORY
from .plan.sweep_plan import SweepPlan, plan_sweep
from .run.checkpoint import NoCheckpoint
from .run.execution import SweepResult, execute
from .run.executor import InProcess
from .run.sink import Sink
from .spec.sweep_spec import Spec, load_spec
from .store.dataset import build_dataset
from .store.files import (
    DISK_MARGIN,
    DISK_SLACK,
    OutputExistsError,
    check_output,
    is_zarr,
    open_result,
    replace_output,
    require_disk_space,
    write_dataset,
)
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
    """``execute`` with the executor (here, or ``client``'s workers) and the checkpoint
    (``partial_dir``, or none) the arguments ask for."""
    if client is not None and simulate is not None:
        raise ValueError("simulate: a Dask cluster runs stabjax.simulate; pass simulate=None with client")
    if client is not None:
        from .run.distributed import DaskExecutor

        executor = DaskExecutor(plan, client)
    else:
        executor = InProcess(plan, simulate)
    checkpoint = PartialDirectory(partial_dir, plan.spec) if partial_dir is not None else NoCheckpoint()
    with checkpoint:
        return execute(
            plan, sink=sink, executor=executor, checkpoint=checkpoint, progress=progress, after_chunk=after_chunk
        )


def partial_path(out) -> Path:
    """Where unfinished chunks of a run writing ``out`` are kept."""
    out = Path(out)
    return out.with_name(out.name.rstrip("/") + ".partial")


def _require_ours(partial: Path) -> None:
    """``OutputExistsError`` when ``partial`` exists but holds no stabjax manifest (we never touch it)."""
    if partial.exists() and not (partial / "manifest.json").is_file():
        raise OutputExistsError(
            f"{partial} exists and is not a stabjax partial-results directory "
            "(no manifest.json); stabjax never removes what it did not write: "
            "choose another output"
        )


def _remove_partial(partial: Path) -> None:
    """Remove a partial-results directory, only if it is one of ours."""
    _require_ours(partial)
    if partial.exists():
        shutil.rmtree(partial)


def sweep_to_file(
    spec, out, *, simulate=None, progress=None, after_chunk=None, restart=False, overwrite=False, client=None
):
    """Run (or resume) a sweep and write it to ``out``; returns the Dataset (lazy for Zarr).

    Finished chunks live in ``OUT.partial/`` until the final file has been written
    (to a temporary name, then renamed), so an interrupted run resumes where it stopped.
    A ``.zarr`` output streams: each chunk is written into the store as it finishes and the
    measures are computed block by block, so memory is bounded by the chunk size; a NetCDF
    output is assembled in memory. A partial run from another spec or another stabjax source
    raises :class:`SpecError`; ``restart=True`` discards it first. An existing ``out`` raises
    :class:`OutputExistsError` before anything runs, unless ``overwrite=True`` and it is a
    stabjax result. ``client``: a ``dask.distributed.Client`` whose workers compute the chunks.
    """
    check_output(out, overwrite)
    partial = partial_path(out)
    _require_ours(partial)
    if restart:
        _remove_partial(partial)
    streaming = is_zarr(out)
    plan = plan_sweep(_as_spec(spec), streaming=streaming)
    # the chunks in OUT.partial/ and the final file, before the first chunk runs
    require_disk_space(
        out,
        int(2 * plan.n_trajectories * BYTES_PER_TRAJECTORY * DISK_SLACK) + DISK_MARGIN,
        f"a sweep of {plan.n_trajectories} trajectories (its chunks and the results file)",
    )
    if not streaming:
        result = run_plan(plan, MemorySink(plan), simulate, partial, progress, after_chunk, client)
        dataset = build_dataset(result)
        write_dataset(dataset, out, overwrite=overwrite)
    else:
        from .store.zarr_output import ZarrSink

        Path(out).parent.mkdir(parents=True, exist_ok=True)
        writing = Path(out).with_name(f".{Path(out).name.rstrip('/')}.writing")
        run_plan(plan, ZarrSink(plan, writing), simulate, partial, progress, after_chunk, client)
        replace_output(writing, out, overwrite)
        dataset = open_result(out, load=False)
    _remove_partial(partial)
    return dataset
