"""``stabjax bench``: the unicycle throughput benchmark (``benchmarks/`` of a source checkout)."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import click

from ._errors import translate_errors

_DEVICE_FLAG = "xla_force_host_platform_device_count"


def _benchmarks_package():
    """Import ``benchmarks`` from the checkout this stabjax is installed from (editable)."""
    root = Path(__file__).resolve().parents[2]
    if not (root / "benchmarks" / "unicycle_throughput.py").is_file():
        raise ValueError(
            f"stabjax bench needs a source checkout: no benchmarks/unicycle_throughput.py under {root} "
            "(install stabjax editable from the repository)"
        )
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    from benchmarks import unicycle_throughput, workload

    return unicycle_throughput, workload


def _request_host_devices(count: int) -> int:
    """Ask JAX for ``count`` CPU devices (stabjax shards a chunk over local devices).

    Only possible before JAX's backend starts; returns the device count actually in use.
    """
    import jax

    from .._config import _backends_started

    if not _backends_started() and _DEVICE_FLAG not in os.environ.get("XLA_FLAGS", ""):
        jax.config.update("jax_num_cpu_devices", count)
    return jax.local_device_count()


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-n", "--trajectories", default=16384, show_default=True, type=click.IntRange(1),
              help="Initial states, uniform in [-0.1, 0.1]^3.")
@click.option("--periods", default=2, show_default=True, type=click.IntRange(1), help="Horizon in periods T = 2.")
@click.option("--steps-per-half-period", default=1000, show_default=True, type=click.IntRange(2),
              help="RK4 steps per half period (h = 1/steps).")
@click.option("--tol", default=1e-6, show_default=True, type=click.FloatRange(min=0, min_open=True),
              help="Settling tolerance on |x|_inf of the timed runs.")
@click.option("--check-tol", default=1e-3, show_default=True, type=click.FloatRange(min=0, min_open=True),
              help="Tolerance of the untimed agreement check (one that trajectories reach).")
@click.option("--check-sample", default=1024, show_default=True, type=click.IntRange(1),
              help="Trajectories in the untimed agreement check.")
@click.option("--repeats", default=3, show_default=True, type=click.IntRange(1), help="Timed repeats (best is kept).")
@click.option("--only", "implementations", default="stabjax,numpy,numba,scipy,diffrax", show_default=True,
              help="Comma-separated implementations to run (stabjax is required).")
@click.option("--scipy-sample", default=16, show_default=True, type=click.IntRange(1),
              help="Trajectories timed for scipy (extrapolated).")
@click.option("--diffrax-sample", default=2048, show_default=True, type=click.IntRange(1),
              help="Trajectories timed for diffrax (extrapolated).")
@click.option("--diffrax-chunk", default=2048, show_default=True, type=click.IntRange(1),
              help="diffrax trajectories per vmapped call (memory ~ chunk x steps).")
@click.option("--reference-sample", default=0, show_default=True, type=click.IntRange(0),
              help="Trajectories checked against scipy RK45 (rtol 1e-10, atol 1e-12); ~1.5 min each.")
@click.option("--devices", default=os.cpu_count() or 1, show_default=True, type=click.IntRange(1),
              help="JAX CPU devices (stabjax shards over them; one per core). Ignored if XLA_FLAGS sets a count.")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of the initial states.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, writable=True), help="Write the full report here.")
@click.option("--markdown", "markdown_path", type=click.Path(dir_okay=False, writable=True),
              help="Write the results table here.")
@translate_errors
def command(trajectories, periods, steps_per_half_period, tol, check_tol, check_sample, repeats, implementations,
            scipy_sample, diffrax_sample, diffrax_chunk, reference_sample, devices, seed, json_path, markdown_path):
    """Time stabjax against numpy, numba, scipy and diffrax on the unicycle workload.

    The real unicycle under the law of Theorem thm:unicycle_LFTS_1 with the parameters of
    the paper's planned figure (T = 2, nu = 0.5, kappa1 = -0.5, kappa2 = -0.1, l = 3,
    k1 = 10, k2 = k3 = 5), fixed-step RK4, float64, settling metrics on the fly. Prints
    trajectory-steps per second, speed-ups of stabjax and the agreement of the results.
    """
    names = tuple(name.strip() for name in re.split(r"[,\s]+", implementations) if name.strip())
    used_devices = _request_host_devices(devices)
    if used_devices != devices:
        click.echo(f"[bench] note: JAX was already started with {used_devices} device(s), not {devices}", err=True)
    throughput, workload_module = _benchmarks_package()
    workload = workload_module.Workload(
        n_trajectories=trajectories, periods=periods, steps_per_half_period=steps_per_half_period, tol=tol, seed=seed
    )
    report = throughput.run_benchmark(
        workload, names, repeats=repeats, scipy_sample=scipy_sample, diffrax_sample=diffrax_sample,
        diffrax_chunk=diffrax_chunk, check_tol=check_tol, check_sample=check_sample,
        reference_sample=reference_sample, log=lambda line: click.echo(line, err=True),
    )
    click.echo(throughput.write_report(report, json_path, markdown_path))
