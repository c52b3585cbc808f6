"""The plan of a sweep: parameter points × initial conditions, cut into chunks.

The work is cut into chunks (a box of parameter points × a box of initial conditions,
``layout.flat_boxes``, at most ``integration.chunk_size`` trajectories, padded to one shape so
one compiled function serves them all). ``run.execution.execute`` runs them, in this process or on
a Dask cluster, and keeps or streams their results.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ...config import configure_defaults
from ...integrators.registry import AUTO, SAMPLED_AUTO_METHOD, SAMPLED_CHOICE, auto_choice, resolve_method
from ...integrators.semi_implicit import SemiImplicitEuler
from ...laws import LAWS
from ...settling import default_tolerance
from ...simulation import plan_steps
from ..spec.sweep_spec import START_TIME, Spec, SpecError, build_system
from .initial_conditions import InitialConditions, from_spec
from .layout import flat_boxes
from .memory import _check_memory


@dataclasses.dataclass(frozen=True)
class LawPlan:
    """One law's share of the sweep: its swept parameters and flattened parameter points."""

    index: int
    name: str
    swept: tuple  # names of the swept parameters this law has (and t0 when swept), in spec order
    shape: tuple  # lengths of those
    values: dict  # law parameter -> (P,) values at every point (fixed ones broadcast)
    t0: np.ndarray | None = None  # (P,) start times when t0 is swept
    implementation: dict = dataclasses.field(default_factory=dict)  # swept implementation number -> (P,) values
    sampled_dt: np.ndarray | None = None  # (P,) steps where a sampled loop's points have several (a swept T)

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

    def simulate_kwargs(self, t0=None, implementation=None) -> dict:
        """Keyword arguments for ``stabjax.simulate``: the spec's options with the sweep's tolerance,
        a swept start time ``t0`` and the ``[implementation]`` at a point (``implementation``: the swept
        implementation numbers' values there). No ``implementation`` keyword when the spec sets none."""
        integration = self.spec.integration
        horizon = integration.horizon if t0 is None else integration.horizon.starting_at(t0)
        built = self.spec.implementation.build(implementation)
        return {
            **integration.simulate_kwargs(),
            "horizon": horizon,
            "settling": integration.settling.with_tol(self.tol),
            "chunk_size": integration.chunk_size,
            **({"implementation": built} if built is not None else {}),
        }

    @property
    def n_trajectories(self) -> int:
        return sum(law.n_points for law in self.laws) * self.initial_conditions.count

    @property
    def n_points(self) -> int:
        return sum(law.n_points for law in self.laws)

    def method_attrs(self) -> dict:
        """Results-file attributes of the method: the spec's, or with ``"auto"`` what each law took and why."""
        integration = self.spec.integration
        if integration.method == AUTO and self.spec.implementation.samples:
            return {"method": SAMPLED_AUTO_METHOD, "method_choice": SAMPLED_CHOICE}
        if integration.method != AUTO:
            semi_implicit = integration.method == "semi_implicit_euler"
            return {
                "method": integration.method,
                **({"implicit_components": integration.implicit} if semi_implicit else {}),
            }
        laws = [LAWS[plan.name](**plan.values) for plan in self.laws]
        steppers = [resolve_method(AUTO, law) for law in laws]
        attrs = {"method": ", ".join(dict.fromkeys(stepper.method_name for stepper in steppers))}
        components = [stepper.components for stepper in steppers if isinstance(stepper, SemiImplicitEuler)]
        if components:
            attrs["implicit_components"] = ", ".join(dict.fromkeys(components))
        return {**attrs, "method_choice": "; ".join(dict.fromkeys(auto_choice(law) for law in laws))}


