"""The in-memory sink: every field of every trajectory, (points, ics) per law (NetCDF, ``run_sweep``)."""

from __future__ import annotations

import numpy as np

from ... import schema
from ..plan.fields import fields_of
from ..plan.sweep_plan import SweepPlan
from ..run.sink import Sink


class MemorySink(Sink):
    """Every field of every trajectory in memory, (points, ics) per law."""

    def __init__(self, plan: SweepPlan):
        count = plan.initial_conditions.count
        self.fields = [
            {name: np.empty((law.n_points, count), dtype=schema.dtype_of(name)) for name in fields_of(plan)}
            for law in plan.laws
        ]

    def open(self, created: str, device: str) -> None:
        pass  # the Dataset is built from the result (``store.dataset.build_dataset``)

    def add(self, chunk, arrays: dict) -> None:
        for name, value in arrays.items():
            self.fields[chunk.law][name][chunk.points, chunk.ics] = value

    def converged(self, law_index: int) -> np.ndarray:
        return self.fields[law_index]["converged"]

    def finish(self, result) -> None:
        pass

    def kept_fields(self) -> list | None:
        return self.fields
