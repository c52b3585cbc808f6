"""Profiling aid: time ``simulate`` on the workload and count what XLA emits per step.

Compares packages side by side in one process (for before/after measurements, e.g. a copy
of an older ``stabjax`` importable as ``stabjax_old``)::

    PYTHONPATH=/tmp/oldsrc python -m benchmarks.profile_simulate 4096 stabjax_old stabjax

prints, per package, the best of ``REPEATS`` calls (M trajectory-steps/s, the first call
minus the best as compile time) and, for the optimised HLO of the chunk function, the
number of fusions and transcendental instructions in the while-loop bodies.
"""

from __future__ import annotations

import importlib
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
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return package.simulate(
            package.systems.unicycle(),
            law,
            x0,
            periods=workload.periods,
            steps_per_half_period=workload.steps_per_half_period,
            method="rk4",
            tol=workload.tol,
            chunk_size=x0.shape[0],
            norm="max",
        )


def hlo_counts(package, workload, n=256) -> dict:
    """Instruction counts of the optimised compiled batch (all computations).

    Uses the documented internal entry point ``stabjax.simulation.lowered_batch``; a package
    without it (an older checkout) reports no counts.
    """
    simulation = getattr(package, "simulation", None)
    if simulation is None or not hasattr(simulation, "lowered_batch"):
        return {}
    law = package.laws.LAWS["unicycle"](**workload.law_parameters)
    x0 = workload.replace(n_trajectories=n).initial_states()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lowered = simulation.lowered_batch(
            package.systems.unicycle(),
            law,
            x0,
            method="rk4",
            tol=workload.tol,
            norm="max",
            periods=workload.periods,
            steps_per_half_period=workload.steps_per_half_period,
        )
    text = lowered.compile().as_text()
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
    compile_times, times, cpu = {}, {name: [] for name in names}, {name: [] for name in names}
    for package in packages:
        start = time.perf_counter()
        results[package.__name__] = _simulate(package, workload, x0)
        compile_times[package.__name__] = time.perf_counter() - start
    # repeats interleaved across the packages, so that load changes on a shared machine hit both alike
    for _ in range(REPEATS):
        for package in packages:
            start, cpu_start = time.perf_counter(), time.process_time()
            _simulate(package, workload, x0)
            times[package.__name__].append(time.perf_counter() - start)
            cpu[package.__name__].append(time.process_time() - cpu_start)
    for name in names:
        best = min(times[name])
        print(
            f"{name}: best {best:.3f} s (all {', '.join(f'{t:.2f}' for t in times[name])}), "
            f"compile {compile_times[name] - best:.2f} s, {n * workload.n_steps / best / 1e6:.3f} M traj-steps/s; "
            f"CPU time best {min(cpu[name]):.3f} s = "
            f"{min(cpu[name]) / n / workload.n_steps * 1e9:.0f} ns per traj-step",
            flush=True,
        )
    if len(names) > 1:
        for name in names[1:]:
            print(f"  {name} / {names[0]} wall-time throughput: {min(times[names[0]]) / min(times[name]):.3f}")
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
                print(
                    f"  {name} vs {names[0]}: {field}: inf pattern equal {same_inf}, "
                    f"max rel diff {rel:.3g}, max abs diff {absdiff:.3g}"
                )


if __name__ == "__main__":
    import stabjax

    stabjax.configure()  # float64 and one CPU device per core: importing stabjax sets no JAX flag
    main()
