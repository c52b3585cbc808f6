"""The sampling strategy a spec asks for."""

from __future__ import annotations

from ..plan.sweep_plan import SweepPlan
from .refine import AdaptiveRefinement
from .sequential import SequentialSampling
from .strategy import SamplingStrategy
from .uniform import UniformChunks


def strategy_for(plan: SweepPlan) -> SamplingStrategy:
    """Sequential sampling (``[measures] basin_halfwidth``), adaptive refinement (``refine = K``),
    else the uniform chunks."""
    if plan.spec.basin_halfwidth:
        return SequentialSampling()
    if plan.spec.initial_conditions.refine:
        return AdaptiveRefinement()
    return UniformChunks()
