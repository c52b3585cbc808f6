"""The prepared accelerator script runs on the CPU too (benchmarks/gpu_check.sh)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_sweep_cli import TINY
from test_sweep_spec import write

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow  # 31 s: the benchmark script end to end; the device run is its real use
def test_gpu_check_script_runs_here_and_reports_both_precisions(tmp_path):
    spec = write(tmp_path, TINY)
    out = tmp_path / "check"
    done = subprocess.run(
        ["bash", str(ROOT / "benchmarks" / "gpu_check.sh"), str(out), "256", str(spec)],
        env={**os.environ, "PYTHON": sys.executable},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    report = json.loads((out / "gpu_check.json").read_text())
    rows = {row["dtype"]: row for row in report["throughput"]}
    assert set(rows) == {"float32", "float64"}
    for row in rows.values():
        assert row["states"] == 256 and row["steps"] == 2000 and row["trajectory_steps_per_s"] > 0
        assert row["device"].startswith(("cpu", "gpu", "cuda"))
        # the workload settles: in float64 at tol 1e-6, in float32 at 1e-3 (both in rho_bar)
        assert row["settled"] > 0
    assert report["sweep"]["exit"] == 0 and report["sweep"]["trajectories"] == 120
