"""Settled within T of every start time? The unicycle from s = T/2 (Definition ``epsilontoujours``).

``epsilontoujours`` asks x(τ) = 0 for τ ≥ s + T from every start time s. Under the law
``u1u2_unicycle_en0_fast4`` a state that starts at s = T/2 meets phase 2 first (x1 → 0), then phase 1
zeroes (x2, x3) but moves x1 by Δx1 = ∫|x2|^ν cos x3 dt (``cl1_unicycle-simp1``), and the next phase 2
zeroes x1 at 3T/2 + δ, where s + T = 3T/2. Homogeneity predicts δ ∝ ε^p with p = -κ1(ν - κ2)
(docs/numerics.md, "Paper claims: findings"): on the sphere ρ̄(x) = ε of the phase-1 weights
r = (ν-κ2, 1, 1+κ2-ν) (``defrhobar``) the state at the end of phase 2 is the dilation Λ_r(ε) of one of
unit size (x2 += Δx1 tan x3 keeps the weight r2 = r1 + r3), so Δx1 ∝ ε^{r1}, and phase 2 takes
δ = |Δx1|^{-κ1}/(-κ1 k1) to zero it.

For each start time s this measures δ = arrival − (start of the phase 2 in which x1 arrives) on
dilations of the same 16 directions, with an independent reference (``tests/_unicycle_reference.py``:
RK4 at two fine steps for phase 1, phase 2 exactly) and with ``stabjax.simulate(..., t0=s)`` (RK4,
fixed step); fits the exponent per s (per-direction least squares, mean and 95 % t-interval) and draws
``figures/unicycle_t0_excess.png``. Where phase 1 finishes in its first window, the claim holds from s
iff δ is below the margin m_s = s + T − (that phase 2's start): s + T/2 from s in phase 1, s − T/2 from s
in phase 2, 0 from s = T/2.

Run ``python figures/unicycle_t0_excess.py [OUT.png]`` (about 3 minutes on 2 cores).
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy import stats

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from _unicycle_reference import arrival_times  # noqa: E402

#: the paper's planned figure (fig:simu1): T = 2, ν = 0.5, κ1 = -0.5, κ2 = -0.1, l = 3, k1 = 10, k2 = k3 = 5
PARAMETERS = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)
START_TIMES = (0.0, 0.5, 0.75, 1.0, 1.5)  # 0, T/4, 3T/8, T/2, 3T/4
RADII = 10.0 ** np.arange(-2.0, -6.01, -0.5)  # ρ̄ = ε, four decades
N_DIRECTIONS = 16
REFERENCE_STEPS = (2e-4, 1e-4)  # the reference's two RK4 steps for phase 1
STABJAX_STEPS_PER_HALF_PERIOD = 8000  # RK4, h = 1.25e-4: the smallest δ (~1e-3 s) is 8 steps
PERIODS = 3


def weights(p):
    """The phase-1 weights r = (ν-κ2, 1, 1+κ2-ν) of ``cl1_unicycle-simp1``, those of ρ̄."""
    return np.array([p["nu"] - p["kappa2"], 1.0, 1 + p["kappa2"] - p["nu"]])


def predicted_exponent(p) -> float:
    """p = -κ1 (ν - κ2): δ = |Δx1|^{-κ1}/(-κ1 k1) with Δx1 ∝ ε^{r1}, r1 = ν - κ2."""
    return -p["kappa1"] * (p["nu"] - p["kappa2"])


def states(p, radii=RADII, n=N_DIRECTIONS, seed=0):
    """Dilations Λ_r(ε) of the same ``n`` directions on the unit sphere ρ̄ = 1: shape (radii, n, 3)."""
    r = weights(p)
    d = np.random.default_rng(seed).normal(size=(n, 3))
    d = d / np.sum(np.abs(d) ** (1 / r), -1, keepdims=True) ** r  # ρ̄(d) = 1
    return np.stack([d * eps**r for eps in radii])


def tail_of(p, arrival):
    """δ = arrival − the start of its phase interval (phase 2 for an x1 arrival)."""
    half = p["T"] / 2
    return arrival - np.floor(arrival / half + 1e-12) * half


def margin(p, s) -> float:
    """m_s = s + T − the start of the first phase 2 after a whole phase 1 from s (or of the first phase 2
    from s in phase 2): the largest δ for which the claim holds, if phase 1 finishes in its window."""
    half, phase = p["T"] / 2, s % p["T"]
    return phase + half if phase < half else phase - half


def reference(p, s, x, h):
    """Reference arrivals (absolute times) from s, RK4 step ``h`` in phase 1, phase 2 exact."""
    arrival, _ = arrival_times(p, x.reshape(-1, 3), t0=s, h=h, periods=PERIODS)
    return arrival.reshape(x.shape[:2])


def stabjax_arrivals(p, s, x, steps=STABJAX_STEPS_PER_HALF_PERIOD):
    """stabjax's settling times from t0 = s (RK4, fixed step), as absolute times; and the result."""
    import stabjax
    from stabjax import laws, systems

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # outside the hypotheses of thm:unicycle_LFTS_1 (k3 < h): said below
        result = stabjax.simulate(
            systems.unicycle(),
            laws.unicycle(**p),
            x.reshape(-1, 3),
            periods=PERIODS,
            t0=s,
            steps_per_half_period=steps,
            method="rk4",
        )
    return s + np.asarray(result.settling_time).reshape(x.shape[:2]), result


