"""The simulator, one job per module.

- ``plan``: the step plan (steps per phase, phases) from the horizon and step options;
- ``schedule``: the one drive loop over the law's phases (batched, single-trajectory, reference);
- ``batch``: the compiled batch of (parameter point, initial state) pairs, on-the-fly metrics;
- ``reference_batch``: the same metrics from the adaptive reference solver;
- ``metrics``: status, settling time and error estimate of one trajectory from its carry;
- ``pairs``: parameter batches, pairs, padded chunks, device sharding;
- ``certify``: the re-run at dt/2 and the comparison;
- ``result``: :class:`SimulationResult`, :class:`Trajectory`;
- ``driver``: :func:`simulate`; ``record``: :func:`trajectory`;
- ``compiles``: :func:`compile_count`, how many times the compiled batches were compiled.

``stabjax.simulation.batch.lowered_batch`` is the documented internal entry point to the
compiled batch (the benchmarks count its instructions).
"""

from ..options import DEFAULT_CHUNK_SIZE
from .batch import lowered_batch, simulate_batch
from .compiles import compile_count
from .driver import check_inputs, simulate
from .plan import StepPlan, plan_steps
from .record import trajectory
from .result import SimulationResult, Trajectory

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "SimulationResult",
    "StepPlan",
    "Trajectory",
    "check_inputs",
    "compile_count",
    "lowered_batch",
    "plan_steps",
    "simulate",
    "simulate_batch",
    "trajectory",
]
