"""Throughput of stabjax against numpy, numba, scipy and diffrax on the unicycle workload.

Run it as ``make bench`` or ``python -m benchmarks.unicycle_throughput`` from the
repository root (options: ``--help``). Every implementation integrates the same
initial states (``benchmarks.workload``) with the same fixed-step RK4; the script times
each (a warm-up call first, compile time reported separately, best of ``repeats``),
reports trajectory-steps per second and ratios to stabjax, and compares results across
implementations:

* at the benchmark tolerance (``workload.tol``) on the timed outputs;
* at a check tolerance (``check_tol``), untimed, on a subset — non-vacuous when nothing
  settles at ``workload.tol`` within the horizon;
* the conditioning of the final states: the numba run repeated from x0·(1 + 1e-15).

scipy (per-trajectory Python) and diffrax (``SaveAt(steps=True)`` per chunk) run on a
sample of the batch and are extrapolated; the sample sizes are part of the report.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import subprocess
import time
import warnings
from typing import Callable

import click
import numpy as np

from .workload import Metrics, Workload, relative_difference

IMPLEMENTATIONS = ("stabjax", "numpy", "numba", "scipy", "diffrax")
RTOL = 1e-9


def stabjax_run(workload: Workload, x0: np.ndarray) -> Metrics:
    """The stabjax side: ``stabjax.simulate`` with the workload's law, RK4, tol."""
    import stabjax

    law = stabjax.laws.LAWS["unicycle"](**workload.law_parameters)
    with warnings.catch_warnings():
        # tol = 1e-6 sits below what this law reaches by t = 4: stabjax warns, by design
        warnings.simplefilter("ignore")
        result = stabjax.simulate(
            stabjax.systems.unicycle(),
            law,
            x0,
            periods=workload.periods,
            steps_per_half_period=workload.steps_per_half_period,
            method="rk4",
            tol=workload.tol,
            norm="max",
            chunk_size=max(16384, x0.shape[0]),
        )
    return Metrics(result.settling_time_at_tol, result.final_state, result.max_norm)


def _runners(diffrax_chunk: int) -> dict[str, tuple[Callable, str]]:
    from .baselines import diffrax_const, numba_rk4, numpy_rk4, scipy_ivp

    return {
        "stabjax": (stabjax_run, "stabjax.simulate(method='rk4'), jit + vmap (XLA CPU)"),
        "numpy": (numpy_rk4.run, numpy_rk4.DESCRIPTION),
        "numba": (numba_rk4.run, numba_rk4.DESCRIPTION),
        "scipy": (scipy_ivp.run, scipy_ivp.DESCRIPTION),
        "diffrax": (
            lambda w, x: diffrax_const.run(w, x, chunk_size=diffrax_chunk),
            diffrax_const.DESCRIPTION + f", chunks of {diffrax_chunk}",
        ),
    }


@dataclasses.dataclass
class Timing:
    name: str
    description: str
    n_trajectories: int  # trajectories actually timed
    first_call_s: float  # warm-up call (includes compilation)
    times_s: list
    traj_steps_per_s: float = 0.0
    cpu_per_wall: float = 0.0  # process CPU time / wall time of the best repeat: cores used

    @property
    def best_s(self) -> float:
        return min(self.times_s)

    @property
    def compile_s(self) -> float:
        return max(0.0, self.first_call_s - self.best_s)


def time_call(function, repeats: int, warmup: bool = True):
    """(first call seconds, [seconds of each repeat], cpu/wall of the best, last output)."""
    first = None
    output = None
    if warmup:
        start = time.perf_counter()
        output = function()
        first = time.perf_counter() - start
    times, ratios = [], []
    for _ in range(repeats):
        start, cpu = time.perf_counter(), time.process_time()
        output = function()
        wall = time.perf_counter() - start
        times.append(wall)
        ratios.append((time.process_time() - cpu) / wall)
    best = int(np.argmin(times))
    return (first if first is not None else times[0]), times, ratios[best], output


