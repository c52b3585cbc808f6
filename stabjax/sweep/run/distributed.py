"""Batches as tasks of a Dask distributed cluster (``DaskExecutor``).

Each task is one batch (a chunk, a refinement level, a batch of sampled states): the worker
plans the sweep from the spec (once per worker process, cached), runs ``batch.run_batch`` with
``stabjax.simulate`` and returns the batch's arrays, which travel back to the client; the client
saves them in ``OUT.partial/`` and hands them to the sampling strategy and the sink. Workers
therefore need stabjax installed but no disk shared with the client. A worker that dies takes
its running tasks with it and the scheduler reruns them on another worker (tasks are pure
functions of the spec and the batch), so the result does not depend
on which worker computed what, nor on how many there were.

``local_cluster(n_workers)`` starts worker processes on this machine with one Dask thread
each and XLA's CPU thread pool split between them (``cpu_threads_per_worker``).
"""

from __future__ import annotations

import os

from ..plan.sweep_plan import SweepPlan, plan_sweep
from ..sampling.strategy import Batch
from .batch import run_batch
from .executor import Executor, local_devices

_PLANS: dict = {}  # spec digest -> plan, per worker process


def _plan_for(spec):
    digest = spec.digest()
    if digest not in _PLANS:
        _PLANS.clear()  # one sweep at a time per worker: the plan of the previous one is dropped
        _PLANS[digest] = plan_sweep(spec)
    return _PLANS[digest]


def compute_batch(spec, batch: Batch) -> dict:
    """The task: the arrays of one batch (the same function the in-process executor calls)."""
    from ...simulation import simulate

    return run_batch(_plan_for(spec), batch, simulate)


def max_in_flight(client) -> int:
    """Tasks kept submitted at once: two per worker thread, so workers never wait and the
    client never holds more than that many finished batches."""
    return max(2, 2 * sum(client.nthreads().values()))


class DaskExecutor(Executor):
    """The workers of a ``dask.distributed.Client``: one task per batch, retried on a lost worker.

    Each task carries the spec itself (a few kB) rather than a scattered copy: Dask's active memory
    manager keeps one replica of scattered data, and a worker that dies with it would leave the
    tasks it had to rerun without their input.
    """

    def __init__(self, plan: SweepPlan, client):
        from distributed import as_completed

        self.plan = plan
        self.client = client
        self.capacity = max_in_flight(client)
        self._prefix = f"stabjax-{plan.spec.digest()[:12]}"
        self._batches = {}
        self._finished = as_completed()

    def submit(self, batch: Batch) -> None:
        future = self.client.submit(
            compute_batch, self.plan.spec, batch, key=f"{self._prefix}-{batch.name}", pure=False, retries=2
        )
        self._batches[future.key] = batch
        self._finished.add(future)

    def next_done(self) -> tuple[Batch, dict]:
        future = next(self._finished)
        batch = self._batches.pop(future.key)
        arrays = future.result()
        future.release()
        return batch, arrays

    def description(self) -> str:
        threads = self.client.nthreads()  # worker address -> threads
        return f"dask: {len(threads)} worker(s), {sum(threads.values())} thread(s); client {local_devices()}"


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
