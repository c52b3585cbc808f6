"""Chunks as tasks of a Dask distributed cluster.

Each task is one chunk: the worker plans the sweep from the spec (once per worker process,
cached), runs ``chunk.run_chunk`` with ``stabjax.simulate`` and returns the chunk's arrays,
which travel back to the client; the client saves them in ``OUT.partial/`` and hands them to
the sink. Workers therefore need stabjax installed but no disk shared with the client. A
worker that dies takes its running tasks with it and the scheduler reruns them on another
worker (tasks are pure functions of the spec and the chunk), so the result does not depend
on which worker computed what, nor on how many there were.

``local_cluster(n_workers)`` starts worker processes on this machine with one Dask thread
each and XLA's CPU thread pool split between them (``cpu_threads_per_worker``).
"""

from __future__ import annotations

import os

from ..plan.sweep_plan import plan_sweep
from .chunk import run_chunk

_PLANS: dict = {}  # spec digest -> plan, per worker process


def _plan_for(spec):
    digest = spec.digest()
    if digest not in _PLANS:
        _PLANS.clear()  # one sweep at a time per worker: the plan of the previous one is dropped
        _PLANS[digest] = plan_sweep(spec)
    return _PLANS[digest]


def compute_chunk(spec, chunk):
    """The task: the arrays of one chunk (the same function the in-process runner calls)."""
    from ...simulation import simulate

    return run_chunk(_plan_for(spec), chunk, simulate)


def max_in_flight(client) -> int:
    """Tasks kept submitted at once: two per worker thread, so workers never wait and the
    client never holds more than that many finished chunks."""
    return max(2, 2 * sum(client.nthreads().values()))


def run_chunks(client, plan, chunks):
    """``(chunk, arrays)`` for every chunk, as the cluster finishes them."""
    from distributed import as_completed

    pending = list(chunks)
    if not pending:
        return
    spec = client.scatter(plan.spec, broadcast=True)
    keys = {}

    def submit(chunk):
        future = client.submit(
            compute_chunk, spec, chunk, key=f"stabjax-{plan.spec.digest()[:12]}-{chunk.name}", pure=False, retries=2
        )
        keys[future.key] = chunk
        return future

    queue = as_completed([submit(pending.pop(0)) for _ in range(min(max_in_flight(client), len(pending)))])
    for future in queue:
        chunk = keys.pop(future.key)
        arrays = future.result()
        future.release()
        if pending:
            queue.add(submit(pending.pop(0)))
        yield chunk, arrays


def cpu_threads_per_worker(n_workers: int) -> int:
    return max(1, (os.cpu_count() or 1) // max(1, n_workers))


def local_cluster(n_workers: int, **options):
    """A ``LocalCluster`` of ``n_workers`` worker processes, one task thread each, each worker's
    XLA CPU runtime limited to its share of this machine's cores."""
    from distributed import LocalCluster

    if int(n_workers) < 1:
        raise ValueError(f"workers must be >= 1, got {n_workers}")
    threads = cpu_threads_per_worker(n_workers)
    flags = os.environ.get("XLA_FLAGS", "")
    if threads == 1:  # one core per worker: XLA's Eigen thread pool would only oversubscribe it
        flags = f"{flags} --xla_cpu_multi_thread_eigen=false".strip()
    env = {"XLA_FLAGS": flags, "OMP_NUM_THREADS": str(threads)}
    options = {"processes": True, "threads_per_worker": 1, "dashboard_address": None, "env": env, **options}
    return LocalCluster(n_workers=int(n_workers), **options)


def connect(scheduler: str | None = None, workers: int | None = None):
    """A ``Client`` for ``--scheduler ADDRESS`` or ``--workers N`` (and the cluster it started, to close)."""
    try:
        from distributed import Client
    except ModuleNotFoundError:
        raise ModuleNotFoundError(
            "--workers and --scheduler need Dask distributed: pip install 'stabjax[distributed]'"
        ) from None

    if scheduler is not None and workers is not None:
        raise ValueError(
            "--workers and --scheduler: give one (workers start a local cluster, scheduler connects to a running one)"
        )
    if scheduler is not None:
        try:
            return Client(scheduler, timeout="10s"), None
        except OSError as error:
            raise ValueError(f"--scheduler {scheduler}: no Dask scheduler answers there ({error})") from None
    cluster = local_cluster(workers)
    return Client(cluster), cluster
