"""Do the defaults give the right answer? Reported intervals and verdicts against an independent reference.

    python -m benchmarks.verdict_check                      # defaults: no method, no tol, certify on
    python -m benchmarks.verdict_check --states 60 --markdown out.md
    python -m benchmarks.verdict_check --method semi_implicit_euler --implicit actuated

For each unicycle point (the paper's figure point, the same at κ2 = −0.2, the issue's stiff point),
``simulate`` runs with the defaults (``method="auto"``, ``tol`` left to the default rule, every
trajectory certified) and each state's reported interval — ``[settling_time_lower,
settling_time_upper]`` where the result has them, else ``[t − e, t + e]`` — is checked against the
arrival time of a reference that shares no code with stabjax's stepping:

- paper points: numpy RK4 through phase 1 (``u1_FTS_unicycle_1``, ``unicycle-u-2-0-T/2``) at two
  steps 8× and 16× finer than stabjax's, and phase 2 solved exactly: u2 = 0 freezes x3, x1 reaches 0
  after |x1|^{-κ1}/(-κ1 k1 cos x3) and x2 moves by -x1 tan x3 on the way (dx2/dx1 = tan x3); what
  RK4 leaves of (x2, x3) is told from the trajectory's own residual by the two steps
  (:func:`paper_reference`). The arrival is the first phase 2 in which x1 arrives and after which ρ̄
  (``defrhobar``) is below ``depth`` (tol·10^-4, the depth stabjax's ladder reaches);
- the stiff point: ``tests/_unicycle_reference.py``'s sliding reference (RK4 at 1e-5 through the
  reaching phase, then the exact sliding and phase-2 dynamics), at two reaching steps and durations.

A state counts where the reference's two steps agree (verdict, and time within 1e-3 s); the others
are reported as undecided. A state is *contained* when the reference arrives inside the reported
interval, or neither the reference nor stabjax reports an arrival by the horizon; a *verdict* (arrived:
SETTLED or BOUNDARY, or not) is *confirmed* when the reference agrees.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

PAPER = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)
STIFF = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)
#: name -> (gains, system name, box half-width, periods, steps per half period, seed)
POINTS = {
    "paper": (PAPER, "unicycle", 0.2, 5, 500, 1),
    "paper_kappa2_-0.2": ({**PAPER, "kappa2": -0.2}, "unicycle", 0.2, 5, 500, 2),
    "stiff": (STIFF, "unicycle_approx", 0.1, 2, 1000, 3),
}
#: arrivals the two reference steps place within this many seconds agree
AGREE = 1e-3


def _spow(x, a):
    return np.sign(x) * np.abs(x) ** a


def _phase_1_field(x, p, approx):
    x2, x3 = x[:, 1], x[:, 2]
    u1 = np.abs(x2) ** p["nu"]  # u1_FTS_unicycle_1
    x3_bar = -p["k2"] * _spow(x2, 1 + p["kappa2"] - p["nu"])
    exponent = (1 + 2 * p["kappa2"] - p["nu"]) / (p["l"] * (1 + p["kappa2"] - p["nu"]))
    u2 = -p["k3"] * _spow(_spow(x3, p["l"]) - _spow(x3_bar, p["l"]), exponent)  # unicycle-u-2-0-T/2
    if approx:
        return np.stack([u1, u1 * x3, u2], -1)  # unicycle-simp1
    return np.stack([u1 * np.cos(x3), u1 * np.sin(x3), u2], -1)  # unicyclexcossin


#: the last steps of a phase 1 over which RK4's amplitude is taken (a 2-cycle's, or a descent's)
WINDOW = 16


def _rk4_phase_1(x, h, p, approx, steps):
    """(state, its largest |x_i| over the last ``WINDOW`` steps) after ``steps`` RK4 steps of phase 1."""
    amplitude = np.zeros_like(x)
    for step in range(steps):
        k_1 = _phase_1_field(x, p, approx)
        k_2 = _phase_1_field(x + 0.5 * h * k_1, p, approx)
        k_3 = _phase_1_field(x + 0.5 * h * k_2, p, approx)
        k_4 = _phase_1_field(x + h * k_3, p, approx)
        x = x + (h / 6) * (k_1 + 2 * k_2 + 2 * k_3 + k_4)
        if step >= steps - WINDOW:
            amplitude = np.maximum(amplitude, np.abs(x))
    return x, amplitude


def _exact_phase_2(x, p, approx):
    """Phase 2 solved exactly: (state at its end, time x1 takes to arrive, whether it does by T/2)."""
    kappa1, k1, T = p["kappa1"], p["k1"], p["T"]
    c = np.ones(len(x)) if approx else np.cos(x[:, 2])
    duration = np.abs(x[:, 0]) ** (-kappa1) / (-kappa1 * k1 * c)  # ẋ1 = -k1 c {x1}^{1+κ1}
    arrives = duration <= T / 2
    # |x1|^{-κ1} falls at the rate -κ1 k1 c: a phase 2 too short for x1 leaves it part way
    remaining = np.clip(np.abs(x[:, 0]) ** (-kappa1) - (-kappa1) * k1 * c * T / 2, 0, None)
    x1_end = np.where(arrives, 0.0, np.sign(x[:, 0]) * remaining ** (-1 / kappa1))
    x = x.copy()
    x[:, 1] -= (x[:, 0] - x1_end) * (x[:, 2] if approx else np.tan(x[:, 2]))  # dx2/dx1 = tan x3
    x[:, 0] = x1_end
    return x, duration, arrives


def paper_reference(p, x0, *, periods, steps_per_half_period, depth, approx=False):
    """Arrival times at two steps (``steps_per_half_period`` and twice as many; inf: none by the horizon).

    RK4 through phase 1 at both steps, phase 2 exact. What RK4 leaves of (x2, x3) at the end of a phase 1
    is told apart from a residual of the true trajectory by the step: a component whose largest value
    over the last ``WINDOW`` steps shrinks by more than half when the step halves is RK4's floor (its x2
    2-cycle and the x3 = x̄3(x2) it sets, order 5 and 1.5 in h at κ2 = −0.2) and is set to 0 at both
    steps; one that does not is the trajectory's own
    (a phase 1 that ended with x2 still sliding) and is kept. The arrival is then the first phase 2 in
    which x1 arrives and after which ρ̄ (``defrhobar``) is below ``depth``.
    """
    T = p["T"]
    weights = np.array([p["nu"] - p["kappa2"], 1.0, 1 + p["kappa2"] - p["nu"]])
    runs = [np.array(x0, dtype=float), np.array(x0, dtype=float)]
    arrival = [np.full(len(x0), np.inf), np.full(len(x0), np.inf)]
    for period in range(periods):
        amplitudes = [None, None]
        for i, factor in enumerate((1, 2)):
            n = factor * steps_per_half_period
            runs[i], amplitudes[i] = _rk4_phase_1(runs[i], T / 2 / n, p, approx, n)
        # over the last steps a 2-cycle's amplitude shrinks with the step, a descent's does not
        floor = amplitudes[1][:, 1:] < 0.5 * amplitudes[0][:, 1:]
        for i in range(2):
            runs[i][:, 1:] = np.where(floor, 0.0, runs[i][:, 1:])
            runs[i], duration, arrives = _exact_phase_2(runs[i], p, approx)
            at_origin = np.sum(np.abs(runs[i]) ** (1 / weights), axis=-1) <= depth
            new = np.isinf(arrival[i]) & arrives & at_origin
            arrival[i][new] = period * T + T / 2 + duration[new]
    return arrival[0], arrival[1]


def references(name, x0, tol):
    """The reference at two steps: (arrival times, decided mask)."""
    gains, _, _, periods, steps, _ = POINTS[name]
    if name == "stiff":
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
        from _unicycle_reference import sliding_settling_times

        coarse = sliding_settling_times(gains, x0)
        fine = sliding_settling_times(gains, x0, reach_time=0.1, h=5e-6)
        coarse = np.where(coarse <= periods * gains["T"], coarse, np.inf)
        fine = np.where(fine <= periods * gains["T"], fine, np.inf)
    else:
        approx = POINTS[name][1] == "unicycle_approx"
        coarse, fine = paper_reference(
            gains, x0, periods=periods, steps_per_half_period=8 * steps, depth=tol * 1e-4, approx=approx
        )
    same = np.isinf(coarse) == np.isinf(fine)
    close = np.where(np.isfinite(fine), np.abs(np.where(np.isfinite(coarse), coarse, 0) - fine) <= AGREE, True)
    return fine, same & close


def _method(method, implicit):
    if implicit is None:
        return method
    from stabjax.integrators import SemiImplicitEuler

    return SemiImplicitEuler(components=implicit)


def check_point(name, n_states, method="auto", implicit=None):
    """One point's row: run stabjax (certify on, tol by default) and compare with the reference."""
    from stabjax import laws, simulate, systems
    from stabjax.settling import Status

    gains, system, radius, periods, steps, seed = POINTS[name]
    x0 = np.random.default_rng(seed).uniform(-radius, radius, size=(n_states, 3))
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = simulate(
            systems.SYSTEMS[system](),
            laws.unicycle(**gains),
            x0,
            periods=periods,
            steps_per_half_period=steps,
            certify=True,
            method=_method(method, implicit),
        )
    wall = time.perf_counter() - start
    reference, decided = references(name, x0, result.tol)
    t, e = result.settling_time, result.settling_time_error
    lower = getattr(result, "settling_time_lower", None)
    upper = getattr(result, "settling_time_upper", None)
    if lower is None or upper is None:
        lower, upper = t - e, t + e
    arrivals = (result.status == Status.SETTLED) | (result.status == getattr(Status, "BOUNDARY", -1))
    finite = np.isfinite(reference)
    inside = np.where(finite, (lower <= reference) & (reference <= np.where(np.isnan(upper), np.inf, upper)), False)
    contained = np.where(finite, inside, ~arrivals)
    confirmed = arrivals == finite
    d = decided
    n = int(d.sum())
    gap = np.abs(t - reference)[d & finite & arrivals]
    return {
        "point": name,
        "method": f"{result.method} ({result.method_detail.split(', by')[0]})"
        if result.method == "semi_implicit_euler"
        else result.method,
        "tol": result.tol,
        "states": n_states,
        "decided": int(d.sum()),
        "ref arrivals": int((d & finite).sum()),
        "contained": f"{int((contained & d).sum())} / {int(d.sum())}",
        "contained %": 100 * float(contained[d].mean()),
        "verdicts confirmed": f"{int((confirmed & d & arrivals).sum())} / {int((d & arrivals).sum())}",
        "certified": f"{int(np.sum(result.certified[arrivals] == 1))} / {int(arrivals.sum())}",
        # the evidence of the implicit-components choice: certified times that the reference confirms
        "certified and contained": f"{int(np.sum((result.certified == 1) & contained & d & arrivals))} / {n}",
        "within 0.5 %": f"{int(np.sum(np.abs(t - reference)[d & finite] <= 5e-3 * reference[d & finite]))} / {n}",
        "median |t - ref|": float(np.median(gap)) if gap.size else float("nan"),
        "median bar": float(np.median(e[arrivals])) if arrivals.any() else float("nan"),
        "wall s": wall,
        "misses": [(int(i), float(t[i]), float(e[i]), float(reference[i])) for i in np.flatnonzero(d & ~contained)],
    }


def table(rows) -> str:
    """The rows as a markdown table."""
    keys = [k for k in rows[0] if k != "misses"]

    def cell(value):
        if isinstance(value, float):
            return f"{value:.3g}"
        return str(value)

    lines = ["| " + " | ".join(keys) + " |", "| " + " | ".join("---" for _ in keys) + " |"]
    lines += ["| " + " | ".join(cell(row[k]) for k in keys) + " |" for row in rows]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=60)
    parser.add_argument("--points", default=",".join(POINTS), help="comma-separated: " + ", ".join(POINTS))
    parser.add_argument("--method", default="auto")
    parser.add_argument("--implicit", choices=("actuated", "declared"), default=None)
    parser.add_argument("--markdown", type=Path, default=None, help="also write the table to this file")
    args = parser.parse_args(argv)
    import stabjax

    stabjax.configure()
    rows = [check_point(name, args.states, args.method, args.implicit) for name in args.points.split(",")]
    text = table(rows)
    print(text)
    for row in rows:
        if row["misses"]:
            print(f"{row['point']}: not contained (state, t, bar, reference): {row['misses']}")
    if args.markdown is not None:
        args.markdown.write_text(text + "\n")
    return rows


if __name__ == "__main__":
    main()
