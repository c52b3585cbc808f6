"""What a sweep will cost, before it runs: trajectories, chunks, steps, memory, disk, wall time.

The wall-time estimate comes from calibration runs on this machine: the sweep's first parameter
point with its own method, step and horizon, at two batch sizes (``CALIBRATION_STATES`` and up to
``CALIBRATION_LARGE`` initial conditions, each simulated twice: the first call compiles, the
second is timed). A line through the two timings gives a cost per call and a cost per
trajectory-step, which are summed over the chunks of the whole sweep, certification's re-runs at
dt/2 included, and its escalation to dt/4, dt/8, … and the continuation to ``max_periods`` at the
shares measured on the shipped specs (``ESCALATED_SHARE``, ``CONTINUED_SHARE``), and the
verdict's discriminating runs at dt/2 (``simulation.discriminate.SHIPPED_SHARE`` of the trajectories
certification does not re-run). The measured rate is named in the report.
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np

from ...laws import LAWS
from ...laws.base import is_exponent
from ...simulation import plan_steps
from ...simulation.continuation import extended_plan
from ...simulation.discriminate import SHIPPED_SHARE as DISCRIMINATION_SHARE
from ...simulation.pairs import block_for, rerun_shapes
from ..spec.sweep_spec import build_system
from .layout import batch_values
from .memory import BYTES_PER_TRAJECTORY, chunk_memory, results_memory
from .sweep_plan import SweepPlan, static_options

#: initial conditions of the two calibration runs (the larger one at most a chunk)
CALIBRATION_STATES = 256
CALIBRATION_LARGE = 4096
#: share of the checked pairs that each level beyond dt/2 re-runs (of the previous level's), measured
#: on the shipped specs
ESCALATED_SHARE = 0.3
#: share of the trajectories continued to ``max_periods`` (still descending near tol at the horizon)
CONTINUED_SHARE = 0.1


@dataclasses.dataclass(frozen=True)
class Preflight:
    trajectories: int
    chunks: int
    steps_per_trajectory: int  # the longest over the laws
    trajectory_steps: int  # every step of the sweep, certification's re-runs and continuation included
    chunk_bytes: int  # estimated peak of one chunk's arrays in a worker
    results_bytes: int  # held in memory by a NetCDF output (0 when the output streams)
    output_bytes: int  # upper bound of the results file on disk (uncompressed)
    calls: int = 0  # compiled calls of the sweep (a chunk, and its dt/2 re-run when certifying)
    rate: float | None = None  # trajectory-steps per second measured here, per-call cost aside
    call_seconds: float | None = None  # cost of a call beyond its steps
    compile_seconds: float | None = None  # of every distinct compiled call, once per worker
    rate_source: str = "not calibrated"
    upper_bound: str = ""  # why the counts are a ceiling (adaptive refinement, sequential sampling)
    run_calls: int = 0  # compiled calls of the runs themselves (a chunk: one per static value in it)
    static_values: int = 1  # distinct values of the swept t0 and implementation numbers (each compiles)

    def wall_seconds(self, workers: int = 1) -> float | None:
        """Estimated wall time with ``workers`` processes each as fast as this one (compile once per worker)."""
        if self.rate is None:
            return None
        work = self.trajectory_steps / self.rate + self.calls * self.call_seconds
        return self.compile_seconds + work / max(1, workers)

    def describe(self, workers: int | None = None) -> str:
        lines = [
            f"trajectories: {self.trajectories:,} in {self.chunks:,} chunk(s)",
            f"steps: {self.steps_per_trajectory:,} per trajectory, {self.trajectory_steps:,} trajectory-steps in all "
            "(certification's re-runs at dt/2 and finer, continuation in time and the verdict's dt/2 runs included)",
            f"memory: about {_mib(self.chunk_bytes)} per worker for a chunk's arrays, plus the JAX runtime"
            + (
                f"; {_mib(self.results_bytes)} of results in memory (NetCDF output)"
                if self.results_bytes
                else "; results stream to the Zarr store"
            ),
            f"output: at most {_mib(self.output_bytes)} on disk (uncompressed), "
            "as much again in OUT.partial/ while it runs",
        ]
        if self.static_values > 1:
            lines.append(
                f"compiled calls: {self.run_calls:,} runs ({self.static_values} values of the swept t0 and "
                "implementation numbers, each its own compiled call within a chunk, padded to the chunk)"
            )
        if self.upper_bound:
            lines.append(f"upper bounds: {self.upper_bound}")
        if self.rate is None:
            lines.append("wall time: not estimated (no calibration run)")
        else:
            wall = self.wall_seconds(workers or 1)
            who = f"{workers} worker(s) as fast as this machine" if workers else "this process"
            lines.append(
                f"wall time: about {_duration(wall)} with {who}, at {self.rate / 1e6:.3g} M trajectory-steps/s "
                f"and {1e3 * self.call_seconds:.1f} ms per call ({self.rate_source}), "
                f"{self.compile_seconds:.1f} s to compile"
            )
        return "\n".join(lines)


def _mib(size: int) -> str:
    return f"{size / 2**30:.2f} GiB" if size >= 2**30 else f"{size / 2**20:.1f} MiB"


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def steps_of(plan: SweepPlan) -> tuple[int, int]:
    """``(steps per trajectory (the longest law), trajectory-steps of the whole sweep)``."""
    integration = plan.spec.integration
    certification = integration.certification
    total, longest = 0, 0
    for law_plan in plan.laws:
        step_plan, _, _ = plan_steps(LAWS[law_plan.name](**law_plan.values), integration.horizon, integration.step)
        steps = step_plan.total_steps
        longest = max(longest, steps)
        # one compiled call per chunk and static value in it (swept t0, implementation numbers)
        chunks = [g for c in plan.chunks if c.law == law_plan.index for g in _groups(law_plan, c.points)]
        padded = min(plan.point_block, law_plan.n_points) * plan.ic_block  # what each compiled call runs
        total += len(chunks) * padded * steps
        longer = extended_steps(step_plan, integration.horizon.max_periods)
        if longer:
            total += len(chunks) * _rerun(CONTINUED_SHARE * padded, padded) * longer
        share = 0.0
        if certification is not None:
            # a sample of K of the sweep's states, at every point: K/N of each chunk on average
            count = plan.initial_conditions.count
            share = 1.0 if certification.sample is None else min(1.0, certification.sample / count)
            checked = int(np.ceil(share * padded))
            total += len(chunks) * checked * 2 * steps  # the dt/2 re-run has twice the steps
            for level in range(2, certification.levels + 1):  # the escalation: 2**level the steps
                total += len(chunks) * _rerun(ESCALATED_SHARE ** (level - 1) * checked, padded) * 2**level * steps
        # the discriminating run at dt/2 of the undecided trajectories certification did not run there
        discriminated = int(np.ceil(DISCRIMINATION_SHARE * (1.0 - share) * padded))
        total += len(chunks) * discriminated * 2 * steps
    return longest, total


def _groups(law_plan, points: slice) -> list:
    return static_options(law_plan, np.arange(points.start, points.stop))


def calls_and_values(plan: SweepPlan) -> tuple[int, int]:
    """``(compiled calls of the run itself, distinct static values)``: a chunk is one call per value of its
    points' swept t0 and implementation numbers, and each value compiles once."""
    calls, values = 0, 0
    for law_plan in plan.laws:
        calls += sum(len(_groups(law_plan, c.points)) for c in plan.chunks if c.law == law_plan.index)
        values += len(static_options(law_plan, np.arange(law_plan.n_points)))
    return calls, values


