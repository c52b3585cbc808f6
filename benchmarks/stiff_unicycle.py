"""RK4 against semi-implicit Euler on the issue's stiff unicycle example (k3 = 1200 > h ≈ 1126).

Prints, per method and step: the chattering floor, the status counts, the settling time,
field evaluations per step and the measured wall time per step (after compilation).
Run: python -m benchmarks.stiff_unicycle (from the repository root)
"""

import time
import warnings

import numpy as np

from stabjax import laws, simulate, systems
from stabjax.integrators import resolve_method

STIFF = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)


def main(n_states=256, seed=0):
    law, system = laws.unicycle(**STIFF), systems.unicycle_approx()
    rng = np.random.default_rng(seed)
    x0 = np.concatenate([[[0.0, 0.0, 0.1]], rng.uniform(-0.05, 0.05, size=(n_states - 1, 3))])
    print("method               h        floor(x2=0)  settled  chattering  T(x2=0)     evals/step  us/step/traj")
    for dt in (1e-4, 2.5e-5):
        for method in ("rk4", "semi_implicit_euler"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                simulate(system, law, x0, periods=1, dt=dt, method=method)  # compile
                start = time.perf_counter()
                result = simulate(system, law, x0, periods=1, dt=dt, method=method)
                wall = time.perf_counter() - start
            counts = result.status_counts()
            print(
                f"{method:20s} {dt:8.1e} {result.floor[0]:12.3e} {counts['settled']:8d} {counts['chattering']:11d} "
                f"{result.settling_time[0]:10.3e} {resolve_method(method).field_evaluations(system):11d} "
                f"{1e6 * wall / (result.steps * n_states):12.4f}"
            )


if __name__ == "__main__":
    import stabjax

    stabjax.configure()  # float64 and one CPU device per core: importing stabjax sets no JAX flag
    main()
