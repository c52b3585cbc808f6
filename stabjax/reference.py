"""Reference backend: a diffrax adaptive solver, for validating the fixed-step results.

Each phase interval [kT, kT + T/2], [kT + T/2, (k+1)T] (or [0, t1] for autonomous laws)
is its own ``diffeqsolve`` with Tsit5 and a PID step-size controller at tight tolerances,
so the solver never integrates across a switching time. The state is saved on the same
grid t_k = k h as the fixed-step run and the same settling metrics are computed from it,
so fixed-step and reference numbers are directly comparable.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from . import settling

DEFAULT_RTOL = 1e-10
DEFAULT_ATOL = 1e-12
#: smallest adaptive step, as a fraction of the fixed step h: near the non-Lipschitz origin an
#: adaptive solver otherwise shrinks its step without bound (the field's derivative is
#: infinite there) and never reaches t1; below this step it accepts a residual of the size an
#: explicit scheme leaves at h * DTMIN_FRACTION, far below any settling tolerance.
DTMIN_FRACTION = 1e-3
DEFAULT_MAX_STEPS = 1_000_000


def _solve_interval(field, x_start, t_start, step, n_steps, rtol, atol, max_steps):
    """Solve one phase interval, saving the state at t_start + k·step, k = 1 … n_steps."""
    ts = t_start + step * jnp.arange(1, n_steps + 1, dtype=x_start.dtype)
    solution = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: field(y)),
        diffrax.Tsit5(),
        t0=t_start,
        t1=ts[-1],
        dt0=None,
        y0=x_start,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(
            rtol=rtol, atol=atol, pcoeff=0.3, icoeff=0.4, dtmin=DTMIN_FRACTION * step, force_dtmin=True
        ),
        max_steps=max_steps,
        throw=False,
    )
    ok = solution.result == diffrax.RESULTS.successful
    return solution.ys, ok


def _reference_one(params, x0, horizon, tol, blowup, plan, norm, rtol, atol, max_steps):
    from .simulate import _phase_fields, _settling_weights, _step_size, metrics_from_carry, state_size

    system, law = params
    fields = _phase_fields(system, law)
    step = _step_size(params, plan, horizon)
    S = plan.steps_per_phase
    if plan.periodic:
        states, oks, x = [], [], x0
        for half in range(plan.n_half_periods):
            ys, ok = _solve_interval(fields[half % 2], x, half * S * step, step, S, rtol, atol, max_steps)
            states.append(ys)
            oks.append(ok)
            x = ys[-1]
        xs = jnp.concatenate(states, 0)
        solver_ok = jnp.all(jnp.stack(oks))
    else:
        xs, solver_ok = _solve_interval(fields[0], x0, jnp.zeros((), x0.dtype), step, S, rtol, atol, max_steps)

    levels = settling.levels_for(tol)
    total, window = plan.total_steps, plan.window
    first_start, second_start = total - window, total - window // 2
    weights = _settling_weights(law, x0.dtype)
    norms = state_size(xs, weights, norm)
    finite = jnp.all(jnp.isfinite(xs), axis=-1) & (jnp.max(jnp.abs(xs), axis=-1) <= blowup)

    def observe(carry, inputs):
        k, norm = inputs
        t = k.astype(step.dtype) * step
        carry = settling.update_carry(carry, t, norm, levels, (k > first_start) & (k <= second_start), k > second_start)
        return carry, None

    carry, _ = jax.lax.scan(
        observe,
        settling.init_carry(state_size(x0, weights, norm), levels),
        (jnp.arange(1, total + 1), jnp.where(finite, norms, blowup)),
    )
    carry = carry._replace(diverged=~jnp.all(finite))
    return metrics_from_carry(carry, xs[-1], norms[-1], levels, step, total * step, solver_ok)


@eqx.filter_jit
def reference_chunk(params, x0, *, plan, horizon, tol, blowup, norm="homogeneous", rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL, max_steps=DEFAULT_MAX_STEPS):
    """vmap of the reference solve over (parameter point, initial state) pairs."""
    return jax.vmap(
        lambda p, x: _reference_one(p, x, horizon, tol, blowup, plan, norm, rtol, atol, max_steps)
    )(params, x0)