def exponent_settings(plan: SweepPlan, law_plan) -> int:
    """Distinct compiled-in exponent settings of a law's batches: the sweep passes an exponent as a number
    where a batch has one value of it (``layout.batch_values``), and each setting compiles (unicycle_gains:
    a sampled point per batch, two κ2 values); an exponent with several values in a batch is traced."""
    law_class = LAWS[law_plan.name]
    names = [name for name in law_plan.values if is_exponent(law_class, name)]
    if plan.spec.basin_halfwidth:  # sequential sampling: one point per batch
        blocks = [slice(point, point + 1) for point in range(law_plan.n_points)]
    else:
        blocks = [chunk.points for chunk in plan.chunks if chunk.law == law_plan.index]
    settings = set()
    for block in blocks:
        columns = {name: law_plan.values[name][block] for name in names}
        values = [batch_values(law_class, name, column, len(column)) for name, column in columns.items()]
        settings.add(tuple(float(value) if np.ndim(value) == 0 else None for value in values))
    return max(1, len(settings))


def extended_steps(step_plan, max_periods) -> int:
    """Steps of a trajectory continued to ``max_periods`` (0: no continuation)."""
    longer = extended_plan(step_plan, max_periods)
    return 0 if longer is None else longer.total_steps


def _rerun(expected: float, padded: int) -> int:
    """Pairs of a re-run of ``expected`` of a call's ``padded`` pairs, as ``simulate`` pads them (``block_for``)."""
    return block_for(max(1, int(np.ceil(expected))), padded)


