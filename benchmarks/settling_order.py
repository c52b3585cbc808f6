"""Measured order of the settling-time error, and what Richardson extrapolation would give.

At the issue's stiff point (semi-implicit Euler, components="declared", against the sliding-manifold
reference) and at the paper's planned-figure point (the default scheme, against numpy RK4 at 16000
steps per half period), 24 states each as in tests/test_periodic_settling.py: per step, the median
relative error of t(h), of t(h/2) (certify's run) and of the order-1 combination 2 t(h/2) - t(h), over
the trajectories whose two times agree within 1 %. docs/numerics.md quotes its output.
Run: python -m benchmarks.settling_order (from the repository root; about 40 s on 2 CPU cores)
"""

import sys
import warnings
from pathlib import Path

import numpy as np

from stabjax import laws, simulate, systems
from stabjax.integrators import SemiImplicitEuler

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _unicycle_reference import reference_settling_times, sliding_settling_times  # noqa: E402

PAPER = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)
STIFF = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)


def row(label, result, reference):
    coarse, fine = result.settling_time, result.settling_time_refined
    combined = 2 * fine - coarse
    agree = np.isfinite(combined) & (np.abs(coarse - fine) <= 0.01 * fine)
    errors = [np.abs(t - reference)[agree] / reference[agree] for t in (coarse, fine, combined)]
    better = int(np.sum(errors[2] < errors[1]))
    print(f"| {label} | " + " | ".join(f"{np.median(e):.2g}" for e in errors) + f" | {better} / {agree.sum()} |")


def main():
    print("| point, steps per half period at h | t(h) | t(h/2) | 2 t(h/2) - t(h) | combination better |")
    print("| --- | ---: | ---: | ---: | ---: |")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        x0 = np.random.default_rng(3).uniform(-0.1, 0.1, size=(24, 3))
        reference = sliding_settling_times(STIFF, x0)
        for steps in (500, 1000, 2000):
            result = simulate(
                systems.unicycle_approx(),
                laws.unicycle(**STIFF),
                x0,
                periods=1,
                steps_per_half_period=steps,
                method=SemiImplicitEuler(components="declared"),
                tol=1e-4,
                certify=True,
            )
            row(f'stiff ("declared"), {steps}', result, reference)
        x0 = np.random.default_rng(1).uniform(-0.2, 0.2, size=(24, 3))
        reference = reference_settling_times(PAPER, x0, periods=5, steps_per_half_period=16000, depth=1e-8)
        for steps in (250, 500, 1000):
            result = simulate(
                systems.unicycle(),
                laws.unicycle(**PAPER),
                x0,
                periods=5,
                steps_per_half_period=steps,
                method="semi_implicit_euler",
                tol=1e-4,
                certify=True,
            )
            row(f"paper (default), {steps}", result, reference)


if __name__ == "__main__":
    import stabjax

    stabjax.configure()  # float64 and one CPU device per core: importing stabjax sets no JAX flag
    main()
