"""``trajectory``: states and controls of a few trajectories, saved every ``save_every`` steps (for plots)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..integrators import registry
from .batch import step_size
from .driver import check_inputs
from .fields import phase_fields
from .pairs import batch_shape
from .plan import StepPlan, plan_steps
from .result import Trajectory
from .schedule import fixed_steps, run_schedule


@eqx.filter_jit
def _record_batch(params, x0, horizon, blowup, plan: StepPlan, stepper):
    def one(p, x0_one):
        system, law = p
        step = step_size(p, plan, horizon)
        feedbacks = law.phase_feedbacks()
        fields = phase_fields(system, law)

        def body(state, phase):
            x, diverged = state
            x_new = stepper.step(fields[phase], x, step)
            bad = ~jnp.all(jnp.isfinite(x_new)) | (jnp.max(jnp.abs(x_new)) > blowup)
            diverged = diverged | bad
            x_new = jnp.where(diverged, x, x_new)  # freeze at the last finite state
            # phase is static: only the active feedback is traced
            return (x_new, diverged), (x_new, feedbacks[phase](x_new), jnp.int8(phase))

        _, (xs, us, phases) = run_schedule(fixed_steps(body, plan.steps_per_phase), (x0_one, jnp.bool_(False)), plan)
        u0 = feedbacks[0](x0_one)
        return (
            jnp.concatenate([x0_one[None], xs]),
            jnp.concatenate([u0[None], us]),
            jnp.concatenate([jnp.zeros((1,), jnp.int8), phases]),
        )

    return jax.vmap(one, in_axes=(None, 0))(params, x0)


def trajectory(
    system,
    law,
    x0,
    *,
    t1=None,
    periods=None,
    dt=None,
    steps_per_half_period=None,
    steps=None,
    save_every: int = 1,
    method="rk4",
    blowup: float = 1e6,
) -> Trajectory:
    """States and controls of a few trajectories (for plots), every ``save_every`` steps.

    The law's parameters must be scalars here. ``u`` at a saved time is the control of the
    phase whose step produced that state (phase 1 at t = 0). ``method``: a fixed-step
    method (``stabjax.integrators.FIXED_STEP_METHODS``) or stepper object.
    """
    if isinstance(method, str):
        registry.check_method(method, registry.FIXED_STEP_METHODS)
    stepper = registry.resolve_method(method).for_system(system)
    if not stepper.fixed_step:
        raise ValueError(f"trajectory method must be one of {registry.FIXED_STEP_METHODS}, got {method!r}")
    if not (isinstance(save_every, int) and save_every >= 1):
        raise ValueError(f"save_every must be a positive integer, got {save_every!r}")
    x0 = check_inputs(system, law, x0, "float64")
    if batch_shape((system, law)) != ():
        raise ValueError("trajectory needs scalar law parameters; use simulate for batches")
    plan, dt_value, horizon = plan_steps(
        law, t1=t1, periods=periods, dt=dt, steps_per_half_period=steps_per_half_period, steps=steps
    )
    xs, us, phases = _record_batch(
        (system, law), jnp.asarray(x0), jnp.asarray(float(np.max(horizon))), jnp.asarray(blowup), plan, stepper
    )
    h = float(np.asarray(dt_value))
    keep = np.arange(0, plan.total_steps + 1, save_every)
    return Trajectory(
        t=keep * h,
        x=np.asarray(xs)[:, keep],
        u=np.asarray(us)[:, keep],
        phase=np.asarray(phases)[0, keep],
        dt=h,
        method=stepper.method_name,
    )
