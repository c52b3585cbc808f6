"""The phase schedule: the one drive loop of the batched, single-trajectory and reference paths.

A law's phases run in time order, each as its own ``advance(state, phase)`` (a scan of
fixed steps, or one adaptive solve), so no step straddles a switching time and only the
active phase's feedback is evaluated. Periodic laws: phase 1, phase 2, … over
``n_half_periods`` half periods, whole periods as one ``lax.scan`` (compile time does not
grow with the horizon), a trailing half period after it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .plan import StepPlan


def run_schedule(advance, state, plan: StepPlan):
    """Apply ``advance(state, phase) -> (state, outputs)`` over the plan's phases in time order.

    ``outputs`` (any pytree with a leading time axis, or ``None``) are concatenated in time
    order. Returns ``(state, outputs)``.
    """
    if not plan.periodic:
        return advance(state, 0)
    n_full, extra = divmod(plan.n_half_periods, 2)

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


def fixed_steps(body, steps: int):
    """``advance`` for :func:`run_schedule` from a scan ``body(state, None) -> (state, output)``."""

    def advance(state, phase):
        return jax.lax.scan(lambda s, _: body(s, phase), state, None, length=steps)

    return advance
