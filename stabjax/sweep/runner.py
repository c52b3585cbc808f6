"""Chunked, resumable execution of a sweep: parameter points × initial conditions.

The work is cut into chunks (a block of parameter points × a block of initial
conditions, at most ``integration.chunk_size`` trajectories, padded to one shape so one
compiled function serves them all). With a ``partial_dir`` every finished chunk is saved
there (``partial.PartialDirectory``: checksums and identities in the manifest, a lock); a
rerun loads the finished chunks instead of recomputing them, recomputes damaged or foreign
ones, and refuses chunks written from another spec or by another stabjax source (``--restart``).
"""

from __future__ import annotations

import dataclasses
import os
from contextlib import nullcontext

import numpy as np

from ..laws import LAWS
from ..norms import dilate
from ..simulation import plan_steps
from ..simulation import simulate as stabjax_simulate
from ..tolerance import default_tolerance
from . import basin
from .initial_conditions import InitialConditions, from_spec
from .partial import PartialDirectory, now, source_digest  # noqa: F401  (source_digest: re-exported)
from .spec import Spec, SpecError, build_system

#: per-trajectory result fields copied from ``SimulationResult``
FIELDS = ("settling_time", "settling_time_error", "settling_time_at_tol", "converged", "status",
          "max_norm", "final_norm", "floor", "reexcited", "tail_spans_switch")
#: extra fields when certification is on
CERTIFY_FIELDS = ("certified", "settling_time_refined", "status_refined")


@dataclasses.dataclass(frozen=True)
class LawPlan:
    """One law's share of the sweep: its swept parameters and flattened parameter points."""

    index: int
    name: str
    swept: tuple  # names of the swept parameters this law has, in spec order
    shape: tuple  # lengths of those
    values: dict  # parameter -> (P,) values at every point (fixed ones broadcast)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape, dtype=int))


@dataclasses.dataclass(frozen=True)
class Chunk:
    law: int
    number: int
    points: slice
    ics: slice

    @property
    def name(self) -> str:
        return f"L{self.law}_{self.number:05d}"

    @property
    def identity(self) -> str:
        """What the chunk covers (a chunk file records it: a file copied over another is detected)."""
        return f"{self.name}:points {self.points.start}-{self.points.stop}:ics {self.ics.start}-{self.ics.stop}"


@dataclasses.dataclass(frozen=True)
class SweepPlan:
    spec: Spec
    laws: tuple  # LawPlan per law
    initial_conditions: InitialConditions
    chunks: tuple
    point_block: int
    ic_block: int
    tol: float  # settling tolerance used for every chunk

    def simulate_kwargs(self) -> dict:
        return {**self.spec.integration.simulate_kwargs(), "tol": self.tol,
                "chunk_size": self.spec.integration.chunk_size}

    @property
    def n_trajectories(self) -> int:
        return sum(law.n_points for law in self.laws) * len(self.initial_conditions.x0)


