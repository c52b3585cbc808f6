"""Running a sweep's chunks: resume from ``OUT.partial/``, compute the rest here or on a Dask
cluster, hand each finished chunk to a sink (in memory, or a Zarr store it streams into).

Finished chunks are saved in the partial directory of the client (``partial.PartialDirectory``:
checksums and identities in the manifest, a lock) as they arrive, whichever process computed
them: workers need no disk shared with the client, their results travel back through Dask.
A rerun loads the finished chunks, recomputes damaged or foreign ones, and refuses chunks
written from another spec or by another stabjax source (``--restart``).
"""

from __future__ import annotations

import dataclasses
from contextlib import nullcontext

import numpy as np

from ...laws import LAWS
from ...norms import dilate
from ...simulation import simulate as stabjax_simulate
from ..measures import basin
from ..plan.fields import CERTIFY_FIELDS, FIELDS, dtype_of
from ..plan.sweep_plan import SweepPlan, start_time
from ..spec.sweep_spec import build_system
from ..store.partial import PartialDirectory, now
from .chunk import run_chunk


@dataclasses.dataclass
class SweepResult:
    """What a finished sweep produced: per law, fields of shape (points, ics) when they were kept
    in memory (``MemorySink``; ``None`` when they were streamed), and the ray bisection brackets."""

    plan: SweepPlan
    fields: list | None  # per law: dict name -> (P, N)
    bisection: list  # per law: (lower, upper) of shape (P, D), or None
    created: str
    device: str
    n_simulated: list | None = None  # refined grids: per law, trajectories run per point (P,)


def fields_of(plan: SweepPlan) -> tuple:
    refined = ("refinement_level",) if plan.spec.initial_conditions.refine else ()
    sampled = ("sampled",) if plan.spec.basin_halfwidth else ()
    return FIELDS + (CERTIFY_FIELDS if plan.spec.integration.certification is not None else ()) + refined + sampled


class MemorySink:
    """Every field of every trajectory in memory, (points, ics) per law."""

    def __init__(self, plan: SweepPlan):
        count = plan.initial_conditions.count
        self.fields = [
            {name: np.empty((law.n_points, count), dtype=dtype_of(name)) for name in fields_of(plan)}
            for law in plan.laws
        ]

    def add(self, chunk, arrays: dict) -> None:
        for name, value in arrays.items():
            self.fields[chunk.law][name][chunk.points, chunk.ics] = value

    def converged(self, law_index: int) -> np.ndarray:
        return self.fields[law_index]["converged"]


def device_description(client=None) -> str:
    import jax

    devices = jax.local_devices()
    here = f"{devices[0].platform} x{len(devices)}"
    if client is None:
        return here
    threads = client.nthreads()  # worker address -> threads
    return f"dask: {len(threads)} worker(s), {sum(threads.values())} thread(s); client {here}"


def execute(
    plan: SweepPlan, simulate=None, partial_dir=None, progress=None, after_chunk=None, sink=None, client=None
) -> SweepResult:
    """Run (or resume) every chunk of ``plan``.

    Args:
        simulate: the simulator (default ``stabjax.simulate``); a stand-in speeds up unit tests
            (in-process only: a Dask cluster always runs ``stabjax.simulate``).
        partial_dir: where finished chunks are kept for resuming (``None``: nowhere).
        progress: optional ``callable(done, total)`` in trajectories.
        after_chunk: optional ``callable(number_of_chunks_computed)`` after each computed chunk
            is saved (tests raise from it to simulate an interruption).
        sink: where finished chunks go (default: a ``MemorySink``, whose fields the result keeps).
        client: a ``dask.distributed.Client``: chunks become its tasks (``distributed``).
    """
    if client is not None and simulate is not None:
        raise ValueError("simulate: a Dask cluster runs stabjax.simulate; pass simulate=None with client")
    if client is not None and plan.spec.initial_conditions.refine:
        raise ValueError(
            "initial_conditions.refine: adaptive refinement runs in one process (its levels depend "
            "on each other); run it without --workers/--scheduler"
        )
    if client is not None and plan.spec.basin_halfwidth:
        raise ValueError(
            "measures.basin_halfwidth: sequential sampling runs in one process (each batch depends "
            "on the ones before); run it without --workers/--scheduler"
        )
    simulate = simulate or stabjax_simulate
    sink = sink if sink is not None else MemorySink(plan)
    partial = PartialDirectory(partial_dir, plan.spec) if partial_dir is not None else None
    fields = fields_of(plan)
    with partial if partial is not None else nullcontext():
        created = partial.manifest["created"] if partial is not None else now()
        if hasattr(sink, "open"):
            sink.open(created, device_description(client))
        if plan.spec.basin_halfwidth:
            from ..sampling.sequential import sample_point

            _point_by_point(plan, sample_point, sink, simulate, partial, progress, after_chunk)
            return SweepResult(
                plan, getattr(sink, "fields", None), [None] * len(plan.laws), created, device_description(None)
            )
        if plan.spec.initial_conditions.refine:
            from ..sampling.refine import refine_point

            n_simulated = _point_by_point(plan, refine_point, sink, simulate, partial, progress, after_chunk)
            if hasattr(sink, "n_simulated"):
                sink.n_simulated = n_simulated
            return SweepResult(
                plan,
                getattr(sink, "fields", None),
                [None] * len(plan.laws),
                created,
                device_description(None),
                n_simulated,
            )
        done, total, computed = 0, plan.n_trajectories, 0
        todo = []
        for chunk in plan.chunks:
            arrays = partial.load(chunk.name, chunk.identity, fields) if partial is not None else None
            if arrays is None:
                todo.append(chunk)
                continue
            sink.add(chunk, arrays)
            done += _size(chunk)
            if progress is not None:
                progress(done, total)
        for chunk, arrays in _computed(plan, todo, simulate, client):
            if partial is not None:
                partial.save(chunk.name, chunk.identity, arrays)
            sink.add(chunk, arrays)
            computed += 1
            done += _size(chunk)
            if progress is not None:
                progress(done, total)
            if after_chunk is not None:
                after_chunk(computed)
        bisection = [_bisect(plan, law, sink, simulate, partial) for law in plan.laws]
    return SweepResult(plan, getattr(sink, "fields", None), bisection, created, device_description(client))


