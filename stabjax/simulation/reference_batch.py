"""The reference path: adaptive solves phase by phase, sampled on the fixed-step grid, same metrics.

Each phase interval is one ``Reference.solve_interval`` (diffrax Tsit5 + PID), driven by
the same phase schedule as the fixed-step paths (``schedule.run_schedule``). The states
saved at t_k = k h then go through the same settling carry as a fixed-step run, so the
two are directly comparable.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import settling
from ..norms import settling_norm
from ..settling import SettlingCarry, SettlingContext
from .batch import settling_weights, step_size
from .compiles import count_compilation
from .fields import phase_fields
from .metrics import (
    Candidates,
    arrival_phase_of,
    choose_first_settling,
    keep_candidate,
    metrics_from_carry,
    no_candidates,
    window_bounds,
)
from .plan import StepPlan
from .schedule import run_schedule


class SolveState(NamedTuple):
    """The state of the phase-by-phase solve: where the last interval ended, whether all succeeded."""

    x: jax.Array
    k: jax.Array  # the step index of x on the grid t_k = k h
    solver_ok: jax.Array


class ObserveState(NamedTuple):
    """The state of the scan over the saved grid: the settling carry and the first-settling candidates."""

    carry: SettlingCarry
    candidates: Candidates


def _reference_one(params, x0, horizon, tol, blowup, plan: StepPlan, norm, reference):
    system, law = params
    fields = phase_fields(system, law)
    step = step_size(params, plan, horizon)
    S = plan.steps_per_phase

    def advance(state: SolveState, phase):
        ys, solved = reference.solve_interval(fields[phase], state.x, state.k.astype(state.x.dtype) * step, step, S)
        return SolveState(ys[-1], state.k + S, state.solver_ok & solved), ys

    solved, xs = run_schedule(advance, SolveState(x0, jnp.int32(0), jnp.bool_(True)), plan)

    levels = settling.levels_for(tol)
    total = plan.total_steps
    first_start, second_start = window_bounds(plan)
    weights = settling_weights(law, x0.dtype)
    norms = settling_norm(xs, weights, norm)
    finite = jnp.all(jnp.isfinite(xs), axis=-1) & (jnp.max(jnp.abs(xs), axis=-1) <= blowup)

    period_steps = 2 * S

    def observe(state: ObserveState, inputs):
        carry, kept = state
        k, size = inputs
        t = k.astype(step.dtype) * step
        carry = settling.update_carry(carry, t, size, levels, (k > first_start) & (k <= second_start), k > second_start)
        if plan.periodic:
            interval_end = k % S == 0
            exited_here = interval_end & (carry.t_above >= (k - S).astype(step.dtype) * step - 0.5 * step)
            carry = settling.close_interval(carry, exited_here, size)
            # a period end within tol: a first-settling candidate (see ``metrics``)
            kept = keep_candidate(kept, carry, size, tol, (k % period_steps == 0) & ~carry.diverged)
        return ObserveState(carry, kept), None

    carry0 = settling.init_carry(settling_norm(x0, weights, norm), levels)
    sizes = jnp.where(finite, norms, blowup)
    observed, _ = jax.lax.scan(
        observe, ObserveState(carry0, no_candidates(carry0, carry0.max_norm)), (jnp.arange(1, total + 1), sizes)
    )
    diverged = ~jnp.all(finite)
    carry = observed.carry._replace(diverged=diverged)
    first, _, settled_once = choose_first_settling(observed.candidates, levels, carry.window_second)
    first = first._replace(diverged=diverged)
    arrival_phase = arrival_phase_of(law, plan.periodic)
    context = SettlingContext(
        levels=levels,
        step=step,
        horizon=total * step,
        interval=S * step if plan.periodic else None,
        tail_exponent=law.tail_exponent(norm) if arrival_phase is not None else None,  # None: not known
        arrival_phase=arrival_phase,
    )
    return metrics_from_carry(
        carry, xs[-1], norms[-1], context, first=first, settled_once=settled_once, solver_ok=solved.solver_ok
    )


@eqx.filter_jit
def reference_batch(params, x0, horizon, tol, blowup, plan: StepPlan, reference, norm: str):
    """``vmap`` of the reference solve over (parameter point, initial state) pairs (all parameters traced).

    Args:
        params: the parameters of ``(system, law)``, leaves (B,).
        x0: the initial states, shape (B, n).
        horizon: the run's duration.
        tol: the settling tolerance.
        blowup: |x|_inf beyond this counts as divergence.
        plan: the static step plan (the grid the states are saved on).
        reference: the :class:`~stabjax.integrators.Reference` solver, static.
        norm: the settling norm's name, static.

    Returns:
        The :class:`~stabjax.simulation.metrics.Metrics` of each pair, leaves (B, ...).
    """
    count_compilation("reference_batch")  # runs when jit traces, i.e. once per compilation
    return jax.vmap(lambda p, x: _reference_one(p, x, horizon, tol, blowup, plan, norm, reference))(params, x0)
