"""The measures that count: basin fraction (arrivals) with its Wilson interval, the in-tol share beside it
and the boundary share, share settled by the horizon, certified share, states sampled (one pass each)."""

from __future__ import annotations

import numpy as np

from ...laws import LAWS
from ...settling import Status
from .base import Measure, Output
from .statistics import wilson_interval


def _trials(state, block):
    """Add a block's trials to ``state["trials"]``: its sampled states, or all of them."""
    if "sampled" in block:
        return state["trials"] + np.asarray(block["sampled"]).astype(np.int64).sum(axis=-1)
    return state["trials"]


def _initial_trials(context):
    """Every initial condition, or (sequential sampling) the ones counted block by block."""
    return np.zeros(context.n_points, np.int64) if "sampled" in context.fields else np.int64(context.n_ics)


#: what the arrival measures count (``counts`` attribute of their outputs)
ARRIVALS = "status settled or boundary (arrived at the origin by the horizon); in_tol is counted apart"


class BasinFraction(Measure):
    """Share of the initial conditions (the sampled ones, sequential sampling) that arrive at the origin
    (``converged``: status settled or boundary; in_tol is :class:`InTolFraction`'s)."""

    outputs = (
        Output("basin_fraction", "1", "basin fraction: share of initial conditions that arrive at the origin"),
        Output("basin_fraction_lower", "1", "basin fraction, lower end of the 95% Wilson interval"),
        Output("basin_fraction_upper", "1", "basin fraction, upper end of the 95% Wilson interval"),
    )
    reads = ("converged",)
    optional_reads = ("sampled",)

    def attrs(self, output, plan):
        return {**super().attrs(output, plan), "counts": ARRIVALS}

    def init(self, context):
        return {"successes": np.zeros(context.n_points, np.int64), "trials": _initial_trials(context)}

    def update(self, state, block):
        successes = state["successes"] + np.asarray(block["converged"]).astype(bool).sum(axis=-1)
        return {"successes": successes, "trials": _trials(state, block)}

    def finalize(self, state):
        lower, upper = wilson_interval(state["successes"], state["trials"])
        fraction = state["successes"] / state["trials"]
        return {"basin_fraction": fraction, "basin_fraction_lower": lower, "basin_fraction_upper": upper}


class StatusFraction(Measure):
    """Share of the initial conditions (the sampled ones) whose status is ``status``, with its 95% Wilson interval."""

    status: int = 0
    prefix: str = ""
    meaning: str = ""
    wilson: bool = True

    @property
    def outputs(self):
        main = Output(f"{self.prefix}_fraction", "1", f"share of initial conditions {self.meaning}")
        if not self.wilson:
            return (main,)
        return (
            main,
            Output(
                f"{self.prefix}_fraction_lower", "1", f"{self.prefix} fraction, lower end of the 95% Wilson interval"
            ),
            Output(
                f"{self.prefix}_fraction_upper", "1", f"{self.prefix} fraction, upper end of the 95% Wilson interval"
            ),
        )

    reads = ("status",)
    optional_reads = ("sampled",)

    def attrs(self, output, plan):
        return {**super().attrs(output, plan), "counts": f"status {Status(self.status).name.lower()}"}

    def init(self, context):
        return {"hits": np.zeros(context.n_points, np.int64), "trials": _initial_trials(context)}

    def update(self, state, block):
        hits = state["hits"] + (np.asarray(block["status"]) == self.status).sum(axis=-1)
        return {"hits": hits, "trials": _trials(state, block)}

    def finalize(self, state):
        out = {f"{self.prefix}_fraction": state["hits"] / state["trials"]}
        if self.wilson:
            lower, upper = wilson_interval(state["hits"], state["trials"])
            out.update({f"{self.prefix}_fraction_lower": lower, f"{self.prefix}_fraction_upper": upper})
        return out


