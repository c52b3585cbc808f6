"""The sampling-strategy interface: a sweep's work as units, each a generator of batches.

A unit (a chunk, or one parameter point sampled level by level or batch by batch) yields the
:class:`Batch` it needs next, receives that batch's arrays, and returns what it puts in the
output: ``(chunk, arrays)``. A unit depends only on its own batches, so an executor may run the
units of a strategy in any order and any number at once (``run.execution.execute``); a strategy
never simulates, so the same strategy runs in this process or on a Dask cluster.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Generator, Iterator

import numpy as np

from ..plan.sweep_plan import Chunk, SweepPlan


@dataclasses.dataclass(frozen=True, eq=False)
class Batch:
    """One simulate call: one law's parameter points × states, padded to one compiled shape.

    The states are ``ics`` (rows of the plan's initial conditions, made where the batch runs)
    or ``states`` (explicit, shape (n, D)). ``name`` and ``identity`` key it in ``OUT.partial/``.
    ``indices``: the explicit states' deterministic indices (n,) (the noise streams of an implemented
    loop follow them); ``None``: the rows of ``ics``, or 0 … n-1 for explicit states (the ray
    bisection's directions).
    """

    name: str
    identity: str
    law: int
    points: slice
    point_block: int  # parameter points padded to this many rows
    state_block: int  # states padded to this many rows
    ics: slice | None = None
    states: np.ndarray | None = None
    indices: np.ndarray | None = None

    @property
    def n_states(self) -> int:
        return len(self.states) if self.states is not None else self.ics.stop - self.ics.start

    def state_indices(self) -> np.ndarray:
        """The states' indices (``simulate(state_index=)``): the initial conditions' own, or ``indices``."""
        if self.states is None:
            return np.arange(self.ics.start, self.ics.stop)
        return np.arange(len(self.states)) if self.indices is None else np.asarray(self.indices)


#: what a unit is: it yields batches, is sent their arrays, and returns ``(chunk, arrays)``
Unit = Generator[Batch, dict, tuple[Chunk, dict]]


class SamplingStrategy(abc.ABC):
    """Which trajectories a sweep simulates, and in which dependent steps."""

    @abc.abstractmethod
    def units(self, plan: SweepPlan) -> Iterator[Unit]:
        """The sweep's independent units of work, in output order."""

    @abc.abstractmethod
    def tasks(self, plan: SweepPlan) -> tuple[int, str]:
        """``(most batches it may run, what one batch is)``, for ``--check``."""

    def n_simulated(self) -> list | None:
        """Per law, the trajectories simulated per parameter point (``None``: every one of the plan)."""
        return None


def point_chunk(plan: SweepPlan, law_index: int, point: int) -> Chunk:
    """The output region of one parameter point: all its initial conditions."""
    return Chunk(law_index, point, slice(point, point + 1), slice(0, plan.initial_conditions.count))
