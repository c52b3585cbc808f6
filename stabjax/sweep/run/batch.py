"""One batch's run: its parameter points and states, padded to one compiled shape, simulated."""

from __future__ import annotations

import numpy as np

from ... import schema
from ...laws import LAWS
from ..plan.fields import simulated_fields
from ..plan.layout import batch_values, pad_rows
from ..plan.sweep_plan import SweepPlan, static_options
from ..sampling.strategy import Batch
from ..spec.sweep_spec import build_system


def run_batch(plan: SweepPlan, batch: Batch, simulate) -> dict:
    """Simulate one batch.

    With swept start times or implementation numbers the batch's points are run in one call per
    value (each is static in a compiled call: the step at which the run starts, the steps per sample),
    each padded to the most points that value has in the sweep (at most the batch's shape), not to the
    batch's shape: the other values' rows would be simulated as padding (8 times the work with 8 t0s).

    Args:
        plan: the sweep's plan.
        batch: what to simulate (a chunk, a refinement level, a batch of sampled states).
        simulate: the simulator (``stabjax.simulate`` or a stand-in with its signature).

    Returns:
        The stored result fields (``stabjax.schema.encode``), shape (points, states), unpadded.
    """
    law_plan = plan.laws[batch.law]
    points = np.arange(batch.points.start, batch.points.stop)
    states = batch.states if batch.states is not None else plan.initial_conditions.rows(batch.ics.start, batch.ics.stop)
    groups = static_options(law_plan, points)
    if len(groups) == 1:
        return _run_points(plan, batch, points, states, simulate, groups[0][0], batch.point_block)
    everywhere = static_options(law_plan, np.arange(law_plan.n_points))
    blocks = [(extra, min(batch.point_block, int(mask.sum()))) for extra, mask in everywhere]
    parts = []
    for extra, mask in groups:
        block = next(size for values, size in blocks if values == extra)  # the same for every batch
        parts.append((mask, _run_points(plan, batch, points[mask], states, simulate, extra, block)))
    out = {}
    for name in parts[0][1]:
        value = np.empty((len(points), len(states)), dtype=schema.dtype_of(name))
        for mask, arrays in parts:
            value[mask] = arrays[name]
        out[name] = value
    return out


def _run_points(plan, batch, points, states, simulate, extra, point_block) -> dict:
    spec = plan.spec
    law_plan = plan.laws[batch.law]
    law_class = LAWS[law_plan.name]
    params = {p: batch_values(law_class, p, v[points], point_block) for p, v in law_plan.values.items()}
    law = law_class(**params)
    x0 = pad_rows(states, batch.state_block)
    system = build_system(spec, law_plan.name)
    options = plan.simulate_kwargs(**extra)
    if options.get("implementation") is not None:
        # the noise of a state follows its index in the sweep, not its row in this (padded) batch
        options["state_index"] = pad_rows(batch.state_indices(), batch.state_block)
    if batch.states is None and options.get("certification") is not None:
        # a sample is of the sweep's states, by index, not of this batch's (padded) rows
        options["certification"] = options["certification"].for_states(batch.ics.start, plan.initial_conditions.count)
    result = simulate(system, law, x0, **options)
    out = {}
    for name in simulated_fields(plan):
        try:
            value = np.asarray(getattr(result, name))
        except AttributeError:
            raise RuntimeError(f"stabjax.simulate returned no field {name!r} (see docs/DESIGN.md)") from None
        if value.size != point_block * batch.state_block:  # every parameter a scalar: one point's rows
            value = np.broadcast_to(value.reshape(batch.state_block), (point_block, batch.state_block))
        out[name] = value.reshape(point_block, batch.state_block)[: len(points), : len(states)]
    return schema.encode(out)
