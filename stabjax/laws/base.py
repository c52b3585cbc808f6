"""Base classes shared by every feedback law.

A law is an immutable ``equinox.Module`` whose numeric fields are its parameters (named
as in the paper), and whose class carries its metadata: name, label, theorem, sizes, the
systems it runs on, default parameters, long names and the horizon its theorem promises.
A class that sets its own ``law_name`` and has ``defaults`` registers itself in
``stabjax.laws.LAWS`` (``registry``); any law class can also be named by its import path.
Numeric fields are arrays, so a law can carry a batch axis on any of them and be ``vmap``-ed
over (a gain sweep in one compiled call): a field declared with :func:`parameter`, or with a
plain annotation (``k: float``, converted the same way when the class is defined). Its static
structure (which phases exist, which variant of a formula) is marked ``eqx.field(static=True)``.

What a law must define is abstract (``abc``): ``feedback`` (:class:`AutonomousLaw`) or
``phase_1``/``phase_2`` and a field ``T`` (:class:`TwoPhasePeriodicLaw`), and ``homogeneity()``.
Everything else has a fallback: ``law_name`` (the import path), ``systems`` (any system whose
sizes fit), ``n_states`` (the length of the weights), ``defaults`` (none: every parameter is
given), ``theory()`` (no hypotheses), control forms and tail exponent (none declared), long
names (the generic ones), ``promised_periods`` (none).

Every law is called as ``law(t, x) -> u`` with ``x`` of shape ``(..., n)``. Laws are
*time-piecewise stationary*: on each phase the law is a continuous stationary feedback
``phase_feedbacks()[i](x)``. Autonomous laws have one phase; the paper's periodic laws
have phase 1 on [kT, kT + T/2] and phase 2 on (kT + T/2, (k+1)T) (``defTPC``).
"""

import abc
import dataclasses
import functools
import inspect
from typing import Callable, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from equinox import AbstractVar

from ..registry import import_path
from ..theory import TheoryReport
from . import registry


def as_parameter(value):
    """Converter for numeric law parameters: a floating-point JAX array."""
    array = jnp.asarray(value)
    if not jnp.issubdtype(array.dtype, jnp.floating):
        array = array.astype(jnp.result_type(float))
    return array


def parameter(*, exponent: bool = False, **kwargs):
    """A numeric law parameter field: converted by :func:`as_parameter` (``eqx.field`` options pass through).

    ``exponent=True``: the parameter sets powers of the law (κ, ν, l), not a gain; unbatched, it is compiled
    in even where a small call traces the gains (``simulation.pairs.split_params``: the powers specialise).
    """
    metadata = {**kwargs.pop("metadata", {}), "exponent": exponent}
    return eqx.field(converter=as_parameter, metadata=metadata, **kwargs)


def is_exponent(module, name: str) -> bool:
    """Whether field ``name`` of ``module`` (a law or system) is declared ``exponent=True``."""
    if not dataclasses.is_dataclass(module):
        return False
    found = {field.name: field for field in dataclasses.fields(module)}.get(name)
    return found is not None and bool(found.metadata.get("exponent", False))


#: annotations of a plain numeric parameter field (by their last dotted name)
_NUMERIC_ANNOTATIONS = {"float", "int", "Array", "ndarray", "ArrayLike"}


def _declare_plain_parameters(cls) -> None:
    """Give each field ``cls`` annotates as a number or array (``k: float``, ``T: jax.Array``, with or
    without a plain default) and declares without ``eqx.field`` the converter of :func:`parameter`.

    Runs before equinox turns the class into a dataclass, so a law outside stabjax declares its
    parameters in plain Python and gets floating-point arrays all the same.
    """
    for name, annotation in inspect.get_annotations(cls).items():
        text = annotation if isinstance(annotation, str) else getattr(annotation, "__qualname__", repr(annotation))
        value = cls.__dict__.get(name, dataclasses.MISSING)
        if text.rsplit(".", 1)[-1] not in _NUMERIC_ANNOTATIONS or isinstance(value, dataclasses.Field):
            continue
        setattr(cls, name, parameter() if value is dataclasses.MISSING else parameter(default=value))


def concrete(value):
    """The value as a numpy array, or ``None`` while it is traced (inside jit/vmap)."""
    try:
        return np.asarray(value, dtype=float)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError, TypeError):
        return None


