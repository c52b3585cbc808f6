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