def fit_exponent(radii, tails, level=0.95):
    """Per-direction least-squares slope of log δ on log ε; mean slope and its t-interval."""
    logs = np.log10(radii)
    slopes = np.array([np.polyfit(logs, np.log10(column), 1)[0] for column in tails.T])
    mean = slopes.mean()
    half = stats.t.ppf(0.5 + level / 2, len(slopes) - 1) * slopes.std(ddof=1) / np.sqrt(len(slopes))
    return mean, half, slopes


def fit_range(tails, arrivals, p):
    """Radii (from the smallest up) at which every direction arrives in the same phase 2 as at the smallest."""
    half = p["T"] / 2
    interval = np.floor(arrivals / half + 1e-12)
    same = np.all(interval == interval[-1], axis=1) & np.all(np.isfinite(tails), axis=1)
    keep = np.zeros(len(same), bool)
    for i in range(len(same) - 1, -1, -1):
        if not same[i]:
            break
        keep[i] = True
    return keep


def measure(p=PARAMETERS, start_times=START_TIMES, radii=RADII, n=N_DIRECTIONS, with_stabjax=True):
    """Every number of the finding, per start time: reference (two steps) and stabjax arrivals."""
    x = states(p, radii, n)
    rows = {}
    for s in start_times:
        t = time.perf_counter()
        coarse, fine = (reference(p, s, x, h) for h in REFERENCE_STEPS)
        row = {"reference": fine, "reference_coarse": coarse, "reference_s": time.perf_counter() - t}
        if with_stabjax:
            t = time.perf_counter()
            row["stabjax"], result = stabjax_arrivals(p, s, x)
            row["stabjax_error"] = np.asarray(result.settling_time_error).reshape(x.shape[:2])
            row["stabjax_status"] = np.asarray(result.status).reshape(x.shape[:2])
            row["stabjax_s"] = time.perf_counter() - t
        rows[s] = row
    return x, rows


def report(p, radii, rows):
    """Print δ at the radii and the fitted exponents; return the fits for the figure."""
    exponent = predicted_exponent(p)
    print(f"predicted exponent p = -κ1(ν - κ2) = {exponent:.3f}")
    fits = {}
    for s, row in rows.items():
        tails = tail_of(p, row["reference"])
        coarse = tail_of(p, row["reference_coarse"])
        holds = row["reference"] <= s + p["T"]
        keep = fit_range(tails, row["reference"], p)
        step_gap = np.nanmax(np.abs(coarse[keep] - tails[keep]) / tails[keep])
        print(f"s = {s:g}: reference {row['reference_s']:.0f} s, stabjax {row.get('stabjax_s', 0):.0f} s;")
        print(f"  fit over ε = {radii[keep].max():.0e} … {radii[keep].min():.0e}, δ(h)/δ(h/2) - 1 ≤ {step_gap:.1e}")
        for name in ("reference", "stabjax"):
            if name not in row or keep.sum() < 2:
                continue
            t = tail_of(p, row[name])
            mean, half, _ = fit_exponent(radii[keep], t[keep])
            fits[s, name] = (mean, half, keep)
            print(f"  {name:9s} exponent {mean:.4f} ± {half:.4f} (95 %, {t.shape[1]} directions)")
        for i, eps in enumerate(radii):
            line = (
                f"  ε = {eps:.1e}: δ median {np.median(tails[i]):.4e} s (min {tails[i].min():.3e}, max "
                f"{tails[i].max():.3e}), arrival − (s+T) median {np.median(row['reference'][i] - s - p['T']):+.4f},"
                f" holds {holds[i].sum()}/{holds.shape[1]}"
            )
            if "stabjax" in row:
                gap = np.abs(row["stabjax"][i] - row["reference"][i])
                inside = np.sum(gap <= row["stabjax_error"][i])
                line += f"; stabjax |Δ| max {gap.max():.1e}, bar contains {inside}/{len(gap)}"
            print(line)
        print(f"  margin m_s = {margin(p, s):g} s")
    return fits


