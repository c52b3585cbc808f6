"""The per-trajectory fields a sweep records, and their stored dtypes."""

from __future__ import annotations

import numpy as np

#: per-trajectory result fields copied from ``SimulationResult``
FIELDS = (
    "settling_time",
    "settling_time_error",
    "settling_time_at_tol",
    "converged",
    "status",
    "max_norm",
    "final_norm",
    "floor",
    "reexcited",
    "tail_spans_switch",
)
#: extra fields when certification is on
CERTIFY_FIELDS = ("certified", "settling_time_refined", "status_refined", "floor_refined")


def encode_fields(arrays: dict) -> dict:
    """The stored form of a chunk's fields: their dtypes, and -1 for "not checked" in the
    certification fields (the trajectories that were not sampled have no refined time)."""
    arrays = dict(arrays)
    if "settling_time_refined" in arrays:
        unchecked = np.isnan(arrays["settling_time_refined"])
        for name in ("certified", "status_refined"):
            arrays[name] = np.where(unchecked, -1, arrays[name])
    return {name: np.asarray(value).astype(dtype_of(name)) for name, value in arrays.items()}


def dtype_of(name):
    return (
        np.int8
        if name
        in (
            "converged",
            "status",
            "certified",
            "status_refined",
            "reexcited",
            "tail_spans_switch",
            "refinement_level",
            "sampled",
        )
        else np.float64
    )


def fields_of(plan) -> tuple:
    """Every per-trajectory field a plan's output holds: the simulated ones, then ``refinement_level``
    (refined grids) and ``sampled`` (sequential sampling)."""
    refined = ("refinement_level",) if plan.spec.initial_conditions.refine else ()
    sampled = ("sampled",) if plan.spec.basin_halfwidth else ()
    return simulated_fields(plan) + refined + sampled


def simulated_fields(plan) -> tuple:
    """The fields each batch's simulation returns (certification's when it is on)."""
    return FIELDS + (CERTIFY_FIELDS if plan.spec.integration.certification is not None else ())
