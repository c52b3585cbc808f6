"""The per-trajectory fields: one table, from which everything that holds one value per trajectory is built.

Each :class:`Field` says what one per-trajectory value is (name, dtype, units, long name, the value a
trajectory without one holds, status flags) and where it comes from. From this table are built:

- :class:`~stabjax.simulation.metrics.Metrics`, the jitted batch's output (``in_batch`` fields);
- :class:`~stabjax.simulation.SimulationResult` (every field but the sweep strategies' own);
- a sweep's chunks (:func:`chunk_fields`, :func:`dtype_of`, :func:`encode`) and its NetCDF and Zarr
  variables with their attributes (:meth:`Field.attrs`).

A field of one's own is declared with :func:`register_field`: its ``value(result, x0)`` is computed from
the other fields of a :class:`~stabjax.simulation.SimulationResult` and the initial states after the
compiled batch (which it leaves unchanged), and it then appears in ``SimulationResult``, in sweep
chunks and in both output formats (``docs/DATASET.md``).
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import numpy as np

from .implementation import BINS_PER_OCTAVE, PRACTICAL_FACTOR
from .settling import CLEAR_MARGIN, DESCENT_SHARE, ORDER_SHARE, RATIO_CEILING, STATUS_MEANINGS, Status

#: when a field is part of a sweep's chunks: always, with certification on, with sequential sampling
#: (``measures.basin_halfwidth``), with adaptive refinement (``initial_conditions.refine``)
GROUPS = ("always", "certification", "sampling", "refinement")
#: the dtypes a field may have
DTYPES = ("float64", "int8", "int64")
#: the certification field that is NaN where a trajectory was not checked at dt/2
CHECKED_BY = "settling_time_refined"
#: names a registered field may not take: the settings of a ``SimulationResult`` and the dataset's own
RESERVED = frozenset(
    (
        "tol",
        "norm",
        "norm_weights",
        "dt",
        "method",
        "t1",
        "dtype",
        "steps",
        "steps_per_half_period",
        "batch_shape",
        "t0",
        "method_detail",
        "extensions",
        "initial_state",
        "n_simulated",
    )
)


class Field(eqx.Module):
    """One per-trajectory value.

    Attributes:
        name: the attribute of ``SimulationResult`` and the dataset variable.
        dtype: ``"float64"``, ``"int8"`` or ``"int64"``: its dtype in sweep chunks and files.
        units: CF ``units`` attribute.
        long_name: CF ``long_name`` attribute.
        group: when it is in a sweep's chunks (:data:`GROUPS`).
        fill_value: the value of a trajectory that has none (a state sequential sampling did not run,
            a trajectory certification did not check). It is not written as ``_FillValue``.
        in_batch: computed by the compiled batch (a field of ``Metrics``).
        stored: a variable of a sweep's dataset (``final_state``, one per state component, is not).
        flags: a status code (``Status``): ``flag_values`` and ``flag_meanings`` attributes.
        value: for a registered field, ``value(result, x0)`` -> array of ``result.batch_shape + (N,)``,
            computed after the batch from the other fields and the (N, n) initial states.
    """

    name: str
    dtype: str
    units: str
    long_name: str
    group: str = "always"
    fill_value: float = float("nan")
    in_batch: bool = False
    stored: bool = True
    flags: bool = False
    value: Callable | None = None

    def __check_init__(self):
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            raise ValueError(f"name: a Python identifier, got {self.name!r}")
        if self.dtype not in DTYPES:
            raise ValueError(f"dtype: one of {DTYPES}, got {self.dtype!r} (field {self.name})")
        if self.group not in GROUPS:
            raise ValueError(f"group: one of {GROUPS}, got {self.group!r} (field {self.name})")
        if not isinstance(self.units, str) or not isinstance(self.long_name, str) or not self.long_name:
            raise ValueError(f"units, long_name: strings, the long name not empty (field {self.name})")
        if self.value is not None and not callable(self.value):
            raise ValueError(f"value: a callable value(result, x0), got {self.value!r} (field {self.name})")
        if np.dtype(self.dtype).kind == "i" and not float(self.fill_value).is_integer():
            raise ValueError(
                f"fill_value: an integer for dtype {self.dtype}, got {self.fill_value} (field {self.name})"
            )

    @property
    def numpy_dtype(self) -> np.dtype:
        return np.dtype(self.dtype)

    def attrs(self) -> dict:
        """The variable's attributes in a results file."""
        attrs = {"units": self.units, "long_name": self.long_name}
        if self.flags:
            attrs.update(
                flag_values=np.array([int(s) for s in Status], dtype=self.dtype), flag_meanings=STATUS_MEANINGS
            )
        return attrs

    def fill(self, shape) -> np.ndarray:
        """An array of ``fill_value`` in the field's dtype."""
        return np.full(shape, self.fill_value, dtype=self.dtype)


