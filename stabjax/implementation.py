"""The law as it is implemented: sampling, measurement noise, input disturbance, saturation, delay.

:class:`Implementation` describes the loop a controller closes on a real plant; ``simulate(...,
implementation=...)`` and ``trajectory(..., implementation=...)`` run it (``stabjax.simulation.implemented``,
``docs/numerics.md``, "The implemented loop"). Every option is optional; one left ``None`` is not part
of the loop, and with none set the results are today's continuous-time ones, bit for bit.

This module imports no JAX: specs and the command line read it to check their tables.
"""

from __future__ import annotations

import math

import equinox as eqx

from .options import _number, _whole

#: the practical settling time is the entry, for good, into this multiple of the ultimate bound
PRACTICAL_FACTOR = 2.0
#: … resolved to logarithmic bins of the settling norm, this many per octave (the level within 2^(1/4) below)
BINS_PER_OCTAVE = 4
#: ``noise_kind``: one amplitude (or one per coordinate) in every coordinate, or σ^{r_i} in coordinate i
NOISE_KINDS = ("uniform", "homogeneous")
#: ``disturbance_kind``: a constant, a·sin(ωt), or a seeded piecewise-constant draw in [-a, a]
DISTURBANCE_KINDS = ("constant", "sinusoidal", "piecewise")
#: the options that change the loop (and their attribute names in results files: ``implementation_<name>``)
OPTIONS = (
    "sample_period",
    "noise",
    "noise_kind",
    "noise_seed",
    "disturbance",
    "disturbance_kind",
    "disturbance_frequency",
    "disturbance_period",
    "saturation",
    "delay",
)


def _amplitudes(value):
    """A float, a tuple of floats, or ``value`` itself where it is neither (``__check_init__`` names it)."""
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, (list, tuple)) or hasattr(value, "__len__"):
        try:
            return tuple(float(v) for v in value)
        except (TypeError, ValueError):
            return value
    try:
        return float(value)
    except (TypeError, ValueError):
        return value


def _check_amplitudes(name, value, positive) -> None:
    if value is None:
        return
    values = value if isinstance(value, tuple) else (value,)
    ok = bool(values) and all(
        isinstance(v, float) and math.isfinite(v) and (v > 0 if positive else v >= 0) for v in values
    )
    if not ok:
        bound = "> 0" if positive else ">= 0"
        raise ValueError(f"{name} must be a finite number {bound}, or a tuple of them, got {value!r}")


