"""Profiling aid: time ``simulate`` on the workload and count what XLA emits per step.

Compares packages side by side in one process (for before/after measurements, e.g. a copy
of an older ``stabjax`` importable as ``stabjax_old``)::

    PYTHONPATH=/tmp/oldsrc python -m benchmarks.profile_simulate 4096 stabjax_old stabjax

prints, per package, the best of ``REPEATS`` calls (M trajectory-steps/s, the first call
minus the best as compile time) and, for the optimised HLO of the chunk function, the
number of fusions and transcendental instructions in the while-loop bodies.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import os
import re
import sys
import time
import warnings
from collections import Counter

import numpy as np

from .workload import Workload

REPEATS = int(os.environ.get("REPEATS", "3"))


def _simulate(package, workload, x0):
    law = package.laws.LAWS["unicycle"](**workload.law_parameters)
    options = {"norm": "max"} if "norm" in inspect.signature(package.simulate).parameters else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return package.simulate(
            package.systems.unicycle(), law, x0, periods=workload.periods,
            steps_per_half_period=workload.steps_per_half_period, method="rk4", tol=workload.tol,
            chunk_size=x0.shape[0], **options,
        )


def hlo_counts(package, workload, n=256) -> dict:
    """Instruction counts of the optimised chunk function (all computations)."""
    import jax
    import jax.numpy as jnp

    simulate_module = sys.modules[package.__name__ + ".simulate"]
    law = package.laws.LAWS["unicycle"](**workload.law_parameters)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan, _, _ = simulate_module.plan_steps(law, periods=workload.periods, steps_per_half_period=workload.steps_per_half_period)
    if "constants" in inspect.signature(simulate_module._simulate_chunk).parameters:
        # unbatched parameters are compile-time constants since the static-exponent change
        params, constants, _ = simulate_module._split_params((package.systems.unicycle(), law), (), jnp.float64)
        chunk = functools.partial(simulate_module._simulate_chunk, constants=constants)
    else:
        params, _ = simulate_module._flatten_params((package.systems.unicycle(), law), (), jnp.float64)
        chunk = simulate_module._simulate_chunk
    params = jax.tree.map(lambda leaf: jnp.broadcast_to(leaf, (n,)), params)
    scalars = dict(horizon=jnp.asarray(workload.t1), tol=jnp.asarray(workload.tol), blowup=jnp.asarray(1e6))
    options = {"norm": "max"} if "norm" in inspect.signature(simulate_module._simulate_chunk).parameters else {}
    x0 = jnp.asarray(workload.replace(n_trajectories=n).initial_states())
    text = jax.jit(
        lambda p, x: chunk(p, x0=x, plan=plan, method="rk4", **options, **scalars)
    ).lower(params, x0).compile().as_text()
    ops = Counter(re.findall(r"= \w+\[[^\]]*\]\S* (\w+)\(", text))
    keep = ("fusion", "exponential", "log", "power", "sine", "cosine", "sqrt", "transpose", "copy", "while")
    return {k: ops.get(k, 0) for k in keep}


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 4096
    names = sys.argv[2:] or ["stabjax"]
    packages = [importlib.import_module(name) for name in names]
    workload = Workload(n_trajectories=n, tol=float(os.environ.get("TOL", "1e-6")))
    x0 = workload.initial_states()
    results = {}
    for package in packages:
        print(package.__name__, "HLO:", hlo_counts(package, workload), flush=True)
    for package in packages:
        start = time.perf_counter()
        results[package.__name__] = _simulate(package, workload, x0)
        first = time.perf_counter() - start
        times, cpu = [], []
        for _ in range(REPEATS):
            start, cpu_start = time.perf_counter(), time.process_time()
            _simulate(package, workload, x0)
            times.append(time.perf_counter() - start)
            cpu.append(time.process_time() - cpu_start)
        best = min(times)
        print(f"{package.__name__}: best {best:.3f} s (all {', '.join(f'{t:.2f}' for t in times)}), "
              f"compile {first - best:.2f} s, {n * workload.n_steps / best / 1e6:.3f} M traj-steps/s; "
              f"CPU time best {min(cpu):.3f} s = {min(cpu) / n / workload.n_steps * 1e9:.0f} ns per traj-step", flush=True)
    if len(packages) > 1:
        base = results[names[0]]
        for name in names[1:]:
            other = results[name]
            for field in ("settling_time", "settling_time_at_tol", "max_norm", "final_state", "floor", "status"):
                a, b = np.asarray(getattr(base, field), float), np.asarray(getattr(other, field), float)
                same_inf = np.array_equal(np.isinf(a), np.isinf(b))
                finite = np.isfinite(a) & np.isfinite(b)
                rel = np.max(np.abs(a[finite] - b[finite]) / np.maximum(np.abs(a[finite]), 1e-300), initial=0.0)
                absdiff = np.max(np.abs(a[finite] - b[finite]), initial=0.0)
                print(f"  {name} vs {names[0]}: {field}: inf pattern equal {same_inf}, "
                      f"max rel diff {rel:.3g}, max abs diff {absdiff:.3g}")


if __name__ == "__main__":
    main()
