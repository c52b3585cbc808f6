"""Throughput of the implemented loop against today's continuous-time loop, in one run.

    python -m benchmarks.sampled_throughput [--states 1024] [--steps-per-half-period 500] [--repeats 5]

Times the compiled batch (``stabjax.simulation.simulate_batch``, the function ``simulate`` calls per
chunk; compiled first, then ``repeats`` interleaved rounds, best of each case, in CPU seconds of this
process (what a loaded machine distorts least) and wall seconds) on the unicycle at the paper's point from the README,
one period, for: the continuous loop with RK4 and with ``method="auto"`` (the semi-implicit scheme),
the sampled loop (zero-order hold, Ts = 10 dt; ``auto`` takes RK4) and the sampled loop with
measurement noise, and prints trajectory-steps per second and the ratios to the continuous RK4
loop. ``--continuous-only`` times the first two alone, so that the same script run on an older
checkout (without ``stabjax.Implementation``) gives the cost of the loop metrics every run now has.
"""

from __future__ import annotations

import time

import click
import jax
import jax.numpy as jnp
import numpy as np

import stabjax
from stabjax.integrators.registry import resolve_method
from stabjax.simulation.batch import simulate_batch
from stabjax.simulation.pairs import split_params
from stabjax.simulation.plan import plan_steps

PAPER_POINT = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)


def _case(law, system, x0, plan, t1, method, implementation=None):
    """A timed closure over one compiled batch, and its step count."""
    stepper = resolve_method(method, law).for_system(system)
    x0 = jnp.asarray(x0)
    params, constants, _ = split_params((system, law), (), x0.dtype)
    params = jax.tree.map(lambda leaf: jnp.broadcast_to(leaf, (x0.shape[0],)), params)
    scalars = dict(horizon=jnp.asarray(t1), tol=jnp.asarray(1e-6), blowup=jnp.asarray(1e6))
    extra = {}
    if implementation is not None:
        from stabjax.simulation.implemented import loop_config, loop_inputs

        _, dt, _ = plan_steps(law, stabjax.Horizon(periods=1), stabjax.Step(steps_per_half_period=plan.steps_per_phase))
        inputs = loop_inputs(implementation, system.n_states, system.n_controls, x0.dtype)
        extra = dict(
            loop=loop_config(implementation, dt),
            loop_inputs=inputs._replace(state_index=jnp.arange(x0.shape[0], dtype=jnp.int32)),
        )

    def run():
        out = simulate_batch(params, constants, x0, plan=plan, stepper=stepper, norm="homogeneous", **scalars, **extra)
        jax.block_until_ready(out)
        return out

    return run


def _timed(run):
    """(CPU seconds of this process, wall seconds) of one call."""
    wall, cpu = time.perf_counter(), time.process_time()
    run()
    return time.process_time() - cpu, time.perf_counter() - wall


@click.command()
@click.option("--states", default=1024, show_default=True)
@click.option("--steps-per-half-period", default=500, show_default=True)
@click.option("--repeats", default=5, show_default=True)
@click.option("--continuous-only", is_flag=True, help="time the continuous loops alone (any checkout)")
def main(states, steps_per_half_period, repeats, continuous_only):
    stabjax.configure()
    law = stabjax.laws.unicycle(**PAPER_POINT)
    system = stabjax.systems.unicycle()
    x0 = np.random.default_rng(0).uniform(-0.1, 0.1, size=(states, 3))
    plan, dt, t1 = plan_steps(
        law, stabjax.Horizon(periods=1), stabjax.Step(steps_per_half_period=steps_per_half_period)
    )
    cases = {"continuous rk4": (None, "rk4"), "continuous auto": (None, "auto")}
    if not continuous_only:
        dt = float(np.asarray(dt))
        cases["sampled (Ts = 10 dt), auto = rk4"] = (stabjax.Implementation(sample_period=10 * dt), "rk4")
        cases["sampled + noise 1e-4"] = (stabjax.Implementation(sample_period=10 * dt, noise=1e-4), "rk4")
    steps = states * plan.total_steps
    print(f"{states} states x {plan.total_steps} steps, unicycle paper point, {jax.devices()[0].platform}")
    runs = {}
    for name, (implementation, method) in cases.items():
        runs[name] = _case(law, system, x0, plan, t1, method, implementation)
        compile_s = _timed(runs[name])[1]
        print(f"compiled {name} ({compile_s:.1f} s)", flush=True)
    # interleaved repeats, best of each: the cases share whatever else the machine is doing
    best = {name: [np.inf, np.inf] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            best[name] = np.minimum(best[name], _timed(run))
    for name, (cpu, wall) in best.items():
        print(f"{name:36s} {steps / cpu:10.4g} trajectory-steps per CPU-s  {steps / wall:10.4g} per wall-s")
    base = best["continuous rk4"]
    for name, (cpu, wall) in best.items():
        print(f"ratio to continuous rk4: {name:36s} CPU {base[0] / cpu:6.3f}  wall {base[1] / wall:6.3f}")


if __name__ == "__main__":
    main()
