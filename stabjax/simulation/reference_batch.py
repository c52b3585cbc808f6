"""The reference path: adaptive solves phase by phase, sampled on the fixed-step grid, same metrics.

Each phase interval is one ``Reference.solve_interval`` (diffrax Tsit5 + PID), driven by
the same phase schedule as the fixed-step paths (``schedule.run_schedule``). The states
saved at t_k = k h then go through the same settling carry as a fixed-step run, so the
two are directly comparable.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import settling
from ..norms import settling_norm
from .batch import settling_weights, step_size
from .fields import phase_fields
from .metrics import choose_first_settling, keep_candidate, metrics_from_carry, no_candidates, window_bounds
from .plan import StepPlan
from .schedule import run_schedule


def _reference_one(params, x0, horizon, tol, blowup, plan: StepPlan, norm, reference):
    system, law = params
    fields = phase_fields(system, law)
    step = step_size(params, plan, horizon)
    S = plan.steps_per_phase

    def advance(state, phase):
        x, k, ok = state
        ys, solved = reference.solve_interval(fields[phase], x, k.astype(x.dtype) * step, step, S)
        return (ys[-1], k + S, ok & solved), ys

    (_, _, solver_ok), xs = run_schedule(advance, (x0, jnp.int32(0), jnp.bool_(True)), plan)

    levels = settling.levels_for(tol)
    total = plan.total_steps
    first_start, second_start = window_bounds(plan)
    weights = settling_weights(law, x0.dtype)
    norms = settling_norm(xs, weights, norm)
    finite = jnp.all(jnp.isfinite(xs), axis=-1) & (jnp.max(jnp.abs(xs), axis=-1) <= blowup)

    period_steps = 2 * S

    def observe(state, inputs):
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
        return (carry, kept), None

    carry0 = settling.init_carry(settling_norm(x0, weights, norm), levels)
    sizes = jnp.where(finite, norms, blowup)
    (carry, (candidates, kept_sizes, count)), _ = jax.lax.scan(
        observe, (carry0, no_candidates(carry0, carry0.max_norm)), (jnp.arange(1, total + 1), sizes)
    )
    diverged = ~jnp.all(finite)
    carry = carry._replace(diverged=diverged)
    first, _, settled_once = choose_first_settling(candidates, kept_sizes, count, levels, carry.window_second)
    first = first._replace(diverged=diverged)
    interval = S * step if plan.periodic else None
    arrival_phase = getattr(law, "arrival_phase", None) if plan.periodic else None
    return metrics_from_carry(
        carry,
        xs[-1],
        norms[-1],
        levels,
        step,
        total * step,
        solver_ok,
        first=first,
        settled_once=settled_once,
        interval=interval,
        arrival_phase=arrival_phase,
        tail_exponent=law.tail_exponent(norm) if arrival_phase is not None else None,
    )  # None: not known


@eqx.filter_jit
def reference_batch(params, x0, horizon, tol, blowup, plan: StepPlan, reference, norm: str):
    """``vmap`` of the reference solve over (parameter point, initial state) pairs (all parameters traced)."""
    return jax.vmap(lambda p, x: _reference_one(p, x, horizon, tol, blowup, plan, norm, reference))(params, x0)
