"""Running a sweep: a sampling strategy's units driven through an executor, resumed from a
checkpoint, each finished region handed to a sink.

Finished batches are saved in the checkpoint of the client (``store.partial.PartialDirectory``:
checksums and identities in the manifest, a lock) as they arrive, whichever process computed
them: workers need no disk shared with the client, their results travel back through Dask.
A rerun loads the finished batches, recomputes damaged or foreign ones, and refuses batches
written from another spec or by another stabjax source (``--restart``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ...norms import dilate
from ..measures import basin
from ..plan.fields import simulated_fields
from ..plan.sweep_plan import SweepPlan
from ..sampling.select import strategy_for
from ..sampling.strategy import Batch, SamplingStrategy
from .checkpoint import Checkpoint
from .executor import Executor
from .sink import Sink


@dataclasses.dataclass
class SweepResult:
    """What a finished sweep produced: per law, fields of shape (points, ics) when they were kept
    in memory (``store.memory.MemorySink``; ``None`` when they were streamed), and the ray bisection brackets."""

    plan: SweepPlan
    fields: list | None  # per law: dict name -> (P, N)
    bisection: list  # per law: (lower, upper) of shape (P, D), or None
    created: str
    device: str
    n_simulated: list | None = None  # refined grids: per law, trajectories run per point (P,)


@dataclasses.dataclass(eq=False)
class _Running:
    unit: object  # the strategy's generator
    computed: bool = False  # at least one of its batches was simulated in this run


def execute(
    plan: SweepPlan,
    *,
    sink: Sink,
    executor: Executor,
    checkpoint: Checkpoint,
    strategy: SamplingStrategy | None = None,
    progress=None,
    after_chunk=None,
) -> SweepResult:
    """Run (or resume) every unit of ``plan``'s sampling strategy.

    Args:
        plan: the sweep's plan.
        sink: where finished regions go (``store.memory.MemorySink``, ``store.zarr_output.ZarrSink``).
        executor: what simulates the batches (``run.executor.InProcess``, ``run.distributed.DaskExecutor``).
        checkpoint: where finished batches are kept for resuming (an open one).
        strategy: the sampling strategy (default: the one the spec asks for, ``sampling.select``).
        progress: optional ``callable(done, total)`` in trajectories, after each finished unit.
        after_chunk: optional ``callable(units_computed)`` after each unit that simulated something
            (tests raise from it to simulate an interruption).

    Returns:
        The :class:`SweepResult` (also handed to ``sink.finish``).
    """
    strategy = strategy if strategy is not None else strategy_for(plan)
    created, device = checkpoint.created, executor.description()
    sink.open(created, device)
    fields = simulated_fields(plan)
    owners = {}  # batch name -> the running unit that waits for it
    counts = {"done": 0, "computed": 0}

    def advance(running, arrays):
        """Send ``arrays`` to the unit and go on until it needs a batch not in the checkpoint
        (submitted) or it is finished (its region goes to the sink)."""
        try:
            batch = running.unit.send(arrays)
            while (loaded := checkpoint.load(batch.name, batch.identity, fields)) is not None:
                batch = running.unit.send(loaded)
        except StopIteration as finished:
            chunk, region = finished.value
            sink.add(chunk, region)
            counts["done"] += (chunk.points.stop - chunk.points.start) * (chunk.ics.stop - chunk.ics.start)
            if progress is not None:
                progress(counts["done"], plan.n_trajectories)
            if running.computed:
                counts["computed"] += 1
                if after_chunk is not None:
                    after_chunk(counts["computed"])
            return
        executor.submit(batch)
        owners[batch.name] = running

    units = iter(strategy.units(plan))
    exhausted = False
    while True:
        while not exhausted and len(owners) < executor.capacity:
            unit = next(units, None)
            if unit is None:
                exhausted = True
            else:
                advance(_Running(unit), None)
        if not owners:
            break
        batch, arrays = executor.next_done()
        _require_fields(batch, arrays, fields)
        checkpoint.save(batch.name, batch.identity, arrays)
        running = owners.pop(batch.name)
        running.computed = True
        advance(running, arrays)
    bisection = [_bisect(plan, law, sink, executor, checkpoint) for law in plan.laws]
    result = SweepResult(plan, sink.kept_fields(), bisection, created, device, strategy.n_simulated())
    sink.finish(result)
    return result


def _require_fields(batch, arrays, fields) -> None:
    """A batch simulated elsewhere holds every field this process expects (registered ones included)."""
    missing = [name for name in fields if name not in arrays]
    if missing:
        raise RuntimeError(
            f"batch {batch.name} came back without the fields {missing}: a field added with "
            "stabjax.schema.register_field must be registered in every process that simulates "
            "(on Dask workers: import the module that registers it there)"
        )


def _bisect(plan, law_plan, sink, executor, checkpoint):
    """Refine the basin radius along each ray by bisection (``bisection_steps`` > 0): each step
    runs one batch per parameter point through the executor."""
    ic = plan.spec.initial_conditions
    ics = plan.initial_conditions
    if ic.kind != "rays":
        return None
    shape = (law_plan.n_points,) + ics.shape  # (P, D, R)
    lower, upper = basin.basin_radius_from_grid(
        sink.converged(law_plan.index).reshape(shape).astype(bool), ics.coords["radius"]
    )
    for step in range(ic.bisection_steps):
        name = f"L{law_plan.index}_bisect_{step:03d}"
        arrays = checkpoint.load(name, name, ("lower", "upper"))
        if arrays is None:
            mid = 0.5 * (lower + np.where(np.isfinite(upper), upper, lower))
            for point in range(law_plan.n_points):
                x0 = np.asarray(dilate(ics.weights, mid[point], ics.directions))
                points = slice(point, point + 1)
                executor.submit(Batch(f"{name}_P{point:05d}", "", law_plan.index, points, 1, len(x0), states=x0))
            converged = np.empty(lower.shape, dtype=bool)
            for _ in range(law_plan.n_points):
                batch, found = executor.next_done()
                converged[batch.points.start] = found["converged"].reshape(-1).astype(bool)
            lower, upper = basin.bisection_step(lower, upper, converged)
            checkpoint.save(name, name, {"lower": lower, "upper": upper})
        else:
            lower, upper = arrays["lower"], arrays["upper"]
    return lower, upper
