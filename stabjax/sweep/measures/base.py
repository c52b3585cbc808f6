"""The measure interface: a per-parameter-point statistic of the per-trajectory fields, in the optax shape.

A :class:`Measure` declares, like an xclim indicator, what it writes (:class:`Output`: name, units, long
name, the dimensions it adds) and which per-trajectory fields it reads, and computes in three steps:
``state = init(context)``, ``state = update(state, block)`` for every block, ``finalize(state)``. A block
holds the fields it reads for the context's parameter points and some of their initial conditions,
arrays of shape (points, initial conditions). The in-memory (NetCDF) path gives every initial condition
in one block, the Zarr store reads them in as many blocks as its memory budget needs: both run the same
code, so they cannot disagree. A measure that needs several passes over the blocks (exact quantiles of a
stream, ``quantiles``) says so in ``passes`` and moves its state on between them with ``next_pass``.
"""

from __future__ import annotations

import abc

import equinox as eqx
import numpy as np


class Output(eqx.Module):
    """One variable a measure writes, on the parameter dimensions followed by ``dims``.

    Attributes:
        name: the dataset variable.
        units: CF ``units`` attribute.
        long_name: CF ``long_name`` attribute.
        dims: dimensions it adds after the parameter dimensions (each sized by ``Measure.sizes``).
        dtype: ``"float64"`` or ``"int64"``.
    """

    name: str
    units: str
    long_name: str
    dims: tuple = ()
    dtype: str = "float64"

    def __check_init__(self):
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            raise ValueError(f"name: a Python identifier, got {self.name!r}")
        if self.dtype not in ("float64", "int64"):
            raise ValueError(f"dtype: 'float64' or 'int64', got {self.dtype!r} (output {self.name})")
        if not isinstance(self.dims, tuple) or not all(isinstance(d, str) for d in self.dims):
            raise ValueError(f"dims: a tuple of dimension names, got {self.dims!r} (output {self.name})")

    def fill(self, shape) -> np.ndarray:
        """The array a store declares before the measure runs (NaN, or 0 for counts)."""
        return np.full(shape, np.nan if self.dtype == "float64" else 0, dtype=self.dtype)


class Context(eqx.Module):
    """What a measure knows besides its blocks.

    Attributes:
        spec: the sweep's :class:`~stabjax.sweep.Spec`.
        n_points: the parameter points of this evaluation (the blocks' first axis).
        n_ics: initial conditions per point, every block together.
        fields: the per-trajectory fields of the sweep (``schema.chunk_fields``).
        points: per-point arrays (n_points,) of parameter variables (``settled_by_horizon``).
    """

    spec: object
    n_points: int
    n_ics: int
    fields: tuple
    points: dict


class Measure(eqx.Module):
    """A per-parameter-point statistic (module docstring).

    Subclasses set ``outputs`` (a tuple of :class:`Output`), ``reads`` (the fields every block must
    hold) and may set ``optional_reads`` (read when the sweep has them, e.g. ``sampled``) and
    ``passes``; they implement ``init``, ``update`` and ``finalize``.
    """

    outputs = ()
    reads = ()
    optional_reads = ()
    passes = 1

    def applies(self, spec, fields) -> bool:
        """Whether the sweep writes this measure: by default, when it has every field it reads.

        Args:
            spec: the sweep's spec.
            fields: its per-trajectory field names.
        """
        return all(name in fields for name in self.reads)

    def sizes(self, spec) -> dict:
        """The size of each dimension the outputs add (``Output.dims``)."""
        return {}

    def attrs(self, output: Output, plan) -> dict:
        """The attributes of ``output`` in the results file."""
        return {"units": output.units, "long_name": output.long_name}

    @abc.abstractmethod
    def init(self, context: Context):
        """The state before the first block."""

    @abc.abstractmethod
    def update(self, state, block: dict):
        """The state after one block (field name -> (points, initial conditions) array)."""

    def next_pass(self, state):
        """The state at the start of the next pass (measures with ``passes`` > 1)."""
        return state

    @abc.abstractmethod
    def finalize(self, state) -> dict:
        """Output name -> array of shape (points,) + the sizes of its ``dims``."""


def evaluate(measures, context: Context, blocks) -> dict:
    """Run ``measures`` over the blocks that ``blocks(names)`` yields (restartable: once per pass).

    Args:
        measures: the :class:`Measure` instances.
        context: their :class:`Context`.
        blocks: ``blocks(names)`` -> iterable of dicts with those field names.

    Returns:
        Output name -> array of shape (n_points,) + its added dimensions.
    """
    states = [measure.init(context) for measure in measures]
    for number in range(max((m.passes for m in measures), default=0)):
        active = [i for i, m in enumerate(measures) if m.passes > number]
        names = tuple(
            dict.fromkeys(
                name
                for i in active
                for name in measures[i].reads + measures[i].optional_reads
                if name in context.fields
            )
        )
        for block in blocks(names):
            for i in active:
                states[i] = measures[i].update(states[i], block)
        for i in active:
            if number < measures[i].passes - 1:
                states[i] = measures[i].next_pass(states[i])
    out = {}
    for measure, state in zip(measures, states, strict=True):
        out.update(measure.finalize(state))
    return out
