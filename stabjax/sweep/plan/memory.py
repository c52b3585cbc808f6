"""What a sweep needs in memory: its results held in this process, a chunk while it runs; refused early."""

from __future__ import annotations

import os

import numpy as np

from ... import schema
from ..spec.checker import SpecError

#: bytes per trajectory the in-process runner holds: its result fields (and certification's) as
#: float64, plus the initial state
BYTES_PER_TRAJECTORY = 8 * len(schema.chunk_fields(certify=True))


def _ic_count(ic) -> tuple[int, str]:
    if ic.kind == "grid":
        return int(np.prod(ic.resolution, dtype=np.int64)) * 4**ic.refine, "initial_conditions.resolution"
    if ic.kind in ("box", "ball"):
        return int(ic.count), "initial_conditions.count"
    directions = ic.directions if isinstance(ic.directions, int) else len(ic.directions)
    return int(directions) * len(ic.radii), "initial_conditions.radii"


def _available_memory() -> int:
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


#: bytes per trajectory of a chunk while it runs: the state and up to four RK4 stages, the
#: carried metrics and the settling candidates, as float64, times two for certification's pairs
CHUNK_BYTES_PER_STATE = 8 * 2 * (5 + 4)
CHUNK_BYTES_PER_TRAJECTORY = 8 * 2 * (2 * 4 + 16) + BYTES_PER_TRAJECTORY


def chunk_memory(spec, n_states) -> int:
    """Estimated peak bytes of one chunk while it runs (its arrays, not JAX's own runtime)."""
    return spec.integration.chunk_size * (n_states * CHUNK_BYTES_PER_STATE + CHUNK_BYTES_PER_TRAJECTORY)


def results_memory(spec, law_plans, n_states) -> int:
    """Bytes of a sweep's results held in memory (NetCDF output, ``run_sweep``)."""
    n_ics, _ = _ic_count(spec.initial_conditions)
    n_points = sum(plan.n_points for plan in law_plans)
    return n_points * n_ics * BYTES_PER_TRAJECTORY + n_ics * n_states * 8


def _check_memory(spec, law_plans, n_states, streaming=False) -> None:
    """Refuse, before allocating anything, a sweep that cannot fit in memory (``--check`` too):
    its results when they are kept in memory, a chunk in any case."""
    available = _available_memory()
    n_ics, key = _ic_count(spec.initial_conditions)
    n_points = sum(plan.n_points for plan in law_plans)
    eager = spec.initial_conditions.kind in ("ball", "rays")  # drawn whole (initial_conditions)
    if (not streaming or eager) and (needed := results_memory(spec, law_plans, n_states)) > available // 2:
        advice = (
            "reduce it (balls and rays are drawn whole; a box or grid streams)"
            if eager
            else "write a Zarr output (-o NAME.zarr; library: sweep_to_file(spec, 'NAME.zarr')), which streams "
            "chunk by chunk, or reduce it"
        )
        raise SpecError(
            spec.source,
            key,
            f"a sweep whose results fit in memory: {n_points} parameter points x {n_ics} initial conditions "
            f"need about {needed / 2**30:.1f} GiB, more than half of the {available / 2**30:.1f} GiB "
            f"available; {advice}",
        )
    if (needed := chunk_memory(spec, n_states)) > available // 2:
        raise SpecError(
            spec.source,
            "integration.chunk_size",
            f"a chunk that fits in memory: {spec.integration.chunk_size} trajectories need about "
            f"{needed / 2**30:.1f} GiB, more than half of the {available / 2**30:.1f} GiB available; reduce it",
        )
