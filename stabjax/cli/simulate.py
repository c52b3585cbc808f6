"""``stabjax simulate LAW``: a few initial conditions from the command line."""

from __future__ import annotations

import json
import warnings

import click
import numpy as np
import xarray as xr

from .._version import __version__
from ..integrators.registry import AUTO, METHOD_CHOICES
from ..laws import default_law
from ..options import DEFAULT_CERTIFY_LEVELS, DEFAULT_METHOD, MAX_CERTIFY_LEVELS, Certification
from ..output_files import check_output, is_stabjax_dataset, write_netcdf
from ..settling import STATUS_NAMES, Status
from ..simulation import plan_steps
from ..simulation import simulate as simulate_fn
from ..simulation import trajectory as trajectory_fn
from ..systems import resolve_system
from ._errors import translate_errors
from ._implementation import build_implementation, finite_or_none, implementation_options, loop_metrics, loop_table


def _parse_param(text):
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise click.BadParameter(f"expected NAME=VALUE, got {text!r}", param_hint="--param")
    try:
        return name.strip(), float(value)
    except ValueError:
        raise click.BadParameter(f"{name}: expected a number, got {value!r}", param_hint="--param") from None


def _parse_state(text, n):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise click.BadParameter(f"expected {n} comma-separated numbers, got {text!r}", param_hint="--x0") from None
    if len(values) != n:
        raise click.BadParameter(
            f"expected {n} comma-separated numbers, got {len(values)} in {text!r}", param_hint="--x0"
        )
    return values


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("law")
@click.option(
    "--system",
    default=None,
    help="System name or import path package.module:ClassName (default: the law's first system, e.g. unicycle).",
)
@click.option(
    "--param",
    "params",
    multiple=True,
    metavar="NAME=VALUE",
    help="Law parameter (repeatable); unset ones take the law's defaults.",
)
@click.option("--x0", "x0", multiple=True, metavar="X1,X2,...", help="Initial state (repeatable).")
@click.option("--periods", type=float, default=None, help="Horizon in periods (periodic laws).")
@click.option("--t1", type=float, default=None, help="Horizon in seconds.")
@click.option("--steps-per-half-period", type=int, default=None, help="Steps per half period (periodic laws).")
@click.option("--dt", type=float, default=None, help="Step size (autonomous laws).")
@click.option("--steps", type=int, default=None, help="Total number of steps.")
@click.option(
    "--method",
    default=DEFAULT_METHOD,
    show_default=True,
    help=" | ".join(METHOD_CHOICES) + " (auto: the law chooses, semi_implicit_euler for non-Lipschitz controls)",
)
@click.option(
    "--tol",
    type=float,
    default=None,
    help="Settling tolerance in the settling norm rho_bar (defrhobar) (default: the simulator's).",
)
@click.option("--certify", is_flag=True, help="Re-run at dt/2 and report whether results agree.")
@click.option(
    "--certify-levels",
    type=click.IntRange(1, MAX_CERTIFY_LEVELS),
    default=DEFAULT_CERTIFY_LEVELS,
    show_default=True,
    help="With --certify: re-run the trajectories dt/2 does not certify at dt/4, … down to dt/2**LEVELS.",
)
@click.option(
    "--trajectory",
    "trajectory_path",
    type=click.Path(),
    default=None,
    help="Also write the trajectories (states, controls) to this NetCDF file.",
)
@click.option("--save-every", type=int, default=1, show_default=True, help="Trajectory: keep every k-th step.")
@click.option(
    "--overwrite",
    is_flag=True,
    help="Replace the --trajectory file if it exists and stabjax wrote it (never another file).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the results as one JSON object instead of tables.")
