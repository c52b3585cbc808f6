"""The compiled batch: every (parameter point, initial state) pair of a chunk in one XLA call.

The step is single-trajectory code (the law, the system, the stepper), ``vmap``-ed over
the pairs and compiled once per static configuration (stepper, step plan, norm, chunk
size, unbatched parameter values). The loop carries the batch as contiguous rows (n, B)
and the settling ladder as (levels, B); the per-trajectory metrics are computed after it.

Unbatched (shape ()) parameters of the law and the system are compile-time constants:
they reach the compiled function as static Python numbers (``constants``), so that the
laws' exponents are known at trace time and the signed powers become sqrt and multiplies
where they can (``signed_power``); batched parameters (``params``, leaves (B,)) stay traced.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import settling
from ..integrators.registry import resolve_method
from ..norms import settling_norm_of_rows
from ..options import DEFAULT_METHOD, KEYWORDS, Horizon, Settling, Step, resolve
from ..settling import LadderCarry, SettlingContext
from .compiles import count_compilation
from .fields import phase_fields
from .implemented import (
    Held,
    LoopConfig,
    applied_control,
    disturbance_at,
    init_held,
    loop_field,
    perturbed_metrics,
    sample_rows,
    sampled_control,
)
from .loop_metrics import LoopRecords, bound_window, finish_records, init_records, update_records
from .metrics import (
    Candidates,
    LadderRecords,
    arrival_phase_of,
    keep_candidate,
    metrics_from_ladders,
    no_candidates,
    window_bounds,
)
from .pairs import split_params
from .plan import StepPlan, plan_steps
from .schedule import StepCounts, counted_steps, fixed_steps, run_counted_schedule, run_schedule
from .sharded import batch_mesh, per_device


def settling_weights(law, dtype):
    """The weights of the settling norm ρ̄, as one array (n,)."""
    return jnp.stack([jnp.asarray(w, dtype) for w in law.settling_weights()])


def step_size(params, plan, horizon):
    """h = T/(2·steps_per_half_period) for a periodic law, horizon/steps otherwise.

    ``plan``: a :class:`StepPlan` or its :class:`~stabjax.simulation.schedule.StepCounts`.
    """
    _, law = params
    if plan.periodic:
        return law.T / (2 * plan.steps_per_phase)
    return horizon / plan.total_steps


def per_trajectory(fn, params, constants, batch):
    """``fn`` of each trajectory's parameters, shape (B, ...); computed once when nothing is batched."""
    if not jax.tree.leaves(params):
        value = fn(eqx.combine(params, constants))
        return jnp.broadcast_to(value, (batch,) + jnp.shape(value))
    return jax.vmap(lambda p: fn(eqx.combine(p, constants)))(params)


class BatchState(NamedTuple):
    """The loop state of a batched scan; trajectories last.

    Attributes:
        x: the states as rows, shape (n, B).
        k: the absolute step counter (``plan.start_step`` at t0), int32.
        ladder: the settling ladder, leaves (LEVELS, B) or (B,).
        diverged: whether each trajectory left the finite states or the blow-up bound, (B,).
        size: the settling norm of ``x`` (a diverged trajectory's is frozen with its state), (B,).
        candidates: the first-settling candidates kept at period ends within tol.
        held: the controller's held control and delay buffer (``implemented``).
        records: the loop metrics' records (``loop_metrics``).
    """

    x: jax.Array
    k: jax.Array
    ladder: LadderCarry
    diverged: jax.Array
    size: jax.Array
    candidates: Candidates
    held: Held
    records: LoopRecords


def _rows_step(stepper, system, phase: int, constants):
    """One step of every trajectory on states laid out as rows, shape (n, B).

    The single-trajectory step is ``vmap``-ed over the last axis of the state (and the
    leading axis of parameters and step sizes), so that the loop carries contiguous rows x_i
    of length B; with the state as (B, n) every component access x[..., i] is strided.
    """

    def one(p, x, h):
        system_one, law_one = eqx.combine(p, constants)
        return stepper.step(phase_fields(system_one, law_one)[phase], x, h)

    return jax.vmap(one, in_axes=(0, 1, 0), out_axes=1)


def _loop_rows_step(stepper, phase: int, constants, loop: LoopConfig, inputs):
    """One step of every trajectory of the implemented loop (``implemented.loop_field``), on rows."""

    def one(p, x, h, u, index, k):
        system_one, law_one = eqx.combine(p, constants)
        d = disturbance_at(loop, inputs, index, k, h)
        return stepper.step(loop_field(loop, inputs, system_one, law_one, phase, u, d), x, h)

    return jax.vmap(one, in_axes=(0, 1, 0, 1, 0, None), out_axes=1)


