"""The executor interface: batches submitted, their arrays handed back as they finish.

``InProcess`` runs them here, one at a time in submission order; ``distributed.DaskExecutor``
makes each batch a task of a Dask cluster. Either runs any sampling strategy: the strategies
yield batches and never simulate themselves.
"""

from __future__ import annotations

import abc
import collections

from ...simulation import simulate as stabjax_simulate
from ..plan.sweep_plan import SweepPlan
from ..sampling.strategy import Batch
from .batch import run_batch


def local_devices() -> str:
    """This process's JAX devices, e.g. ``cpu x1``."""
    import jax

    devices = jax.local_devices()
    return f"{devices[0].platform} x{len(devices)}"


class Executor(abc.ABC):
    """Runs one plan's batches."""

    #: batches worth keeping submitted at once (more only queue)
    capacity: int = 1

    @abc.abstractmethod
    def submit(self, batch: Batch) -> None:
        """Start ``batch`` (or queue it)."""

    @abc.abstractmethod
    def next_done(self) -> tuple[Batch, dict]:
        """Wait for a submitted batch to finish; returns it and its arrays (``run_batch``)."""

    @abc.abstractmethod
    def description(self) -> str:
        """What computes the batches (the results files' ``device`` attribute)."""


class InProcess(Executor):
    """This process: each batch run when its result is asked for, in submission order."""

    capacity = 1

    def __init__(self, plan: SweepPlan, simulate=None):
        self.plan = plan
        self.simulate = simulate or stabjax_simulate
        self._queue = collections.deque()

    def submit(self, batch: Batch) -> None:
        self._queue.append(batch)

    def next_done(self) -> tuple[Batch, dict]:
        batch = self._queue.popleft()
        return batch, run_batch(self.plan, batch, self.simulate)

    def description(self) -> str:
        return local_devices()
