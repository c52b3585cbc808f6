"""``trajectory``: states and controls of a few trajectories, saved every ``save_every`` steps (for plots)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..implementation import Implementation, check_implementation
from ..integrators import registry
from ..options import DEFAULT_METHOD, Horizon, Settling, Step, resolve
from .batch import step_size
from .driver import check_inputs, check_state_index
from .fields import phase_fields
from .implemented import (
    LoopConfig,
    applied_control,
    disturbance_at,
    loop_config,
    loop_field,
    loop_inputs,
    sampled_control,
)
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


@eqx.filter_jit
def _record_loop(params, x0, horizon, blowup, plan: StepPlan, stepper, loop: LoopConfig, inputs):
    """States and the applied control of each step of the implemented loop (``implemented``)."""
    system, law = params
    step = step_size(params, plan, horizon)
    m_s = loop.steps_per_sample

    def one(x0_one, index):
        def body(state, phase):
            x, diverged, k, u_held, buffer = state
            if m_s is None:
                u = applied_control(loop, inputs, law, phase, x)
            else:

                def take(held):
                    u_new = sampled_control(loop, inputs, law, phase, x, index, k // m_s)
                    if not loop.delay:
                        return u_new, held[1]
                    return held[1][0], jnp.concatenate([held[1][1:], u_new[None]], 0)

                u_held, buffer = jax.lax.cond(k % m_s == 0, take, lambda held: held, (u_held, buffer))
                u = u_held
            d = disturbance_at(loop, inputs, index, k, step)
            x_new = stepper.step(loop_field(loop, inputs, system, law, phase, u_held, d), x, step)
            bad = ~jnp.all(jnp.isfinite(x_new)) | (jnp.max(jnp.abs(x_new)) > blowup)
            diverged = diverged | bad
            x_new = jnp.where(diverged, x, x_new)
            return (x_new, diverged, k + 1, u_held, buffer), (x_new, u, jnp.int8(phase))

        zeros = jnp.zeros((law.n_controls,), x0.dtype)
        state = (x0_one, jnp.bool_(False), jnp.int32(0), zeros, jnp.zeros((loop.delay, law.n_controls), x0.dtype))
        _, (xs, us, phases) = run_schedule(fixed_steps(body, plan.steps_per_phase), state, plan)
        return (
            jnp.concatenate([x0_one[None], xs]),
            jnp.concatenate([us, us[-1:]]),
            jnp.concatenate([jnp.zeros((1,), jnp.int8), phases]),
        )

    return jax.vmap(one)(x0, inputs.state_index)


def trajectory(
    system,
    law,
    x0,
    *,
    horizon: Horizon | None = None,
    step: Step | None = None,
    save_every: int = 1,
    method=DEFAULT_METHOD,
    settling: Settling | None = None,
    t1=None,
    periods=None,
    dt=None,
    steps_per_half_period=None,
    steps=None,
    blowup=None,
    implementation: Implementation | None = None,
    state_index=None,
) -> Trajectory:
    """States and controls of a few trajectories (for plots), every ``save_every`` steps.

    Args:
        system: the control system (scalar parameters).
        law: the feedback law (scalar parameters).
        x0: initial states, shape ``(N, n)``.
        horizon: a :class:`stabjax.Horizon` from t0 = 0.
        step: a :class:`stabjax.Step`.
        save_every: keep every ``save_every``-th step.
        method: ``"auto"`` (default: the law chooses, as in :func:`~stabjax.simulate`), a fixed-step
            method (``stabjax.integrators.FIXED_STEP_METHODS``) or stepper object.
        settling: a :class:`stabjax.Settling`; only its ``blowup`` applies: a trajectory beyond it
            (or not finite) is frozen at its last state within it.
        t1, periods, dt, steps_per_half_period, steps, blowup: the plain keywords (the thin layer
            kept for one release, as in :func:`~stabjax.simulate`).
        implementation: a :class:`stabjax.Implementation`, as in :func:`~stabjax.simulate` (the same
            loop, step for step); ``method="auto"`` takes RK4 with a sample period.
        state_index: each initial state's index (N,), as in :func:`~stabjax.simulate` (the noise stream).

    Returns:
        A :class:`Trajectory`; ``u`` at a saved time is the control of the phase whose step
        produced that state (phase 1 at t = 0); with an implementation, the control applied over the
        step that starts there (after saturation, before the disturbance; at t1, that of the last step).
    """
    horizon = resolve(Horizon, horizon, t1=t1, periods=periods)
    step = resolve(Step, step, dt=dt, steps_per_half_period=steps_per_half_period, steps=steps)
    settling = resolve(Settling, settling, blowup=blowup)
    if isinstance(method, str):
        registry.check_method(method, (registry.AUTO, *registry.FIXED_STEP_METHODS))
    implementation = check_implementation(implementation)
    if isinstance(method, str) and method == registry.AUTO and implementation and implementation.sample_period:
        method = registry.SAMPLED_AUTO_METHOD
    stepper = registry.resolve_method(method, law).for_system(system)
    if not stepper.fixed_step:
        raise ValueError(f"trajectory method must be one of {registry.FIXED_STEP_METHODS}, got {method!r}")
    if not (isinstance(save_every, int) and save_every >= 1):
        raise ValueError(f"save_every must be a positive integer, got {save_every!r}")
    if horizon is not None and horizon.t0:
        raise ValueError(f"t0 = {horizon.t0}: trajectory starts at t0 = 0 only (simulate takes a start time)")
    x0 = check_inputs(system, law, x0, "float64")
    if batch_shape((system, law)) != ():
        raise ValueError("trajectory needs scalar law parameters; use simulate for batches")
    plan, dt_value, duration = plan_steps(law, horizon, step)
    arguments = (
        (system, law),
        jnp.asarray(x0),
        jnp.asarray(float(np.max(duration))),
        jnp.asarray(settling.blowup),
        plan,
        stepper,
    )
    if implementation is None:
        xs, us, phases = _record_batch(*arguments)
    else:
        inputs = loop_inputs(implementation, system.n_states, system.n_controls, jnp.float64)
        index = jnp.asarray(check_state_index(state_index, x0.shape[0]), jnp.int32)
        loop = loop_config(implementation, dt_value)
        xs, us, phases = _record_loop(*arguments, loop, inputs._replace(state_index=index))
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
