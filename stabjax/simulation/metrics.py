"""Per-trajectory metrics from a settling carry: status, settling time and its error, floor."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .. import settling
from ..status import Status


class Metrics(NamedTuple):
    """The metrics of one trajectory (a batch of them after ``vmap``)."""

    settling_time: jnp.ndarray
    settling_time_error: jnp.ndarray
    settling_time_at_tol: jnp.ndarray
    status: jnp.ndarray
    final_state: jnp.ndarray
    final_norm: jnp.ndarray
    max_norm: jnp.ndarray
    floor: jnp.ndarray


def metrics_from_carry(carry, x_final, final_size, levels, step, horizon, solver_ok=True) -> Metrics:
    """Settling estimate, status and the metrics of one trajectory (fixed-step and reference paths).

    ``solver_ok = False`` (a reference solve that failed) makes the trajectory NOT_SETTLED.
    """
    time_at_tol, settling_time, error = settling.settling_estimate(carry, levels, step, horizon=horizon)
    status = settling.classify(carry, time_at_tol)
    status = jnp.where(solver_ok, status, jnp.int8(Status.NOT_SETTLED)).astype(jnp.int8)
    converged = status == Status.SETTLED
    return Metrics(
        settling_time=jnp.where(converged, settling_time, jnp.inf),
        settling_time_error=jnp.where(converged, error, jnp.inf),
        settling_time_at_tol=jnp.where(converged, time_at_tol, jnp.inf),
        status=status,
        final_state=x_final,
        final_norm=final_size,
        max_norm=carry.max_norm,
        floor=carry.window_second,
    )


def metrics_from_ladder(ladder, diverged, x_final, final_size, levels, step, horizon) -> Metrics:
    """The metrics of one trajectory from the lean ladder a batched scan carries."""
    carry = settling.settling_carry(ladder, final_size, levels, step, diverged)
    return metrics_from_carry(carry, x_final, final_size, levels, step, horizon)


def window_bounds(plan):
    """(first, second): steps k with first < k <= second are the final window's first half, k > second its second."""
    total, window = plan.total_steps, plan.window
    return total - window, total - window // 2
