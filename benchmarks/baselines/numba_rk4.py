"""Baseline: numba, a ``prange`` loop over trajectories, scalar RK4 inside.

Each trajectory is integrated start to finish by one thread (the state lives in
registers); ``prange`` spreads trajectories over ``numba.get_num_threads()`` threads.
Compiled without ``fastmath`` so that results match the other implementations to
rounding.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..workload import Metrics, Workload

DESCRIPTION = "numba prange over trajectories, scalar RK4 (all threads)"


@numba.njit(inline="always")
def _spow(x, a):
    # {x}^a = sign(x)|x|^a (paper macro \pui); exactly 0 at 0 for a > 0
    if x > 0.0:
        return x**a
    if x < 0.0:
        return -((-x) ** a)
    return 0.0


@numba.njit(inline="always")
def _field(phase, x1, x2, x3, e_u1, e_bar, e_l, e_u2, e_u1b, k1, k2, k3):
    if phase == 0:
        u1 = abs(x2) ** e_u1  # u1_FTS_unicycle_1
        x3_bar = -k2 * _spow(x2, e_bar)
        gap = _spow(x3, e_l) - _spow(x3_bar, e_l)
        u2 = -k3 * _spow(gap, e_u2)  # unicycle-u-2-0-T/2
    else:
        u1 = -k1 * _spow(x1, e_u1b)
        u2 = 0.0
    return u1 * math.cos(x3), u1 * math.sin(x3), u2  # unicyclexcossin


@numba.njit(parallel=True)
def _integrate(
    x0,
    n_half_periods,
    steps_per_half,
    h,
    tol,
    e_u1,
    e_bar,
    e_l,
    e_u2,
    e_u1b,
    k1,
    k2,
    k3,
    settling,
    final_state,
    max_norm,
):
    n = x0.shape[0]
    for i in numba.prange(n):
        x1, x2, x3 = x0[i, 0], x0[i, 1], x0[i, 2]
        norm = max(abs(x1), abs(x2), abs(x3))
        peak = norm
        t_settle = 0.0
        step = 0
        for half in range(n_half_periods):
            phase = half % 2
            for _ in range(steps_per_half):
                a1, a2, a3 = _field(phase, x1, x2, x3, e_u1, e_bar, e_l, e_u2, e_u1b, k1, k2, k3)
                b1, b2, b3 = _field(
                    phase,
                    x1 + 0.5 * h * a1,
                    x2 + 0.5 * h * a2,
                    x3 + 0.5 * h * a3,
                    e_u1,
                    e_bar,
                    e_l,
                    e_u2,
                    e_u1b,
                    k1,
                    k2,
                    k3,
                )
                c1, c2, c3 = _field(
                    phase,
                    x1 + 0.5 * h * b1,
                    x2 + 0.5 * h * b2,
                    x3 + 0.5 * h * b3,
                    e_u1,
                    e_bar,
                    e_l,
                    e_u2,
                    e_u1b,
                    k1,
                    k2,
                    k3,
                )
                d1, d2, d3 = _field(
                    phase, x1 + h * c1, x2 + h * c2, x3 + h * c3, e_u1, e_bar, e_l, e_u2, e_u1b, k1, k2, k3
                )
                x1 = x1 + (h / 6.0) * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
                x2 = x2 + (h / 6.0) * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
                x3 = x3 + (h / 6.0) * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
                step += 1
                new_norm = max(abs(x1), abs(x2), abs(x3))
                if norm > tol and new_norm <= tol:  # last down-crossing wins
                    t_settle = (step - 1) * h + h * (norm - tol) / (norm - new_norm)
                peak = max(peak, new_norm)
                norm = new_norm
        settling[i] = math.inf if norm > tol else t_settle
        final_state[i, 0], final_state[i, 1], final_state[i, 2] = x1, x2, x3
        max_norm[i] = peak


def run(workload: Workload, x0: np.ndarray) -> Metrics:
    """Integrate every trajectory of ``x0`` (N, 3) on ``numba.get_num_threads()`` threads."""
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    n = x0.shape[0]
    settling, max_norm = np.empty(n), np.empty(n)
    final_state = np.empty((n, 3))
    e = workload.exponents
    _integrate(
        x0,
        workload.n_half_periods,
        workload.steps_per_half_period,
        workload.dt,
        workload.tol,
        e["u1_phase1"],
        e["x3_bar"],
        e["l"],
        e["u2"],
        e["u1_phase2"],
        workload.k1,
        workload.k2,
        workload.k3,
        settling,
        final_state,
        max_norm,
    )
    return Metrics(settling, final_state, max_norm)


def threads() -> int:
    """Threads ``prange`` uses (``numba.get_num_threads()``; config ``NUMBA_NUM_THREADS``)."""
    return numba.get_num_threads()


def threading_layer() -> str:
    """The threading layer numba picked (valid only after the first parallel call)."""
    try:
        return numba.threading_layer()
    except ValueError:
        return "not initialised"
