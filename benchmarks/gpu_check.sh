#!/usr/bin/env bash
# The accelerator check as one prepared script: throughput in float32 and float64 at 1 M states and a
# shipped sweep (benchmarks/gpu_check.py). Runs on the CPU too.
#   usage: bash benchmarks/gpu_check.sh [OUT_DIR] [STATES] [SWEEP_SPEC]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-gpu_check_out}"
STATES="${2:-1048576}"
SWEEP="${3:-sweeps/unicycle_paper.toml}"
PYTHON="${PYTHON:-python3}"
"$PYTHON" -c "import jax; print('jax', jax.__version__, jax.devices())"
exec "$PYTHON" -m benchmarks.gpu_check --out "$OUT" --states "$STATES" --sweep "$SWEEP"