def plan_sweep(spec: Spec) -> SweepPlan:
    """Lay out the parameter points, the initial conditions and the chunks."""
    swept = dict(spec.swept)
    law_plans = []
    for index, name in enumerate(spec.laws):
        names = LAWS[name].parameter_names()
        relevant = tuple(p for p in spec.swept_names if p in names)
        shape = tuple(len(swept[p]) for p in relevant)
        grids = np.meshgrid(*(swept[p] for p in relevant), indexing="ij") if relevant else []
        n_points = int(np.prod(shape, dtype=int))
        values = {p: np.full(n_points, float(spec.fixed[p])) for p in names if p in spec.fixed}
        values.update({p: g.ravel().astype(float) for p, g in zip(relevant, grids)})
        law_plans.append(LawPlan(index, name, relevant, shape, values))
    _check_step_plan(spec, law_plans)
    system = build_system(spec, spec.laws[0])
    _check_memory(spec, law_plans, system.n_states)
    weights = _dilation_weights(spec, law_plans)
    ics = from_spec(spec.initial_conditions, system.state_names, weights)
    n_ics = len(ics.x0)
    ic_block = min(n_ics, spec.integration.chunk_size)
    point_block = max(1, spec.integration.chunk_size // ic_block)
    chunks = []
    for law in law_plans:
        number = 0
        for p0 in range(0, law.n_points, point_block):
            for i0 in range(0, n_ics, ic_block):
                chunks.append(Chunk(law.index, number, slice(p0, min(p0 + point_block, law.n_points)),
                                    slice(i0, min(i0 + ic_block, n_ics))))
                number += 1
    return SweepPlan(spec, tuple(law_plans), ics, tuple(chunks), point_block, ic_block,
                     _tolerance(spec, law_plans))


def _tolerance(spec, law_plans) -> float:
    """The spec's tol, or (``tol = "auto"``) the simulator's default rule applied once to the
    whole sweep — max(default, 10 × a priori residual) over every parameter point — so that
    results do not depend on how the sweep is cut into chunks."""
    if spec.integration.tol is not None:
        return spec.integration.tol
    horizon = spec.integration.step_kwargs()
    tolerances = []
    for plan in law_plans:
        law = LAWS[plan.name](**plan.values)
        _, dt_values, _ = plan_steps(law, **horizon)
        tolerances.append(default_tolerance(law, dt_values, spec.integration.dtype, spec.integration.norm))
    return float(max(tolerances))


#: bytes per trajectory the in-process runner holds: its result fields (and certification's) as
#: float64, plus the initial state
BYTES_PER_TRAJECTORY = 8 * (len(FIELDS) + len(CERTIFY_FIELDS))


def _ic_count(ic) -> tuple[int, str]:
    if ic.kind == "grid":
        return int(np.prod(ic.resolution, dtype=np.int64)), "initial_conditions.resolution"
    if ic.kind in ("box", "ball"):
        return int(ic.count), "initial_conditions.count"
    directions = ic.directions if isinstance(ic.directions, int) else len(ic.directions)
    return int(directions) * len(ic.radii), "initial_conditions.radii"


def _available_memory() -> int:
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def _check_memory(spec, law_plans, n_states) -> None:
    """Refuse, before allocating anything, a sweep whose results do not fit in memory (``--check`` too)."""
    n_ics, key = _ic_count(spec.initial_conditions)
    n_points = sum(plan.n_points for plan in law_plans)
    needed = n_points * n_ics * BYTES_PER_TRAJECTORY + n_ics * n_states * 8
    available = _available_memory()
    if needed > available // 2:
        raise SpecError(spec.source, key,
                        f"a sweep whose results fit in memory: {n_points} parameter points x {n_ics} initial conditions "
                        f"need about {needed / 2**30:.1f} GiB, more than half of the {available / 2**30:.1f} GiB "
                        "available; reduce it (or the swept values)")


def _check_step_plan(spec, law_plans) -> None:
    """The run's step planning, done at planning time (``--check`` included): ``SpecError`` naming the key."""
    horizon = spec.integration.step_kwargs()
    for plan in law_plans:
        try:
            plan_steps(LAWS[plan.name](**plan.values), **horizon)
        except ValueError as error:
            key = next((k for k in ("dt", "steps", "steps_per_half_period", "periods", "t1")
                        if k in horizon and k.split("_")[0] in str(error)), "integration")
            raise SpecError(spec.source, key if key == "integration" else f"integration.{key}",
                            f"steps that fit law {plan.name}: {error}") from None


def _dilation_weights(spec, law_plans):
    """The laws' weights r (last phase), required constant over the sweep, for balls and rays."""
    ic = spec.initial_conditions
    if ic.kind not in ("ball", "rays") or ic.weights is not None:
        return ic.weights
    found = None
    for plan in law_plans:
        law = LAWS[plan.name](**plan.values)
        weights = np.stack(np.broadcast_arrays(*(np.asarray(w, float) for w in law.weights)), axis=-1)
        weights = weights.reshape(-1, weights.shape[-1])
        if np.ptp(weights, axis=0).max() > 1e-12 or (found is not None and np.abs(found - weights[0]).max() > 1e-12):
            raise SpecError(spec.source, "initial_conditions.weights",
                            "explicit weights: the laws' weights vary over the sweep "
                            f"(swept: {list(spec.swept_names)})")
        found = weights[0]
    return tuple(found.tolist())


# -- execution ---------------------------------------------------------------------------
def _take(array, index_slice, block):
    """Rows ``index_slice`` of ``array`` padded to ``block`` rows by repeating the last one."""
    idx = np.arange(index_slice.start, index_slice.stop)
    idx = np.concatenate([idx, np.full(block - len(idx), idx[-1], dtype=int)])
    return array[idx]


def run_chunk(plan: SweepPlan, chunk: Chunk, simulate) -> dict:
    """Simulate one chunk; returns the result fields, shape (points, ics), unpadded."""
    spec = plan.spec
    law_plan = plan.laws[chunk.law]
    point_block = min(plan.point_block, law_plan.n_points)
    params = {p: _take(v, chunk.points, point_block) for p, v in law_plan.values.items()}
    law = LAWS[law_plan.name](**params)
    x0 = _take(plan.initial_conditions.x0, chunk.ics, plan.ic_block)
    system = build_system(spec, law_plan.name)
    result = simulate(system, law, x0, **plan.simulate_kwargs())
    n_points = chunk.points.stop - chunk.points.start
    n_ics = chunk.ics.stop - chunk.ics.start
    fields = FIELDS + (CERTIFY_FIELDS if spec.integration.certify else ())
    out = {}
    for name in fields:
        if not hasattr(result, name):
            raise RuntimeError(f"stabjax.simulate returned no field {name!r} (see docs/DESIGN.md)")
        value = np.asarray(getattr(result, name))
        out[name] = value.reshape(point_block, plan.ic_block)[:n_points, :n_ics]
    return out


def simulate_converged(plan, law_index, point, x0, simulate):
    """Whether each of the states ``x0`` (D, n) converges at one parameter point."""
    spec = plan.spec
    law_plan = plan.laws[law_index]
    params = {p: v[point : point + 1] for p, v in law_plan.values.items()}
    law = LAWS[law_plan.name](**params)
    system = build_system(spec, law_plan.name)
    result = simulate(system, law, x0, **plan.simulate_kwargs())
    return np.asarray(result.converged).reshape(-1).astype(bool)


@dataclasses.dataclass
class SweepResult:
    """Raw arrays of a finished sweep: per law, fields of shape (points, ics)."""

    plan: SweepPlan
    fields: list  # per law: dict name -> (P, N)
    bisection: list  # per law: (lower, upper) of shape (P, D), or None
    created: str
    device: str


def _device() -> str:
    import jax

    devices = jax.local_devices()
    return f"{devices[0].platform} x{len(devices)}"


def execute(plan: SweepPlan, simulate=None, partial_dir=None, progress=None, after_chunk=None) -> SweepResult:
    """Run (or resume) every chunk of ``plan``.

    Args:
        simulate: the simulator (default ``stabjax.simulate``); a stand-in speeds up unit tests.
        partial_dir: where finished chunks are kept for resuming (``None``: in memory only).
        progress: optional ``callable(done, total)`` in trajectories.
        after_chunk: optional ``callable(number_of_chunks_computed)`` after each computed chunk
            is saved (tests raise from it to simulate an interruption).
    """
    simulate = simulate or stabjax_simulate
    spec = plan.spec
    partial = PartialDirectory(partial_dir, spec) if partial_dir is not None else None
    with partial if partial is not None else nullcontext():
        created = partial.manifest["created"] if partial is not None else now()
        n_ics = len(plan.initial_conditions.x0)
        fields = FIELDS + (CERTIFY_FIELDS if spec.integration.certify else ())
        results = [
            {name: np.empty((law.n_points, n_ics), dtype=_dtype(name)) for name in fields} for law in plan.laws
        ]
        total = plan.n_trajectories
        done = 0
        computed = 0
        for chunk in plan.chunks:
            arrays = partial.load(chunk.name, chunk.identity, fields) if partial is not None else None
            if arrays is None:
                arrays = run_chunk(plan, chunk, simulate)
                if partial is not None:
                    partial.save(chunk.name, chunk.identity, arrays)
                computed += 1
                if after_chunk is not None:
                    after_chunk(computed)
            for name in fields:
                results[chunk.law][name][chunk.points, chunk.ics] = arrays[name]
            done += (chunk.points.stop - chunk.points.start) * (chunk.ics.stop - chunk.ics.start)
            if progress is not None:
                progress(done, total)
        bisection = [_bisect(plan, law, results[law.index], simulate, partial) for law in plan.laws]
    return SweepResult(plan, results, bisection, created, _device())


def _dtype(name):
    return np.int8 if name in ("converged", "status", "certified", "status_refined", "reexcited",
                               "tail_spans_switch") else np.float64


def _bisect(plan, law_plan, results, simulate, partial):
    """Refine the basin radius along each ray by bisection (``bisection_steps`` > 0)."""
    ic = plan.spec.initial_conditions
    ics = plan.initial_conditions
    if ic.kind != "rays":
        return None
    shape = (law_plan.n_points,) + ics.shape  # (P, D, R)
    lower, upper = basin.basin_radius_from_grid(results["converged"].reshape(shape).astype(bool),
                                                ics.coords["radius"])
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