def plan_sweep(spec: Spec, streaming: bool = False) -> SweepPlan:
    """Lay out the parameter points, the initial conditions and the chunks.

    ``streaming``: the results go to a Zarr store chunk by chunk (``zarr_output``) rather than
    into memory, so only a chunk's memory is checked, not the whole sweep's.
    """
    configure_defaults()  # a Dask worker gets its spec unpickled, not parsed: float64 before any array
    swept = dict(spec.swept)
    static = (START_TIME, *spec.implementation.swept)  # swept, but not law parameters
    law_plans = []
    for index, name in enumerate(spec.laws):
        names = LAWS[name].parameter_names()
        relevant = tuple(p for p in spec.swept_names if p in names or p in static)
        shape = tuple(len(swept[p]) for p in relevant)
        grids = np.meshgrid(*(swept[p] for p in relevant), indexing="ij") if relevant else []
        n_points = int(np.prod(shape, dtype=int))
        values = {p: np.full(n_points, float(spec.fixed[p])) for p in names if p in spec.fixed}
        values.update({p: g.ravel().astype(float) for p, g in zip(relevant, grids, strict=False)})
        start_times = values.pop(START_TIME, None)
        implementation = {p: values.pop(p) for p in spec.implementation.swept}
        law_plans.append(LawPlan(index, name, relevant, shape, values, start_times, implementation))
    _check_step_plan(spec, law_plans)
    law_plans = _check_sample_period(spec, law_plans)
    system = build_system(spec, spec.laws[0])
    _check_memory(spec, law_plans, system.n_states, streaming)
    weights = _dilation_weights(spec, law_plans)
    ics = from_spec(spec.initial_conditions, system.state_names, weights)
    chunks, point_block, ic_block = _chunk_layout(law_plans, ics, spec.integration.chunk_size)
    return SweepPlan(spec, tuple(law_plans), ics, chunks, point_block, ic_block, _tolerance(spec, law_plans))


