"""Sweep spec files (``sweeps/*.toml``): loading and validation.

A spec names the system, the law (or a list of laws, which becomes a dimension
``law``), fixed and swept parameters, the initial conditions and the integration
settings. Everything is checked when the file is loaded; any problem raises
:class:`SpecError` naming the file, the key and what was expected (the CLI turns it
into exit status 2, no traceback). See ``docs/sweeps.md`` for the format.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import math
import re
import tomllib
from pathlib import Path

import numpy as np

from ..laws import LAWS
from ..systems import SYSTEMS

METHODS = ("euler", "heun", "rk4", "semi_implicit_euler", "reference")
DTYPES = ("float64", "float32")
#: settling norms of ``stabjax.simulate`` (kept here so loading a spec does not import JAX)
NORMS = ("homogeneous", "max")
IC_KINDS = ("grid", "box", "ball", "rays")


class SpecError(ValueError):
    """A spec file is invalid: ``file: key: what was expected``."""

    def __init__(self, source, key, message):
        self.source, self.key, self.message = str(source), key, message
        super().__init__(f"{source}: {key}: {message}")


@dataclasses.dataclass(frozen=True)
class InitialConditionsSpec:
    """Validated ``[initial_conditions]`` table (fields unused by a kind keep their defaults)."""

    kind: str
    coordinates: tuple = ()  # grid: the two sliced states
    ranges: tuple = ()  # grid: ((lo, hi), (lo, hi))
    resolution: tuple = ()  # grid: (n_a, n_b)
    fixed: tuple = ()  # grid: ((state, value), ...) for the other states
    low: tuple = ()  # box
    high: tuple = ()  # box
    count: int = 0  # box, ball: number of samples
    seed: int = 0  # box, ball, random ray directions
    radius: float = 0.0  # ball: homogeneous radius
    weights: tuple | None = None  # ball, rays: dilation weights (None: the law's)
    directions: object = None  # rays: int (random) or tuple of vectors
    radii: tuple = ()  # rays: homogeneous radii
    bisection_steps: int = 0  # rays: bisection refinements of the basin radius


@dataclasses.dataclass(frozen=True)
class IntegrationSpec:
    """Validated ``[integration]`` table."""

    method: str = "rk4"
    steps_per_half_period: int | None = None
    dt: float | None = None
    steps: int | None = None
    periods: float | None = None
    t1: float | None = None
    tol: float | None = None  # None: the simulator's rule, resolved once per sweep
    norm: str = "homogeneous"  # settling norm: rho_bar (defrhobar) or "max" (|x|_inf)
    certify: object = False
    dtype: str = "float64"
    chunk_size: int = 16384
    blowup: float = 1e6

    def simulate_kwargs(self) -> dict:
        """Keyword arguments for ``stabjax.simulate`` (unset ones left out)."""
        out = {"method": self.method, "tol": self.tol, "norm": self.norm, "dtype": self.dtype,
               "certify": self.certify, "blowup": self.blowup}
        for key in ("steps_per_half_period", "dt", "steps", "periods", "t1"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out


@dataclasses.dataclass(frozen=True)
class Spec:
    """A validated sweep spec."""

    source: str
    title: str
    system: str  # a name in SYSTEMS, or "auto" (each law's first system)
    laws: tuple  # law names
    law_dimension: bool  # True when the spec gave a list of laws
    fixed: dict  # parameter -> float
    swept: tuple  # ((parameter, np.ndarray of values), ...) in spec order
    initial_conditions: InitialConditionsSpec
    integration: IntegrationSpec
    quantiles: tuple
    raw: dict  # the file's content, as loaded

    @property
    def swept_names(self) -> tuple:
        return tuple(name for name, _ in self.swept)

    def to_json(self) -> str:
        """The spec as a canonical JSON string (stored in the dataset's ``spec`` attribute)."""
        return json.dumps(self.raw, sort_keys=True, separators=(",", ":"))

    def digest(self) -> str:
        """SHA-256 of the canonical JSON: identifies the sweep for resuming."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()

    def law_parameter_names(self, law: str) -> tuple:
        return tuple(inspect.signature(LAWS[law]).parameters)

    def system_for(self, law: str) -> str:
        if self.system != "auto":
            return self.system
        return _law_class_systems(law, self)[0]

    def is_periodic(self, law: str) -> bool:
        return _build_law(law, self, self.fixed_and_first()).period is not None

    def fixed_and_first(self) -> dict:
        """Fixed parameters plus the first value of each swept one."""
        return {**self.fixed, **{name: float(values[0]) for name, values in self.swept}}


# -- loading ---------------------------------------------------------------------------
def load_spec(path) -> Spec:
    """Read and validate a spec file; raise :class:`SpecError` on any problem."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise SpecError(path, "(file)", "no such file") from None
    except OSError as error:
        raise SpecError(path, "(file)", f"cannot be read ({error.strerror})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise SpecError(path, "(syntax)", f"not valid TOML: {error}") from None
    return parse_spec(raw, source=str(path))


def parse_spec(raw: dict, source="<spec>") -> Spec:
    """Validate a spec given as a dict (the content of a TOML file)."""
    check = _Checker(source)
    check.keys("", raw, required=("law", "initial_conditions", "integration"),
               optional=("title", "description", "system", "parameters", "sweep", "measures"))
    title = check.string("title", raw.get("title", ""))
    if "description" in raw:
        check.string("description", raw["description"])

    laws_value = raw["law"]
    law_dimension = isinstance(laws_value, list)
    laws = tuple(laws_value) if law_dimension else (laws_value,)
    if law_dimension and not laws:
        check.fail("law", "a law name or a non-empty list of law names")
    for law in laws:
        check.choice("law", law, tuple(LAWS))
    if len(set(laws)) != len(laws):
        check.fail("law", f"distinct law names, got {list(laws)}")

    system = check.string("system", raw.get("system", "auto"))
    if system != "auto":
        check.choice("system", system, ("auto", *SYSTEMS))

    all_parameters = {p for law in laws for p in inspect.signature(LAWS[law]).parameters}
    fixed_table = check.table("parameters", raw.get("parameters", {}))
    fixed = {}
    for name, value in fixed_table.items():
        key = f"parameters.{name}"
        if name not in all_parameters:
            check.fail(key, f"a parameter of law {' or '.join(laws)}: one of {sorted(all_parameters)}")
        fixed[name] = check.number(key, value)

    sweep_table = check.table("sweep", raw.get("sweep", {}))
    swept = []
    for name, value in sweep_table.items():
        key = f"sweep.{name}"
        if name not in all_parameters:
            check.fail(key, f"a parameter of law {' or '.join(laws)}: one of {sorted(all_parameters)}")
        if name in fixed:
            check.fail(key, f"a parameter given only once, but {name} is also fixed in [parameters]")
        swept.append((name, parse_values(check, key, value)))

    for law in laws:
        names = inspect.signature(LAWS[law]).parameters
        missing = [p for p in names if p not in fixed and p not in sweep_table]
        if missing:
            check.fail("parameters", f"a value for every parameter of law {law}; missing {missing}")

    integration = _parse_integration(check, raw["integration"])
    spec = Spec(
        source=str(source), title=title, system=system, laws=laws, law_dimension=law_dimension,
        fixed=fixed, swept=tuple(swept), initial_conditions=InitialConditionsSpec("grid"),
        integration=integration, quantiles=(), raw=raw,
    )
    _check_laws(check, spec)
    n_states = _n_states(check, spec)
    ics = _parse_initial_conditions(check, raw["initial_conditions"], n_states, _state_names(spec))
    measures = check.table("measures", raw.get("measures", {}))
    check.keys("measures", measures, optional=("quantiles",))
    quantiles = tuple(
        check.number(f"measures.quantiles[{i}]", q, low=0.0, high=1.0, closed=False)
        for i, q in enumerate(check.list("measures.quantiles", measures.get("quantiles", [0.5, 0.9])))
    )
    return dataclasses.replace(spec, initial_conditions=ics, quantiles=quantiles)


def parse_values(check, key, value) -> np.ndarray:
    """Swept values: an explicit list, or ``{start, stop, num, scale = "linear"|"log"}``."""
    if isinstance(value, list):
        if not value:
            check.fail(key, "a non-empty list of numbers")
        values = np.array([check.number(f"{key}[{i}]", v) for i, v in enumerate(value)])
    elif isinstance(value, dict):
        check.keys(key, value, required=("start", "stop", "num"), optional=("scale",))
        start = check.number(f"{key}.start", value["start"])
        stop = check.number(f"{key}.stop", value["stop"])
        num = check.integer(f"{key}.num", value["num"], low=1)
        scale = value.get("scale", "linear")
        check.choice(f"{key}.scale", scale, ("linear", "log"))
        if scale == "log":
            if start <= 0 or stop <= 0:
                check.fail(key, f"positive start and stop for a log range, got start = {start}, stop = {stop}")
            values = np.geomspace(start, stop, num)
        else:
            values = np.linspace(start, stop, num)
        if num > 1 and start == stop:
            check.fail(key, f"start != stop for a range of {num} values")
    else:
        check.fail(key, f"a list of numbers or a table {{start, stop, num, scale}}, got {_type_name(value)}")
    if len(np.unique(values)) != len(values):
        check.fail(key, f"distinct values, got {values.tolist()}")
    return values


# -- sections --------------------------------------------------------------------------
def _parse_integration(check, table) -> IntegrationSpec:
    table = check.table("integration", table)
    check.keys("integration", table, optional=(
        "method", "steps_per_half_period", "dt", "steps", "periods", "t1", "tol", "norm", "certify",
        "dtype", "chunk_size", "blowup"))
    key = "integration"
    step_keys = [k for k in ("steps_per_half_period", "dt", "steps") if k in table]
    if len(step_keys) != 1:
        check.fail(key, f"exactly one of steps_per_half_period, dt, steps; got {step_keys or 'none'}")
    horizon_keys = [k for k in ("periods", "t1") if k in table]
    if len(horizon_keys) != 1:
        check.fail(key, f"exactly one of periods, t1; got {horizon_keys or 'none'}")
    method = table.get("method", "rk4")
    check.choice(f"{key}.method", method, METHODS)
    dtype = table.get("dtype", "float64")
    check.choice(f"{key}.dtype", dtype, DTYPES)
    norm = table.get("norm", "homogeneous")
    check.choice(f"{key}.norm", norm, NORMS)
    certify = table.get("certify", False)
    if not isinstance(certify, bool):
        certify = check.integer(f"{key}.certify", certify, low=1, what="true, false or a sample size >= 1")

    def opt_int(name):
        return check.integer(f"{key}.{name}", table[name], low=1) if name in table else None

    def opt_pos(name):
        return check.number(f"{key}.{name}", table[name], low=0.0, closed=False) if name in table else None

    return IntegrationSpec(
        method=method,
        steps_per_half_period=opt_int("steps_per_half_period"),
        dt=opt_pos("dt"),
        steps=opt_int("steps"),
        periods=opt_pos("periods"),
        t1=opt_pos("t1"),
        tol=_tolerance(check, f"{key}.tol", table.get("tol", "auto")),
        norm=norm,
        certify=certify,
        dtype=dtype,
        chunk_size=check.integer(f"{key}.chunk_size", table.get("chunk_size", 16384), low=1),
        blowup=check.number(f"{key}.blowup", table.get("blowup", 1e6), low=0.0, closed=False),
    )


def _tolerance(check, key, value):
    if value == "auto":
        return None
    if isinstance(value, str):
        check.fail(key, f"a positive number or \"auto\", got {value!r}")
    return check.number(key, value, low=0.0, closed=False)


def _parse_initial_conditions(check, table, n_states, state_names) -> InitialConditionsSpec:
    key = "initial_conditions"
    table = check.table(key, table)
    if "kind" not in table:
        check.fail(f"{key}.kind", f"one of {list(IC_KINDS)} (missing)")
    kind = table["kind"]
    check.choice(f"{key}.kind", kind, IC_KINDS)
    if kind == "grid":
        check.keys(key, table, required=("kind", "coordinates", "ranges", "resolution"), optional=("fixed",))
        coords = check.list(f"{key}.coordinates", table["coordinates"], length=2)
        for i, c in enumerate(coords):
            check.choice(f"{key}.coordinates[{i}]", c, state_names)
        if coords[0] == coords[1]:
            check.fail(f"{key}.coordinates", f"two different states, got {coords}")
        ranges = check.list(f"{key}.ranges", table["ranges"], length=2)
        parsed_ranges = []
        for i, r in enumerate(ranges):
            pair = check.list(f"{key}.ranges[{i}]", r, length=2)
            lo, hi = (check.number(f"{key}.ranges[{i}][{j}]", v) for j, v in enumerate(pair))
            if not lo < hi:
                check.fail(f"{key}.ranges[{i}]", f"[low, high] with low < high, got {pair}")
            parsed_ranges.append((lo, hi))
        resolution = table["resolution"]
        if isinstance(resolution, list):
            resolution = check.list(f"{key}.resolution", resolution, length=2)
            resolution = tuple(check.integer(f"{key}.resolution[{i}]", v, low=2) for i, v in enumerate(resolution))
        else:
            resolution = (check.integer(f"{key}.resolution", resolution, low=2),) * 2
        fixed = check.table(f"{key}.fixed", table.get("fixed", {}))
        fixed_values = []
        for name, value in fixed.items():
            check.choice(f"{key}.fixed.{name}", name, tuple(s for s in state_names if s not in coords),
                         what="a state not on the slice")
            fixed_values.append((name, check.number(f"{key}.fixed.{name}", value)))
        return InitialConditionsSpec(kind, coordinates=tuple(coords), ranges=tuple(parsed_ranges),
                                     resolution=resolution, fixed=tuple(fixed_values))
    if kind == "box":
        check.keys(key, table, required=("kind", "low", "high", "count"), optional=("seed",))
        low = _vector(check, f"{key}.low", table["low"], n_states)
        high = _vector(check, f"{key}.high", table["high"], n_states)
        for i, (lo, hi) in enumerate(zip(low, high)):
            if not lo <= hi:
                check.fail(f"{key}.high[{i}]", f"high >= low = {lo}, got {hi}")
        return InitialConditionsSpec(kind, low=low, high=high,
                                     count=check.integer(f"{key}.count", table["count"], low=1),
                                     seed=check.integer(f"{key}.seed", table.get("seed", 0), low=0))
    weights = None
    if "weights" in table:
        weights = _vector(check, f"{key}.weights", table["weights"], n_states, positive=True)
    if kind == "ball":
        check.keys(key, table, required=("kind", "radius", "count"), optional=("seed", "weights"))
        return InitialConditionsSpec(
            kind, radius=check.number(f"{key}.radius", table["radius"], low=0.0, closed=False),
            count=check.integer(f"{key}.count", table["count"], low=1),
            seed=check.integer(f"{key}.seed", table.get("seed", 0), low=0), weights=weights)
    # rays
    check.keys(key, table, required=("kind", "directions", "radii"),
               optional=("seed", "weights", "bisection_steps"))
    directions = table["directions"]
    if isinstance(directions, list):
        if not directions:
            check.fail(f"{key}.directions", "a number of random directions or a non-empty list of vectors")
        directions = tuple(_vector(check, f"{key}.directions[{i}]", d, n_states) for i, d in enumerate(directions))
        for i, d in enumerate(directions):
            if not any(d):
                check.fail(f"{key}.directions[{i}]", "a non-zero vector")
    else:
        directions = check.integer(f"{key}.directions", directions, low=1,
                                   what="a number of random directions or a list of vectors")
    radii = parse_values(check, f"{key}.radii", table["radii"])
    if np.any(radii <= 0):
        check.fail(f"{key}.radii", f"positive radii, got {radii.tolist()}")
    return InitialConditionsSpec(
        kind, directions=directions, radii=tuple(np.sort(radii).tolist()), weights=weights,
        seed=check.integer(f"{key}.seed", table.get("seed", 0), low=0),
        bisection_steps=check.integer(f"{key}.bisection_steps", table.get("bisection_steps", 0), low=0))


def _vector(check, key, value, n, positive=False) -> tuple:
    items = check.list(key, value, length=n)
    low = 0.0 if positive else None
    return tuple(check.number(f"{key}[{i}]", v, low=low, closed=False) for i, v in enumerate(items))


# -- laws and systems ------------------------------------------------------------------
_PARAMETER_IN_MESSAGE = re.compile(r"^[\w ]+: (\w+) = ")


def _build_law(law, spec, values):
    names = inspect.signature(LAWS[law]).parameters
    return LAWS[law](**{p: values[p] for p in names})


def _law_class_systems(law, spec):
    return _build_law(law, spec, spec.fixed_and_first()).systems


def _check_laws(check, spec):
    """Build every law on the full parameter grid: ill-defined values are reported by key."""
    swept = dict(spec.swept)
    for law in spec.laws:
        names = inspect.signature(LAWS[law]).parameters
        relevant = [n for n in spec.swept_names if n in names]
        grids = np.meshgrid(*(swept[n] for n in relevant), indexing="ij") if relevant else []
        values = {**spec.fixed, **{n: g.ravel() for n, g in zip(relevant, grids)}}
        try:
            built = LAWS[law](**{p: values[p] for p in names})
        except ValueError as error:
            message = str(error)
            match = _PARAMETER_IN_MESSAGE.match(message)
            parameter = match.group(1) if match else None
            if parameter in swept:
                key = f"sweep.{parameter}"
            elif parameter in spec.fixed:
                key = f"parameters.{parameter}"
            else:
                key = "parameters"
            check.fail(key, f"a value for which law {law} is defined: {message}")
        if spec.system != "auto" and spec.system not in built.systems:
            check.fail("system", f"a system law {law} is written for: one of {list(built.systems)} or 'auto'")
        system_parameters = inspect.signature(SYSTEMS[spec.system_for(law)]).parameters
        for p in system_parameters:
            if p in swept:
                check.fail(f"sweep.{p}", f"a fixed value: {p} is also a parameter of system "
                           f"{spec.system_for(law)}, which a sweep cannot vary")
            if p not in spec.fixed:
                check.fail("parameters", f"a value for {p}, a parameter of system {spec.system_for(law)}")
        periodic = built.period is not None
        integration = spec.integration
        if periodic and integration.t1 is None and integration.periods is None:
            check.fail("integration", "periods or t1")
        if not periodic and integration.periods is not None:
            check.fail("integration.periods", f"t1: law {law} is autonomous (no period)")
        if not periodic and integration.steps_per_half_period is not None:
            check.fail("integration.steps_per_half_period", f"dt or steps: law {law} is autonomous (no period)")


def build_system(spec: Spec, law: str):
    """The system instance a law runs on (system parameters taken from the fixed parameters)."""
    name = spec.system_for(law)
    factory = SYSTEMS[name]
    return factory(**{p: spec.fixed[p] for p in inspect.signature(factory).parameters})


def _n_states(check, spec) -> int:
    sizes = {build_system(spec, law).n_states for law in spec.laws}
    if len(sizes) != 1:
        check.fail("law", f"laws on systems with the same number of states, got {sorted(sizes)}")
    return sizes.pop()


def _state_names(spec) -> tuple:
    return build_system(spec, spec.laws[0]).state_names


# -- type checks -----------------------------------------------------------------------
def _type_name(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(value), type(value).__name__)


class _Checker:
    def __init__(self, source):
        self.source = source

    def fail(self, key, expected):
        raise SpecError(self.source, key or "(top level)", f"expected {expected}")

    def keys(self, where, table, required=(), optional=()):
        prefix = f"{where}." if where else ""
        for key in table:
            if key not in required and key not in optional:
                allowed = sorted((*required, *optional))
                raise SpecError(self.source, f"{prefix}{key}", f"unknown key; allowed keys here are {allowed}")
        for key in required:
            if key not in table:
                raise SpecError(self.source, f"{prefix}{key}", "missing key (required)")

    def table(self, key, value):
        if not isinstance(value, dict):
            self.fail(key, f"a table, got {_type_name(value)}")
        return value

    def list(self, key, value, length=None):
        if not isinstance(value, list):
            self.fail(key, f"a list, got {_type_name(value)}")
        if length is not None and len(value) != length:
            self.fail(key, f"a list of {length} items, got {len(value)}")
        return value

    def string(self, key, value):
        if not isinstance(value, str):
            self.fail(key, f"a string, got {_type_name(value)}")
        return value

    def choice(self, key, value, choices, what=None):
        if not isinstance(value, str) or value not in choices:
            got = repr(value) if isinstance(value, str) else _type_name(value)
            self.fail(key, f"{what + ': ' if what else ''}one of {list(choices)}, got {got}")
        return value

    def number(self, key, value, low=None, high=None, closed=True):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"a number, got {_type_name(value)}")
        value = float(value)
        if not math.isfinite(value):
            self.fail(key, f"a finite number, got {value}")
        if low is not None and (value < low or (not closed and value == low)):
            self.fail(key, f"a number {'>=' if closed else '>'} {low:g}, got {value:g}")
        if high is not None and (value > high or (not closed and value == high)):
            self.fail(key, f"a number {'<=' if closed else '<'} {high:g}, got {value:g}")
        return value

    def integer(self, key, value, low=None, what=None):
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"{what or 'an integer'}, got {_type_name(value)}")
        if low is not None and value < low:
            self.fail(key, f"{what or f'an integer >= {low}'}, got {value}")
        return value
