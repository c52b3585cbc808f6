"""``stabjax simulate``'s implementation options (``--sample-period``, ``--noise``, …) and the loop metrics' output."""

from __future__ import annotations

import math

import click
import numpy as np

from ..implementation import DISTURBANCE_KINDS, NOISE_KINDS, OPTIONS, Implementation

#: the loop metrics of every result (``stabjax.schema``), in output order, with their table headers
LOOP_METRICS = (
    ("ultimate_bound", "ultimate_bound"),
    ("practical_settling_time", "practical_t"),
    ("peak_control", "peak_|u|"),
    ("control_effort", "int_|u|^2"),
    ("control_variation", "TV(u)"),
)
_POSITIVE = click.FloatRange(min=0.0, min_open=True)


def _amplitudes(text, option, size, positive=False):
    """``A`` or ``A1,A2,...`` (``size`` of them): a float or a tuple, each finite and >= 0 (> 0: ``positive``)."""
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise click.BadParameter(
            f"expected a number or {size} comma-separated numbers, got {text!r}", param_hint=option
        ) from None
    if len(values) not in (1, size):
        expected = "1 number" if size == 1 else f"1 or {size} numbers"
        raise click.BadParameter(f"expected {expected}, got {len(values)} in {text!r}", param_hint=option)
    for v in values:
        if not math.isfinite(v) or v < 0 or (positive and v == 0):
            raise click.BadParameter(
                f"expected numbers {'> 0' if positive else '>= 0'}, got {text!r}", param_hint=option
            )
    return values[0] if len(values) == 1 else tuple(values)


def implementation_options(command):
    """Decorate ``command`` with the implementation options (keyword arguments of :func:`build_implementation`)."""
    options = (
        click.option(
            "--sample-period", type=_POSITIVE, default=None, help="Zero-order hold: sample the law every Ts s."
        ),
        click.option("--noise", default=None, metavar="A|A1,A2,...", help="Measurement noise amplitude (per state)."),
        click.option("--noise-kind", type=click.Choice(NOISE_KINDS), default=None, help="uniform or homogeneous."),
        click.option("--noise-seed", type=click.IntRange(min=0), default=None, help="Seed of the noise stream."),
        click.option("--disturbance", default=None, metavar="D|D1,D2,...", help="Input disturbance amplitude."),
        click.option("--disturbance-kind", type=click.Choice(DISTURBANCE_KINDS), default=None, help="Its shape."),
        click.option("--disturbance-frequency", type=_POSITIVE, default=None, help="Sinusoidal: rad/s."),
        click.option("--disturbance-period", type=_POSITIVE, default=None, help="Piecewise-constant: hold, s."),
        click.option("--saturation", default=None, metavar="U|U1,U2,...", help="Input bound |u_j| <= u_max."),
        click.option("--delay", type=click.IntRange(min=0), default=None, help="Input delay, whole samples."),
    )
    for option in reversed(options):
        command = option(command)
    return command


#: option of each Implementation field, for messages
OPTION = {name: "--" + name.replace("_", "-") for name in OPTIONS}


def build_implementation(values: dict, n_states: int, n_controls: int, dt: float | None) -> Implementation | None:
    """The :class:`Implementation` the options ask for (``None``: none given); bad values are usage errors
    naming the option (a sample period not a whole multiple of the step ``dt`` among them)."""
    values = dict(values)
    values["noise"] = _amplitudes(values["noise"], "--noise", n_states)
    values["disturbance"] = _amplitudes(values["disturbance"], "--disturbance", n_controls)
    values["saturation"] = _amplitudes(values["saturation"], "--saturation", n_controls, positive=True)
    given = {k: v for k, v in values.items() if v is not None}
    if not given:
        return None
    needs = (("delay", "sample_period"), ("noise", "sample_period"), ("noise_kind", "noise"), ("noise_seed", "noise"))
    for name, needed in needs:
        if name in given and needed not in given:
            raise click.BadParameter(f"needs {OPTION[needed]}", param_hint=OPTION[name])
    for name in ("disturbance_kind", "disturbance_frequency", "disturbance_period"):
        if name in given and "disturbance" not in given:
            raise click.BadParameter("needs --disturbance", param_hint=OPTION[name])
    period = given.get("sample_period")
    if period is not None and dt is not None:
        ratio = period / dt
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * max(ratio, 1.0):
            raise click.BadParameter(
                f"a whole multiple of the step dt = {dt:.6g} s, got {period:.6g} s ({ratio:.6g} steps)",
                param_hint="--sample-period",
            )
    try:
        return Implementation(**given)
    except ValueError as error:
        message = str(error)
        named = next((n for n in sorted(OPTION, key=len, reverse=True) if message.startswith(n)), None)
        raise click.BadParameter(message, param_hint=OPTION.get(named, "--sample-period")) from None


def loop_metrics(result) -> dict:
    """The loop metrics a result has: name -> (N,) array."""
    out = {}
    for name, _ in LOOP_METRICS:
        value = getattr(result, name, None)
        if value is not None:
            out[name] = np.asarray(value, float).reshape(-1)
    return out


def loop_table(result) -> list:
    """Rows (header first) of the loop metrics' table, one per trajectory."""
    metrics = loop_metrics(result)
    header = ["#", *(label for name, label in LOOP_METRICS if name in metrics)]
    count = len(np.asarray(result.status).reshape(-1))
    rows = [[str(i), *(f"{metrics[name][i]:.4g}" for name, _ in LOOP_METRICS if name in metrics)] for i in range(count)]
    return [header, *rows]


def finite_or_none(value):
    """A float for JSON: ``None`` where it is not finite (``inf``: not settled, ``nan``: not defined)."""
    value = float(value)
    return value if math.isfinite(value) else None
