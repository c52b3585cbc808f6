"""The ``[implementation]`` table of a sweep spec, and implementation numbers swept under ``[sweep]``.

The table has the keys of :class:`stabjax.Implementation`. Any number of it may instead be swept:
``[sweep] implementation.sample_period = [...]`` or the flat ``sample_period = [...]`` (one name either
way: the dataset dimension ``sample_period``). A swept value is one number per point (a per-coordinate
noise or per-input bound is fixed in the table).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ...implementation import DISTURBANCE_KINDS, NOISE_KINDS, Implementation
from .checker import parse_values

#: the table's key for the sweep's dotted names (``implementation.sample_period``)
TABLE = "implementation"
#: numeric keys (each sweepable): units and long name of the dataset dimension
NUMERIC = {
    "sample_period": ("s", "sample period Ts of the zero-order hold"),
    "noise": ("1", "measurement-noise amplitude (uniform in [-a, a] per coordinate, or sigma^r_i)"),
    "noise_seed": ("1", "seed of the measurement-noise stream"),
    "disturbance": ("1", "amplitude of the additive input disturbance"),
    "disturbance_frequency": ("rad/s", "angular frequency of the sinusoidal input disturbance"),
    "disturbance_period": ("s", "hold period of the piecewise-constant input disturbance"),
    "saturation": ("1", "input bound u_max (|u_j| <= u_max)"),
    "delay": ("1", "input delay in whole samples"),
}
#: keys whose values are whole numbers
WHOLE = ("noise_seed", "delay")
#: keys that must be > 0 (the others >= 0)
POSITIVE = ("sample_period", "disturbance_frequency", "disturbance_period", "saturation")
#: keys that may be a list, one per state coordinate ("states") or per input ("inputs")
PER_COORDINATE = {"noise": "states", "disturbance": "inputs", "saturation": "inputs"}
#: string keys and their choices
KINDS = {"noise_kind": NOISE_KINDS, "disturbance_kind": DISTURBANCE_KINDS}
#: a key that applies only with another set: key -> (the key it needs, the kind it needs, if any)
NEEDS = {
    "delay": ("sample_period", None),
    "noise": ("sample_period", None),  # drawn at each sample
    "noise_kind": ("noise", None),
    "noise_seed": ("noise", None),
    "disturbance_kind": ("disturbance", None),
    "disturbance_frequency": ("disturbance", "sinusoidal"),
    "disturbance_period": ("disturbance", "piecewise"),
}


@dataclasses.dataclass(frozen=True)
class ImplementationSpec:
    """The validated ``[implementation]`` table and the names of the implementation numbers swept."""

    fixed: dict = dataclasses.field(default_factory=dict)  # key -> number, tuple or kind
    swept: tuple = ()  # names under [sweep], in spec order
    swept_keys: tuple = ()  # their spec keys (``sweep.implementation.sample_period`` or ``sweep.sample_period``)

    @property
    def is_set(self) -> bool:
        return bool(self.fixed) or bool(self.swept)

    @property
    def samples(self) -> bool:
        """Whether the loop is sampled (a fixed or swept ``sample_period``)."""
        return "sample_period" in self.fixed or "sample_period" in self.swept

    def key(self, name: str) -> str:
        """The spec key of an implementation number: where it is swept, else in the table."""
        return dict(zip(self.swept, self.swept_keys, strict=True)).get(name, f"{TABLE}.{name}")

    def build(self, point=None) -> Implementation | None:
        """The :class:`Implementation` at one point (``point``: swept name -> value), ``None`` when nothing is set."""
        if not self.is_set:
            return None
        values = {**self.fixed, **(point or {})}
        return Implementation(**{k: int(v) if k in WHOLE else v for k, v in values.items()})

    def attrs(self, first=None) -> dict:
        """Dataset attributes: ``Implementation.attrs`` of the fixed values (built at the ``first`` point's
        swept values, which are left out) and ``implementation_swept``, the numbers swept."""
        if not self.is_set:
            return {}
        point = {name: (first or {})[name] for name in self.swept}
        drop = {f"implementation_{name}" for name in self.swept}
        attrs = {k: v for k, v in self.build(point).attrs().items() if k not in drop}
        if self.swept:
            attrs["implementation_swept"] = ", ".join(self.swept)
        return attrs


def swept_name(name: str, value) -> list:
    """``[(flat name, values)]`` of one ``[sweep]`` entry that is an implementation number, else ``[]``.

    ``implementation.sample_period = [...]`` (a TOML dotted key: the entry ``implementation`` is a
    table) gives each of its keys; a flat ``sample_period = [...]`` gives itself.
    """
    if name == TABLE and isinstance(value, dict):
        return [(key, inner, f"sweep.{TABLE}.{key}") for key, inner in value.items()]
    if name in NUMERIC:
        return [(name, value, f"sweep.{name}")]
    return []


def parse_swept(check, name, key, value) -> np.ndarray:
    """The values of one swept implementation number (``key``: the spec key named in errors)."""
    if name not in NUMERIC:
        check.fail(key, f"a number of [implementation]: one of {sorted(NUMERIC)}")
    values = parse_values(check, key, value)
    for v in values:
        _check_value(check, name, key, float(v))
    return values.astype(float)


def _check_value(check, name, key, value):
    low = "> 0" if name in POSITIVE else ">= 0"
    if name in WHOLE and (value != int(value) or value < 0):
        check.fail(key, f"whole numbers >= 0, got {value:g}")
    if value < 0 or (name in POSITIVE and value == 0):
        check.fail(key, f"numbers {low}, got {value:g}")


def parse_implementation(check, table, swept: dict, n_states: int, n_controls: int) -> ImplementationSpec:
    """Validate the ``[implementation]`` table against the swept implementation numbers.

    Args:
        check: the spec's ``Checker``.
        table: the table as loaded (``{}`` when absent).
        swept: swept implementation name -> (spec key, values).
        n_states: state coordinates (the length of a per-coordinate noise).
        n_controls: inputs (the length of a per-input disturbance or bound).

    Returns:
        The :class:`ImplementationSpec`.
    """
    table = check.table(TABLE, table)
    check.keys(TABLE, table, optional=(*NUMERIC, *KINDS))
    fixed = {}
    for name, value in table.items():
        key = f"{TABLE}.{name}"
        if name in KINDS:
            fixed[name] = check.choice(key, value, KINDS[name])
            continue
        if name in swept:
            check.fail(swept[name][0], f"{name} given once, but it is also fixed in [implementation]")
        if isinstance(value, list) and name in PER_COORDINATE:
            size = n_states if PER_COORDINATE[name] == "states" else n_controls
            check.list(key, value, length=size)
            items = tuple(check.number(f"{key}[{i}]", v) for i, v in enumerate(value))
            for i, v in enumerate(items):
                _check_value(check, name, f"{key}[{i}]", v)
            fixed[name] = items
            continue
        number = check.number(key, value)
        _check_value(check, name, key, number)
        fixed[name] = int(number) if name in WHOLE else number
    given = set(fixed) | set(swept)
    kinds = {k: fixed.get(k) for k in KINDS}
    for name, (needed, kind) in NEEDS.items():
        if name not in given:
            continue
        where = swept[name][0] if name in swept else f"{TABLE}.{name}"
        if needed not in given:
            check.fail(where, f"{needed} set too ({name} applies to it)")
        if kind is not None and kinds["disturbance_kind"] != kind:
            check.fail(where, f'disturbance_kind = "{kind}" ({name} applies to that kind only)')
    if kinds["disturbance_kind"] == "sinusoidal" and "disturbance_frequency" not in given:
        check.fail(f"{TABLE}.disturbance_kind", "disturbance_frequency set too (a sinusoidal disturbance)")
    if kinds["disturbance_kind"] == "piecewise" and "disturbance_period" not in given:
        check.fail(f"{TABLE}.disturbance_kind", "disturbance_period set too (a piecewise-constant disturbance)")
    spec = ImplementationSpec(fixed, tuple(swept), tuple(key for key, _ in swept.values()))
    first = {name: float(values[0]) for name, (_, values) in swept.items()}
    for name, (key, values) in swept.items():  # every value builds (the class's own checks), the others at their first
        for value in values:
            _build(check, spec, {**first, name: float(value)}, key)
    if spec.is_set:
        _build(check, spec, {name: float(values[0]) for name, (_, values) in swept.items()}, TABLE)
    return spec


def _build(check, spec, point, key):
    try:
        spec.build(point)
    except ValueError as error:
        message = str(error)
        named = next((n for n in (*NUMERIC, *KINDS) if message.startswith(n)), None)
        where = key if key != TABLE or named is None else f"{TABLE}.{named}"
        check.fail(where, f"a valid implementation: {message}")


def dimension_attrs(name: str) -> dict | None:
    """``units`` and ``long_name`` of a swept implementation number's dimension (``None``: not one)."""
    if name not in NUMERIC:
        return None
    units, long_name = NUMERIC[name]
    return {"units": units, "long_name": long_name}