_BUILTIN = (
    Field(
        "settling_time",
        "float64",
        "s",
        "settling time: first arrival at the origin, extrapolated to tolerance 0 within the "
        "phase interval of the final descent (inf when not settled)",
        in_batch=True,
    ),
    Field("settling_time_error", "float64", "s", "error estimate of the settling time", in_batch=True),
    Field(
        "settling_time_at_tol",
        "float64",
        "s",
        "last exit time from the tolerance ball: settled from then until the horizon",
        in_batch=True,
    ),
    Field(
        "settling_time_lower",
        "float64",
        "s",
        "lower end of an interval that contains the true arrival time: t - error (SETTLED), the smaller "
        "candidate less its bar (BOUNDARY), the entry into tol for good (IN_TOL); NaN elsewhere",
    ),
    Field(
        "settling_time_upper",
        "float64",
        "s",
        "upper end of that interval: t + error (SETTLED), the larger candidate plus its bar (BOUNDARY); "
        "NaN elsewhere (IN_TOL: not arrived by the horizon)",
    ),
    Field(
        "floor_ratio",
        "float64",
        "1",
        "floor at dt/2 over floor at dt, the step's-floor test of a trajectory inside tol at the horizon "
        f"whose floor is above {CLEAR_MARGIN:g} tol (NaN: not needed): above min({RATIO_CEILING:g}, "
        f"(2^(1/kappa))^{ORDER_SHARE:g}), kappa the slowest phase's degree, the floor is not the step's: in_tol "
        "(unless final_norm_ratio is below it)",
    ),
    Field(
        "final_norm_ratio",
        "float64",
        "1",
        "settling norm at the horizon at dt/2 over that at dt, measured where the floor did not shrink and "
        f"the norm at the horizon is below {DESCENT_SHARE:g} floor (the descent went on inside the final "
        "window; NaN: not measured); at most the floor-ratio threshold: arrived on the step's floor",
    ),
    Field(
        "converged",
        "int8",
        "1",
        "arrived at the origin by the horizon (status settled or boundary; in_tol is not)",
        fill_value=0,
    ),
    Field("status", "int8", "1", "trajectory status", fill_value=-1, in_batch=True, flags=True),
    Field("final_state", "float64", "1", "state x(t1) at the horizon", in_batch=True, stored=False),
    Field("max_norm", "float64", "1", "peak settling norm (attribute norm) along the trajectory", in_batch=True),
    Field("final_norm", "float64", "1", "settling norm (attribute norm) of x(t1) at the horizon", in_batch=True),
    Field(
        "floor",
        "float64",
        "1",
        "chattering floor: peak settling norm over the second half of the last phase interval, or of its "
        "part after the last switch when t0 is inside one (last 10% of the horizon: autonomous laws)",
        in_batch=True,
    ),
    Field(
        "reexcited",
        "int8",
        "1",
        "left the tolerance ball again after the first settling (1) or not (0)",
        fill_value=0,
        in_batch=True,
    ),
    Field(
        "tail_spans_switch",
        "int8",
        "1",
        "the final descent could not be extrapolated within one phase interval (1): "
        "time placed at the arrival phase or the latest exit, error bar to match",
        fill_value=0,
        in_batch=True,
    ),
    Field(
        "dwell_levels",
        "int8",
        "1",
        "ladder levels a periodic law's trajectory left for good a period or more before its final "
        "descent (a plateau it dwelt on across a switch; 0: none, not arrived, or an autonomous law)",
        fill_value=0,
        in_batch=True,
        stored=False,
    ),
    Field(
        "ultimate_bound",
        "float64",
        "1",
        "peak settling norm over the final window (the last period; autonomous laws: the last 10% of the "
        "horizon, at least 10 samples): the size of the cycle the loop ends in",
        in_batch=True,
    ),
    Field(
        "practical_settling_time",
        "float64",
        "s",
        f"entry for good into {PRACTICAL_FACTOR:g} x ultimate_bound (to the step, the level within a factor "
        f"2^(1/{BINS_PER_OCTAVE}) above it)",
        in_batch=True,
    ),
    Field(
        "peak_control",
        "float64",
        "1",
        "max over time and inputs of |u| as the controller applies it (after saturation, before the disturbance)",
        in_batch=True,
    ),
    Field("control_effort", "float64", "1", "integral of |u|^2 dt (|u| Euclidean over the inputs)", in_batch=True),
    Field(
        "control_variation",
        "float64",
        "1",
        "total variation of u: sum over steps of |u(t_k+1) - u(t_k)|_1 (the chattering measure)",
        in_batch=True,
    ),
    Field(
        "certified",
        "int8",
        "1",
        "classification and settling time survive halving the step (-1: not checked)",
        group="certification",
        fill_value=-1,
    ),
    Field(
        "settling_time_refined", "float64", "s", "settling time at half the step (NaN: not checked)", "certification"
    ),
    Field(
        "status_refined",
        "int8",
        "1",
        "trajectory status at half the step (-1: not checked)",
        group="certification",
        fill_value=-1,
        flags=True,
    ),
    Field(
        "floor_refined",
        "float64",
        "1",
        "chattering floor at half the step (NaN: not checked): a floor that does not shrink "
        "at dt/2 is the law's residual, not the step's",
        group="certification",
    ),
    Field(
        "certify_level",
        "int8",
        "1",
        "certified by the pair of runs at dt/2**(L-1) and dt/2**L: L (0: checked, agreed at no level; "
        "-1: not checked); the refined fields and the settling time come from that pair",
        group="certification",
        fill_value=-1,
    ),
    Field(
        "settling_time_alternative",
        "float64",
        "s",
        "BOUNDARY: the other candidate arrival time (the finer run of the finest pair, whose settling "
        "period differs, or its time a period earlier where its plateau still moves; NaN elsewhere)",
        group="certification",
    ),
    Field(
        "certify_cause",
        "int8",
        "1",
        "why certification failed at the finest pair: 0 certified, 1 status differs, 2 settling period flips, "
        "3 finer time outside the coarser interval, 4 error bar wider than 10 % and the step allowance, "
        "5 plateau before the arrival moves with the step (-1: not checked)",
        group="certification",
        fill_value=-1,
    ),
    Field(
        "refinement_level",
        "int8",
        "1",
        "refinement level whose simulated cell centre this cell's values come from "
        "(0: the coarse grid; refine: the effective resolution)",
        group="refinement",
        fill_value=0,
    ),
    Field(
        "sampled",
        "int8",
        "1",
        "this parameter point ran this state (1) or stopped sampling before it (0; its other "
        "fields then hold status -1, NaN times)",
        group="sampling",
        fill_value=0,
    ),
)