def _control_rows(phase: int, constants, loop: LoopConfig | None, inputs):
    """The control each trajectory's law applies at the start of a step (saturated), on rows (m, B)."""

    def one(p, x):
        return applied_control(loop, inputs, eqx.combine(p, constants)[1], phase, x)

    return jax.vmap(one, in_axes=(0, 1), out_axes=1)


def _last_phase_control(controls, counts, params, x):
    """The control at the run's end, in the phase of its last step (a traced phase: ``lax.switch``)."""
    if not counts.periodic:
        return controls[0](params, x)
    phase = ((counts.start_step + counts.total_steps - 1) // counts.steps_per_phase) % len(controls)
    if isinstance(phase, int):
        return controls[phase](params, x)
    return jax.lax.switch(phase, [lambda x, c=c: c(params, x) for c in controls], x)


def simulate_batch(
    params,
    constants,
    x0,
    horizon,
    tol,
    blowup,
    plan: StepPlan,
    stepper,
    norm: str,
    loop: LoopConfig | None = None,
    loop_inputs=None,
    traced_steps: bool = False,
):
    """Simulate every (parameter point, initial state) pair of a chunk.

    Step for step, the results are those of a single-trajectory simulation.

    Args:
        params: the batched parameters of ``(system, law)``, leaves (B,) (``None`` where constant).
        constants: the unbatched parameters, static (``pairs.split_params``).
        x0: the initial states, shape (B, n).
        horizon: the run's duration (the last step's time from t0 for an autonomous law).
        tol: the settling tolerance.
        blowup: |x|_inf beyond this counts as divergence.
        plan: the step plan.
        stepper: a fixed-step :class:`~stabjax.integrators.AbstractStepper`, static.
        norm: the settling norm's name, static.
        loop: the implemented loop's structure (``implemented.LoopConfig``), static; ``None``: the law
            in continuous time, as it is.
        loop_inputs: its traced inputs (``implemented.LoopInputs``, state indices (B,) included).
        traced_steps: compile the plan's numbers in (``False``: the step is a constant of the
            program, the fastest to run) or trace them (``True``: one executable serves every step,
            horizon and start time, so the re-runs at h/2, h/4, … and over more periods of the same
            configuration compile once; it runs about 15 % slower and agrees to the rounding).

    Returns:
        The :class:`~stabjax.simulation.metrics.Metrics` of each pair, leaves (B, ...).
    """
    sampled = loop is not None and loop.steps_per_sample is not None
    window = bound_window(plan, loop.steps_per_sample if sampled else None)
    counts = StepCounts.of(plan, window_bounds(plan), plan.start_step + plan.total_steps - window, traced=traced_steps)
    schedule = None if traced_steps else plan
    mesh = batch_mesh(x0.shape[0])
    return _compiled_batch(
        params, constants, x0, horizon, tol, blowup, counts, schedule, stepper, norm, loop, loop_inputs, mesh
    )


@eqx.filter_jit
def _compiled_batch(
    params, constants, x0, horizon, tol, blowup, counts, schedule, stepper, norm, loop, loop_inputs, mesh
):
    # ``counts`` holds Python ints (static: ``schedule`` is the plan, run by ``run_schedule``) or
    # int32 arrays (traced: ``schedule`` is None, run by ``run_counted_schedule``)
    count_compilation("simulate_batch")  # runs when jit traces, i.e. once per compilation
    traced_counts, static_counts = eqx.partition(counts, eqx.is_array)
    index = None if loop_inputs is None else loop_inputs.state_index
    amplitudes = None if loop_inputs is None else loop_inputs._replace(state_index=None)

    def local(params, x0, index, horizon, tol, blowup, traced_counts, amplitudes):
        inputs = None if amplitudes is None else amplitudes._replace(state_index=index)
        counts = eqx.combine(traced_counts, static_counts)
        return _batch(params, constants, x0, horizon, tol, blowup, counts, schedule, stepper, norm, loop, inputs)

    return per_device(local, mesh, (params, x0, index), (horizon, tol, blowup, traced_counts, amplitudes))


def _batch(params, constants, x0, horizon, tol, blowup, counts, schedule, stepper, norm, loop, loop_inputs):
    system, law = eqx.combine(params, constants)  # structure only: leaves (B,) or constants
    periodic = counts.periodic
    dtype = x0.dtype
    batch = x0.shape[0]
    steps = per_trajectory(lambda p: jnp.asarray(step_size(p, counts, horizon), dtype), params, constants, batch)
    inverse_weights_rows = (1.0 / per_trajectory(lambda p: settling_weights(p[1], dtype), params, constants, batch)).T
    levels = settling.levels_for(tol)
    ladder = levels[:, None]
    first_start, second_start = counts.window_first, counts.window_second

    def size(x_rows):
        return settling_norm_of_rows(x_rows, inverse_weights_rows, norm)

    def phase_step(phase):
        rows_step = _rows_step(stepper, system, phase, constants)
        return lambda x: rows_step(params, x, steps)

    n_phases = len(law.phase_feedbacks())
    start = jnp.int32(counts.start_step)
    sampled = loop is not None and loop.steps_per_sample is not None
    if loop is None:
        step_functions = tuple(phase_step(phase) for phase in range(n_phases))
    else:
        loop_steps = tuple(_loop_rows_step(stepper, phase, constants, loop, loop_inputs) for phase in range(n_phases))
        step_functions = tuple(
            (lambda x, u, k, f=f: f(params, x, steps, u, loop_inputs.state_index, k)) for f in loop_steps
        )
    controls = tuple(_control_rows(phase, constants, loop, loop_inputs) for phase in range(n_phases))

    def take_for(phase):
        def take_one(p, x, index, sample):
            return sampled_control(loop, loop_inputs, eqx.combine(p, constants)[1], phase, x, index, sample)

        return take_one

    bound_start = counts.bound_start

    def body(state: BatchState, phase):
        # a trajectory whose step leaves the finite states or the blow-up bound is frozen at its
        # last good state; the size the ladder sees is then the frozen state's (carried, not recomputed)
        held = state.held
        if sampled:
            held = sample_rows(loop, loop_inputs, take_for(phase), params, held, state.x, state.k, start)
            u = held.u
        else:
            u = controls[phase](params, state.x)
        if loop is None:
            x_new = step_functions[phase](state.x)
        else:
            x_new = step_functions[phase](state.x, held.u, state.k)
        new_size, largest = size(x_new)
        diverged = state.diverged | ~jnp.isfinite(largest) | (largest > blowup)
        x_new = jnp.where(diverged[None, :], state.x, x_new)
        new_size = jnp.where(diverged, state.size, new_size)
        k = state.k + 1
        carry = settling.update_ladder(
            state.ladder, k, state.size, new_size, ladder, (k > first_start) & (k <= second_start), k > second_start
        )
        records = update_records(state.records, u, steps, state.k, start, new_size, k > bound_start)
        return BatchState(x_new, k, carry, diverged, new_size, state.candidates, held, records), None

    last_phase = len(step_functions) - 1

    def advance(state: BatchState, phase, length, period_end=None):
        # ``length`` < steps_per_phase: the partial first or last segment of a run from t0 > 0;
        # ``period_end``: whether the segment ends at a kT (static), or None: read from the step counter
        if schedule is None:
            state = counted_steps(body, length, state, phase)
        else:
            state, _ = fixed_steps(body, length)(state, phase)
        if periodic:
            carry = settling.close_interval(state.ladder, state.ladder.step_above >= state.k - length, state.size)
            state = state._replace(ladder=carry)
            if phase == last_phase and period_end is not False:  # a period end within tol: a first-settling candidate
                kept = keep_candidate(state.candidates, carry, state.size, tol, ~state.diverged)
                if period_end is None:
                    at_period_end = state.k % (n_phases * counts.steps_per_phase) == 0
                    kept = jax.tree.map(lambda new, old: jnp.where(at_period_end, new, old), kept, state.candidates)
                state = state._replace(candidates=kept)
        return state

    def advance_static(state, phase, length=counts.steps_per_phase, period_end=True):
        return advance(state, phase, length, period_end), None

    x0_rows = x0.T
    size0 = size(x0_rows)[0]
    carry0 = settling.init_ladder(size0, ladder)
    # the step counter k is absolute (k = start_step at t0), so exit times are absolute and the
    # phase intervals [mT/2, (m+1)T/2) of the settling estimate stay where the law switches
    n_controls = system.n_controls
    state = BatchState(
        x=x0_rows,
        k=start,
        ladder=carry0,
        diverged=jnp.zeros(size0.shape, bool),
        size=size0,
        candidates=no_candidates(carry0, size0),
        held=init_held(loop or LoopConfig(), n_controls, batch, dtype),
        records=init_records(size0, start, n_controls),
    )
    if schedule is None:
        final = run_counted_schedule(advance, state, counts, n_phases)
    else:
        final, _ = run_schedule(advance_static, state, schedule)
    u_end = None if sampled else _last_phase_control(controls, counts, params, final.x)
    loop_found = finish_records(final.records, steps, start, u_end)

    def by_trajectory(tree):  # trajectories last -> first: (LEVELS, B) -> (B, LEVELS), (K, LEVELS, B) -> (B, K, LEVELS)
        return jax.tree.map(lambda a: jnp.moveaxis(a, -1, 0), tree)

    records = LadderRecords(
        ladder=by_trajectory(final.ladder),
        candidates=Candidates(
            slots=by_trajectory(final.candidates.slots), sizes=final.candidates.sizes.T, count=final.candidates.count
        ),
        diverged=final.diverged | ~jnp.isfinite(size0),
        final_state=final.x.T,
        final_size=final.size,
    )
    arrival_phase = arrival_phase_of(law, periodic)
    # elementwise in the parameters, so the structure's (B,) leaves give it per trajectory
    exponent = law.tail_exponent(norm) if arrival_phase is not None else None
    tail_exponent = None if exponent is None else jnp.broadcast_to(jnp.asarray(exponent, dtype), (batch,))
    context = SettlingContext(
        levels=levels,
        step=steps,
        horizon=steps * (counts.start_step + counts.total_steps),
        interval=steps * counts.steps_per_phase if periodic else None,
        tail_exponent=tail_exponent,
        arrival_phase=arrival_phase,
    )
    # the ladder is shared, every other array has one row per trajectory
    context_axes = SettlingContext(
        levels=None,
        step=0,
        horizon=0,
        interval=None if context.interval is None else 0,
        tail_exponent=None if tail_exponent is None else 0,
        arrival_phase=arrival_phase,
    )
    found = jax.vmap(metrics_from_ladders, in_axes=(0, context_axes))(records, context)._replace(**loop_found)
    if loop is not None and loop.perturbs:
        found = perturbed_metrics(found)
    if schedule is not None and not schedule.start_step:
        return found
    origin = steps * counts.start_step  # times from t0
    return found._replace(
        settling_time=found.settling_time - origin, settling_time_at_tol=found.settling_time_at_tol - origin
    )


def lowered_batch(system, law, x0, *, horizon=None, step=None, method=DEFAULT_METHOD, settling=None, **keywords):
    """The compiled batch for these inputs, lowered: a ``jax.stages.Lowered`` (``.compile().as_text()``
    gives its optimised HLO).

    A documented internal entry point for benchmarks: the same function and arguments that
    ``simulate`` calls for one chunk of ``x0`` (scalar parameters only). ``horizon``, ``step``,
    ``settling`` and the plain ``keywords`` are those of :func:`~stabjax.simulate`; a tolerance
    left to the default rule is 1e-6 here. Lowered for one device: ``simulate`` on several runs the
    same program on each device's share (``sharded``).
    """
    groups = {cls: {key: keywords.pop(key, None) for key in KEYWORDS[cls]} for cls in (Horizon, Step, Settling)}
    if keywords:
        raise TypeError(f"lowered_batch got unexpected keyword arguments {sorted(keywords)}")
    horizon = resolve(Horizon, horizon, **groups[Horizon])
    step = resolve(Step, step, **groups[Step])
    settling = resolve(Settling, settling, **groups[Settling])
    tol = 1e-6 if settling.tol is None else settling.tol
    stepper = resolve_method(method, law).for_system(system)
    plan, _, t1 = plan_steps(law, horizon, step)
    x0 = jnp.asarray(x0)
    params, constants, _ = split_params((system, law), (), x0.dtype)
    params = jax.tree.map(lambda leaf: jnp.broadcast_to(leaf, (x0.shape[0],)), params)
    scalars = dict(
        horizon=jnp.asarray(float(t1), x0.dtype),
        tol=jnp.asarray(tol, x0.dtype),
        blowup=jnp.asarray(settling.blowup, x0.dtype),
    )
    counts = StepCounts.of(
        plan, window_bounds(plan), plan.start_step + plan.total_steps - bound_window(plan, None), traced=False
    )
    return _compiled_batch.lower(
        params,
        constants,
        x0,
        counts=counts,
        schedule=plan,
        stepper=stepper,
        norm=settling.norm,
        loop=None,
        loop_inputs=None,
        mesh=None,
        **scalars,
    ).lowered