def compare(a: Metrics, b: Metrics, rtol: float = RTOL) -> dict:
    """How far two results are apart (relative differences; inf must match inf)."""
    settling = relative_difference(a.settling_time_at_tol, b.settling_time_at_tol)
    final = relative_difference(a.final_state, b.final_state).max(axis=-1)
    # normwise: |Δx|_inf against the trajectory's size (components near 0 make the componentwise test ill-posed)
    final_normwise = np.abs(a.final_state - b.final_state).max(axis=-1) / np.maximum(a.max_norm, b.max_norm)
    peak = relative_difference(a.max_norm, b.max_norm)
    return {
        "n": int(settling.size),
        "settled": int(np.isfinite(a.settling_time_at_tol).sum()),
        "inf_mismatch": int(np.sum(np.isinf(a.settling_time_at_tol) != np.isinf(b.settling_time_at_tol))),
        "settling_max_rel": float(settling.max()),
        "settling_within_rtol": bool(np.all(settling <= rtol)),
        "final_state_frac_within_rtol": float(np.mean(final <= rtol)),
        "final_state_frac_normwise_within_rtol": float(np.mean(final_normwise <= rtol)),
        "final_state_max_abs": float(np.abs(a.final_state - b.final_state).max()),
        "max_norm_max_rel": float(peak.max()),
    }