def reruns(spec) -> int:
    """Compiled calls per chunk beyond the run itself: each certification level, the continuation."""
    integration = spec.integration
    levels = 0 if integration.certification is None else integration.certification.levels
    return levels + (integration.horizon.max_periods is not None)


def estimate(plan: SweepPlan, streaming: bool, calibrate: bool = True) -> Preflight:
    spec = plan.spec
    n_states = plan.initial_conditions.n_states
    steps, total = steps_of(plan)
    output = plan.n_trajectories * BYTES_PER_TRAJECTORY + plan.initial_conditions.count * n_states * 8
    # a chunk, its re-runs, and the verdict's discriminating run at dt/2
    run_calls, static_values = calls_and_values(plan)
    calls = run_calls * (2 + reruns(spec))
    ceiling = []
    if spec.initial_conditions.refine:
        ceiling.append(
            "adaptive refinement runs a fraction of the effective grid (6.9 % of 512 x 512 on the paper "
            "slice from 16 x 16), these are the uniform map's trajectories and time"
        )
    if spec.basin_halfwidth:
        ceiling.append("sequential sampling stops each point at its half-width, these count every state of the sample")
    preflight = Preflight(
        plan.n_trajectories,
        len(plan.chunks),
        steps,
        total,
        chunk_memory(spec, n_states),
        0 if streaming else results_memory(spec, plan.laws, n_states),
        output,
        calls,
        upper_bound="; ".join(ceiling),
        run_calls=run_calls,
        static_values=static_values,
    )
    if not calibrate:
        return preflight
    rate, call_seconds, compile_seconds, sizes = calibration(plan)
    # for every static value and exponent setting: the run compiled in, and the re-runs (traced steps) in
    # their padded shapes (``simulation.pairs.rerun_shapes``), one per re-run call at most
    shapes = len(rerun_shapes(plan.point_block * plan.ic_block))
    configurations = sum(
        len(static_options(law_plan, np.arange(law_plan.n_points))) * exponent_settings(plan, law_plan)
        for law_plan in plan.laws
    )
    compiles = (1 + min(shapes, 1 + reruns(spec))) * configurations
    return dataclasses.replace(
        preflight,
        rate=rate,
        call_seconds=call_seconds,
        compile_seconds=compiles * compile_seconds,
        rate_source=(
            f"calibrated here on {' and '.join(map(str, sizes))} states at the first parameter point, {_device()}"
        ),
    )


def _device() -> str:
    import jax

    devices = jax.local_devices()
    return f"{devices[0].platform} x{len(devices)}"


def calibration(plan: SweepPlan) -> tuple[float, float, float, tuple]:
    """``(trajectory-steps per second, seconds per call, compile seconds, batch sizes)`` measured here."""
    from ...simulation import simulate

    law_plan = plan.laws[0]
    law = LAWS[law_plan.name](**{p: v[:1] for p, v in law_plan.values.items()})
    system = build_system(plan.spec, law_plan.name)
    options = {**plan.simulate_kwargs(**static_options(law_plan, [0])[0][0]), "certification": None}
    step_plan, _, _ = plan_steps(law, plan.spec.integration.horizon, plan.spec.integration.step)
    largest = min(plan.initial_conditions.count, CALIBRATION_LARGE, plan.ic_block * plan.point_block)
    sizes = tuple(sorted({min(CALIBRATION_STATES, largest), largest}))
    runs, compile_seconds = [], 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for states in sizes:
            x0 = plan.initial_conditions.rows(0, states)
            if "implementation" in options:
                options["state_index"] = np.arange(states)
            timings = []
            for _ in range(2):
                start = time.perf_counter()
                result = simulate(system, law, x0, **options)
                np.asarray(result.settling_time)
                timings.append(time.perf_counter() - start)
            # the timed call includes the discriminating run at dt/2 (twice the steps) of its undecided share
            discriminated = float(np.mean(np.isfinite(result.floor_ratio)))
            runs.append((states * step_plan.total_steps * (1.0 + 2.0 * discriminated), timings[1]))
            compile_seconds = max(compile_seconds, timings[0] - timings[1])
    if len(runs) == 1:
        ((work, seconds),) = runs
        return work / max(seconds, 1e-9), 0.0, compile_seconds, sizes
    (small_work, small_time), (large_work, large_time) = runs
    per_step = max((large_time - small_time) / (large_work - small_work), 1e-12)
    call = max(0.0, small_time - per_step * small_work)
    return 1.0 / per_step, call, compile_seconds, sizes