def draw(p, radii, rows, fits, out):
    """δ against ε (log-log), one series per s, the predicted slope, and each s's margin m_s."""
    fig = Figure(figsize=(10.5, 5.2), layout="constrained")
    ax = fig.add_subplot()
    colours = dict(zip(rows, ("tab:blue", "tab:green", "tab:purple", "tab:red", "tab:orange"), strict=False))
    names = {0.0: "0", 0.5: "T/4", 0.75: "3T/8", 1.0: "T/2", 1.5: "3T/4"}
    for s, row in rows.items():
        # only radii at which all directions arrive in one phase interval; open: it is after s + T
        tails = tail_of(p, row["reference"])
        interval = np.floor(row["reference"] / (p["T"] / 2) + 1e-12)
        uniform = np.all(interval == interval[:, :1], axis=1)
        holds = np.all(row["reference"] <= s + p["T"], axis=1)
        median = np.where(uniform, np.median(tails, axis=1), np.nan)
        c = colours[s]
        fit = fits.get((s, "reference"))
        label = f"s = {names.get(s, f'{s:g}')}" + (f": slope {fit[0]:.3f} ± {fit[1]:.3f}" if fit else "")
        late = row["reference"] - tails > s + p["T"] - margin(p, s) + 1e-9  # after a later phase 1
        if fit and late[fit[2]].all():
            label += " (a period late: not a dilation)"
        same_as_half = s == 1.5 and 1.0 in rows  # from 3T/4 the state at T is the one from T/2
        if same_as_half:
            ax.plot(radii, median, color=c, lw=1.5, ls=":", label=label + " (δ as from T/2; all hold)")
        else:
            ax.plot(radii, median, color=c, lw=3 if s == 1.0 else 1, label=label)
            ax.plot(radii[holds & uniform], median[holds & uniform], "o", color=c)
            ax.plot(radii[~holds & uniform], median[~holds & uniform], "o", mfc="white", color=c)
        if "stabjax" in row:
            ax.plot(radii, np.where(uniform, np.median(tail_of(p, row["stabjax"]), axis=1), np.nan), "kx", ms=4)
        if margin(p, s) > 0:
            ax.axhline(margin(p, s), color=c, ls="--", lw=0.8)
    exponent = predicted_exponent(p)
    anchor = np.median(tail_of(p, rows[1.0]["reference"])[-1]) if 1.0 in rows else 1e-3
    ax.plot(radii, 0.6 * anchor * (radii / radii[-1]) ** exponent, "k--", lw=1.2, label=f"predicted slope {exponent:g}")
    ax.plot([], [], "x", color="k", ms=4, label="stabjax simulate (RK4, h = 1.25e-4), median")
    ax.plot([], [], "o", color="gray", label="filled: every state arrives by s + T")
    ax.plot([], [], "o", color="gray", mfc="white", label="open: all arrive after s + T")
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="ε = ρ̄(x(s))",
        ylabel="δ = arrival − start of its phase 2  [s]",
        title="Unicycle from start time s, paper gains (k3 = 5 < h: thm:unicycle_LFTS_1's bound fails)\n"
        "δ: median over 16 directions at ρ̄ = ε; dashed lines: margin m_s (the claim holds iff δ < m_s)",
    )
    ax.title.set_fontsize(9)
    ax.legend(fontsize=7.5, loc="center left", bbox_to_anchor=(1.01, 0.5))
    from stabjax import plots

    return plots.save_figure(fig, out)


def main(argv):
    out = argv[1] if len(argv) > 1 else str(ROOT / "figures" / "unicycle_t0_excess.png")
    from stabjax import laws

    law = laws.unicycle(**PARAMETERS)
    print(f"theory holds at the paper gains: {bool(law.theory().holds)} (k3 = 5 < h(l, κ2, ν, k2))")
    _, rows = measure()
    fits = report(PARAMETERS, RADII, rows)
    print(f"wrote {draw(PARAMETERS, RADII, rows, fits, out)}")


if __name__ == "__main__":
    import stabjax

    stabjax.configure()  # float64 and one CPU device per core: importing stabjax sets no JAX flag
    main(sys.argv)