def _chunk_layout(law_plans, ics, chunk_size):
    """Chunks that are boxes of the output layout (``layout.flat_boxes``): at most ``chunk_size``
    trajectories, a range of initial conditions times a range of one law's parameter points, so that
    a finished chunk is one rectangular region of every variable."""
    ic_ranges = flat_boxes(ics.shape, chunk_size)
    ic_block = max(stop - start for start, stop in ic_ranges)
    point_budget = max(1, chunk_size // ic_block)
    chunks, point_block = [], 1
    for law in law_plans:
        number = 0
        for p0, p1 in flat_boxes(law.shape, point_budget):
            point_block = max(point_block, p1 - p0)
            for i0, i1 in ic_ranges:
                chunks.append(Chunk(law.index, number, slice(p0, p1), slice(i0, i1)))
                number += 1
    return tuple(chunks), point_block, ic_block


def _tolerance(spec, law_plans) -> float:
    """The spec's tol, or (``tol = "auto"``) the simulator's default rule applied once to the
    whole sweep — max(default, 10 × a priori residual) over every parameter point — so that
    results do not depend on how the sweep is cut into chunks."""
    integration = spec.integration
    if integration.settling.tol is not None:
        return integration.settling.tol
    tolerances = []
    method = integration.simulate_kwargs()["method"]
    if integration.method == AUTO and spec.implementation.samples:
        method = SAMPLED_AUTO_METHOD
    for plan in law_plans:
        law = LAWS[plan.name](**plan.values)
        _, dt_values, _ = plan_steps(law, integration.horizon, integration.step)
        explicit_floor = resolve_method(method, law).leaves_explicit_floor(build_system(spec, plan.name))
        tolerances.append(
            default_tolerance(law, dt_values, integration.dtype, integration.settling.norm, explicit_floor)
        )
    return float(max(tolerances))


def _check_step_plan(spec, law_plans) -> None:
    """The run's step planning, done at planning time (``--check`` included): ``SpecError`` naming the key."""
    horizon, step = spec.integration.horizon, spec.integration.step
    given = [key for key in ("t1", "periods") if getattr(horizon, key) is not None] + list(step.attrs())
    for plan in law_plans:
        law = LAWS[plan.name](**plan.values)
        try:
            plan_steps(law, horizon, step)
            for t0 in np.unique(plan.t0) if plan.t0 is not None else ():
                try:
                    plan_steps(law, horizon.starting_at(float(t0)), step)
                except ValueError as error:
                    raise SpecError(
                        spec.source, f"sweep.{START_TIME}", f"start times that fit law {plan.name}: {error}"
                    ) from None
        except ValueError as error:
            key = next(
                (
                    k
                    for k in ("dt", "steps", "steps_per_half_period", "periods", "t1")
                    if k in given and k.split("_")[0] in str(error)
                ),
                "integration",
            )
            raise SpecError(
                spec.source,
                key if key == "integration" else f"integration.{key}",
                f"steps that fit law {plan.name}: {error}",
            ) from None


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
            raise SpecError(
                spec.source,
                "initial_conditions.weights",
                f"explicit weights: the laws' weights vary over the sweep (swept: {list(spec.swept_names)})",
            )
        found = weights[0]
    return tuple(found.tolist())


def _check_sample_period(spec, law_plans) -> list:
    """A sample period that is a whole multiple of the step at every point, else ``SpecError`` naming its key.

    Returns:
        The law plans, with ``sampled_dt`` where a law's points have several steps (a swept T): a compiled
        call holds one number of steps per sample, so they are grouped by it (``static_options``).
    """
    implementation = spec.implementation
    swept = "sample_period" in implementation.swept
    if not implementation.samples:
        return law_plans
    key = implementation.key("sample_period")
    out = []
    for plan in law_plans:
        law = LAWS[plan.name](**plan.values)
        _, dt, _ = plan_steps(law, spec.integration.horizon, spec.integration.step)
        periods = plan.implementation["sample_period"] if swept else implementation.fixed["sample_period"]
        ratio = np.broadcast_to(np.asarray(periods, float) / np.asarray(dt, float), (plan.n_points,))
        bad = (np.abs(ratio - np.round(ratio)) > SAMPLE_RTOL * np.maximum(ratio, 1.0)) | (np.round(ratio) < 1)
        if np.any(bad):
            i = int(np.argmax(bad))
            step = float(np.broadcast_to(np.asarray(dt, float), (plan.n_points,))[i])
            raise SpecError(
                spec.source,
                key,
                f"expected a whole multiple of the step dt = {step:.6g} s (law {plan.name}), "
                f"got {float(np.broadcast_to(periods, ratio.shape)[i]):.6g} s ({ratio[i]:.6g} steps)",
            )
        steps = np.broadcast_to(np.asarray(dt, float), (plan.n_points,))
        out.append(dataclasses.replace(plan, sampled_dt=steps.copy()) if np.unique(steps).size > 1 else plan)
    return out


#: how far Ts / dt may be from a whole number (rounding of the two floats)
SAMPLE_RTOL = 1e-9
#: the grouping column of ``static_options`` for a sampled loop's step
SAMPLED_DT = "dt"


def static_options(law_plan, points) -> list:
    """The points' arguments of ``SweepPlan.simulate_kwargs`` that a compiled call holds fixed (a swept
    ``t0``, swept implementation numbers), grouped: ``[(kwargs, mask over points), ...]``, one per value."""
    points = np.asarray(points)
    columns = ([("t0", law_plan.t0)] if law_plan.t0 is not None else []) + list(law_plan.implementation.items())
    if law_plan.sampled_dt is not None:  # grouped by it, not an argument: the law's T gives it
        columns.append((SAMPLED_DT, law_plan.sampled_dt))
    if not columns:
        return [({}, np.ones(len(points), bool))]
    table = np.stack([np.asarray(values, float)[points] for _, values in columns], axis=-1)
    groups = []
    for row in np.unique(table, axis=0):
        mask = np.all(table == row, axis=-1)
        kwargs = {}
        for (name, _), value in zip(columns, row, strict=True):
            if name == SAMPLED_DT:
                continue
            if name == "t0":
                kwargs["t0"] = float(value)
            else:
                kwargs.setdefault("implementation", {})[name] = float(value)
        groups.append((kwargs, mask))
    return groups


def start_time(law_plan, point) -> dict:
    """``{"t0": ...}`` of a point when t0 is swept, else nothing (a fixed t0 is in the spec's horizon):
    the arguments of ``SweepPlan.simulate_kwargs``."""
    return {} if law_plan.t0 is None else {"t0": float(law_plan.t0[point])}
