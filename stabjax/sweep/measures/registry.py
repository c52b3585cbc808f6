"""The measures a sweep writes: the built-in ones, then those registered with :func:`register_measure`."""

from __future__ import annotations

from ... import schema
from .base import Measure
from .counts import BOUNDARY_FRACTION, IN_TOL_FRACTION, BasinFraction, CertifiedFraction, SampledCount, SettledByHorizon
from .loop import LOOP_QUANTILES
from .quantiles import SettlingTimeQuantiles

#: dataset variables that are neither fields nor measure outputs (a measure output may not take them)
OTHER_VARIABLES = frozenset(("initial_state", "n_simulated", "settled_by_horizon", "theory_holds", "direction_vector"))

_BUILTIN = (
    BasinFraction(),
    IN_TOL_FRACTION,
    BOUNDARY_FRACTION,
    SettledByHorizon(),
    CertifiedFraction(),
    SampledCount(),
    SettlingTimeQuantiles(),
    *LOOP_QUANTILES,  # where the sweep has the loop's metrics (stabjax.schema)
)
_REGISTERED: list = []


def all_measures() -> tuple:
    """Every measure, built-in then registered."""
    return _BUILTIN + tuple(_REGISTERED)


def register_measure(measure: Measure) -> Measure:
    """Add ``measure`` to every sweep that has the fields it reads.

    Args:
        measure: a :class:`~stabjax.sweep.measures.Measure` instance.

    Returns:
        ``measure``. An output name that another measure, a field or a dataset variable has raises
        ``ValueError``.
    """
    if not isinstance(measure, Measure) or not measure.outputs:
        raise ValueError(f"measure: a Measure instance with outputs, got {measure!r}")
    taken = {o.name for m in all_measures() for o in m.outputs} | {f.name for f in schema.fields()} | OTHER_VARIABLES
    for output in measure.outputs:
        if output.name in taken or output.name.startswith("condition_") or output.name.endswith("_worst_t0"):
            raise ValueError(f"outputs: {output.name!r} is already a dataset variable")
    unknown = [name for name in measure.reads + measure.optional_reads if name not in {f.name for f in schema.fields()}]
    if unknown:
        raise ValueError(f"reads: {unknown} are not fields (stabjax.schema)")
    _REGISTERED.append(measure)
    return measure


def unregister_measure(measure: Measure) -> None:
    """Remove a measure added by :func:`register_measure`."""
    if not any(m is measure for m in _REGISTERED):
        raise ValueError(f"measure: {measure!r} is not registered")
    _REGISTERED[:] = [m for m in _REGISTERED if m is not measure]


def measures_for(spec, fields) -> tuple:
    """The measures a sweep of ``spec`` with per-trajectory ``fields`` writes, in order."""
    return tuple(m for m in all_measures() if m.applies(spec, fields))