def _check_positive(name, value) -> None:
    if value is not None and not (isinstance(value, float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite positive number, got {value!r}")


class Implementation(eqx.Module):
    """How the law is implemented: zero-order hold, noise, disturbance, saturation, delay.

    Args:
        sample_period: Ts: the law is evaluated at t = kTs (and at t0) on the measured state and held
            until the next sample; a whole multiple of the step dt (checked by ``simulate``).
        noise: measurement noise amplitude a: uniform in [-a, a] per coordinate at each sample (a float,
            or one per state coordinate); needs ``sample_period``.
        noise_kind: ``"uniform"`` (the amplitudes as given) or ``"homogeneous"`` (σ = ``noise``, amplitude
            σ^{r_i} in coordinate i with the law's settling weights r_i).
        noise_seed: the seed of the noise and piecewise-disturbance streams (default 0); a trajectory's
            stream depends on it and on the trajectory's state index only.
        disturbance: amplitude of an additive input disturbance (a float, or one per input), added to
            the applied control after saturation.
        disturbance_kind: ``"constant"`` (default), ``"sinusoidal"`` (a·sin(ωt)) or ``"piecewise"``
            (uniform in [-a, a], redrawn every ``disturbance_period``).
        disturbance_frequency: ω in rad/s (``"sinusoidal"``).
        disturbance_period: the length of a piece in s (``"piecewise"``).
        saturation: u_max: |u_j| <= u_max (a float, or one per input).
        delay: an input delay of whole samples (needs ``sample_period``); 0 until the first delayed
            control arrives.
    """

    sample_period: float | None = eqx.field(default=None, converter=_number, static=True)
    noise: float | tuple | None = eqx.field(default=None, converter=_amplitudes, static=True)
    noise_kind: str = eqx.field(default="uniform", static=True)
    noise_seed: int = eqx.field(default=0, converter=_whole, static=True)
    disturbance: float | tuple | None = eqx.field(default=None, converter=_amplitudes, static=True)
    disturbance_kind: str = eqx.field(default="constant", static=True)
    disturbance_frequency: float | None = eqx.field(default=None, converter=_number, static=True)
    disturbance_period: float | None = eqx.field(default=None, converter=_number, static=True)
    saturation: float | tuple | None = eqx.field(default=None, converter=_amplitudes, static=True)
    delay: int | None = eqx.field(default=None, converter=_whole, static=True)

    def __check_init__(self):
        _check_positive("sample_period", self.sample_period)
        _check_amplitudes("noise", self.noise, positive=False)
        _check_amplitudes("disturbance", self.disturbance, positive=False)
        _check_amplitudes("saturation", self.saturation, positive=True)
        if self.noise_kind not in NOISE_KINDS:
            raise ValueError(f"noise_kind must be one of {NOISE_KINDS}, got {self.noise_kind!r}")
        if self.noise_kind == "homogeneous" and isinstance(self.noise, tuple):
            raise ValueError("noise: one amplitude σ with noise_kind='homogeneous' (σ^{r_i} per coordinate)")
        if self.noise is not None and self.sample_period is None:
            raise ValueError("noise is drawn at each sample: it needs sample_period")
        if not (isinstance(self.noise_seed, int) and not isinstance(self.noise_seed, bool) and self.noise_seed >= 0):
            raise ValueError(f"noise_seed must be a whole number >= 0, got {self.noise_seed!r}")
        if self.disturbance_kind not in DISTURBANCE_KINDS:
            raise ValueError(f"disturbance_kind must be one of {DISTURBANCE_KINDS}, got {self.disturbance_kind!r}")
        _check_positive("disturbance_frequency", self.disturbance_frequency)
        _check_positive("disturbance_period", self.disturbance_period)
        if (
            self.disturbance is not None
            and self.disturbance_kind == "sinusoidal"
            and self.disturbance_frequency is None
        ):
            raise ValueError("disturbance_frequency (rad/s) is required with disturbance_kind='sinusoidal'")
        if self.disturbance is not None and self.disturbance_kind == "piecewise" and self.disturbance_period is None:
            raise ValueError("disturbance_period (s) is required with disturbance_kind='piecewise'")
        if self.delay is not None:
            if not (isinstance(self.delay, int) and not isinstance(self.delay, bool) and self.delay >= 0):
                raise ValueError(f"delay must be a whole number of samples >= 0, got {self.delay!r}")
            if self.sample_period is None:
                raise ValueError("delay counts whole samples: it needs sample_period")

    @property
    def is_set(self) -> bool:
        """Whether any option changes the loop (``noise_seed`` and the kinds alone do not)."""
        return any(
            getattr(self, name) is not None for name in ("sample_period", "noise", "disturbance", "saturation", "delay")
        )

    @property
    def perturbs(self) -> bool:
        """Whether the loop can no longer arrive at the origin: sampling, noise or a disturbance is set
        (saturation alone keeps the law's arrival near the origin, where it is inactive)."""
        return self.sample_period is not None or bool(self.noise) or bool(self.disturbance)

    def attrs(self) -> dict:
        """Results-file attributes ``implementation_<option>`` of the options set (none when nothing is)."""
        if not self.is_set:
            return {}
        out = {}
        for name in OPTIONS:
            value = getattr(self, name)
            if value is None:
                continue
            if name == "noise_kind" and self.noise is None or name.startswith("disturbance_") and not self.disturbance:
                continue
            if name == "noise_seed" and self.noise is None and self.disturbance_kind != "piecewise":
                continue
            out[f"implementation_{name}"] = list(value) if isinstance(value, tuple) else value
        return out


def check_implementation(implementation) -> Implementation | None:
    """``implementation`` itself, ``None`` where it is ``None`` or sets nothing, ``ValueError`` for another type."""
    if implementation is None:
        return None
    if not isinstance(implementation, Implementation):
        raise ValueError(f"implementation must be a stabjax.Implementation, got {type(implementation).__name__}")
    return implementation if implementation.is_set else None
