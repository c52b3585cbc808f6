"""The per-trajectory fields a sweep's plan records: its selection from the field table (``stabjax.schema``)."""

from __future__ import annotations

from ... import schema


def fields_of(plan) -> tuple:
    """Every per-trajectory field a plan's output holds: the simulated ones, then ``refinement_level``
    (refined grids) and ``sampled`` (sequential sampling), registered fields included."""
    spec = plan.spec
    return schema.chunk_fields(
        certify=spec.integration.certification is not None,
        sampling=bool(spec.basin_halfwidth),
        refinement=bool(spec.initial_conditions.refine),
    )


def simulated_fields(plan) -> tuple:
    """The fields each batch's simulation returns (certification's when it is on)."""
    return schema.simulated_fields(plan.spec.integration.certification is not None)