def machine() -> dict:
    """CPU model, cores, load, versions — for the report."""
    info = {"date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "python": platform.python_version()}
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        fields = dict(line.split(":", 1) for line in lscpu.splitlines() if ":" in line)
        for key in ("Model name", "CPU(s)", "Thread(s) per core", "L2 cache", "L3 cache", "Hypervisor vendor"):
            if key in fields:
                info[key] = fields[key].strip()
        flags = fields.get("Flags", "")
        info["simd"] = " ".join(f for f in ("avx2", "fma", "avx512f") if f in flags.split())
    except (OSError, subprocess.CalledProcessError):
        info["Model name"] = platform.processor()
    info["load_average"] = " ".join(f"{v:.2f}" for v in os.getloadavg())
    import diffrax
    import jax
    import numba
    import scipy

    info["versions"] = (
        f"numpy {np.__version__}, jax {jax.__version__}, diffrax {diffrax.__version__}, "
        f"numba {numba.__version__}, scipy {scipy.__version__}"
    )
    info["jax_devices"] = jax.local_device_count()
    info["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "")
    info["numba_threads"] = numba.get_num_threads()
    info["NUMBA_NUM_THREADS"] = numba.config.NUMBA_NUM_THREADS
    return info


def run_benchmark(
    workload: Workload,
    implementations=IMPLEMENTATIONS,
    repeats: int = 3,
    scipy_sample: int = 16,
    diffrax_sample: int = 2048,
    diffrax_chunk: int = 2048,
    check_tol: float = 1e-3,
    check_sample: int = 1024,
    reference_sample: int = 0,
    log: Callable[[str], None] = print,
) -> dict:
    """Time every implementation and compare their results; returns a JSON-able report."""
    unknown = set(implementations) - set(IMPLEMENTATIONS)
    if unknown:
        raise ValueError(f"implementations: unknown {sorted(unknown)}; choose from {IMPLEMENTATIONS}")
    if "stabjax" not in implementations:
        raise ValueError("implementations must include stabjax (the ratios and checks are relative to it)")
    x0 = workload.initial_states()
    runners = _runners(diffrax_chunk)
    samples = {"scipy": scipy_sample, "diffrax": diffrax_sample}
    timings, outputs = {}, {}
    for name in implementations:
        function, description = runners[name]
        n = min(samples.get(name, workload.n_trajectories), workload.n_trajectories)
        x = x0[:n]
        log(f"[bench] {name}: {n} trajectories x {workload.n_steps} steps, {repeats} repeats ...")
        # scipy is pure Python: no warm-up to pay for, and one repeat is minutes
        first, times, ratio, output = time_call(
            lambda function=function, x=x: function(workload, x), repeats, warmup=name != "scipy"
        )
        timing = Timing(name, description, n, first, times, cpu_per_wall=ratio)
        timing.traj_steps_per_s = n * workload.n_steps / timing.best_s
        timings[name], outputs[name] = timing, output
        log(f"[bench] {name}: best {timing.best_s:.3f} s, {timing.traj_steps_per_s / 1e6:.3f} M traj-steps/s")

    reference = outputs["stabjax"]
    agreement = {
        name: compare(out, reference.take(slice(0, len(out.max_norm))))
        for name, out in outputs.items()
        if name != "stabjax"
    }

    # untimed check at a tolerance that trajectories do reach within the horizon
    check = workload.replace(tol=check_tol)
    n_check = min(check_sample, workload.n_trajectories)
    check_outputs = {}
    for name in implementations:
        n = min(n_check, samples.get(name, n_check))
        log(f"[check] {name}: tol = {check_tol:g} on {n} trajectories")
        check_outputs[name] = runners[name][0](check, x0[:n])
    check_reference = check_outputs["stabjax"]
    check_agreement = {
        name: compare(out, check_reference.take(slice(0, len(out.max_norm))))
        for name, out in check_outputs.items()
        if name != "stabjax"
    }
    conditioning = None
    if "numba" in implementations:
        from .baselines import numba_rk4

        log("[check] conditioning: numba from x0*(1 + 1e-15)")
        perturbed = numba_rk4.run(check, x0[:n_check] * (1 + 1e-15))
        conditioning = compare(perturbed, check_outputs["numba"])
    reference_check = None
    if reference_sample:
        from .baselines import scipy_ivp

        log(f"[check] RK45 rtol=1e-10 atol=1e-12 reference on {reference_sample} trajectories (slow)")
        start = time.perf_counter()
        rk45 = scipy_ivp.run_reference(check, x0[:reference_sample])
        reference_check = compare(rk45, check_reference.take(slice(0, reference_sample)))
        reference_check["seconds"] = time.perf_counter() - start
        reference_check["settling_rk45"] = rk45.settling_time_at_tol.tolist()
        reference_check["settling_stabjax"] = check_reference.settling_time_at_tol[:reference_sample].tolist()

    stabjax_rate = timings["stabjax"].traj_steps_per_s
    return {
        "machine": machine(),
        "workload": dataclasses.asdict(workload) | {"dt": workload.dt, "n_steps": workload.n_steps},
        "repeats": repeats,
        "timings": {
            name: dataclasses.asdict(t)
            | {
                "best_s": t.best_s,
                "compile_s": t.compile_s,
                "stabjax_speedup": stabjax_rate / t.traj_steps_per_s,
            }
            for name, t in timings.items()
        },
        "agreement": agreement,
        "check_tol": check_tol,
        "check_agreement": check_agreement,
        "conditioning": conditioning,
        "reference_check": reference_check,
    }


def markdown(report: dict) -> str:
    """The results table (and the machine block) as Markdown."""
    m, w = report["machine"], report["workload"]
    lines = [
        f"Machine: {m.get('Model name', '?')}, {m.get('CPU(s)', '?')} cores ({m.get('simd', '')}), "
        f"{m.get('Hypervisor vendor', 'bare metal')} VM; {m['date_utc']}; load average at the end {m['load_average']}.",
        f"{m['versions']}; jax devices {m['jax_devices']} (XLA_FLAGS={m['XLA_FLAGS'] or 'unset'}), "
        f"numba threads {m['numba_threads']}.",
        "",
        f"Workload: {w['n_trajectories']} trajectories x {w['n_steps']} RK4 steps (h = {w['dt']:g}), "
        f"tol = {w['tol']:g}; best of {report['repeats']} after a warm-up.",
        "",
        "| implementation | trajectories timed | best [s] | compile [s] | M traj-steps/s | stabjax speed-up "
        "| cores used (cpu/wall) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, t in report["timings"].items():
        lines.append(
            f"| {name}: {t['description']} | {t['n_trajectories']} | {t['best_s']:.3f} | {t['compile_s']:.2f} | "
            f"{t['traj_steps_per_s'] / 1e6:.3f} | {t['stabjax_speedup']:.2f}x | {t['cpu_per_wall']:.2f} |"
        )
    lines += [
        "",
        f"Agreement with stabjax (relative, rtol = {RTOL:g}):",
        "",
        "| implementation | tol | n | settled | inf mismatch | settling max rel "
        "| final states within rtol (componentwise) | (normwise) | final max abs | max_norm max rel |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    blocks = [(w["tol"], report["agreement"]), (report["check_tol"], report["check_agreement"])]
    if report.get("conditioning"):
        blocks.append((report["check_tol"], {"numba from x0(1+1e-15) vs numba": report["conditioning"]}))
    if report.get("reference_check"):
        blocks.append((report["check_tol"], {"scipy RK45 rtol 1e-10 (reference)": report["reference_check"]}))
    for tol, block in blocks:
        for name, a in block.items():
            lines.append(
                f"| {name} | {tol:g} | {a['n']} | {a['settled']} | {a['inf_mismatch']} | {a['settling_max_rel']:.2e} | "
                f"{a['final_state_frac_within_rtol']:.3f} | {a['final_state_frac_normwise_within_rtol']:.3f} | "
                f"{a['final_state_max_abs']:.2e} | {a['max_norm_max_rel']:.2e} |"
            )
    return "\n".join(lines) + "\n"


def write_report(report: dict, json_path=None, markdown_path=None) -> str:
    text = markdown(report)
    if json_path:
        with open(json_path, "w") as handle:
            json.dump(report, handle, indent=2, default=float)
    if markdown_path:
        with open(markdown_path, "w") as handle:
            handle.write(text)
    return text


def _request_host_devices(count: int) -> int:
    """Ask JAX for ``count`` CPU devices (stabjax shards a chunk over local devices).

    Only possible before JAX's backend starts; returns the device count actually in use.
    """
    import jax

    import stabjax

    stabjax.configure(cpu_devices=count)
    return jax.local_device_count()


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option(
    "-n",
    "--trajectories",
    default=16384,
    show_default=True,
    type=click.IntRange(1),
    help="Initial states, uniform in [-0.1, 0.1]^3.",
)
@click.option("--periods", default=2, show_default=True, type=click.IntRange(1), help="Horizon in periods T = 2.")
@click.option(
    "--steps-per-half-period",
    default=1000,
    show_default=True,
    type=click.IntRange(2),
    help="RK4 steps per half period (h = 1/steps).",
)
@click.option(
    "--tol",
    default=1e-6,
    show_default=True,
    type=click.FloatRange(min=0, min_open=True),
    help="Settling tolerance on |x|_inf of the timed runs.",
)
@click.option(
    "--check-tol",
    default=1e-3,
    show_default=True,
    type=click.FloatRange(min=0, min_open=True),
    help="Tolerance of the untimed agreement check (one that trajectories reach).",
)
@click.option(
    "--check-sample",
    default=1024,
    show_default=True,
    type=click.IntRange(1),
    help="Trajectories in the untimed agreement check.",
)
@click.option("--repeats", default=3, show_default=True, type=click.IntRange(1), help="Timed repeats (best is kept).")
@click.option(
    "--only",
    "implementations",
    default="stabjax,numpy,numba,scipy,diffrax",
    show_default=True,
    help="Comma-separated implementations to run (stabjax is required).",
)
@click.option(
    "--scipy-sample",
    default=16,
    show_default=True,
    type=click.IntRange(1),
    help="Trajectories timed for scipy (extrapolated).",
)
@click.option(
    "--diffrax-sample",
    default=2048,
    show_default=True,
    type=click.IntRange(1),
    help="Trajectories timed for diffrax (extrapolated).",
)
@click.option(
    "--diffrax-chunk",
    default=2048,
    show_default=True,
    type=click.IntRange(1),
    help="diffrax trajectories per vmapped call (memory ~ chunk x steps).",
)
@click.option(
    "--reference-sample",
    default=0,
    show_default=True,
    type=click.IntRange(0),
    help="Trajectories checked against scipy RK45 (rtol 1e-10, atol 1e-12); ~1.5 min each.",
)
@click.option(
    "--devices",
    default=os.cpu_count() or 1,
    show_default=True,
    type=click.IntRange(1),
    help="JAX CPU devices (stabjax shards over them; one per core). Ignored if XLA_FLAGS sets a count.",
)
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of the initial states.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, writable=True), help="Write the full report here.")
@click.option(
    "--markdown", "markdown_path", type=click.Path(dir_okay=False, writable=True), help="Write the results table here."
)
def main(
    trajectories,
    periods,
    steps_per_half_period,
    tol,
    check_tol,
    check_sample,
    repeats,
    implementations,
    scipy_sample,
    diffrax_sample,
    diffrax_chunk,
    reference_sample,
    devices,
    seed,
    json_path,
    markdown_path,
):
    """Time stabjax against numpy, numba, scipy and diffrax on the unicycle workload.

    The real unicycle under the law of Theorem thm:unicycle_LFTS_1 with the parameters of
    the paper's planned figure (T = 2, nu = 0.5, kappa1 = -0.5, kappa2 = -0.1, l = 3,
    k1 = 10, k2 = k3 = 5), fixed-step RK4, float64, settling metrics on the fly. Prints
    trajectory-steps per second, speed-ups of stabjax and the agreement of the results.
    """
    import re

    names = tuple(name.strip() for name in re.split(r"[,\s]+", implementations) if name.strip())
    used_devices = _request_host_devices(devices)
    if used_devices != devices:
        click.echo(f"[bench] note: JAX was already started with {used_devices} device(s), not {devices}", err=True)
    workload = Workload(
        n_trajectories=trajectories, periods=periods, steps_per_half_period=steps_per_half_period, tol=tol, seed=seed
    )
    try:
        report = run_benchmark(
            workload,
            names,
            repeats=repeats,
            scipy_sample=scipy_sample,
            diffrax_sample=diffrax_sample,
            diffrax_chunk=diffrax_chunk,
            check_tol=check_tol,
            check_sample=check_sample,
            reference_sample=reference_sample,
            log=lambda line: click.echo(line, err=True),
        )
    except ValueError as error:
        raise click.UsageError(str(error)) from None
    click.echo(write_report(report, json_path, markdown_path))


if __name__ == "__main__":
    main()
