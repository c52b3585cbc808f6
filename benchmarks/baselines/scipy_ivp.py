"""Baseline: ``scipy.integrate.solve_ivp``, one call per trajectory and half period.

scipy ships no fixed-step method, but ``solve_ivp`` accepts any ``OdeSolver`` subclass as
``method``: ``FixedStepRK4`` below is the classical RK4 with exactly
``steps_per_half_period`` steps on [t0, t_bound], the same arithmetic as the other
baselines, so ``run`` gives *identical* results (to rounding) and its throughput counts
the same trajectory-steps. ``solve_ivp`` keeps every step (t, y); the settling metric is
computed from those stored norms (``settling_from_norms``), which is cheap next to the
per-step Python overhead that this baseline measures.

``run_reference`` is the accuracy reference instead: ``solve_ivp(method="RK45",
rtol=1e-10, atol=1e-12)`` per half period (the switch is a boundary of the integration
interval, never inside a step), its dense output sampled on the RK4 grid t_k = k h.
It is a different method with a different error, so its settling times are compared with
a looser, stated tolerance (see ``benchmarks/RESULTS.md``).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import OdeSolver, solve_ivp

from ..workload import Metrics, Workload, settling_from_norms

DESCRIPTION = "scipy solve_ivp per trajectory, fixed-step RK4 OdeSolver (1 thread)"


class FixedStepRK4(OdeSolver):
    """Classical RK4 with ``n_steps`` equal steps on [t0, t_bound] (an ``OdeSolver`` for ``solve_ivp``)."""

    def __init__(self, fun, t0, y0, t_bound, vectorized=False, n_steps=1000, **extraneous):
        super().__init__(fun, t0, y0, t_bound, vectorized)
        if int(n_steps) < 1:
            raise ValueError(f"FixedStepRK4: n_steps must be >= 1, got {n_steps!r}")
        self.n_steps = int(n_steps)
        self.t_start = t0
        self.h_step = (t_bound - t0) / self.n_steps
        self.steps_done = 0

    def _step_impl(self):
        h, y, t = self.h_step, self.y, self.t
        k1 = self.fun(t, y)
        k2 = self.fun(t + 0.5 * h, y + 0.5 * h * k1)
        k3 = self.fun(t + 0.5 * h, y + 0.5 * h * k2)
        k4 = self.fun(t + h, y + h * k3)
        self.y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.steps_done += 1
        # land exactly on t_bound so that solve_ivp stops after n_steps steps
        self.t = self.t_bound if self.steps_done == self.n_steps else self.t_start + self.steps_done * h
        return True, None

    def _dense_output_impl(self):
        raise NotImplementedError("FixedStepRK4 has no dense output")


def make_fields(workload: Workload):
    """The closed-loop fields ``fun(t, y)`` of the two phases, on one state (3,)."""
    e = workload.exponents
    k1, k2, k3 = workload.k1, workload.k2, workload.k3

    def spow(x, a):
        return math.copysign(abs(x) ** a, x) if x != 0.0 else 0.0

    def phase_1(t, y):
        x1, x2, x3 = y
        u1 = abs(x2) ** e["u1_phase1"]  # u1_FTS_unicycle_1
        x3_bar = -k2 * spow(x2, e["x3_bar"])
        u2 = -k3 * spow(spow(x3, e["l"]) - spow(x3_bar, e["l"]), e["u2"])  # unicycle-u-2-0-T/2
        return np.array([u1 * math.cos(x3), u1 * math.sin(x3), u2])  # unicyclexcossin

    def phase_2(t, y):
        x1, x2, x3 = y
        u1 = -k1 * spow(x1, e["u1_phase2"])
        return np.array([u1 * math.cos(x3), u1 * math.sin(x3), 0.0])

    return phase_1, phase_2


def _solve(workload, x0, solve_half_period):
    """Chain the half periods of every trajectory; metrics from the norms on the grid t_k."""
    fields = make_fields(workload)
    n = x0.shape[0]
    half = workload.T / 2
    settling, max_norm = np.empty(n), np.empty(n)
    final_state = np.empty((n, 3))
    for i in range(n):
        y = np.array(x0[i], dtype=np.float64)
        norms = [np.max(np.abs(y))]
        for k in range(workload.n_half_periods):
            ys = solve_half_period(fields[k % 2], k * half, (k + 1) * half, y)  # (3, steps + 1)
            norms.extend(np.max(np.abs(ys[:, 1:]), axis=0))
            y = ys[:, -1]
        norms = np.asarray(norms)
        settling[i] = settling_from_norms(norms, workload.dt, workload.tol)
        max_norm[i] = norms.max()
        final_state[i] = y
    return Metrics(settling, final_state, max_norm)


def run(workload: Workload, x0: np.ndarray) -> Metrics:
    """``solve_ivp(method=FixedStepRK4)`` per trajectory and half period (identical results)."""
    steps = workload.steps_per_half_period

    def solve_half_period(field, t0, t1, y):
        solution = solve_ivp(field, (t0, t1), y, method=FixedStepRK4, n_steps=steps)
        if not solution.success or solution.y.shape[1] != steps + 1:
            raise RuntimeError(f"FixedStepRK4 took {solution.y.shape[1] - 1} steps, not {steps}")
        return solution.y

    return _solve(workload, np.asarray(x0), solve_half_period)


def run_reference(workload: Workload, x0: np.ndarray, rtol=1e-10, atol=1e-12) -> Metrics:
    """Accuracy reference: adaptive RK45 (rtol, atol) per half period, sampled on the RK4 grid."""
    steps = workload.steps_per_half_period

    def solve_half_period(field, t0, t1, y):
        grid = np.linspace(t0, t1, steps + 1)
        solution = solve_ivp(field, (t0, t1), y, method="RK45", rtol=rtol, atol=atol, t_eval=grid)
        if not solution.success:
            raise RuntimeError(f"RK45 reference failed: {solution.message}")
        return solution.y

    return _solve(workload, np.asarray(x0), solve_half_period)
