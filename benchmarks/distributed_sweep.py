"""Sweeps on Dask: the cost of a chunk on the scheduler path, and scaling from 1 to 2 workers.

    python -m benchmarks.distributed_sweep [--json FILE]

1. Chunk overhead: a sweep of many tiny chunks (the integrator law, 16 states a chunk, 10
   steps), so that almost all of a chunk's time is overhead; ms per chunk in this process and
   through a ``LocalCluster`` of one worker process (submit, run, return, save).
2. Scaling: ``sweeps/unicycle_paper.toml`` cut into one chunk per parameter point (12 chunks of
   225 trajectories) in this process, then on 1 and on 2 worker processes of this machine.
   Each cluster runs the sweep twice: the first run includes each worker's compilation, the
   second is warm. Wall times exclude starting the cluster (reported apart).

All in one run, on whatever machine runs it (named in the output); ratios are against the
in-process numbers of the same run.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
import warnings
from pathlib import Path

from stabjax.sweep import load_spec, sweep_to_file
from stabjax.sweep.run.distributed import local_cluster

from .report import emit_report

ROOT = Path(__file__).resolve().parent.parent

TINY_CHUNKS = """
title = "chunk overhead: 64 chunks of 16 trajectories, 10 steps"
system = "integrator"
law = "integrator_power"
[parameters]
kappa = -0.5
[sweep]
k = [0.5, 1.0, 2.0, 4.0]
[initial_conditions]
kind = "box"
low = [-1.0]
high = [1.0]
count = 256
seed = 1
[integration]
method = "rk4"
dt = 0.01
t1 = 0.1
tol = 1e-3
chunk_size = 16
"""


def _timed_sweep(spec, out, client=None):
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sweep_to_file(spec, out, client=client, overwrite=True)
    return time.perf_counter() - start


def _cluster(n_workers):
    from distributed import Client

    start = time.perf_counter()
    cluster = local_cluster(n_workers)
    client = Client(cluster)
    return cluster, client, time.perf_counter() - start


def chunk_overhead(folder: Path) -> dict:
    spec_path = folder / "tiny_chunks.toml"
    spec_path.write_text(TINY_CHUNKS)
    spec = load_spec(spec_path)
    from stabjax.sweep import plan_sweep

    chunks = len(plan_sweep(spec).chunks)
    _timed_sweep(spec, folder / "warm.nc")  # compile here
    here = min(_timed_sweep(spec, folder / f"here{i}.nc") for i in range(3))
    cluster, client, started = _cluster(1)
    try:
        _timed_sweep(spec, folder / "warm_cluster.nc", client)  # compile in the worker
        there = min(_timed_sweep(spec, folder / f"there{i}.nc", client) for i in range(3))
    finally:
        client.close()
        cluster.close()
    return {
        "chunks": chunks,
        "in_process_ms_per_chunk": 1e3 * here / chunks,
        "scheduler_ms_per_chunk": 1e3 * there / chunks,
        "ratio": there / here,
        "cluster_start_s": started,
    }


def scaling(folder: Path) -> dict:
    text = (
        (ROOT / "sweeps" / "unicycle_paper.toml")
        .read_text()
        .replace("certify = 256", "certify = 256\nchunk_size = 225")
    )
    spec_path = folder / "unicycle_paper_per_point.toml"
    spec_path.write_text(text)
    spec = load_spec(spec_path)
    rows = {"in_process": {"first_s": _timed_sweep(spec, folder / "a.nc")}}
    rows["in_process"]["warm_s"] = _timed_sweep(spec, folder / "b.nc")
    for n in (1, 2):
        cluster, client, started = _cluster(n)
        try:
            first = _timed_sweep(spec, folder / f"w{n}a.nc", client)
            warm = _timed_sweep(spec, folder / f"w{n}b.nc", client)
        finally:
            client.close()
            cluster.close()
        rows[f"{n}_workers"] = {"first_s": first, "warm_s": warm, "cluster_start_s": started}
    base = rows["in_process"]["warm_s"]
    for row in rows.values():
        row["speed_vs_in_process_warm"] = base / row["warm_s"]
    rows["2_vs_1_workers_warm"] = rows["1_workers"]["warm_s"] / rows["2_workers"]["warm_s"]
    return rows


def machine() -> str:
    import os

    import jax

    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"jax {jax.__version__} on {jax.devices()[0].platform}"
    )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None, help="write the numbers here")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        results = {
            "machine": machine(),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "chunk_overhead": chunk_overhead(folder),
            "scaling": scaling(folder),
        }
    return emit_report(results, args.json)


if __name__ == "__main__":
    import stabjax

    stabjax.configure()  # float64 and one CPU device per core: importing stabjax sets no JAX flag
    main()