_TABLE: dict[str, Field] = {field.name: field for field in _BUILTIN}


def register_field(field: Field) -> Field:
    """Add a per-trajectory field computed after the batch (``field.value`` required).

    Args:
        field: a :class:`Field` with ``value(result, x0)``, group ``"always"``, not ``in_batch``.

    Returns:
        ``field``. A name already in the table, or one of :data:`RESERVED`, raises ``ValueError``.
    """
    if field.value is None or field.in_batch or field.group != "always" or not field.stored:
        raise ValueError(f"field {field.name}: a registered field has a value(result, x0), group 'always', is stored")
    if field.name in _TABLE or field.name in RESERVED:
        raise ValueError(f"name: {field.name!r} is already a field or a reserved name")
    _TABLE[field.name] = field
    return field


def unregister_field(name: str) -> None:
    """Remove a field added by :func:`register_field` (the built-in ones stay)."""
    if name not in _TABLE or _TABLE[name].value is None:
        raise ValueError(f"name: {name!r} is not a registered field")
    del _TABLE[name]


def fields() -> tuple[Field, ...]:
    """Every field, built-in then registered, in table order."""
    return tuple(_TABLE.values())


def field(name: str) -> Field:
    """The field called ``name`` (``KeyError`` when there is none)."""
    return _TABLE[name]


def batch_fields() -> tuple[Field, ...]:
    """The fields the compiled batch computes (``Metrics``)."""
    return tuple(f for f in _TABLE.values() if f.in_batch)


def builtin_result_fields() -> tuple[Field, ...]:
    """The built-in fields of a ``SimulationResult``: all but the sweep strategies' own."""
    return tuple(f for f in _BUILTIN if f.group in ("always", "certification"))


def registered_fields() -> tuple[Field, ...]:
    return tuple(f for f in _TABLE.values() if f.value is not None)


def chunk_fields(certify=False, sampling=False, refinement=False) -> tuple[str, ...]:
    """Names of the fields a sweep's chunks (and its dataset) hold, in table order.

    Args:
        certify: certification is on.
        sampling: sequential sampling (``measures.basin_halfwidth``).
        refinement: adaptive refinement (``initial_conditions.refine``).
    """
    groups = {"always": True, "certification": bool(certify), "sampling": bool(sampling)}
    groups["refinement"] = bool(refinement)
    return tuple(f.name for f in _TABLE.values() if f.stored and groups[f.group])


def simulated_fields(certify=False) -> tuple[str, ...]:
    """Names of the chunk fields one ``simulate`` call gives (the sweep strategies add their own)."""
    return chunk_fields(certify=certify)


def dtype_of(name: str) -> np.dtype:
    """The stored dtype of field ``name``."""
    return _TABLE[name].numpy_dtype


def encode(arrays: dict) -> dict:
    """The stored form of a chunk's fields: their dtypes, and the fill value of the integer
    certification fields where the trajectory was not checked (its refined time is NaN).

    Args:
        arrays: field name -> array.

    Returns:
        A new dict, same names, each array in its field's dtype.
    """
    arrays = dict(arrays)
    if CHECKED_BY in arrays:
        unchecked = np.isnan(arrays[CHECKED_BY])
        for name, value in arrays.items():
            f = _TABLE[name]
            if f.group == "certification" and f.numpy_dtype.kind == "i":
                arrays[name] = np.where(unchecked, int(f.fill_value), value)
    return {name: np.asarray(value).astype(dtype_of(name)) for name, value in arrays.items()}
