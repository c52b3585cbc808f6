"""An independent reference for the unicycle's settling time: numpy RK4 at a fine step for the
(x2, x3) phases, and the exact phase-2 tail of x1.

Written from the paper, not from stabjax: phase 1 (``u1_FTS_unicycle_1``, ``unicycle-u-2-0-T/2``)
u1 = |x2|^ν, u2 = -k3{{x3}^l - {x̄3}^l}^{(1+2κ2-ν)/(l(1+κ2-ν))}, x̄3 = -k2{x2}^{1+κ2-ν};
phase 2: u1 = -k1{x1}^{1+κ1}, u2 = 0 (``u1u2_unicycle_en0_fast4``).

In phase 2, u2 = 0 freezes x3, so x1 obeys ẋ1 = -k1{x1}^{1+κ1} c with c = cos x3 (the real
unicycle) or c = 1 (``unicycle-simp1``): from x1 at the start of phase 2 it reaches 0 after
|x1|^{-κ1}/(-κ1 k1 c) exactly (the scalar check of READING.md). The reference settling time is
that arrival in the first phase-2 interval in which x1 arrives before the interval ends and
after which the whole state is at the origin: ρ̄ below ``depth`` at the interval's end (x2 is
pushed by u1 sin x3 while x1 moves, so a phase 1 that ended with x3 still small but not 0
leaves x2 for the next period). ``depth`` is the resolution asked of the arrival: stabjax's
ladder reaches tol·10^-4, so the tests pass that.
"""

from __future__ import annotations

import numpy as np


def _spow(x, a):
    return np.sign(x) * np.abs(x) ** a


def _field(x, p, phase, approx):
    x1, x2, x3 = x[:, 0], x[:, 1], x[:, 2]
    if phase == 0:
        u1 = np.abs(x2) ** p["nu"]
        x3_bar = -p["k2"] * _spow(x2, 1 + p["kappa2"] - p["nu"])
        gap = _spow(x3, p["l"]) - _spow(x3_bar, p["l"])
        exponent = (1 + 2 * p["kappa2"] - p["nu"]) / (p["l"] * (1 + p["kappa2"] - p["nu"]))
        u2 = -p["k3"] * _spow(gap, exponent)
    else:
        u1 = -p["k1"] * _spow(x1, 1 + p["kappa1"])
        u2 = np.zeros_like(x1)
    if approx:
        return np.stack([u1, u1 * x3, u2], -1)
    return np.stack([u1 * np.cos(x3), u1 * np.sin(x3), u2], -1)


def _rk4(x, h, p, phase, approx):
    k1 = _field(x, p, phase, approx)
    k2 = _field(x + 0.5 * h * k1, p, phase, approx)
    k3 = _field(x + 0.5 * h * k2, p, phase, approx)
    k4 = _field(x + h * k3, p, phase, approx)
    return x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)


def reference_settling_times(params: dict, x0, *, periods: int, steps_per_half_period: int, depth: float, approx=False):
    """Reference settling times (inf where none within the horizon) from fine-step numpy RK4."""
    x = np.array(x0, dtype=float)
    T = params["T"]
    h = T / 2 / steps_per_half_period
    weights = np.array([params["nu"] - params["kappa2"], 1.0, 1 + params["kappa2"] - params["nu"]])
    kappa1, k1 = params["kappa1"], params["k1"]
    settled = np.full(len(x), np.inf)
    for period in range(periods):
        for _ in range(steps_per_half_period):
            x = _rk4(x, h, params, 0, approx)
        start = period * T + T / 2
        c = 1.0 if approx else np.cos(x[:, 2])
        arrival = start + np.abs(x[:, 0]) ** (-kappa1) / (-kappa1 * k1 * c)
        for _ in range(steps_per_half_period):
            x = _rk4(x, h, params, 1, approx)
        at_origin = np.sum(np.abs(x) ** (1 / weights), axis=-1) <= depth
        new = np.isinf(settled) & at_origin & (arrival <= start + T / 2)
        settled[new] = arrival[new]
    return settled


def sliding_settling_times(params: dict, x0, *, reach_time: float = 0.05, h: float = 1e-5):
    """Reference settling times for ``unicycle-simp1`` with a stiff last gain (k3 >> 1), inf if not by T.

    For stiff k3 the phase-1 control u2 brings x3 onto the manifold x3 = x̄3(x2) within a few ms
    (``thmDI``: the last state reaches its virtual control in finite time) and keeps it there.
    Numpy RK4 at step ``h`` covers that reaching, up to ``reach_time``; afterwards the state is on
    the manifold and the rest is exact: ẋ2 = u1 x3 = -k2{x2}^{1+κ2}, so s = |x2|^{-κ2} falls at the
    rate -κ2 k2 and x2 reaches 0 after s/(-κ2 k2); meanwhile ẋ1 = |x2|^ν = s^{ν/(-κ2)}, so x1 gains
    s^{e+1}/((-κ2 k2)(e+1)), e = ν/(-κ2), by T/2; x3 = x̄3(0) = 0 then, phase 2 leaves x2 and x3 at 0
    and x1 arrives |x1(T/2)|^{-κ1}/(-κ1 k1) after T/2 (``cl2_unicycle-simp1``). Valid when x2 reaches
    0 before T/2 (else inf: not settled by T on this reference).
    """
    x = np.array(x0, dtype=float)
    nu, kappa1, kappa2, k1, k2, T = (params[k] for k in ("nu", "kappa1", "kappa2", "k1", "k2", "T"))
    for _ in range(int(round(reach_time / h))):
        x = _rk4(x, h, params, 0, True)
    s = np.abs(x[:, 1]) ** (-kappa2)
    rate = -kappa2 * k2
    exponent = nu / (-kappa2)
    x1_half = x[:, 0] + s ** (exponent + 1) / (rate * (exponent + 1))
    arrival = T / 2 + np.abs(x1_half) ** (-kappa1) / (-kappa1 * k1)
    return np.where(reach_time + s / rate < T / 2, arrival, np.inf)