class PhaseHomogeneity(NamedTuple):
    """Weights r and degree κ of the closed loop on one phase, as the paper gives them.

    ``weights`` covers the full state; ``stated`` says which part the paper states and
    which part stabjax derived (the paper often gives weights only for a subsystem).
    """

    weights: tuple
    degree: object
    stated: str


class FeedbackLaw(eqx.Module):
    """Base class of every feedback law ``u = law(t, x)``."""

    @property
    def name(self) -> str:
        """``law_name``, else the class's import path ``"module:ClassName"``."""
        return type(self).law_name or import_path(type(self))

    #: the name the law is registered and written under (``None``: its import path, not registered)
    law_name = None
    #: label of the formula the law transcribes
    label = ""
    #: the theorem whose hypotheses ``theory()`` reports
    theorem = ""
    #: names of the systems (``stabjax.systems.SYSTEMS``) the law is written for; the first is
    #: the one its theorem is about, and the default (``stabjax.systems.resolve_system``);
    #: empty: any system whose sizes fit, named explicitly
    systems = ()
    n_controls = 1
    #: parameters at which the theorem holds (the command line's defaults); ``None``: the law is
    #: built from structure (e.g. backstepping) and not registered by name
    defaults = None
    #: parameter -> long name for files and plots, beyond :data:`PARAMETER_LONG_NAMES`
    long_names = {}
    #: the theorem promises settling within this many periods T (periodic laws); ``None``:
    #: no promised horizon (measures then use the simulation horizon)
    promised_periods = None
    #: whether some control is sign-like or non-Lipschitz at the origin, so that an explicit scheme
    #: chatters there and ``method="auto"`` takes the semi-implicit one; ``None``: a phase of negative
    #: homogeneity degree says so (:meth:`has_non_lipschitz_controls`)
    non_lipschitz = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        _declare_plain_parameters(cls)
        if "law_name" in cls.__dict__ and cls.law_name is not None and cls.defaults is not None:
            registry.register(cls)

    @property
    def n_states(self) -> int:
        """The state dimension (the length of the first phase's weights unless the class sets it)."""
        return len(self.homogeneity()[0].weights)

    @classmethod
    def parameter_names(cls) -> tuple:
        """The numeric parameters, by their paper names, in declaration order (the schema of specs)."""
        return tuple(f.name for f in dataclasses.fields(cls) if not f.metadata.get("static", False))

    @classmethod
    def parameter_long_name(cls, name: str) -> str:
        """A parameter's long name: the class's own, else the generic one for its symbol."""
        if name in cls.long_names:
            return cls.long_names[name]
        return parameter_long_name(name)

    @classmethod
    def promised_horizon(cls, T):
        """``(horizon, description)`` of the theorem's promise for period ``T``, or ``None``."""
        if cls.promised_periods is None:
            return None
        periods = cls.promised_periods
        return periods * T, ("T" if periods == 1 else f"{periods:g}T")

    # -- structure ---------------------------------------------------------------------
    @property
    def period(self):
        """The period T of a periodic law, ``None`` for an autonomous law."""
        return None

    @abc.abstractmethod
    def phase_feedbacks(self) -> tuple[Callable, ...]:
        """The continuous stationary feedback of each phase, in time order."""

    def phase_fractions(self) -> tuple[float, ...]:
        """Length of each phase as a fraction of the period (``(1.0,)`` when autonomous)."""
        return (1.0,)

    def phase_control_forms(self) -> tuple[Callable, ...]:
        """Per phase, (x, j) ↦ the power-gap form of each control with respect to x_j.

        (``stabjax.control_forms``), computed from the other components of x and, where the form
        depends on it (a |x_j|^ν), the sign of x_j; the semi-implicit scheme asks for the
        components of ``system.implicit_pairs``. A function may return ``None``, or ``None`` for
        a control (no form declared: the semi-implicit scheme then uses bisection on the field).
        """
        return tuple((lambda x, j: None) for _ in self.phase_feedbacks())

    @abc.abstractmethod
    def homogeneity(self) -> tuple[PhaseHomogeneity, ...]:
        """Weights and degree of the closed loop on each phase (:class:`PhaseHomogeneity` each)."""

    def settling_weights(self):
        """Weights of the homogeneous norm ρ̄ (``defrhobar``) in which settling is measured.

        Those of the first phase: for the periodic laws the phase that steers the
        underactuated part (its coordinates of small weight are the ones whose numerical
        floor a max-norm would magnify); for autonomous laws, the closed loop's weights.
        """
        return self.homogeneity()[0].weights

    def has_non_lipschitz_controls(self) -> bool:
        """The class's ``non_lipschitz`` flag where it sets one, else whether some phase has degree κ < 0
        (at any parameter point of a batch): its controls are then non-Lipschitz at the origin."""
        if type(self).non_lipschitz is not None:
            return bool(type(self).non_lipschitz)
        degrees = [concrete(phase.degree) for phase in self.homogeneity()]
        return any(degree is not None and bool(np.any(degree < 0)) for degree in degrees)

    @property
    def degree(self):
        """The homogeneity degree κ of the closed loop on the last phase (where it settles)."""
        return self.homogeneity()[-1].degree

    @property
    def weights(self):
        """The weights r of the closed loop on the last phase."""
        return self.homogeneity()[-1].weights

    def theory(self) -> TheoryReport:
        """Every hypothesis of the law's theorem with both sides and whether it holds (none by default)."""
        return TheoryReport(self.theorem or "(none stated)", self.name, ())

    # -- parameters --------------------------------------------------------------------
    @property
    def parameters(self) -> dict:
        """The numeric parameters, by their paper names."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if not f.metadata.get("static", False)}

    def replace(self, **parameters) -> "FeedbackLaw":
        """A copy with some parameters changed (validated like a new law)."""
        unknown = set(parameters) - set(self.parameters)
        if unknown:
            raise ValueError(
                f"{self.name}: unknown parameter(s) {sorted(unknown)}; parameters are {sorted(self.parameters)}"
            )
        static = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.metadata.get("static", False)}
        return type(self)(**{**self.parameters, **static, **parameters})

    # -- validation helpers ------------------------------------------------------------
    def _require_finite(self):
        for key, value in self.parameters.items():
            array = concrete(value)
            if array is not None and not np.all(np.isfinite(array)):
                raise ValueError(f"{self.name}: parameter {key} = {array} must be finite")

    def _require(self, parameter: str, value, ok: Callable, bound: str, label: str, also=()):
        """Raise ``LawParameterError`` when a concrete ``value`` violates ``bound``.

        ``also`` names the other parameters the bound involves; the message and the error's
        ``parameters`` name them too, so that a spec can point at every key that takes part.
        """
        array = concrete(value)
        if array is not None and not np.all(ok(array)):
            failing = ~np.broadcast_to(ok(array), np.shape(array))
            others = "".join(
                f" with {name} = {_short(_where(concrete(getattr(self, name)), failing))}" for name in also
            )
            raise LawParameterError(
                f"{self.name}: {parameter} = {_short(_where(array, failing))}{others} violates {bound}, "
                f"needed for ({label}) to be defined and continuous",
                parameters=(parameter, *also),
            )


registry.LAWS.base = FeedbackLaw  # every law, registered or named by path, derives from it


class LawParameterError(ValueError):
    """A parameter value for which a law is not defined; ``parameters`` names those involved."""

    def __init__(self, message: str, parameters=()):
        super().__init__(message)
        self.parameters = tuple(parameters)


#: generic long names of the paper's parameter symbols
PARAMETER_LONG_NAMES = {
    "T": "period T",
    "nu": "exponent ν",
    "mu": "exponent μ",
    "l": "desingularizing power l",
    "kappa": "homogeneity degree κ",
    "kappa1": "homogeneity degree κ1",
    "kappa2": "homogeneity degree κ2",
    "k": "gain k",
    "t0": "start time t0 (settling times are durations from it)",
}


def parameter_long_name(name: str) -> str:
    """The long name of a parameter symbol: ``PARAMETER_LONG_NAMES``, "gain k<i>", or the name."""
    if name in PARAMETER_LONG_NAMES:
        return PARAMETER_LONG_NAMES[name]
    if name.startswith("k") and name[1:].isdigit():
        return f"gain k{name[1:]}"
    return name


def _where(array, failing):
    """The distinct values of ``array`` where a bound fails (all of a scalar)."""
    array = np.asarray(array)
    if array.ndim == 0 or np.shape(failing) != array.shape:
        return np.unique(array) if array.ndim else array
    values = np.unique(array[failing])
    return values[0] if values.size == 1 else values


def _short(array) -> str:
    array = np.asarray(array)
    return f"{float(array):.6g}" if array.ndim == 0 else np.array2string(array, precision=6, threshold=6)


class AutonomousLaw(FeedbackLaw):
    """A stationary feedback u = feedback(x) (one phase): define ``feedback`` and ``homogeneity``."""

    @abc.abstractmethod
    def feedback(self, x):
        """The control u of shape ``(..., n_controls)`` at states ``x`` of shape ``(..., n_states)``."""

    def phase_feedbacks(self):
        return (self.feedback,)

    def control_forms(self, x, j):
        """The power-gap form of each control w.r.t. x_j (see ``phase_control_forms``); ``None``: not declared."""
        del x, j
        return None

    def phase_control_forms(self):
        return (self.control_forms,)

    def __call__(self, t, x):
        del t
        return self.feedback(jnp.asarray(x))


class TwoPhasePeriodicLaw(FeedbackLaw):
    """A T-periodic law with phase 1 on [kT, kT + T/2] and phase 2 on (kT + T/2, (k+1)T).

    Subclasses have a parameter ``T`` and define ``phase_1(x)``, ``phase_2(x)`` and ``homogeneity``.
    """

    T: AbstractVar[jnp.ndarray]

    #: the phase (0-based) whose closed loop brings the state to the origin: phase 2 for the
    #: paper's laws (phase 1 steers the underactuated part, the drift coordinate x1 is left to
    #: phase 2); the settling estimate does not place an arrival elsewhere unless the state was
    #: already at its floor (``stabjax.settling.settling_estimate``)
    arrival_phase = 1

    @property
    def period(self):
        return self.T

    def tail_exponent(self, norm: str = "homogeneous"):
        """p in T* − t(ε) ∝ ε^p in the arrival phase, where the law knows it; None (the default) where not.

        Used by the settling estimate where the ladder has too few levels for Aitken
        (``stabjax.settling.known_exponent_settling_time``). A law returns
        :meth:`homogeneous_tail_exponent` only where its arrival phase's tail is self-similar: the
        slider's phase 2 is not (measured: 12 of 32 certified with it, 32 of 32 without).
        """
        del norm
        return None

    def homogeneous_tail_exponent(self, norm: str = "homogeneous"):
        """p in T* − t(ε) ∝ ε^p for the ε-ball of the settling norm, along a self-similar arrival tail.

        The arrival phase's closed loop is homogeneous of degree κ with weights r (``homogeneity()``),
        so along a self-similar tail x_i ∝ λ^{r_i} the time left is ∝ λ^{-κ}. ρ̄ uses the settling
        weights s (the first phase's; s = 1 for ``norm="max"``), and its slowest term gives ρ̄ ∝ λ^m,
        m = min_i r_i/s_i. Hence p = -κ/m.
        """
        arrival = self.homogeneity()[self.arrival_phase]
        settling_weights = self.settling_weights() if norm == "homogeneous" else (1.0,) * len(arrival.weights)
        ratios = [jnp.asarray(r) / jnp.asarray(s) for r, s in zip(arrival.weights, settling_weights, strict=False)]
        return -jnp.asarray(arrival.degree) / functools.reduce(jnp.minimum, ratios)

    @abc.abstractmethod
    def phase_1(self, x):
        """The control on [kT, kT + T/2]."""

    @abc.abstractmethod
    def phase_2(self, x):
        """The control on (kT + T/2, (k+1)T)."""

    def phase_feedbacks(self):
        return (self.phase_1, self.phase_2)

    def phase_1_forms(self, x, j):
        """The power-gap form of each control w.r.t. x_j in phase 1 (see ``phase_control_forms``)."""
        del x, j
        return None

    def phase_2_forms(self, x, j):
        """The power-gap form of each control w.r.t. x_j in phase 2 (see ``phase_control_forms``)."""
        del x, j
        return None

    def phase_control_forms(self):
        return (self.phase_1_forms, self.phase_2_forms)

    def phase_fractions(self):
        return (0.5, 0.5)

    def phase_index(self, t):
        """0 on [kT, kT + T/2], 1 on (kT + T/2, (k+1)T) (``u1u2_unicycle_en0_fast4``)."""
        tau = jnp.mod(jnp.asarray(t), self.T)
        return jnp.where(tau <= self.T / 2, 0, 1)

    def __call__(self, t, x):
        x = jnp.asarray(x)
        in_phase_1 = self.phase_index(t) == 0
        return jnp.where(jnp.expand_dims(in_phase_1, -1), self.phase_1(x), self.phase_2(x))
