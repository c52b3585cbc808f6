"""Sweep spec files (``sweeps/*.toml``): loading and validation.

A spec names the system, the law (or a list of laws, which becomes a dimension
``law``), fixed and swept parameters, the initial conditions and the integration
settings. A law or system is a registered name, an import path ``"package.module:ClassName"``
or an installed entry point's name (``stabjax.registry``; ``docs/extending.md``). Everything is
checked when the file is loaded; any problem raises
:class:`SpecError` naming the file, the key and what was expected (the CLI turns it
into exit status 2, no traceback). See ``docs/sweeps.md`` for the format.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import tomllib
from pathlib import Path

import numpy as np

from ...config import configure_defaults
from ...laws import LAWS
from ...systems import SYSTEMS, default_system_name, resolve_system, written_for
from .checker import Checker, SpecError, parse_values
from .ic_spec import InitialConditionsSpec, parse_initial_conditions
from .implementation_spec import TABLE as IMPLEMENTATION
from .implementation_spec import (
    ImplementationSpec,
    parse_implementation,
    parse_swept,
    swept_name,
)
from .integration_spec import IntegrationSpec, parse_integration
from .names import law_provenance, resolve_name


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
    basin_halfwidth: float | None = None  # sequential sampling: stop at this Wilson 95% half-width
    sampling_batch: int = 256  # sequential sampling: states drawn per batch
    implementation: ImplementationSpec = dataclasses.field(default_factory=ImplementationSpec)

    @property
    def swept_names(self) -> tuple:
        return tuple(name for name, _ in self.swept)

    def to_json(self) -> str:
        """The spec as a canonical JSON string (stored in the dataset's ``spec`` attribute)."""
        return json.dumps(self.raw, sort_keys=True, separators=(",", ":"))

    def digest(self) -> str:
        """SHA-256 of the canonical JSON, and of the source of laws from outside stabjax: identifies the
        sweep for resuming (an edited user law does not resume its old chunks)."""
        outside = law_provenance(self).get("law_digest", "")
        return hashlib.sha256((self.to_json() + outside).encode()).hexdigest()

    def law_parameter_names(self, law: str) -> tuple:
        return LAWS[law].parameter_names()

    def system_for(self, law: str) -> str:
        """The system name a law runs on: the spec's, or the law's default (``resolve_system``)."""
        if self.system != "auto":
            return self.system
        return default_system_name(LAWS[law])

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
    except UnicodeDecodeError as error:  # a binary file given as the spec
        raise SpecError(
            path, "(file)", f"not TOML text: not UTF-8 (byte 0x{error.object[error.start]:02x} at offset {error.start})"
        ) from None
    except OSError as error:
        raise SpecError(path, "(file)", f"cannot be read ({error.strerror})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise SpecError(path, "(syntax)", f"not valid TOML: {error}") from None
    return parse_spec(raw, source=str(path))


def parse_spec(raw: dict, source="<spec>") -> Spec:
    """Validate a spec given as a dict (the content of a TOML file)."""
    configure_defaults()  # the sweep computes as documented (float64) whatever imported stabjax
    check = Checker(source)
    check.keys(
        "",
        raw,
        required=("law", "initial_conditions", "integration"),
        optional=("title", "description", "system", "parameters", "sweep", "measures", IMPLEMENTATION),
    )
    title = check.string("title", raw.get("title", ""))
    if "description" in raw:
        check.string("description", raw["description"])

    laws_value = raw["law"]
    law_dimension = isinstance(laws_value, list)
    laws = tuple(laws_value) if law_dimension else (laws_value,)
    if law_dimension and not laws:
        check.fail("law", "a law name or a non-empty list of law names")
    for law in laws:
        resolve_name(check, "law", law, LAWS)
    if len(set(laws)) != len(laws):
        check.fail("law", f"distinct law names, got {list(laws)}")

    system = check.string("system", raw.get("system", "auto"))
    if system != "auto":
        resolve_name(check, "system", system, SYSTEMS)

    all_parameters = {p for law in laws for p in LAWS[law].parameter_names()}
    fixed_table = check.table("parameters", raw.get("parameters", {}))
    fixed = {}
    for name, value in fixed_table.items():
        key = f"parameters.{name}"
        if name not in all_parameters:
            check.fail(key, f"a parameter of law {' or '.join(laws)}: one of {sorted(all_parameters)}")
        fixed[name] = check.number(key, value)

    sweep_table = check.table("sweep", raw.get("sweep", {}))
    swept, swept_implementation = [], {}
    for name, value in sweep_table.items():
        key = f"sweep.{name}"
        if name not in all_parameters and (entries := swept_name(name, value)):
            for flat, inner, inner_key in entries:  # an implementation number: a dimension like t0
                if flat in swept_implementation:
                    check.fail(inner_key, f"{flat} swept once, but it is also swept as {swept_implementation[flat][0]}")
                values = parse_swept(check, flat, inner_key, inner)
                swept_implementation[flat] = (inner_key, values)
                swept.append((flat, values))
            continue
        if name == START_TIME:  # not a law parameter: the start time of every trajectory
            values = parse_values(check, key, value)
            if np.any(values < 0) or len(np.unique(values)) != len(values):
                check.fail(key, f"distinct start times >= 0, got {values.tolist()}")
            if "t0" in check.table("integration", raw["integration"]):
                check.fail(key, "t0 given once, but it is also fixed in [integration]")
            swept.append((name, values))
            continue
        if name not in all_parameters:
            check.fail(
                key,
                f"a parameter of law {' or '.join(laws)}, t0 (start times) or an implementation number: "
                f"one of {sorted(all_parameters)}",
            )
        if name in fixed:
            check.fail(key, f"a parameter given only once, but {name} is also fixed in [parameters]")
        swept.append((name, parse_values(check, key, value)))

    for law in laws:
        names = LAWS[law].parameter_names()
        missing = [p for p in names if p not in fixed and p not in sweep_table]
        if missing:
            check.fail("parameters", f"a value for every parameter of law {law}; missing {missing}")

    integration = parse_integration(check, raw["integration"])
    spec = Spec(
        source=str(source),
        title=title,
        system=system,
        laws=laws,
        law_dimension=law_dimension,
        fixed=fixed,
        swept=tuple(swept),
        initial_conditions=InitialConditionsSpec("grid"),
        integration=integration,
        quantiles=(),
        raw=raw,
    )
    _check_laws(check, spec)
    n_states = _n_states(check, spec)
    n_controls = build_system(spec, laws[0]).n_controls
    implementation = parse_implementation(
        check, raw.get(IMPLEMENTATION, {}), swept_implementation, n_states, n_controls
    )
    ics = parse_initial_conditions(check, raw["initial_conditions"], n_states, _state_names(spec))
    measures = check.table("measures", raw.get("measures", {}))
    check.keys("measures", measures, optional=("quantiles", "basin_halfwidth", "sampling_batch"))
    quantiles = tuple(
        check.number(f"measures.quantiles[{i}]", q, low=0.0, high=1.0, closed=False)
        for i, q in enumerate(check.list("measures.quantiles", measures.get("quantiles", [0.5, 0.9])))
    )
    halfwidth = None
    if "basin_halfwidth" in measures:
        if ics.kind not in ("box", "ball"):
            check.fail(
                "measures.basin_halfwidth", f"random initial conditions (kind box or ball), got kind {ics.kind!r}"
            )
        halfwidth = check.number(
            "measures.basin_halfwidth", measures["basin_halfwidth"], low=0.0, high=0.5, closed=False
        )
    batch = check.integer("measures.sampling_batch", measures.get("sampling_batch", 256), low=1)
    return dataclasses.replace(
        spec,
        initial_conditions=ics,
        quantiles=quantiles,
        basin_halfwidth=halfwidth,
        sampling_batch=batch,
        implementation=implementation,
    )


#: the swept name of the start time (``simulate(t0=...)``), a dimension like a parameter's
START_TIME = "t0"


# -- laws and systems ------------------------------------------------------------------
_PARAMETER_IN_MESSAGE = re.compile(r"^[\w ]+: (\w+) = ")


def _parameter_in(message: str) -> tuple:
    match = _PARAMETER_IN_MESSAGE.match(message)
    return (match.group(1),) if match else ()


def _keys_of(parameters, spec, swept) -> str:
    """The spec keys of the parameters a law's error names ("parameters" when it names none)."""
    keys = [f"sweep.{p}" if p in swept else f"parameters.{p}" for p in parameters if p in swept or p in spec.fixed]
    return ", ".join(keys) or "parameters"


def _build_law(law, spec, values):
    return LAWS[law](**{p: values[p] for p in LAWS[law].parameter_names()})


def _check_laws(check, spec):
    """Build every law on the full parameter grid: ill-defined values are reported by key."""
    swept = dict(spec.swept)
    for law in spec.laws:
        names = LAWS[law].parameter_names()
        relevant = [n for n in spec.swept_names if n in names]
        grids = np.meshgrid(*(swept[n] for n in relevant), indexing="ij") if relevant else []
        values = {**spec.fixed, **{n: g.ravel() for n, g in zip(relevant, grids, strict=False)}}
        try:
            built = LAWS[law](**{p: values[p] for p in names})
        except ValueError as error:
            message = str(error)
            key = _keys_of(getattr(error, "parameters", None) or _parameter_in(message), spec, swept)
            check.fail(key, f"a value for which law {law} is defined: {message}")
        if spec.system != "auto" and not written_for(built, spec.system, SYSTEMS[spec.system]):
            check.fail("system", f"a system law {law} is written for: one of {list(built.systems)} or 'auto'")
        try:
            system_name = spec.system_for(law)
        except ValueError as error:
            check.fail("system", f"a system to close law {law} on: {error}")
        system_parameters = SYSTEMS[system_name].parameter_names()
        for p in system_parameters:
            if p in swept:
                check.fail(
                    f"sweep.{p}",
                    f"a fixed value: {p} is also a parameter of system "
                    f"{spec.system_for(law)}, which a sweep cannot vary",
                )
            if p not in spec.fixed:
                check.fail("parameters", f"a value for {p}, a parameter of system {spec.system_for(law)}")
        periodic = built.period is not None
        integration = spec.integration
        if not periodic and integration.horizon.periods is not None:
            check.fail("integration.periods", f"t1: law {law} is autonomous (no period)")
        if not periodic and integration.step.steps_per_half_period is not None:
            check.fail("integration.steps_per_half_period", f"dt or steps: law {law} is autonomous (no period)")


def build_system(spec: Spec, law: str):
    """The system instance a law runs on (``stabjax.systems.resolve_system``; its parameters are fixed ones)."""
    return resolve_system(_build_law(law, spec, spec.fixed_and_first()), spec.system_for(law))


def _n_states(check, spec) -> int:
    sizes = {build_system(spec, law).n_states for law in spec.laws}
    if len(sizes) != 1:
        check.fail("law", f"laws on systems with the same number of states, got {sorted(sizes)}")
    return sizes.pop()


def _state_names(spec) -> tuple:
    return build_system(spec, spec.laws[0]).state_names
