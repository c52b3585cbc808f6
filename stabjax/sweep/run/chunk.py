"""One chunk's run: its points and initial conditions, padded to one compiled shape, simulated."""

from __future__ import annotations

import numpy as np

from ...laws import LAWS
from ..plan.fields import CERTIFY_FIELDS, FIELDS, dtype_of, encode_fields
from ..plan.layout import pad_rows
from ..plan.sweep_plan import Chunk, SweepPlan
from ..spec.sweep_spec import build_system


def run_chunk(plan: SweepPlan, chunk: Chunk, simulate) -> dict:
    """Simulate one chunk; returns the result fields, shape (points, ics), unpadded.

    With swept start times the chunk's points are run in one call per t0 value (t0 is static:
    the step at which the run starts), each padded to the chunk's shape.
    """
    law_plan = plan.laws[chunk.law]
    if law_plan.t0 is None:
        return _run_points(plan, chunk, np.arange(chunk.points.start, chunk.points.stop), simulate, {})
    points = np.arange(chunk.points.start, chunk.points.stop)
    starts = law_plan.t0[points]
    parts = {}
    for t0 in np.unique(starts):
        parts[float(t0)] = _run_points(plan, chunk, points[starts == t0], simulate, {"t0": float(t0)})
    out = {}
    for name in next(iter(parts.values())):
        value = np.empty((len(points), chunk.ics.stop - chunk.ics.start), dtype=dtype_of(name))
        for t0, arrays in parts.items():
            value[starts == t0] = arrays[name]
        out[name] = value
    return out


def _run_points(plan, chunk, points, simulate, extra) -> dict:
    spec = plan.spec
    law_plan = plan.laws[chunk.law]
    point_block = min(plan.point_block, law_plan.n_points)
    params = {p: pad_rows(v[points], point_block) for p, v in law_plan.values.items()}
    law = LAWS[law_plan.name](**params)
    x0 = pad_rows(plan.initial_conditions.rows(chunk.ics.start, chunk.ics.stop), plan.ic_block)
    system = build_system(spec, law_plan.name)
    result = simulate(system, law, x0, **plan.simulate_kwargs(**extra))
    n_points = len(points)
    n_ics = chunk.ics.stop - chunk.ics.start
    fields = FIELDS + (CERTIFY_FIELDS if spec.integration.certification is not None else ())
    out = {}
    for name in fields:
        if not hasattr(result, name):
            raise RuntimeError(f"stabjax.simulate returned no field {name!r} (see docs/DESIGN.md)")
        value = np.asarray(getattr(result, name))
        out[name] = value.reshape(point_block, plan.ic_block)[:n_points, :n_ics]
    return encode_fields(out)
