"""Batches as tasks of a Dask distributed cluster (``DaskExecutor``).

Each task is one batch (a chunk, a refinement level, a batch of sampled states): the worker
plans the sweep from the spec (once per worker process, cached), runs ``batch.run_batch`` with
``stabjax.simulate`` and returns the batch's arrays, which travel back to the client; the client
saves them in ``OUT.partial/`` and hands them to the sampling strategy and the sink. Workers
therefore need stabjax installed but no disk shared with the client. A worker that dies takes
its running tasks with it and the scheduler reruns them on another worker (tasks are pure
functions of the spec and the batch), so the result does not depend
on which worker computed what, nor on how many there were. A batch whose task is lost with its
worker anyway (a worker without a nanny, killed while the client fetched its result) is
submitted again under a new key, up to ``RESUBMITS`` times. The warnings a task raised travel
back with its arrays and are raised again on the client, where the caller's filters (``-q``)
and format apply.

``local_cluster(n_workers)`` starts worker processes on this machine with one Dask thread
each and XLA's CPU thread pool split between them (``cpu_threads_per_worker``).
"""

from __future__ import annotations

import os
import warnings

from ...user_warning import warn
from ..plan.sweep_plan import SweepPlan, plan_sweep
from ..sampling.strategy import Batch
from .batch import run_batch
from .executor import Executor, local_devices

_PLANS: dict = {}  # spec digest -> plan, per worker process
#: times a batch lost with its worker is submitted again before the sweep fails
RESUBMITS = 3


def _plan_for(spec):
    digest = spec.digest()
    if digest not in _PLANS:
        _PLANS.clear()  # one sweep at a time per worker: the plan of the previous one is dropped
        _PLANS[digest] = plan_sweep(spec)
    return _PLANS[digest]


def compute_batch(spec, batch: Batch) -> tuple[dict, list]:
    """The task: ``(the arrays of one batch, the warnings it raised)`` (the arrays the in-process
    executor computes)."""
    from ...simulation import simulate

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        arrays = run_batch(_plan_for(spec), batch, simulate)
    return arrays, [(str(w.message), w.category) for w in caught]


def _lost_with_a_worker(error: BaseException) -> bool:
    """The task did not fail: its worker (or the connection to it) went away."""
    from distributed import KilledWorker
    from distributed.comm import CommClosedError

    return isinstance(error, (KilledWorker, CommClosedError, OSError)) or type(error).__name__.endswith(
        "CancelledError"
    )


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
        self._resubmitted = {}  # batch name -> times submitted again
        self._finished = as_completed()

    def submit(self, batch: Batch) -> None:
        again = self._resubmitted.get(batch.name, 0)
        key = f"{self._prefix}-{batch.name}" + (f"-again{again}" if again else "")
        future = self.client.submit(compute_batch, self.plan.spec, batch, key=key, pure=False, retries=2)
        self._batches[future.key] = batch
        self._finished.add(future)

    def next_done(self) -> tuple[Batch, dict]:
        while True:
            future = next(self._finished)
            batch = self._batches.pop(future.key)
            try:
                arrays, raised = future.result()
            except Exception as error:
                if not _lost_with_a_worker(error) or self._resubmitted.get(batch.name, 0) >= RESUBMITS:
                    raise
                future.release()
                self._resubmitted[batch.name] = self._resubmitted.get(batch.name, 0) + 1
                self.submit(batch)
                continue
            future.release()
            for message, category in raised:
                warn(message, category)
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
    # no dashboard, and the scheduler's HTTP server (health, metrics) on a free port: by default it
    # takes 8787 and warns "Port 8787 is already in use" whenever another cluster holds it
    options = {
        "processes": True,
        "threads_per_worker": 1,
        "dashboard_address": None,
        "scheduler_kwargs": {"dashboard_address": ":0"},
        "env": env,
        **options,
    }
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
