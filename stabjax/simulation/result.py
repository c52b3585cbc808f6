"""Result types: per-trajectory settling metrics (:class:`SimulationResult`) and saved trajectories."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from .. import settling
from ..options import Settling, start_time_attrs
from ..status import Status


@dataclasses.dataclass(frozen=True)
class SimulationResult:
    """Per-trajectory settling metrics and the numerical settings they rest on.

    Arrays have shape ``batch_shape + (N,)`` (``final_state``: ``batch_shape + (N, n)``),
    where ``batch_shape`` is the broadcast shape of the law's (and system's) parameters.

    ``settling_time`` is the arrival at the origin, extrapolated within the phase interval of
    the final descent of the first settling (``simulation.metrics``); ``settling_time_at_tol``
    the time after which the trajectory stays within tol until t1; ``reexcited`` (int8) marks
    trajectories that left the tol ball after their first settling, ``tail_spans_switch``
    (int8) those whose tail could not be extrapolated within one phase interval.
    """

    settling_time: np.ndarray
    settling_time_error: np.ndarray
    settling_time_at_tol: np.ndarray
    converged: np.ndarray
    status: np.ndarray
    final_state: np.ndarray
    final_norm: np.ndarray
    max_norm: np.ndarray
    floor: np.ndarray
    reexcited: np.ndarray
    tail_spans_switch: np.ndarray
    certified: np.ndarray | None
    settling_time_refined: np.ndarray | None
    status_refined: np.ndarray | None
    floor_refined: np.ndarray | None
    tol: float
    norm: str
    norm_weights: np.ndarray
    dt: np.ndarray
    method: str
    t1: np.ndarray
    dtype: str
    steps: int
    steps_per_half_period: int | None
    batch_shape: tuple
    t0: float = 0.0  # start time; settling times are durations from it
    method_detail: str = ""  # what the method does beyond its name (the semi-implicit solver)

    def attrs(self) -> dict:
        """The numerical settings, as flat attributes for a labelled results file."""
        attrs = {
            **Settling(tol=self.tol, norm=self.norm).attrs(),
            "method": self.method,
            "dtype": self.dtype,
            "steps": self.steps,
            "settling_levels": f"tol*10**j, j=-{settling.BELOW_TOL}..{settling.LEVELS_ABOVE - 1}",
            "settling_extrapolation": (
                "Aitken delta-squared over the exit times of the ladder levels above "
                f"{settling.FLOOR_MARGIN:g} x floor exited within the phase interval of the final descent of "
                "the first settling (first period end within tol), power-law interpolation within the step; "
                "where no two Aitken estimates agree and the law knows its tail exponent, from the deepest "
                f"two levels above {settling.KNOWN_FLOOR_MARGIN:g} x floor in the arrival phase"
            ),
        }
        if self.method_detail:
            attrs["method_detail"] = self.method_detail
        if self.steps_per_half_period is not None:
            attrs["steps_per_half_period"] = self.steps_per_half_period
        attrs.update(start_time_attrs(self.t0))
        dt = np.unique(self.dt)
        if dt.size == 1:
            attrs["dt"] = float(dt[0])
        weights = np.unique(self.norm_weights.reshape(-1, self.norm_weights.shape[-1]), axis=0)
        if self.norm == "homogeneous" and weights.shape[0] == 1:
            attrs["norm_weights"] = weights[0].tolist()
        return attrs

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def status_counts(self) -> dict:
        return {s.name.lower(): int(np.sum(self.status == s)) for s in Status}


class Trajectory(NamedTuple):
    """Saved states and controls: ``t`` (K,), ``x`` (N, K, n), ``u`` (N, K, m), ``phase`` (K,)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    phase: np.ndarray
    dt: float
    method: str