def _phase_1_rk4(x, n_steps, h, params, approx):
    """``n_steps`` RK4 steps of phase 1; returns the state and the first time (from the start of the
    steps) at which (x2, x3) is at the origin: |x2| + |x3|^{1/r3} below 1e-30 (RK4's floor at h = 1e-4
    is ~1e-38 there, a state of ρ̄ = 1e-6 is 24 decades above)."""
    r3 = 1 + params["kappa2"] - params["nu"]
    reached = np.full(len(x), np.nan)
    for i in range(n_steps):
        x = _rk4(x, h, params, 0, approx)
        new = np.isnan(reached) & (np.abs(x[:, 1]) + np.abs(x[:, 2]) ** (1 / r3) <= 1e-30)
        reached[new] = (i + 1) * h
    return x, reached


def _phase_2_exact(x, duration, params, approx):
    """Phase 2 (``cl2_unicycle-simp1``, or ``unicyclexcossin`` with u2 = 0) solved exactly over
    ``duration``: x3 is frozen, |x1|^{-κ1} falls at the rate -κ1 k1 c (c = cos x3, or 1 on the
    approximation) until x1 = 0, and x2 moves by Δx1 tan x3 (Δx1 x3): ẋ2/ẋ1 is constant.
    Returns the new state and the x1 arrival time from the start (inf if x1 does not arrive)."""
    kappa1, k1 = params["kappa1"], params["k1"]
    x1, x2, x3 = x[:, 0], x[:, 1], x[:, 2]
    c = 1.0 if approx else np.cos(x3)
    slope = x3 if approx else np.tan(x3)
    s = np.abs(x1) ** (-kappa1)
    needed = s / (-kappa1 * k1 * c)
    s_end = np.maximum(s - (-kappa1 * k1 * c) * duration, 0.0)
    x1_end = np.sign(x1) * s_end ** (1 / -kappa1)
    out = np.stack([x1_end, x2 + (x1_end - x1) * slope, x3], -1)
    return out, np.where(needed <= duration, needed, np.inf)


def arrival_times(params: dict, x0, *, t0: float, h: float, periods: int = 3, approx=False):
    """True arrival times at the origin from the start time ``t0`` (absolute times; inf if none in
    ``periods`` periods), and the start of the phase 2 in which x1 arrives.

    Phase by phase, independent of stabjax: RK4 at step ``h`` for phase 1 (x1 does not feed back:
    ẋ1 = |x2|^ν cos x3 is a quadrature) and the exact solution of phase 2. The arrival is the x1
    arrival in the first phase 2 that begins with (x2, x3) at the origin (after it nothing moves: the
    next phase 1 starts at x = 0, ``0toujours``), or the time (x2, x3) reached it in phase 1 if x1 was
    already 0. ``t0`` and the phase ends must lie on the step grid.
    """
    x = np.array(x0, dtype=float)
    half = params["T"] / 2
    arrival = np.full(len(x), np.inf)
    phase_2_start = np.full(len(x), np.nan)
    t = float(t0)
    while t < t0 + periods * params["T"] - 1e-12:
        k = int(np.floor(t / half + 1e-9))
        end = (k + 1) * half
        if k % 2 == 0:  # phase 1 on [kT, kT + T/2]
            n_steps = int(round((end - t) / h))
            assert abs(n_steps * h - (end - t)) < 1e-9 * half, "t0 and the phase ends must lie on the step grid"
            x, reached = _phase_1_rk4(x, n_steps, h, params, approx)
            done = np.isinf(arrival) & (x[:, 0] == 0) & np.isfinite(reached)
            arrival[done] = t + reached[done]
        else:
            r3 = 1 + params["kappa2"] - params["nu"]
            at_zero = np.abs(x[:, 1]) + np.abs(x[:, 2]) ** (1 / r3) <= 1e-30
            x, needed = _phase_2_exact(x, end - t, params, approx)
            done = np.isinf(arrival) & at_zero & np.isfinite(needed)
            arrival[done] = t + needed[done]
            phase_2_start[done] = t
            x[done, 1:] = 0.0  # below 1e-30: the exact solution is at the origin; RK4's floor is not carried on
        t = end
    return arrival, phase_2_start
