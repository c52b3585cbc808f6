"""The accelerator check: throughput in float32 and float64 at 1 M states, and a shipped sweep.

    python -m benchmarks.gpu_check --out DIR [--states N] [--sweep SPEC]
    bash benchmarks/gpu_check.sh DIR [N]          # the same, as one prepared script

Runs on whatever JAX finds (GPU when there is one, else the CPU) and says which. Throughput is
``stabjax.simulate`` on the benchmark workload (paper-figure unicycle, RK4, states uniform in
the 0.1-box, one period at 1,000 steps per half period), one warm-up call then the best of
``--repeats``, each precision in its own process (``STABJAX_ENABLE_X64``). The sweep is run
through the CLI into a Zarr store and timed as a user would see it. Everything lands in
``DIR/gpu_check.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def throughput(states: int, steps_per_half_period: int, repeats: int) -> dict:
    """Trajectory-steps per second of ``stabjax.simulate`` here (this process's precision)."""
    import jax
    import numpy as np

    import stabjax

    law = stabjax.laws.unicycle(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)
    dtype = np.float64 if stabjax.config.x64_enabled() else np.float32
    x0 = np.random.default_rng(0).uniform(-0.1, 0.1, size=(states, 3)).astype(dtype)
    options = dict(
        periods=1,
        steps_per_half_period=steps_per_half_period,
        tol=1e-3 if dtype == np.float32 else 1e-6,
        dtype=np.dtype(dtype).name,
        chunk_size=states,
    )
    timings = []
    for _ in range(repeats + 1):
        start = time.perf_counter()
        result = stabjax.simulate(stabjax.systems.unicycle(), law, x0, **options)
        np.asarray(result.settling_time)
        timings.append(time.perf_counter() - start)
    best = min(timings[1:])
    steps = 2 * steps_per_half_period
    return {
        "dtype": np.dtype(dtype).name,
        "states": states,
        "steps": steps,
        "best_s": best,
        "compile_and_first_s": timings[0],
        "trajectory_steps_per_s": states * steps / best,
        "settled": int(np.sum(np.asarray(result.status) == 0)),
        "device": f"{jax.devices()[0].platform}: {jax.devices()[0].device_kind} x{len(jax.devices())}",
    }


def _child(precision: str, args) -> dict:
    env = {**os.environ, "STABJAX_ENABLE_X64": "1" if precision == "float64" else "0"}
    command = [
        sys.executable,
        "-m",
        "benchmarks.gpu_check",
        "--child",
        "--states",
        str(args.states),
        "--steps-per-half-period",
        str(args.steps_per_half_period),
        "--repeats",
        str(args.repeats),
    ]
    done = subprocess.run(command, env=env, cwd=ROOT, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        return {"dtype": precision, "error": done.stderr[-2000:]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def sweep(spec: Path, out: Path) -> dict:
    store = out / f"{spec.stem}.zarr"
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "stabjax", "sweep", str(spec), "-o", str(store), "-q", "--overwrite"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    wall = time.perf_counter() - start
    row = {"spec": str(spec), "wall_s": wall, "exit": done.returncode}
    if done.returncode != 0:
        row["error"] = (done.stdout + done.stderr)[-2000:]
        return row
    from stabjax.sweep import open_result

    dataset = open_result(store)
    row.update(
        trajectories=int(dataset["settling_time"].size),
        device=dataset.attrs["device"],
        basin_fraction_min=float(dataset["basin_fraction"].min()),
        basin_fraction_max=float(dataset["basin_fraction"].max()),
    )
    return row


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("gpu_check_out"))
    parser.add_argument("--states", type=int, default=2**20)
    parser.add_argument("--steps-per-half-period", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--sweep", type=Path, default=ROOT / "sweeps" / "unicycle_paper.toml")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(throughput(args.states, args.steps_per_half_period, args.repeats)))
        return None
    args.out.mkdir(parents=True, exist_ok=True)
    report = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "throughput": [_child(p, args) for p in ("float32", "float64")],
        "sweep": sweep(args.sweep.resolve(), args.out.resolve()),
    }
    try:
        report["nvidia_smi"] = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True).stdout.strip()
    except OSError:
        report["nvidia_smi"] = "not found"
    (args.out / "gpu_check.json").write_text(json.dumps(report, indent=1))
    print(json.dumps(report, indent=1))
    failed = [row for row in report["throughput"] if "error" in row] + (
        [report["sweep"]] if report["sweep"]["exit"] else []
    )
    return 1 if failed else 0


if __name__ == "__main__":
    import stabjax

    stabjax.configure()  # float64 and one CPU device per core: importing stabjax sets no JAX flag
    sys.exit(main())
