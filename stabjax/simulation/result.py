"""Result types: per-trajectory settling metrics (:class:`SimulationResult`) and saved trajectories."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from .. import schema, settling
from ..implementation import PRACTICAL_FACTOR
from ..options import Settling, start_time_attrs
from ..settling import Status


class _ResultMethods:
    """The methods of :class:`SimulationResult` (its fields come from ``stabjax.schema``)."""

    def __getattr__(self, name):
        # registered fields (``stabjax.schema.register_field``) live in ``extensions``
        if name != "extensions" and not name.startswith("__"):
            extensions = self.__dict__.get("extensions", {})
            if name in extensions:
                return extensions[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def attrs(self) -> dict:
        """The numerical settings, as flat attributes for a labelled results file."""
        attrs = {
            **Settling(tol=self.tol, norm=self.norm).attrs(),
            "method": self.method,
            "dtype": self.dtype,
            "steps": self.steps,
            "settling_levels": f"tol*10**j, j=-{settling.BELOW_TOL}..{settling.LEVELS_ABOVE - 1}",
            "settling_extrapolation": (
                "Aitken delta-squared over the exit times of the ladder levels above "
                f"{settling.FLOOR_MARGIN:g} x floor exited within the phase interval of the final descent of "
                "the first settling (first period end within tol), power-law interpolation within the step; "
                "where no two Aitken estimates agree and the law knows its tail exponent, from the deepest "
                f"two levels above {settling.KNOWN_FLOOR_MARGIN:g} x floor in the arrival phase"
            ),
        }
        if self.method_detail:
            attrs["method_detail"] = self.method_detail
        if self.method_choice:
            attrs["method_choice"] = self.method_choice
        if self.steps_per_half_period is not None:
            attrs["steps_per_half_period"] = self.steps_per_half_period
        attrs.update(start_time_attrs(self.t0))
        attrs["practical_factor"] = PRACTICAL_FACTOR
        attrs.update(self.implementation_attrs)
        dt = np.unique(self.dt)
        if dt.size == 1:
            attrs["dt"] = float(dt[0])
        weights = np.unique(self.norm_weights.reshape(-1, self.norm_weights.shape[-1]), axis=0)
        if self.norm == "homogeneous" and weights.shape[0] == 1:
            attrs["norm_weights"] = weights[0].tolist()
        return attrs

    def to_dict(self) -> dict:
        """Every field and setting by name, the registered fields included."""
        kept = (f.name for f in dataclasses.fields(self) if f.name not in ("extensions", "implementation_attrs"))
        out = {name: getattr(self, name) for name in kept}
        return {**out, **self.extensions}

    def status_counts(self) -> dict:
        return {s.name.lower(): int(np.sum(self.status == s)) for s in Status}

    def with_registered_fields(self, x0):
        """This result with the value of every registered field (``stabjax.schema.register_field``).

        Args:
            x0: the (N, n) initial states it was simulated from.

        Returns:
            A new result whose ``extensions`` (and attributes) hold them.
        """
        registered = schema.registered_fields()
        if not registered:
            return self
        extensions = dict(self.extensions)
        for f in registered:
            value = np.asarray(f.value(self, np.asarray(x0)))
            expected = tuple(self.batch_shape) + (np.shape(x0)[0],)
            if value.shape != expected:
                raise ValueError(f"field {f.name}: value(result, x0) has shape {value.shape}, expected {expected}")
            extensions[f.name] = value.astype(f.dtype)
        return dataclasses.replace(self, extensions=extensions)


_SETTINGS = (
    ("tol", float),
    ("norm", str),
    ("norm_weights", np.ndarray),
    ("dt", np.ndarray),
    ("method", str),
    ("t1", np.ndarray),
    ("dtype", str),
    ("steps", int),
    ("steps_per_half_period", int | None),
    ("batch_shape", tuple),
    ("t0", float, dataclasses.field(default=0.0)),  # start time; settling times are durations from it
    ("method_detail", str, dataclasses.field(default="")),  # what the method does beyond its name
    ("method_choice", str, dataclasses.field(default="")),  # method="auto": what the law chose and why
    ("implementation_attrs", dict, dataclasses.field(default_factory=dict)),  # Implementation.attrs()
    ("extensions", dict, dataclasses.field(default_factory=dict)),  # registered fields by name
)

SimulationResult = dataclasses.make_dataclass(
    "SimulationResult",
    [
        (f.name, np.ndarray) if f.group == "always" else (f.name, np.ndarray | None, dataclasses.field(default=None))
        for f in schema.builtin_result_fields()
    ]
    + list(_SETTINGS),
    bases=(_ResultMethods,),
    frozen=True,
    kw_only=True,
    namespace={
        "__doc__": """Per-trajectory settling metrics and the numerical settings they rest on.

    Its per-trajectory fields are those of ``stabjax.schema`` (groups "always" and "certification";
    certification's are ``None`` when it is off); fields registered there are attributes too (held in
    ``extensions``). Arrays have shape ``batch_shape + (N,)`` (``final_state``: ``batch_shape + (N, n)``),
    where ``batch_shape`` is the broadcast shape of the law's (and system's) parameters.

    ``settling_time`` is the arrival at the origin, extrapolated within the phase interval of
    the final descent of the first settling (``simulation.metrics``); ``settling_time_at_tol``
    the time after which the trajectory stays within tol until t1; ``reexcited`` (int8) marks
    trajectories that left the tol ball after their first settling, ``tail_spans_switch``
    (int8) those whose tail could not be extrapolated within one phase interval, ``dwell_levels``
    (int8, not stored in sweeps) how many ladder levels a periodic law's trajectory left a period or
    more before its final descent (certification compares it at h and h/2). Constructed with keyword
    arguments only.
    """
    },
)
SimulationResult.__module__ = __name__  # pickles by name


class Trajectory(NamedTuple):
    """Saved states and controls: ``t`` (K,), ``x`` (N, K, n), ``u`` (N, K, m), ``phase`` (K,)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    phase: np.ndarray
    dt: float
    method: str
