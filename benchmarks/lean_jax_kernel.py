"""Profiling aid: the workload as a lean hand-written JAX kernel (not stabjax), to locate
what limits stabjax's throughput.

Structure of arrays (rows x1, x2, x3 of length N), ``fori_loop`` per half period, only the
``settling_time_at_tol`` crossing, ``max_norm`` and the final state on the fly. Exponents
are Python constants, so with ``POW=pow`` (default) XLA's algebraic simplifier may rewrite
{x}^3 as multiplies and |x|^0.5 as sqrt; ``POW=pow_traced`` passes the exponents as
traced arguments (as stabjax does, so that sweeps do not recompile); ``POW=explog`` evaluates every power as
exp(a log|x|) like ``stabjax.spow``. Usage::

    POW=explog python -m benchmarks.lean_jax_kernel 16384
    XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m benchmarks.lean_jax_kernel 16384
"""

import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.workload import Workload

jax.config.update("jax_enable_x64", True)

w = Workload(n_trajectories=int(sys.argv[1]) if len(sys.argv) > 1 else 4096)
e = dict(w.exponents)
k1, k2, k3 = w.k1, w.k2, w.k3
h = w.dt
tol = w.tol
POW = os.environ.get("POW", "pow")


def spow(x, a):
    if POW == "explog":
        ax = jnp.abs(x)
        nz = ax > 0
        return jnp.where(nz, jnp.sign(x) * jnp.exp(a * jnp.log(jnp.where(nz, ax, 1.0))), 0.0)
    return jnp.sign(x) * jnp.abs(x) ** a


def f1(x1, x2, x3):
    u1 = jnp.abs(x2) ** e["u1_phase1"] if POW != "explog" else jnp.abs(spow(x2, e["u1_phase1"]))
    xb = -k2 * spow(x2, e["x3_bar"])
    u2 = -k3 * spow(spow(x3, e["l"]) - spow(xb, e["l"]), e["u2"])
    return u1 * jnp.cos(x3), u1 * jnp.sin(x3), u2


def f2(x1, x2, x3):
    u1 = -k1 * spow(x1, e["u1_phase2"])
    return u1 * jnp.cos(x3), u1 * jnp.sin(x3), jnp.zeros_like(x3)


def rk4(f, x):
    a = f(*x)
    b = f(*[xi + 0.5 * h * ki for xi, ki in zip(x, a, strict=False)])
    c = f(*[xi + 0.5 * h * ki for xi, ki in zip(x, b, strict=False)])
    d = f(*[xi + h * ki for xi, ki in zip(x, c, strict=False)])
    return tuple(xi + (h / 6.0) * (p + 2.0 * q + 2.0 * r + s) for xi, p, q, r, s in zip(x, a, b, c, d, strict=False))


def norm(x):
    return jnp.maximum(jnp.maximum(jnp.abs(x[0]), jnp.abs(x[1])), jnp.abs(x[2]))


def simulate(x0, traced):  # x0 (3, N) SoA
    if POW == "pow_traced":
        e.update(traced)  # tracers replace the Python constants while tracing
    x = (x0[0], x0[1], x0[2])
    n = norm(x)
    carry = (x, n, n, jnp.zeros_like(n), 0)

    def half(f):
        def body(_, c):
            x, n, peak, st, k = c
            x = rk4(f, x)
            k = k + 1
            nn = norm(x)
            crossed = (n > tol) & (nn <= tol)
            st = jnp.where(crossed, (k - 1) * h + h * (n - tol) / jnp.where(crossed, n - nn, 1.0), st)
            return (x, nn, jnp.maximum(peak, nn), st, k)

        return body

    for kk in range(w.n_half_periods):
        carry = jax.lax.fori_loop(0, w.steps_per_half_period, half([f1, f2][kk % 2]), carry)
    x, n, peak, st, k = carry
    return jnp.where(n > tol, jnp.inf, st), jnp.stack(x, -1), peak


ndev = jax.local_device_count()
if ndev > 1:
    mesh = jax.sharding.Mesh(np.array(jax.devices()), ("b",))
    shard = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec(None, "b"))
    fn = jax.jit(simulate)
    X = jax.device_put(jnp.asarray(w.initial_states().T), shard)
else:
    fn = jax.jit(simulate)
    X = jnp.asarray(w.initial_states().T)
T = {k: jnp.asarray(v) for k, v in w.exponents.items()}
t0 = time.perf_counter()
out = jax.block_until_ready(fn(X, T))
first = time.perf_counter() - t0
ts = []
for _ in range(3):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(X, T))
    ts.append(time.perf_counter() - t0)
print(
    POW,
    "devices",
    ndev,
    "N",
    w.n_trajectories,
    f"first call {first:.2f} s, best {min(ts):.3f} s,",
    w.n_trajectories * w.n_steps / min(ts) / 1e6,
    "M traj-steps/s",
)