#: inside tol at the horizon but not at the origin (beside ``basin_fraction``, which does not count them)
IN_TOL_FRACTION = StatusFraction(
    int(Status.IN_TOL), "in_tol", "inside tol at the horizon but not at the origin (held residual or tail)"
)
#: arrivals whose settling period still flips at the finest step (counted in ``basin_fraction`` too)
BOUNDARY_FRACTION = StatusFraction(
    int(Status.BOUNDARY), "boundary", "that arrive within the step's resolution of a jump of T(x0)", wilson=False
)


class SettledByHorizon(Measure):
    """Share of the initial conditions that converged with a settling time within the horizon its law
    promises (``settled_by_horizon``, a parameter variable)."""

    outputs = (Output("settled_by_horizon_fraction", "1", "share of initial conditions settled by the horizon"),)
    reads = ("converged", "settling_time")
    optional_reads = ("sampled",)

    def attrs(self, output, plan):
        return {
            **super().attrs(output, plan),
            "horizon": horizon_description(plan),
            "counts": f"{ARRIVALS}, with a settling time within the horizon",
        }

    def init(self, context):
        horizon = np.asarray(context.points["settled_by_horizon"], float).reshape(-1, 1)
        return {"settled": np.zeros(context.n_points, np.int64), "trials": _initial_trials(context), "horizon": horizon}

    def update(self, state, block):
        settled = np.asarray(block["converged"]).astype(bool) & (np.asarray(block["settling_time"]) <= state["horizon"])
        return {**state, "settled": state["settled"] + settled.sum(axis=-1), "trials": _trials(state, block)}

    def finalize(self, state):
        return {"settled_by_horizon_fraction": state["settled"] / state["trials"]}


class CertifiedFraction(Measure):
    """Share of the trajectories checked at dt/2 (``certified`` >= 0) that are certified; NaN where none was."""

    outputs = (Output("certified_fraction", "1", "share of checked trajectories certified at dt/2"),)
    reads = ("certified",)

    def init(self, context):
        return np.zeros(context.n_points, np.int64), np.zeros(context.n_points, np.int64)

    def update(self, state, block):
        certified = np.asarray(block["certified"])
        return state[0] + (certified == 1).sum(axis=-1), state[1] + (certified >= 0).sum(axis=-1)

    def finalize(self, state):
        with np.errstate(invalid="ignore", divide="ignore"):
            return {"certified_fraction": state[0] / state[1]}


class SampledCount(Measure):
    """The initial conditions a point ran before sequential sampling stopped."""

    outputs = (
        Output(
            "n_sampled",
            "1",
            "initial conditions this point ran before its Wilson 95% half-width "
            "reached measures.basin_halfwidth (or the count ran out)",
            dtype="int64",
        ),
    )
    reads = ("sampled",)

    def init(self, context):
        return np.zeros(context.n_points, np.int64)

    def update(self, state, block):
        return state + np.asarray(block["sampled"]).astype(np.int64).sum(axis=-1)

    def finalize(self, state):
        return {"n_sampled": state}


def settled_horizon(law_name, values, spec):
    """``(horizon, description)`` of ``settled_by_horizon_fraction`` at a law's points: the horizon its
    theorem promises (the class's ``promised_horizon``: T for the unicycle, 2T for the slider), else the
    simulation horizon."""
    horizon = spec.integration.horizon
    if "T" in values:
        promised = LAWS[law_name].promised_horizon(values["T"])
        if promised is not None:
            return promised
        if horizon.periods is not None:
            return horizon.periods * values["T"], f"{horizon.periods:g} T (the horizon)"
    return np.full_like(next(iter(values.values())), horizon.t1, dtype=float), "t1 (the horizon)"


def horizon_description(plan) -> str:
    spec = plan.spec
    descriptions = [settled_horizon(law.name, law.values, spec)[1] for law in plan.laws]
    return (
        "; ".join(f"{law}: {d}" for law, d in zip(spec.laws, descriptions, strict=False))
        if spec.law_dimension
        else descriptions[0]
    )
