"""Peak memory of a 25-million-trajectory sweep: streamed to Zarr against assembled in memory (NetCDF).

    python -m benchmarks.streaming_memory [--json FILE] [--spec SPEC] [--skip-netcdf]

Runs ``stabjax sweep benchmarks/specs/di_25m.toml`` (the double integrator on a 5000 x 5000 grid
of [-1, 1]^2, 4 RK4 steps) in a child process per output format and reports its wall time and
peak resident set size (``getrusage`` of the child), with the ``--check`` estimate beside them.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .report import emit_report

ROOT = Path(__file__).resolve().parent.parent


def _run(arguments) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "stabjax", "sweep", *arguments], cwd=ROOT, capture_output=True, text=True, check=False
    )
    wall = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB on Linux, the largest child so far
    return {
        "exit": done.returncode,
        "wall_s": wall,
        "peak_rss_gib": peak / 2**20,
        "peak_is_this_run": peak > before,
        "output": (done.stdout + done.stderr)[-1500:],
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", type=Path, default=ROOT / "benchmarks" / "specs" / "di_25m.toml")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--skip-netcdf", action="store_true")
    args = parser.parse_args(argv)
    report = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "spec": str(args.spec)}
    with tempfile.TemporaryDirectory() as tmp:
        report["check"] = _run([str(args.spec), "-o", f"{tmp}/out.zarr", "--check"])["output"]
        # the streamed run first: getrusage keeps the largest child, so the smaller peak must come first
        report["zarr"] = _run([str(args.spec), "-o", f"{tmp}/out.zarr", "-q"])
        store = Path(tmp) / "out.zarr"
        report["zarr"]["store_gib"] = sum(f.stat().st_size for f in store.rglob("*") if f.is_file()) / 2**30
        if not args.skip_netcdf:
            report["netcdf"] = _run([str(args.spec), "-o", f"{tmp}/out.nc", "-q"])
    return emit_report(report, args.json)


if __name__ == "__main__":
    import stabjax

    stabjax.configure()  # float64 and one CPU device per core: importing stabjax sets no JAX flag
    main()
