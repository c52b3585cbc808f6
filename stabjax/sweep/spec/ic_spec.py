"""The ``[initial_conditions]`` table of a spec: grid slice, box or ball samples, rays."""

from __future__ import annotations

import dataclasses

import numpy as np

from .checker import parse_values

IC_KINDS = ("grid", "box", "ball", "rays")


@dataclasses.dataclass(frozen=True)
class InitialConditionsSpec:
    """Validated ``[initial_conditions]`` table (fields unused by a kind keep their defaults)."""

    kind: str
    coordinates: tuple = ()  # grid: the two sliced states
    ranges: tuple = ()  # grid: ((lo, hi), (lo, hi))
    resolution: tuple = ()  # grid: (n_a, n_b)
    fixed: tuple = ()  # grid: ((state, value), ...) for the other states
    low: tuple = ()  # box
    high: tuple = ()  # box
    count: int = 0  # box, ball: number of samples
    seed: int = 0  # box, ball, random ray directions
    radius: float = 0.0  # ball: homogeneous radius
    weights: tuple | None = None  # ball, rays: dilation weights (None: the law's)
    directions: object = None  # rays: int (random) or tuple of vectors
    radii: tuple = ()  # rays: homogeneous radii
    bisection_steps: int = 0  # rays: bisection refinements of the basin radius
    refine: int = 0  # grid: levels of adaptive refinement (refine.py); 0: a uniform vertex grid
    refine_time_rtol: float = 0.05  # grid with refine: split where neighbouring settling times differ by more
    refine_buffer: bool = False  # grid with refine: split the eight neighbours of a split cell too


def parse_initial_conditions(check, table, n_states, state_names) -> InitialConditionsSpec:
    key = "initial_conditions"
    table = check.table(key, table)
    if "kind" not in table:
        check.fail(f"{key}.kind", f"one of {list(IC_KINDS)} (missing)")
    kind = table["kind"]
    check.choice(f"{key}.kind", kind, IC_KINDS)
    if kind == "grid":
        check.keys(
            key,
            table,
            required=("kind", "coordinates", "ranges", "resolution"),
            optional=("fixed", "refine", "refine_time_rtol", "refine_buffer"),
        )
        coords = check.list(f"{key}.coordinates", table["coordinates"], length=2)
        for i, c in enumerate(coords):
            check.choice(f"{key}.coordinates[{i}]", c, state_names)
        if coords[0] == coords[1]:
            check.fail(f"{key}.coordinates", f"two different states, got {coords}")
        ranges = check.list(f"{key}.ranges", table["ranges"], length=2)
        parsed_ranges = []
        for i, r in enumerate(ranges):
            pair = check.list(f"{key}.ranges[{i}]", r, length=2)
            lo, hi = (check.number(f"{key}.ranges[{i}][{j}]", v) for j, v in enumerate(pair))
            if not lo < hi:
                check.fail(f"{key}.ranges[{i}]", f"[low, high] with low < high, got {pair}")
            parsed_ranges.append((lo, hi))
        resolution = table["resolution"]
        if isinstance(resolution, list):
            resolution = check.list(f"{key}.resolution", resolution, length=2)
            resolution = tuple(check.integer(f"{key}.resolution[{i}]", v, low=2) for i, v in enumerate(resolution))
        else:
            resolution = (check.integer(f"{key}.resolution", resolution, low=2),) * 2
        fixed = check.table(f"{key}.fixed", table.get("fixed", {}))
        fixed_values = []
        for name, value in fixed.items():
            check.choice(
                f"{key}.fixed.{name}",
                name,
                tuple(s for s in state_names if s not in coords),
                what="a state not on the slice",
            )
            fixed_values.append((name, check.number(f"{key}.fixed.{name}", value)))
        refine = check.integer(f"{key}.refine", table.get("refine", 0), low=0)
        if refine > 12:
            check.fail(f"{key}.refine", f"at most 12 levels (resolution x 4096), got {refine}")
        rtol = check.number(f"{key}.refine_time_rtol", table.get("refine_time_rtol", 0.05), low=0.0, closed=False)
        buffer = table.get("refine_buffer", False)
        if not isinstance(buffer, bool):
            check.fail(f"{key}.refine_buffer", f"true or false, got {buffer!r}")
        return InitialConditionsSpec(
            kind,
            coordinates=tuple(coords),
            ranges=tuple(parsed_ranges),
            resolution=resolution,
            fixed=tuple(fixed_values),
            refine=refine,
            refine_time_rtol=rtol,
            refine_buffer=buffer,
        )
    if kind == "box":
        check.keys(key, table, required=("kind", "low", "high", "count"), optional=("seed",))
        low = _vector(check, f"{key}.low", table["low"], n_states)
        high = _vector(check, f"{key}.high", table["high"], n_states)
        for i, (lo, hi) in enumerate(zip(low, high, strict=False)):
            if not lo <= hi:
                check.fail(f"{key}.high[{i}]", f"high >= low = {lo}, got {hi}")
        return InitialConditionsSpec(
            kind,
            low=low,
            high=high,
            count=check.integer(f"{key}.count", table["count"], low=1),
            seed=check.integer(f"{key}.seed", table.get("seed", 0), low=0),
        )
    weights = None
    if "weights" in table:
        weights = _vector(check, f"{key}.weights", table["weights"], n_states, positive=True)
    if kind == "ball":
        check.keys(key, table, required=("kind", "radius", "count"), optional=("seed", "weights"))
        return InitialConditionsSpec(
            kind,
            radius=check.number(f"{key}.radius", table["radius"], low=0.0, closed=False),
            count=check.integer(f"{key}.count", table["count"], low=1),
            seed=check.integer(f"{key}.seed", table.get("seed", 0), low=0),
            weights=weights,
        )
    # rays
    check.keys(key, table, required=("kind", "directions", "radii"), optional=("seed", "weights", "bisection_steps"))
    directions = table["directions"]
    if isinstance(directions, list):
        if not directions:
            check.fail(f"{key}.directions", "a number of random directions or a non-empty list of vectors")
        directions = tuple(_vector(check, f"{key}.directions[{i}]", d, n_states) for i, d in enumerate(directions))
        for i, d in enumerate(directions):
            if not any(d):
                check.fail(f"{key}.directions[{i}]", "a non-zero vector")
    else:
        directions = check.integer(
            f"{key}.directions", directions, low=1, what="a number of random directions or a list of vectors"
        )
    radii = parse_values(check, f"{key}.radii", table["radii"])
    if np.any(radii <= 0):
        check.fail(f"{key}.radii", f"positive radii, got {radii.tolist()}")
    return InitialConditionsSpec(
        kind,
        directions=directions,
        radii=tuple(np.sort(radii).tolist()),
        weights=weights,
        seed=check.integer(f"{key}.seed", table.get("seed", 0), low=0),
        bisection_steps=check.integer(f"{key}.bisection_steps", table.get("bisection_steps", 0), low=0),
    )


def _vector(check, key, value, n, positive=False) -> tuple:
    items = check.list(key, value, length=n)
    low = 0.0 if positive else None
    return tuple(check.number(f"{key}[{i}]", v, low=low, closed=False) for i, v in enumerate(items))
