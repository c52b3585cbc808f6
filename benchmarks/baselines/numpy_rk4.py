"""Baseline: numpy, vectorised over trajectories, one RK4 step per Python iteration.

The state is held as three contiguous rows x1, x2, x3 of length N (structure of arrays),
so every ufunc runs on a long contiguous vector (numpy's SIMD loops). numpy is
single-threaded here (no BLAS call is involved).
"""

from __future__ import annotations

import numpy as np

from ..workload import Metrics, Workload

DESCRIPTION = "numpy vectorised RK4 (structure of arrays, 1 thread)"


def _spow(x, a):
    # {x}^a = sign(x)|x|^a (paper macro \pui); exactly 0 at 0 for a > 0
    return np.sign(x) * np.abs(x) ** a


def make_fields(workload: Workload):
    """The closed-loop fields of the two phases, on rows (x1, x2, x3)."""
    e = workload.exponents
    k1, k2, k3 = workload.k1, workload.k2, workload.k3

    def phase_1(x1, x2, x3):
        u1 = np.abs(x2) ** e["u1_phase1"]  # u1_FTS_unicycle_1
        x3_bar = -k2 * _spow(x2, e["x3_bar"])
        gap = _spow(x3, e["l"]) - _spow(x3_bar, e["l"])
        u2 = -k3 * _spow(gap, e["u2"])  # unicycle-u-2-0-T/2
        return u1 * np.cos(x3), u1 * np.sin(x3), u2  # unicyclexcossin

    def phase_2(x1, x2, x3):
        u1 = -k1 * _spow(x1, e["u1_phase2"])
        return u1 * np.cos(x3), u1 * np.sin(x3), np.zeros_like(x3)

    return phase_1, phase_2


def _rk4(field, x, h):
    k1 = field(*x)
    k2 = field(*(xi + 0.5 * h * ki for xi, ki in zip(x, k1, strict=False)))
    k3 = field(*(xi + 0.5 * h * ki for xi, ki in zip(x, k2, strict=False)))
    k4 = field(*(xi + h * ki for xi, ki in zip(x, k3, strict=False)))
    return tuple(
        xi + (h / 6.0) * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=False)
    )


def _norm(x):
    return np.maximum(np.maximum(np.abs(x[0]), np.abs(x[1])), np.abs(x[2]))


def run(workload: Workload, x0: np.ndarray) -> Metrics:
    """Integrate every trajectory of ``x0`` (N, 3); settling metric on the fly."""
    h, tol = workload.dt, workload.tol
    fields = make_fields(workload)
    x = tuple(np.ascontiguousarray(x0[:, i], dtype=np.float64) for i in range(3))
    norm = _norm(x)
    max_norm = norm.copy()
    settling = np.zeros_like(norm)
    step = 0
    for half_period in range(workload.n_half_periods):
        field = fields[half_period % 2]
        for _ in range(workload.steps_per_half_period):
            x = _rk4(field, x, h)
            step += 1
            new_norm = _norm(x)
            # last down-crossing of tol, interpolated within the step
            crossed = (norm > tol) & (new_norm <= tol)
            if crossed.any():
                with np.errstate(divide="ignore", invalid="ignore"):
                    crossing = (step - 1) * h + h * (norm - tol) / (norm - new_norm)
                settling = np.where(crossed, crossing, settling)
            np.maximum(max_norm, new_norm, out=max_norm)
            norm = new_norm
    settling = np.where(norm > tol, np.inf, settling)
    return Metrics(settling, np.stack(x, axis=-1), max_norm)