@implementation_options
@translate_errors
def command(
    law,
    system,
    params,
    x0,
    periods,
    t1,
    steps_per_half_period,
    dt,
    steps,
    method,
    tol,
    certify,
    certify_levels,
    trajectory_path,
    save_every,
    overwrite,
    as_json,
    **implementation_values,
):
    """Simulate LAW from the initial states given with --x0 and print a table.

    LAW is a registered name, an import path package.module:ClassName or an entry point's name
    (docs/extending.md).

    Example: stabjax simulate unicycle --system unicycle --param T=2 --param k2=1
    --x0 0.1,0.05,-0.02 --periods 2 --steps-per-half-period 500

    The law as implemented: --sample-period (zero-order hold), --noise, --disturbance, --saturation,
    --delay (whole samples); the loop metrics (ultimate bound, practical settling time, peak control,
    control effort and variation) are printed in a second table with them, and always with --json.
    """
    if save_every < 1:
        raise click.BadParameter(f"a positive whole number of steps, got {save_every}", param_hint="--save-every")
    if trajectory_path:
        _check_writable(trajectory_path)
        check_output(trajectory_path, overwrite, is_stabjax_dataset, "trajectory file")
    built = default_law(law, **dict(_parse_param(p) for p in params))
    try:
        plant = resolve_system(built, system)
    except ValueError as error:
        raise ValueError(f"--system: {error}") from None
    if not x0:
        raise click.UsageError("give at least one initial state with --x0")
    states = np.array([_parse_state(s, plant.n_states) for s in x0])
    if periods is None and t1 is None:
        periods = 2.0 if built.period is not None else None
        if periods is None:
            raise click.UsageError("give the horizon: --t1 (autonomous law)")
    horizon = {"periods": periods, "t1": t1}
    step = {"steps_per_half_period": steps_per_half_period, "dt": dt, "steps": steps}
    if all(v is None for v in step.values()):
        step = {"steps_per_half_period": 500} if built.period is not None else {"steps": 2000}
    options = {k: v for k, v in {**horizon, **step}.items() if v is not None}
    _, dt_values, _ = plan_steps(built, **options)
    implementation = build_implementation(
        implementation_values, plant.n_states, plant.n_controls, float(np.max(dt_values))
    )
    implemented = {"implementation": implementation} if implementation is not None else {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        certification = Certification(levels=certify_levels) if certify else None
        result = simulate_fn(
            plant, built, states, method=method, tol=tol, certification=certification, **options, **implemented
        )
    if as_json:
        click.echo(json.dumps(_as_json(result, built, plant, states, implementation), indent=1))
        for warning in caught:
            click.echo(f"warning: {warning.message}", err=True)
        _maybe_trajectory(
            trajectory_path, method, plant, built, states, save_every, options, implemented, overwrite, err=True
        )
        return
    status_names = STATUS_NAMES
    names = plant.state_names
    header = ["#", *(f"{n}(0)" for n in names), *(f"{n}(t1)" for n in names), "rho_bar(t1)", "status", "settling_time"]
    if certify:
        header.append("certified")
    rows = []
    for i, state in enumerate(states):
        row = [
            str(i),
            *(f"{v:.4g}" for v in state),
            *(f"{v:.3e}" for v in result.final_state[i]),
            f"{result.final_norm[i]:.3e}",
            status_names[int(result.status[i])],
            _time_text(result, i),
        ]
        if certify:
            row.append({1: "yes", 0: "NO", -1: "-"}[int(result.certified[i])])
        rows.append(row)
    widths = [max(len(r[j]) for r in [header, *rows]) for j in range(len(header))]
    chosen = f"{result.method} (auto)" if method == AUTO else result.method
    click.echo(
        f"{built.name} on {plant.name}, {chosen}, dt = {float(np.max(result.dt)):.4g} s, "
        f"horizon {float(np.max(result.t1)):.4g} s, tol = {result.tol:.3g}"
    )
    for r in [header, *rows]:
        click.echo("  ".join(v.rjust(w) for v, w in zip(r, widths, strict=False)))
    if implementation is not None:
        click.echo(f"implemented loop: {_implementation_text(implementation)}")
        table = loop_table(result)
        widths = [max(len(r[j]) for r in table) for j in range(len(table[0]))]
        for r in table:
            click.echo("  ".join(v.rjust(w) for v, w in zip(r, widths, strict=False)))
    for code, meaning in _STATUS_NOTES.items():
        if np.any(result.status == code):
            click.echo(f"{STATUS_NAMES[code]}: {meaning}")
    for warning in caught:
        click.echo(f"warning: {warning.message}", err=True)
    _maybe_trajectory(trajectory_path, method, plant, built, states, save_every, options, implemented, overwrite)


def _maybe_trajectory(path, method, plant, law, states, save_every, options, implemented, overwrite, err=False):
    """``--trajectory``: record the trajectories (with the implementation) and write them (``err``: say so
    on stderr, stdout holding the JSON)."""
    if not path:
        return
    if method == "reference":
        raise click.UsageError("--trajectory needs a fixed-step method")
    traj = trajectory_fn(plant, law, states, method=method, save_every=save_every, **options, **implemented)
    _write_trajectory(traj, plant, law, path, overwrite)
    click.echo(f"wrote {path}", err=err)


def _implementation_text(implementation) -> str:
    return ", ".join(f"{k.removeprefix('implementation_')} = {v}" for k, v in implementation.attrs().items())


def _as_json(result, law, plant, states, implementation) -> dict:
    """``--json``: the run's settings and, per trajectory, its outcome and loop metrics (non-finite: null)."""
    metrics = loop_metrics(result)
    trajectories = []
    for i, state in enumerate(states):
        entry = {
            "x0": [float(v) for v in state],
            "final_state": [float(v) for v in result.final_state[i]],
            "final_norm": finite_or_none(result.final_norm[i]),
            "status": STATUS_NAMES[int(result.status[i])],
            "settling_time": finite_or_none(result.settling_time[i]),
        }
        entry.update({name: finite_or_none(values[i]) for name, values in metrics.items()})
        trajectories.append(entry)
    return {
        "law": law.name,
        "system": plant.name,
        "method": result.method,
        "dt": float(np.max(result.dt)),
        "t1": float(np.max(result.t1)),
        "tol": float(result.tol),
        "implementation": {} if implementation is None else implementation.attrs(),
        "trajectories": trajectories,
    }


#: the statuses whose meaning the table's reader needs spelled out
_STATUS_NOTES = {
    Status.IN_TOL: "inside tol at the horizon but not at the origin (a residual the law holds, or a tail "
    "still descending): no arrival time; '>' gives its entry into tol for good, a lower bound",
    Status.BOUNDARY: "arrives, but the settling period still flips at the finest step: "
    "the time is one of two candidates (settling_time_lower/upper contain both)",
}


def _time_text(result, i):
    """The settling-time cell: the time, '> entry into tol' for in_tol, 'inf' where it does not arrive."""
    if int(result.status[i]) == Status.IN_TOL:
        return f"> {result.settling_time_lower[i]:.4f}"
    value = result.settling_time[i]
    return f"{value:.4f}" if np.isfinite(value) else "inf"


def _check_writable(path):
    """``--trajectory``: its folder exists and is writable, checked before the simulation runs."""
    import os
    from pathlib import Path

    folder = Path(path).resolve().parent
    if not folder.is_dir() or not os.access(folder, os.W_OK):
        raise click.BadParameter(
            f"{path}: the folder {folder} does not exist or is not writable", param_hint="--trajectory"
        )


def _write_trajectory(traj, plant, law, path, overwrite):
    dataset = xr.Dataset(
        {
            "x": (("trajectory", "time", "state"), traj.x, {"long_name": "state", "units": "1"}),
            "u": (("trajectory", "time", "control"), traj.u, {"long_name": "control", "units": "1"}),
            "phase": (("time",), traj.phase, {"long_name": "phase of the law (0: first half period)", "units": "1"}),
        },
        coords={
            "time": ("time", traj.t, {"long_name": "time", "units": "s"}),
            "state": ("state", np.array(plant.state_names, dtype=object)),
            "control": ("control", np.array(plant.control_names, dtype=object)),
        },
        attrs={
            "law": law.name,
            "system": plant.name,
            "method": traj.method,
            "dt": traj.dt,
            "parameters": str({k: float(np.asarray(v)) for k, v in law.parameters.items()}),
            "stabjax_version": __version__,
        },
    )
    write_netcdf(dataset, path, overwrite=overwrite, is_ours=is_stabjax_dataset, what="trajectory file")
