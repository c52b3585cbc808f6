"""The paper's planned figure (``fig:simu1``, commented out in the source), drawn.

The unicycle (``unicyclexcossin``) and its homogeneous approximation (``unicycle-simp1``)
under the law ``u1u2_unicycle_en0_fast4`` with T = 2, ν = 0.5, κ1 = −0.5, κ2 = −0.1,
l = 3, k1 = 10, k2 = k3 = 5, from a few initial states. These gains do not satisfy
k3 > h(l, κ2, ν, k2) ≈ 202.4 (``def.h``); the figure shows what happens anyway.

Run ``python figures/paper_unicycle.py [OUT.png]``; prints the measured settling times.
"""

from __future__ import annotations

import sys

import numpy as np

import stabjax
from stabjax import plots
from stabjax.laws import LAWS
from stabjax.systems import SYSTEMS

PARAMETERS = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)
INITIAL_STATES = np.array(
    [
        [0.1, 0.1, 0.1],
        [-0.1, 0.1, -0.1],
        [0.2, -0.2, 0.2],
        [0.5, 0.5, 0.5],
    ]
)
PERIODS = 5
STEPS_PER_HALF_PERIOD = 4000
TOL = 1e-4  # in ρ̄ with the law's settling weights (stabjax.simulate's default norm), as in the sweeps


def settling_table(law, systems):
    """Settling time and status per system and initial state (``stabjax.simulate``, same steps)."""
    rows = {}
    for name in systems:
        result = stabjax.simulate(
            SYSTEMS[name](), law, INITIAL_STATES, periods=PERIODS, steps_per_half_period=STEPS_PER_HALF_PERIOD, tol=TOL
        )
        rows[name] = (result.settling_time, result.settling_time_error, result.settling_time_at_tol, result.status)
    return rows


def make(out="figures/paper_unicycle.png"):
    law = LAWS["unicycle"](**PARAMETERS)
    systems = ("unicycle", "unicycle_approx")
    runs = {
        {
            "unicycle": "real unicycle (unicyclexcossin)",
            "unicycle_approx": "homogeneous approximation (unicycle-simp1)",
        }[name]: stabjax.trajectory(
            SYSTEMS[name](),
            law,
            INITIAL_STATES,
            periods=PERIODS,
            steps_per_half_period=STEPS_PER_HALF_PERIOD,
            save_every=20,
        )
        for name in systems
    }
    table = settling_table(law, systems)
    bound = float(stabjax.h(PARAMETERS["l"], PARAMETERS["kappa2"], PARAMETERS["nu"], PARAMETERS["k2"]))
    title = (
        "Unicycle, law u1u2_unicycle_en0_fast4: T = 2, ν = 0.5, κ1 = −0.5, κ2 = −0.1, l = 3, "
        f"k1 = 10, k2 = k3 = 5\n(k3 = 5 < h(l, κ2, ν, k2) = {bound:.1f}: the sufficient condition fails)"
    )
    labels = [f"x0 = ({', '.join(f'{v:g}' for v in x)})" for x in INITIAL_STATES]
    fig = plots.trajectory_plot(runs, law=law, system=SYSTEMS["unicycle"](), tol=TOL, title=title, ic_labels=labels)
    for ax in fig.axes[:2]:
        ax.set_ylim(-1.6, 1.6)  # the diverging real trajectory would flatten the others
    fig.axes[2].set_ylim(-1.6, 3.5)
    plots.save_figure(fig, out)
    return table, bound


def main(argv):
    out = argv[1] if len(argv) > 1 else "figures/paper_unicycle.png"
    table, bound = make(out)
    print(f"h(l, κ2, ν, k2) = {bound:.4f}")
    for name, (settling, error, at_tol, status) in table.items():
        for x0, t, e, a, s in zip(INITIAL_STATES, settling, error, at_tol, status, strict=False):
            print(f"{name:16s} x0 = {x0}  settling time {t:.3f} ± {e:.3f} s (exit at tol {a:.3f} s)  status {int(s)}")
    print(f"wrote {out}")


if __name__ == "__main__":
    import stabjax

    stabjax.configure()  # float64 and one CPU device per core: importing stabjax sets no JAX flag
    main(sys.argv)
