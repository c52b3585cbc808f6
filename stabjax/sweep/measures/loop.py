"""Per-point quantiles of the implemented loop's metrics: ultimate bound, practical settling time, control cost.

Each is an :class:`~stabjax.sweep.measures.quantiles.OrderStatisticQuantiles` over the trajectories
that did not diverge and have a finite value (and, with sequential sampling, were sampled): the
order statistics and their distribution-free 95% intervals of the settling-time quantiles, on the
``quantile`` dimension. Every dataset has them, with an implementation or without.
"""

from __future__ import annotations

import numpy as np

from ...settling import Status
from .base import Output
from .quantiles import OrderStatisticQuantiles

#: which trajectories a loop metric's quantiles count (the ``counts`` attribute)
COUNTED = "trajectories that did not diverge, with a finite value (sequential sampling: the sampled ones)"

#: field -> (units, what it is): the metrics of the implemented loop (``stabjax.schema``)
LOOP_METRICS = {
    "ultimate_bound": ("1", "ultimate bound (peak settling norm over the final window)"),
    "practical_settling_time": ("s", "practical settling time (entry for good into the practical ball)"),
    "peak_control": ("1", "peak control max |u| (after saturation, before the disturbance)"),
    "control_effort": ("1", "control effort, the integral of |u|^2 dt"),
    "control_variation": ("1", "control total variation, sum of |u_(k+1) - u_k|_1"),
}


class FieldQuantiles(OrderStatisticQuantiles):
    """Quantiles of one loop metric with their intervals (module docstring).

    Attributes:
        metric: the per-trajectory field (a key of :data:`LOOP_METRICS`).
        units: its units.
        what: what it is, for the long names.
    """

    metric: str
    units: str
    what: str

    @property
    def value_field(self):
        return self.metric

    @property
    def outputs(self):
        name, dims = self.value_field, ("quantile",)
        interval = "distribution-free 95% confidence interval (order statistics; NaN: too few trajectories)"
        return (
            Output(f"{name}_quantile", self.units, f"{self.what}: quantile over the trajectories", dims),
            Output(f"{name}_quantile_lower", self.units, f"{self.what}: quantile, lower end of its {interval}", dims),
            Output(f"{name}_quantile_upper", self.units, f"{self.what}: quantile, upper end of its {interval}", dims),
        )

    @property
    def reads(self):
        return (self.value_field, "status")

    optional_reads = ("sampled",)

    def attrs(self, output, plan):
        return {**super().attrs(output, plan), "counts": COUNTED}

    def counted(self, block):
        status = np.asarray(block["status"])
        values = np.asarray(block[self.value_field], float)
        counted = np.isfinite(values) & (status >= 0) & (status != Status.DIVERGED)
        if "sampled" in block:
            counted &= np.asarray(block["sampled"]).astype(bool)
        return counted


#: the built-in loop-metric quantiles, one per field of :data:`LOOP_METRICS`
LOOP_QUANTILES = tuple(FieldQuantiles(name, units, what) for name, (units, what) in LOOP_METRICS.items())
