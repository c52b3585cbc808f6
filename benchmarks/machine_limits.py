"""What the machine can do: per-element cost of the workload's transcendental functions,
and the transcendental operations in stabjax's compiled step.

``python -m benchmarks.machine_limits`` prints

* ns per element of pow, exp, log, sin, cos (float64, 65,536 contiguous elements, best of
  30, one thread) for numpy's SIMD loops, XLA CPU (jax.jit) and numba (scalar libm);
* the count of transcendental HLO instructions in stabjax's optimised chunk function for the
  workload (one RK4 step of each phase is one while-loop body);
* the resulting lower bound on ns per trajectory-step per core.
"""

from __future__ import annotations

import math
import re
import time
from collections import Counter

import numpy as np

N = 1 << 16
UNARY = ("pow", "exp", "log", "sin", "cos")


def _best(function, repeats=30):
    function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times) / N * 1e9


def elementwise_costs() -> dict:
    """ns per element, by library and function (single thread)."""
    import jax
    import jax.numpy as jnp
    import numba

    jax.config.update("jax_enable_x64", True)
    x = np.random.default_rng(0).uniform(1e-3, 0.1, N)
    out = np.empty_like(x)
    numpy_fns = {
        "pow": lambda: np.power(x, 0.4, out=out),
        "exp": lambda: np.exp(x, out=out),
        "log": lambda: np.log(x, out=out),
        "sin": lambda: np.sin(x, out=out),
        "cos": lambda: np.cos(x, out=out),
    }
    xj = jax.device_put(jnp.asarray(x), jax.devices()[0])
    a = jnp.asarray(0.4)
    jax_fns = {
        "pow": jax.jit(lambda v: v**a),
        "exp": jax.jit(jnp.exp),
        "log": jax.jit(jnp.log),
        "sin": jax.jit(jnp.sin),
        "cos": jax.jit(jnp.cos),
    }

    @numba.njit
    def nb_pow(v, o):
        for i in range(v.size):
            o[i] = v[i] ** 0.4

    @numba.njit
    def nb_exp(v, o):
        for i in range(v.size):
            o[i] = math.exp(v[i])

    @numba.njit
    def nb_log(v, o):
        for i in range(v.size):
            o[i] = math.log(v[i])

    @numba.njit
    def nb_sin(v, o):
        for i in range(v.size):
            o[i] = math.sin(v[i])

    @numba.njit
    def nb_cos(v, o):
        for i in range(v.size):
            o[i] = math.cos(v[i])

    numba_fns = dict(zip(UNARY, (nb_pow, nb_exp, nb_log, nb_sin, nb_cos), strict=False))
    return {
        "numpy": {k: _best(f) for k, f in numpy_fns.items()},
        "jax": {k: _best(lambda f=f: f(xj).block_until_ready()) for k, f in jax_fns.items()},
        "numba": {k: _best(lambda f=f: f(x, out)) for k, f in numba_fns.items()},
    }


def stabjax_hlo_counts(n_trajectories=256) -> dict:
    """Transcendental HLO instructions in stabjax's optimised chunk function (all loop bodies)."""
    import warnings

    import stabjax

    from .workload import Workload

    w = Workload(n_trajectories=n_trajectories)
    law = stabjax.laws.LAWS["unicycle"](**w.law_parameters)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        compiled = stabjax.simulation.lowered_batch(
            stabjax.systems.unicycle(),
            law,
            w.initial_states(),
            method="rk4",
            tol=w.tol,
            norm="max",
            periods=w.periods,
            steps_per_half_period=w.steps_per_half_period,
        ).compile()
    text = compiled.as_text()
    ops = Counter(re.findall(r"= f64\[[^\]]*\]\S* (\w+)\(", text))
    counts = {k: ops.get(k, 0) for k in TRANSCENDENTAL}
    counts["per step loop body"] = loop_body_counts(text)
    return counts


TRANSCENDENTAL = ("power", "exponential", "log", "sine", "cosine", "sqrt", "divide")


def loop_body_counts(text: str) -> list:
    """Transcendental f64 instructions reachable from each while-loop body of optimised HLO text.

    The innermost bodies are the steps of each phase (one RK4 step each); an outer body
    (the loop over periods) counts its inner loops too.
    """
    computations, current = {}, None
    for line in text.split("\n"):
        match = re.match(r"^(?:ENTRY )?%(\S+) \(", line)
        if match:
            current = match.group(1)
            computations[current] = []
        elif current:
            computations[current].append(line)

    def reachable(name, seen):
        if name not in seen:
            seen.add(name)
            for line in computations.get(name, []):
                for callee in re.findall(r"(?:calls|to_apply|body|condition)=%([\w.\-]+)", line):
                    reachable(callee, seen)
        return seen

    rows = []
    for body in dict.fromkeys(re.findall(r"body=%([\w.\-]+)", text)):
        ops = Counter(
            op
            for name in reachable(body, set())
            for line in computations.get(name, [])
            for op in re.findall(r"= f64\[[^\]]*\]\S* (\w+)\(", line)
        )
        rows.append({k: ops[k] for k in TRANSCENDENTAL if ops[k]})
    return rows


def main():
    costs = elementwise_costs()
    print("ns per element, float64, 1 thread:")
    print("| library | " + " | ".join(UNARY) + " |")
    print("| --- |" + " ---: |" * len(UNARY))
    for library, row in costs.items():
        print(f"| {library} | " + " | ".join(f"{row[k]:.2f}" for k in UNARY) + " |")
    print()
    print("transcendental HLO instructions in stabjax's compiled chunk (both phase bodies):", stabjax_hlo_counts())


if __name__ == "__main__":
    main()
