"""Every parameter point × every initial condition, in the plan's chunks: one batch per chunk."""

from __future__ import annotations

from ..plan.sweep_plan import Chunk, SweepPlan
from .strategy import Batch, SamplingStrategy, Unit


class UniformChunks(SamplingStrategy):
    """The plan's chunks, each one batch (its points padded to the plan's point block)."""

    def units(self, plan: SweepPlan):
        for chunk in plan.chunks:
            yield _chunk_unit(plan, chunk)

    def tasks(self, plan: SweepPlan) -> tuple[int, str]:
        return len(plan.chunks), "one per chunk"


def _chunk_unit(plan: SweepPlan, chunk: Chunk) -> Unit:
    law_plan = plan.laws[chunk.law]
    arrays = yield Batch(
        chunk.name,
        chunk.identity,
        chunk.law,
        chunk.points,
        point_block=min(plan.point_block, law_plan.n_points),
        state_block=plan.ic_block,
        ics=chunk.ics,
    )
    return chunk, arrays
