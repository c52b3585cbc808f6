"""Adaptive refinement of the paper's basin slice against the uniform map at the same resolution.

    python -m benchmarks.refinement [--resolution 16] [--refine 5] [--json FILE]

The slice x1 = 0, (x2, x3) in [-0.3, 0.3]^2 at the paper's gains (T = 2, nu = 0.5, kappa1 = -0.5,
kappa2 = -0.1, l = 3, k1 = 10, k2 = k3 = 5), semi-implicit Euler at 200 steps per half period, 4
periods, tol 1e-4 in rho_bar: ``sweeps/unicycle_paper.toml`` at one gain point, without
certification. The refined map (``refine = K`` from ``resolution``) is run through the sweep
runner; the uniform map simulates every cell centre of the effective grid directly. Reports both
wall times, the share of trajectories the refinement ran, and the share of cells whose status,
settling period or settling time (beyond the rule's 5 %) differ.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from .report import emit_report

ROOT = Path(__file__).resolve().parent.parent


def spec_text(resolution: int, refine: int) -> str:
    text = (ROOT / "sweeps" / "unicycle_paper.toml").read_text()
    text = text.replace(
        "[sweep]\nk3 = [5.0, 50.0, 250.0, 1000.0]\nkappa2 = [-0.2, -0.1, -0.05]", "k3 = 5.0\nkappa2 = -0.1"
    )
    return text.replace("resolution = 15", f"resolution = {resolution}\nrefine = {refine}").replace(
        "certify = 256", "certify = false"
    )


def uniform_map(ds) -> dict:
    """Every cell centre of ``ds``'s effective grid, simulated directly."""
    import stabjax

    law = stabjax.laws.unicycle(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)
    x0 = ds["initial_state"].values.reshape(-1, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = stabjax.simulate(
            stabjax.systems.unicycle(),
            law,
            x0,
            periods=4,
            steps_per_half_period=200,
            method="semi_implicit_euler",
            tol=1e-4,
            chunk_size=16384,
        )
    shape = ds["status"].shape
    return {
        "status": np.asarray(result.status).reshape(shape),
        "settling_time": np.asarray(result.settling_time).reshape(shape),
    }


def compare(ds, uniform) -> dict:
    status = ds["status"].values
    times = ds["settling_time"].values
    same_status = status == uniform["status"]
    both = np.isfinite(times) & np.isfinite(uniform["settling_time"])
    period_differs = both & (np.floor(times / 2.0) != np.floor(uniform["settling_time"] / 2.0))
    with np.errstate(invalid="ignore"):
        time_differs = both & (
            np.abs(times - uniform["settling_time"]) > 0.05 * np.maximum(times, uniform["settling_time"])
        )
    level = ds["refinement_level"].values
    finest = level == level.max()
    return {
        "cells": int(status.size),
        "status_differs_share": float(np.mean(~same_status)),
        "settling_period_differs_share": float(np.mean(period_differs)),
        "settling_time_differs_5pct_share": float(np.mean(time_differs)),
        "finest_cells_equal_uniform": bool(np.array_equal(status[finest], uniform["status"][finest])),
        "cells_per_level": np.bincount(level.ravel()).tolist(),
    }


def main(argv=None):
    from stabjax.sweep import sweep_to_file

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", type=int, default=16)
    parser.add_argument("--refine", type=int, default=5)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "slice.toml"
        spec.write_text(spec_text(args.resolution, args.refine))
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = sweep_to_file(spec, Path(tmp) / "refined.zarr").load()
        refined_s = time.perf_counter() - start
        start = time.perf_counter()
        uniform = uniform_map(ds)
        uniform_s = time.perf_counter() - start
    report = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "resolution": args.resolution,
        "refine": args.refine,
        "effective": list(ds["status"].shape),
        "n_simulated": int(ds.attrs["n_simulated"]),
        "simulated_share": int(ds.attrs["n_simulated"]) / ds["status"].size,
        "refined_wall_s": refined_s,
        "uniform_wall_s": uniform_s,
        **compare(ds, uniform),
    }
    return emit_report(report, args.json)


if __name__ == "__main__":
    import stabjax

    stabjax.configure()  # float64 and one CPU device per core: importing stabjax sets no JAX flag
    main()
