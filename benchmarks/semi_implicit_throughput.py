"""Semi-implicit Euler's cost against RK4, and the stiff unicycle workload, in one run.

Part 1, the throughput benchmark's workload (paper-figure unicycle, ``workload.Workload``,
one period): trajectory-steps per second of RK4 and of semi-implicit Euler with its two
solvers (power-gap Newton, the default, and the former 48-step bisection), same states,
same steps; the ratio to RK4.

Part 2, the stiff workload (the issue's stiff gains: unicycle_approx, κ2 = -0.2, ν = 0.5,
l = 4, k2 = 5, k3 = 1200, T = 2, κ1 = -0.5, k1 = 10; states uniform in the 0.1-box, one
period, tol 1e-4 in ρ̄): semi-implicit Euler (Newton and bisection) at h = 1e-3, RK4 at a
step where it chatters less, and diffrax's implicit solvers on a sample, extrapolated per
trajectory: Kvaerno5 (adaptive, PID) and ImplicitEuler (fixed step h = 1e-3, its default
chord-Newton root finder). Prints a markdown table; ``--json`` writes the numbers.

Run from the repository root: ``python -m benchmarks.semi_implicit_throughput``.
"""

from __future__ import annotations

import json
import os
import platform
import time
import warnings

import click
import numpy as np

from .workload import Workload

STIFF = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)


def _timed(function, repeats):
    function()  # compile
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        out = function()
        best = min(best, time.perf_counter() - start)
    return best, out


def _simulate(system, law, x0, method, **options):
    import stabjax

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return stabjax.simulate(system, law, x0, method=method, **options)


def workload_part(n, repeats, log):
    """Part 1: RK4 and semi-implicit Euler (Newton, bisection) on the throughput workload."""
    import stabjax
    from stabjax.integrators import RK4, SemiImplicitEuler

    w = Workload(n_trajectories=n, periods=1)
    law = stabjax.laws.unicycle(T=w.T, nu=w.nu, kappa1=w.kappa1, kappa2=w.kappa2, l=w.l, k1=w.k1, k2=w.k2, k3=w.k3)
    x0 = w.initial_states()
    options = dict(periods=w.periods, steps_per_half_period=w.steps_per_half_period, tol=1e-4, chunk_size=n)
    rows = {}
    cases = (
        ("rk4", RK4(), repeats),
        ("semi_implicit_euler (power-gap Newton)", SemiImplicitEuler(), repeats),
        ("semi_implicit_euler (bisection)", SemiImplicitEuler(solver="bisection"), 1),
    )
    for name, method, reps in cases:
        seconds, result = _timed(lambda m=method: _simulate(stabjax.systems.unicycle(), law, x0, m, **options), reps)
        steps = n * w.n_steps
        rows[name] = dict(seconds=seconds, rate=steps / seconds, status=result.status_counts())
        log(f"[part 1] {name}: {seconds:.2f} s, {steps / seconds / 1e6:.2f} M traj-steps/s")
    return dict(n_trajectories=n, n_steps=w.n_steps, rows=rows)


def stiff_part(n, repeats, rk4_steps, diffrax_sample, log):
    """Part 2: the stiff gains, one period from the 0.1-box."""
    import stabjax
    from stabjax.integrators import RK4, SemiImplicitEuler

    law, system = stabjax.laws.unicycle(**STIFF), stabjax.systems.unicycle_approx()
    x0 = np.random.default_rng(0).uniform(-0.1, 0.1, size=(n, 3))
    rows = {}
    cases = (
        ("semi_implicit_euler (power-gap Newton), 1000 steps per half period", SemiImplicitEuler(), 1000, 1),
        ("semi_implicit_euler (bisection), 1000 steps per half period", SemiImplicitEuler(solver="bisection"), 1000, 1),
        (f"rk4 at {rk4_steps} steps per half period", RK4(), rk4_steps, 1),
    )
    results = {}
    for name, method, steps, reps in cases:
        seconds, result = _timed(
            lambda m=method, s=steps: _simulate(
                system, law, x0, m, periods=1, steps_per_half_period=s, tol=1e-4, chunk_size=min(n, 16384)
            ),
            reps,
        )
        rows[name] = dict(
            seconds=seconds,
            steps_per_half_period=steps,
            rate=n * 2 * steps / seconds,
            wall_per_trajectory=seconds / n,
            status=result.status_counts(),
            median_settling=float(np.median(result.settling_time[result.converged]))
            if result.converged.any()
            else None,
            largest_floor=float(np.max(result.floor)),
        )
        results[name] = result
        log(f"[part 2] {name}: {seconds:.2f} s, status {result.status_counts()}")
    newton, bisection = (results[name] for name in list(results)[:2])
    both = np.isfinite(newton.settling_time) & np.isfinite(bisection.settling_time)
    agreement = dict(
        same_status=int(np.sum(newton.status == bisection.status)),
        of=n,
        max_settling_difference=float(np.max(np.abs(newton.settling_time - bisection.settling_time)[both])),
    )
    log(f"[part 2] Newton vs bisection: {agreement}")
    rows["diffrax Kvaerno5 (PID rtol 1e-8, atol 1e-10)"] = _diffrax_implicit(
        law, system, x0[:diffrax_sample], log, "Kvaerno5"
    )
    rows["diffrax ImplicitEuler (fixed h = 1e-3)"] = _diffrax_implicit(
        law, system, x0[:diffrax_sample], log, "ImplicitEuler"
    )
    return dict(n_trajectories=n, rows=rows, newton_against_bisection=agreement)


