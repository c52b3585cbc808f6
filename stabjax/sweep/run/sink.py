"""The sink interface: where a sweep's finished regions go (``store.memory``, ``store.zarr_output``)."""

from __future__ import annotations

import abc

import numpy as np

from ..plan.sweep_plan import Chunk


class Sink(abc.ABC):
    """Receives each finished region of the output, in any order, then the whole result."""

    @abc.abstractmethod
    def open(self, created: str, device: str) -> None:
        """Before the first region: the run's start time and what computes it."""

    @abc.abstractmethod
    def add(self, chunk: Chunk, arrays: dict) -> None:
        """The fields of ``chunk``'s region, each of shape (points, initial conditions)."""

    @abc.abstractmethod
    def converged(self, law_index: int) -> np.ndarray:
        """One law's ``converged`` flags (points, initial conditions), for the ray bisection."""

    @abc.abstractmethod
    def finish(self, result) -> None:
        """After the last region: the ``run.execution.SweepResult`` (bisection brackets, counts)."""

    def kept_fields(self) -> list | None:
        """Per law, the fields held in memory (``None``: they were streamed elsewhere)."""
        return None