def _point_by_point(plan, run_point, sink, simulate, partial, progress, after_chunk):
    """``run_point`` (``refine.refine_point`` or ``sequential.sample_point``) for every parameter point,
    in this process; returns the trajectories simulated per point, where ``run_point`` reports them."""
    from ..plan.sweep_plan import Chunk

    count = plan.initial_conditions.count
    n_simulated, done = [], 0
    for law in plan.laws:
        per_point = np.zeros(law.n_points, np.int64)
        for point in range(law.n_points):
            arrays = run_point(plan, law.index, point, simulate, partial)
            simulated = arrays.pop("n_simulated", None)
            if simulated is not None:
                per_point[point] = int(simulated)
            sink.add(
                Chunk(law.index, point, slice(point, point + 1), slice(0, count)),
                {name: value.reshape(1, count) for name, value in arrays.items()},
            )
            done += count
            if progress is not None:
                progress(done, plan.n_trajectories)
            if after_chunk is not None:
                after_chunk(point + 1)
        n_simulated.append(per_point)
    return n_simulated


def _size(chunk) -> int:
    return (chunk.points.stop - chunk.points.start) * (chunk.ics.stop - chunk.ics.start)


def _computed(plan, chunks, simulate, client):
    """``(chunk, arrays)`` for each of ``chunks``: in order here, as they finish on a cluster."""
    if client is None:
        for chunk in chunks:
            yield chunk, run_chunk(plan, chunk, simulate)
        return
    from .distributed import run_chunks

    yield from run_chunks(client, plan, chunks)


def simulate_converged(plan, law_index, point, x0, simulate):
    """Whether each of the states ``x0`` (D, n) converges at one parameter point."""
    law_plan = plan.laws[law_index]
    params = {p: v[point : point + 1] for p, v in law_plan.values.items()}
    law = LAWS[law_plan.name](**params)
    system = build_system(plan.spec, law_plan.name)
    result = simulate(system, law, x0, **plan.simulate_kwargs(**start_time(law_plan, point)))
    return np.asarray(result.converged).reshape(-1).astype(bool)


def _bisect(plan, law_plan, sink, simulate, partial):
    """Refine the basin radius along each ray by bisection (``bisection_steps`` > 0), in this process."""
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
        arrays = partial.load(name, name, ("lower", "upper")) if partial is not None else None
        if arrays is None:
            mid = 0.5 * (lower + np.where(np.isfinite(upper), upper, lower))
            converged = np.empty(lower.shape, dtype=bool)
            for point in range(law_plan.n_points):
                x0 = dilate(ics.weights, mid[point], ics.directions)
                converged[point] = simulate_converged(plan, law_plan.index, point, x0, simulate)
            lower, upper = basin.bisection_step(lower, upper, converged)
            if partial is not None:
                partial.save(name, name, {"lower": lower, "upper": upper})
        else:
            lower, upper = arrays["lower"], arrays["upper"]
    return lower, upper