def _diffrax_implicit(law, system, x0, log, solver_name):
    """A diffrax implicit solver phase by phase; wall time per trajectory and ρ̄ at T."""
    import diffrax
    import jax
    import jax.numpy as jnp

    fields = [lambda t, y, args, fb=fb: system(y, fb(y)) for fb in law.phase_feedbacks()]
    if solver_name == "Kvaerno5":
        solver = diffrax.Kvaerno5()
        controller = dict(
            stepsize_controller=diffrax.PIDController(rtol=1e-8, atol=1e-10, dtmin=1e-9, force_dtmin=True), dt0=None
        )
    else:
        import optimistix

        root_finder = diffrax.VeryChord(rtol=1e-10, atol=1e-12, norm=optimistix.max_norm)
        solver = diffrax.ImplicitEuler(root_finder=root_finder)
        controller = dict(stepsize_controller=diffrax.ConstantStepSize(), dt0=1e-3)

    def one(y0):
        y = y0
        ok = True
        for phase, (t0, t1) in enumerate(((0.0, 1.0), (1.0, 2.0))):
            solution = diffrax.diffeqsolve(
                diffrax.ODETerm(fields[phase]), solver, t0, t1, y0=y, max_steps=200_000, throw=False, **controller
            )
            y = solution.ys[-1]
            ok = ok & (solution.result == diffrax.RESULTS.successful)
        return y, ok

    run = jax.jit(jax.vmap(one))
    run(jnp.asarray(x0))  # compile
    start = time.perf_counter()
    y, ok = run(jnp.asarray(x0))
    y = np.asarray(y)
    seconds = time.perf_counter() - start
    weights = np.array([float(w) for w in law.settling_weights()])
    rho = np.sum(np.abs(y) ** (1 / weights), axis=-1)
    log(
        f"[part 2] {solver_name}: {seconds:.2f} s for {len(x0)}, solved {int(np.sum(ok))}, "
        f"rho(T) <= 1e-4: {int(np.sum(rho <= 1e-4))}"
    )
    return dict(
        seconds=seconds,
        sample=len(x0),
        wall_per_trajectory=seconds / len(x0),
        solved=int(np.sum(ok)),
        within_tol_at_T=int(np.sum(rho <= 1e-4)),
        median_rho_at_T=float(np.median(rho)),
    )


def markdown(report) -> str:
    one, two = report["workload"], report["stiff"]
    rk4 = one["rows"]["rk4"]["rate"]
    lines = [
        f"Machine: {report['machine']}",
        "",
        f"Part 1: throughput workload, {one['n_trajectories']} states x {one['n_steps']} steps (h = 1e-3)",
        "",
        "| method | M traj-steps/s | / RK4 | status counts |",
        "| --- | ---: | ---: | --- |",
    ]
    for name, row in one["rows"].items():
        lines.append(f"| {name} | {row['rate'] / 1e6:.2f} | {row['rate'] / rk4:.3f} | {row['status']} |")
    lines += [
        "",
        f"Part 2: stiff gains, {two['n_trajectories']} states of the 0.1-box, one period",
        "",
        "| method | wall s | us per trajectory | status / result |",
        "| --- | ---: | ---: | --- |",
    ]
    for name, row in two["rows"].items():
        status = row.get("status") or (
            f"{row['solved']}/{row['sample']} solved, {row['within_tol_at_T']} within tol at T"
            f" (sample of {row['sample']}, extrapolated)"
        )
        extra = (
            f", floor max {row['largest_floor']:.2g}, median settling {row['median_settling']}"
            if "largest_floor" in row
            else ""
        )
        lines.append(f"| {name} | {row['seconds']:.2f} | {row['wall_per_trajectory'] * 1e6:.1f} | {status}{extra} |")
    agreement = two["newton_against_bisection"]
    lines += [
        "",
        f"Newton against bisection on the stiff workload: same status for {agreement['same_status']} of "
        f"{agreement['of']}, settling times within {agreement['max_settling_difference']:.2g} s",
    ]
    return "\n".join(lines)


@click.command()
@click.option("-n", "--trajectories", default=16384, show_default=True, type=click.IntRange(1))
@click.option("--repeats", default=3, show_default=True, type=click.IntRange(1))
@click.option(
    "--rk4-steps",
    default=20000,
    show_default=True,
    type=click.IntRange(2),
    help="RK4 steps per half period on the stiff workload.",
)
@click.option("--diffrax-sample", default=64, show_default=True, type=click.IntRange(1))
@click.option("--json", "json_path", type=click.Path(dir_okay=False), default=None)
def main(trajectories, repeats, rk4_steps, diffrax_sample, json_path):
    """RK4 vs semi-implicit Euler throughput, and the stiff workload."""
    log = lambda line: click.echo(line, err=True)  # noqa: E731
    report = dict(
        machine=f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load {os.getloadavg()[0]:.2f} at start",
        workload=workload_part(trajectories, repeats, log),
        stiff=stiff_part(trajectories, repeats, rk4_steps, diffrax_sample, log),
    )
    if json_path:
        with open(json_path, "w") as handle:
            json.dump(report, handle, indent=1, default=float)
    click.echo(markdown(report))


if __name__ == "__main__":
    import stabjax

    stabjax.configure()  # float64 and one CPU device per core: importing stabjax sets no JAX flag
    main()
