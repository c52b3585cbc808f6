"""The phase schedule: the one drive loop of the batched, single-trajectory and reference paths.

A law's phases run in time order, each as its own ``advance(state, phase)`` (a scan of
fixed steps, or one adaptive solve), so no step straddles a switching time and only the
active phase's feedback is evaluated. Periodic laws: phase 1, phase 2, … over
``n_half_periods`` half periods, whole periods as one ``lax.scan`` (compile time does not
grow with the horizon), a trailing half period after it.

The compiled batch runs the same schedule from counts that are traced, not static
(:func:`run_counted_schedule`): one executable serves every step, horizon and start time
of a configuration, so the re-runs at h/2, h/4, … and over more periods compile nothing.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .plan import StepPlan


def run_schedule(advance, state, plan: StepPlan):
    """Apply ``advance(state, phase) -> (state, outputs)`` over the plan's phases in time order.

    ``outputs`` (any pytree with a leading time axis, or ``None``) are concatenated in time
    order. Returns ``(state, outputs)``. A plan that starts inside a phase (``start_step``,
    t0 > 0) calls ``advance(state, phase, steps, period_end)`` for the partial first and last
    segments (``steps`` < steps_per_phase; ``period_end``: the segment ends at a kT).
    """
    if not plan.periodic:
        return advance(state, 0)
    if plan.start_step:
        return _from_start_step(advance, state, plan)
    return _from_phase_one(advance, state, plan.n_half_periods)


def _from_start_step(advance, state, plan):
    steps = plan.steps_per_phase
    phase, into = divmod(plan.start_step, steps)
    outputs = []
    state, out = advance(state, phase, steps - into, phase == 1)
    outputs.append(out)
    halves = plan.n_half_periods - 1  # whole half periods after the first segment
    if phase == 0 and halves:  # at T/2: a whole phase 2 first
        state, out = advance(state, 1)
        outputs.append(out)
        halves -= 1
    if halves:
        state, out = _from_phase_one(advance, state, halves)
        outputs.append(out)
    if into:  # the last, partial, segment: the phase that follows the whole half periods
        state, out = advance(state, (phase + plan.n_half_periods) % 2, into, False)
        outputs.append(out)
    outputs = [o for o in outputs if o is not None]
    if not outputs:
        return state, None
    return state, jax.tree.map(lambda *parts: jnp.concatenate(parts, 0), *outputs)


def _from_phase_one(advance, state, n_half_periods):
    n_full, extra = divmod(n_half_periods, 2)

    def one_period(state, _):
        state, first = advance(state, 0)
        state, second = advance(state, 1)
        return state, (first, second)

    outputs = []
    if n_full:
        state, (first, second) = jax.lax.scan(one_period, state, None, length=n_full)
        # (n_full, S, ...) twice -> (n_full * 2 * S, ...) in time order
        outputs.append(jax.tree.map(lambda a, b: jnp.stack([a, b], 1).reshape((-1,) + a.shape[2:]), first, second))
    if extra:
        state, first = advance(state, 0)
        outputs.append(first)
    if len(outputs) == 1:
        return state, outputs[0]
    return state, jax.tree.map(lambda *parts: jnp.concatenate(parts, 0), *outputs)


class StepCounts(NamedTuple):
    """A :class:`~stabjax.simulation.plan.StepPlan`'s numbers, static (ints) or traced (int32 arrays).

    Attributes:
        periodic: whether the run follows a periodic law's phases (always static).
        steps_per_phase: steps per half period (periodic laws) or the run's steps (autonomous).
        start_step: the absolute step of t0 (0 for autonomous laws).
        total_steps: the run's steps from t0.
        window_first, window_second: the final window's bounds (``metrics.window_bounds``).
        bound_start: the step after which the ultimate bound's window starts (``loop_metrics.bound_window``).
    """

    periodic: bool
    steps_per_phase: jax.Array
    start_step: jax.Array
    total_steps: jax.Array
    window_first: jax.Array
    window_second: jax.Array
    bound_start: jax.Array

    @classmethod
    def of(cls, plan: StepPlan, window_bounds: tuple[int, int], bound_start: int, traced: bool) -> "StepCounts":
        """The plan's numbers: Python ints (compiled in) or, ``traced``, int32 arrays."""
        numbers = (plan.steps_per_phase, plan.start_step, plan.total_steps, *window_bounds, bound_start)
        return cls(plan.periodic, *(jnp.asarray(n, jnp.int32) if traced else int(n) for n in numbers))


def run_counted_schedule(advance, state, counts: StepCounts, n_phases: int):
    """The schedule of :func:`run_schedule` from traced counts, without outputs.

    ``advance(state, phase, length)`` runs ``length`` (traced) steps of the static ``phase`` from
    ``state.k``; the loop runs segments up to the next switching time (or the end) until the
    absolute step ``start_step + total_steps``, each in the phase its first step lies in. Step for
    step the same updates as :func:`run_schedule`'s, in the same order.
    """
    if not counts.periodic:
        return advance(state, 0, counts.total_steps)
    per_phase = counts.steps_per_phase
    end = counts.start_step + counts.total_steps

    def segment(state):
        phase = (state.k // per_phase) % n_phases
        length = jnp.minimum(per_phase - state.k % per_phase, end - state.k)
        branches = [lambda s, p=p: advance(s, p, length) for p in range(n_phases)]
        return jax.lax.switch(phase, branches, state)

    return jax.lax.while_loop(lambda state: state.k < end, segment, state)


def counted_steps(body, length, state, phase):
    """``length`` (traced) steps of ``body(state, phase) -> (state, None)``."""
    return jax.lax.fori_loop(0, length, lambda _, s: body(s, phase)[0], state)


def fixed_steps(body, steps: int):
    """``advance`` for :func:`run_schedule` from a scan ``body(state, None) -> (state, output)``."""

    def advance(state, phase):
        return jax.lax.scan(lambda s, _: body(s, phase), state, None, length=steps)

    return advance
