"""Baseline: ``diffrax.diffeqsolve`` with classical RK4, ``ConstantStepSize``, ``jax.vmap``.

diffrax has no classical RK4 solver class (its explicit RK solvers are Euler, Heun,
Midpoint, Ralston, Bosh3, Tsit5, Dopri5, …; Tsit5 is a different method), so ``RK4``
below declares the classical Butcher tableau as a ``diffrax.AbstractERK`` — the way
diffrax's own Midpoint/Heun are written. One ``diffeqsolve`` per half period with
``dt0 = h``, ``max_steps = steps_per_half_period`` (diffrax raises if it would need one
more), ``SaveAt(steps=True)``; ``jax.vmap`` over initial states. The settling metric
is updated from the saved steps of each half period inside the same jitted function, so
memory is O(chunk · steps_per_half_period): the batch runs in chunks (``chunk_size``).
"""

from __future__ import annotations

from typing import ClassVar

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from diffrax._local_interpolation import ThirdOrderHermitePolynomialInterpolation

from ..workload import Metrics, Workload

jax.config.update("jax_enable_x64", True)

DESCRIPTION = "diffrax diffeqsolve, RK4 tableau, ConstantStepSize, vmap (XLA CPU)"

_rk4_tableau = diffrax.ButcherTableau(
    a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
    b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
    # unused with ConstantStepSize; RK4 minus the midpoint rule, a valid order-2 estimate
    b_error=np.array([1 / 6, 1 / 3 - 1.0, 1 / 3, 1 / 6]),
    c=np.array([0.5, 0.5, 1.0]),
)


class RK4(diffrax.AbstractERK):
    """Classical fourth-order Runge–Kutta (4 stages) as a diffrax solver."""

    tableau: ClassVar[diffrax.ButcherTableau] = _rk4_tableau
    interpolation_cls: ClassVar = ThirdOrderHermitePolynomialInterpolation.from_k

    def order(self, terms):
        del terms
        return 4


def _spow(x, a):
    return jnp.sign(x) * jnp.abs(x) ** a


def make_fields(workload: Workload):
    """The diffrax vector fields ``f(t, y, args)`` of the two phases, on one state (3,)."""
    e = workload.exponents
    k1, k2, k3 = workload.k1, workload.k2, workload.k3

    def phase_1(t, y, args):
        _, x2, x3 = y[0], y[1], y[2]
        u1 = jnp.abs(x2) ** e["u1_phase1"]  # u1_FTS_unicycle_1
        x3_bar = -k2 * _spow(x2, e["x3_bar"])
        u2 = -k3 * _spow(_spow(x3, e["l"]) - _spow(x3_bar, e["l"]), e["u2"])  # unicycle-u-2-0-T/2
        return jnp.stack([u1 * jnp.cos(x3), u1 * jnp.sin(x3), u2])  # unicyclexcossin

    def phase_2(t, y, args):
        x1, x3 = y[0], y[2]
        u1 = -k1 * _spow(x1, e["u1_phase2"])
        return jnp.stack([u1 * jnp.cos(x3), u1 * jnp.sin(x3), jnp.zeros_like(x3)])

    return phase_1, phase_2


def make_chunk_solver(workload: Workload):
    """A jitted function x0 (chunk, 3) -> (settling, final_state, max_norm) for one chunk."""
    h, tol, steps = workload.dt, workload.tol, workload.steps_per_half_period
    half = workload.T / 2
    terms = tuple(diffrax.ODETerm(f) for f in make_fields(workload))
    solver = RK4()

    def half_period(term, y0):
        # the fields are autonomous within a phase: integrate each half period on [0, T/2],
        # where rounding in diffrax's accumulated t stays far below its 100-ulp clip to t1
        solution = diffrax.diffeqsolve(
            term,
            solver,
            0.0,
            half,
            h,
            y0,
            stepsize_controller=diffrax.ConstantStepSize(),
            saveat=diffrax.SaveAt(steps=True),
            max_steps=steps,
        )
        return solution.ys  # (steps, 3)

    def one_trajectory(y0):
        norm = jnp.max(jnp.abs(y0))
        peak, settling, y = norm, jnp.zeros_like(norm), y0
        for k in range(workload.n_half_periods):
            ys = half_period(terms[k % 2], y)
            norms = jnp.max(jnp.abs(ys), axis=-1)  # n at global steps k*steps + 1 .. (k+1)*steps
            previous = jnp.concatenate([norm[None], norms[:-1]])
            crossed = (previous > tol) & (norms <= tol)
            last = steps - 1 - jnp.argmax(crossed[::-1])  # last down-crossing in this half period
            step = k * steps + last + 1
            crossing = (step - 1) * h + h * (previous[last] - tol) / (previous[last] - norms[last])
            settling = jnp.where(crossed.any(), crossing, settling)
            peak = jnp.maximum(peak, norms.max())
            norm, y = norms[-1], ys[-1]
        settling = jnp.where(norm > tol, jnp.inf, settling)
        return settling, y, peak

    return jax.jit(jax.vmap(one_trajectory))


def run(workload: Workload, x0: np.ndarray, chunk_size: int = 2048, solver_fn=None) -> Metrics:
    """All trajectories of ``x0`` (N, 3), ``chunk_size`` at a time (last chunk padded)."""
    solver_fn = solver_fn or make_chunk_solver(workload)
    x0 = np.asarray(x0, dtype=np.float64)
    n = x0.shape[0]
    chunk = min(chunk_size, n)
    outputs = []
    for start in range(0, n, chunk):
        block = x0[start : start + chunk]
        pad = chunk - block.shape[0]
        if pad:
            block = np.concatenate([block, np.repeat(block[-1:], pad, axis=0)])
        settling, final_state, peak = jax.block_until_ready(solver_fn(jnp.asarray(block)))
        keep = chunk - pad
        outputs.append((np.asarray(settling)[:keep], np.asarray(final_state)[:keep], np.asarray(peak)[:keep]))
    settling, final_state, peak = (np.concatenate(parts) for parts in zip(*outputs, strict=False))
    return Metrics(settling, final_state, peak)
