"""Initial conditions of a sweep: a grid on a 2-D slice, seeded samples, or rays.

Homogeneous quantities use the weights r of a dilation Λ_r(λ, x) = (λ^{r_i} x_i)
(``deflambdar``) and the homogeneous "norm" ρ̄(x) = Σ |x_i|^{1/r_i} (``defrhobar``),
for which ρ̄(Λ_r(λ, x)) = λ ρ̄(x).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..norms import dilate, homogeneous_norm


@dataclasses.dataclass(frozen=True)
class InitialConditions:
    """Initial states ``x0`` (N, n), laid out on the dimensions ``dims`` (product = N, C order)."""

    kind: str
    x0: np.ndarray
    dims: tuple
    coords: dict  # dim -> coordinate values
    state_names: tuple
    fixed: dict = dataclasses.field(default_factory=dict)  # grid: values of the other states
    weights: tuple | None = None  # ball, rays
    directions: np.ndarray | None = None  # rays: (D, n) with ρ̄ = 1

    @property
    def shape(self) -> tuple:
        return tuple(len(self.coords[d]) for d in self.dims)

    @property
    def grid_shaped(self) -> np.ndarray:
        """``x0`` reshaped to ``shape + (n,)``."""
        return self.x0.reshape(self.shape + (self.x0.shape[-1],))


def slice_grid(state_names, coordinates, ranges, resolution, fixed=()):
    """A regular grid on the slice of two coordinates, the other states at ``fixed`` (default 0)."""
    n = len(state_names)
    axes = [np.linspace(lo, hi, num) for (lo, hi), num in zip(ranges, resolution)]
    base = np.zeros(n)
    fixed = dict(fixed)
    for name, value in fixed.items():
        base[state_names.index(name)] = value
    a, b = np.meshgrid(*axes, indexing="ij")
    x0 = np.broadcast_to(base, a.shape + (n,)).copy()
    x0[..., state_names.index(coordinates[0])] = a
    x0[..., state_names.index(coordinates[1])] = b
    return InitialConditions(
        "grid", x0.reshape(-1, n), tuple(coordinates), dict(zip(coordinates, axes)), tuple(state_names),
        fixed={s: float(base[i]) for i, s in enumerate(state_names) if s not in coordinates},
    )


def uniform_box(state_names, low, high, count, seed):
    """``count`` states uniform in the box [low, high] (seeded)."""
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(np.asarray(low, float), np.asarray(high, float), size=(count, len(state_names)))
    return InitialConditions("samples", x0, ("sample",), {"sample": np.arange(count)}, tuple(state_names))


def uniform_homogeneous_ball(state_names, radius, weights, count, seed):
    """``count`` states uniform (Lebesgue) in the homogeneous ball {ρ̄(x) <= radius} (seeded).

    With y_i = |x_i|^{1/r_i} the uniform density becomes ∝ Π y_i^{r_i - 1} on the simplex
    Σ y_i <= radius: (y, slack)/radius is Dirichlet(r_1, …, r_n, 1), and signs are fair coins.
    """
    rng = np.random.default_rng(seed)
    weights = np.asarray(weights, float)
    y = radius * rng.dirichlet(np.append(weights, 1.0), size=count)[:, :-1]
    signs = rng.choice([-1.0, 1.0], size=y.shape)
    x0 = signs * y**weights
    return InitialConditions("samples", x0, ("sample",), {"sample": np.arange(count)}, tuple(state_names),
                             weights=tuple(weights.tolist()))


def unit_directions(weights, directions, seed):
    """Directions on the homogeneous unit sphere ρ̄ = 1.

    ``directions`` is a count (random, seeded: (|x_i|^{1/r_i}) is Dirichlet(r), signs fair)
    or an array of non-zero vectors, each brought to ρ̄ = 1 by the dilation Λ_r(1/ρ̄(d), d).
    """
    weights = np.asarray(weights, float)
    if np.ndim(directions) == 0:
        rng = np.random.default_rng(seed)
        y = rng.dirichlet(weights, size=int(directions))
        return rng.choice([-1.0, 1.0], size=y.shape) * y**weights
    vectors = np.asarray(directions, float)
    return dilate(weights, 1.0 / homogeneous_norm(weights, vectors), vectors)


def rays(state_names, weights, directions, radii, seed):
    """States Λ_r(ρ, d) for every unit direction d and homogeneous radius ρ (so ρ̄(x0) = ρ)."""
    unit = unit_directions(weights, directions, seed)
    radii = np.asarray(radii, float)
    x0 = dilate(weights, radii[None, :], unit[:, None, :])  # (D, R, n)
    return InitialConditions(
        "rays", x0.reshape(-1, len(state_names)), ("direction", "radius"),
        {"direction": np.arange(len(unit)), "radius": radii}, tuple(state_names),
        weights=tuple(np.asarray(weights, float).tolist()), directions=unit,
    )


def from_spec(ic_spec, state_names, weights=None) -> InitialConditions:
    """Build the initial conditions of a validated ``InitialConditionsSpec``."""
    kind = ic_spec.kind
    if kind == "grid":
        return slice_grid(state_names, ic_spec.coordinates, ic_spec.ranges, ic_spec.resolution, ic_spec.fixed)
    if kind == "box":
        return uniform_box(state_names, ic_spec.low, ic_spec.high, ic_spec.count, ic_spec.seed)
    weights = ic_spec.weights if ic_spec.weights is not None else weights
    if weights is None:
        raise ValueError(f"initial_conditions.weights: needed for kind {kind!r}")
    if kind == "ball":
        return uniform_homogeneous_ball(state_names, ic_spec.radius, weights, ic_spec.count, ic_spec.seed)
    return rays(state_names, weights, ic_spec.directions, ic_spec.radii, ic_spec.seed)
