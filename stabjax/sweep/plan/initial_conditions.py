"""Initial conditions of a sweep: a grid on a 2-D slice, seeded samples, or rays.

Homogeneous quantities use the weights r of a dilation Λ_r(λ, x) = (λ^{r_i} x_i)
(``deflambdar``) and the homogeneous "norm" ρ̄(x) = Σ |x_i|^{1/r_i} (``defrhobar``),
for which ρ̄(Λ_r(λ, x)) = λ ρ̄(x).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ...norms import dilate, homogeneous_norm


@dataclasses.dataclass(frozen=True)
class InitialConditions:
    """Initial states laid out on the dimensions ``dims`` (product = ``count``, C order).

    States are made on demand, by flat index range (``rows``), so that a sweep of 10^8 states
    never holds them all: a grid computes its rows from the index, a box advances its seeded
    PCG64 stream to the first row (each uniform double takes one 64-bit draw, so any range equals
    the same rows of the whole sample). Balls and rays are drawn whole at construction (``_x0``).
    """

    kind: str
    count: int
    dims: tuple
    coords: dict  # dim -> coordinate values
    state_names: tuple
    fixed: dict = dataclasses.field(default_factory=dict)  # grid: values of the other states
    weights: tuple | None = None  # ball, rays
    directions: np.ndarray | None = None  # rays: (D, n) with ρ̄ = 1
    _x0: np.ndarray | None = None  # ball, rays: every state
    _grid: tuple | None = None  # grid: (base state, index of coordinate 0, index of coordinate 1)
    _box: tuple | None = None  # box: (low, high, seed)

    @property
    def shape(self) -> tuple:
        return tuple(len(self.coords[d]) for d in self.dims)

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    def rows(self, start: int, stop: int) -> np.ndarray:
        """States ``start`` … ``stop - 1`` of the C-order layout, shape (stop - start, n)."""
        if self._x0 is not None:
            return self._x0[start:stop]
        if self._grid is not None:
            base, first, second = self._grid
            index = np.arange(start, stop)
            a, b = self.coords[self.dims[0]], self.coords[self.dims[1]]
            x0 = np.broadcast_to(base, (stop - start, self.n_states)).copy()
            x0[:, first] = a[index // len(b)]
            x0[:, second] = b[index % len(b)]
            return x0
        low, high, seed = self._box
        rng = np.random.default_rng(seed)
        rng.bit_generator.advance(start * self.n_states)
        return rng.uniform(low, high, size=(stop - start, self.n_states))

    @property
    def x0(self) -> np.ndarray:
        """Every state, (count, n): for sweeps that fit in memory."""
        return self.rows(0, self.count)

    @property
    def grid_shaped(self) -> np.ndarray:
        """``x0`` reshaped to ``shape + (n,)``."""
        return self.x0.reshape(self.shape + (self.n_states,))


def cell_centres(low: float, high: float, cells: int) -> np.ndarray:
    """Centres of ``cells`` equal cells of [low, high]."""
    return low + (np.arange(cells) + 0.5) * ((high - low) / cells)


def slice_grid(state_names, coordinates, ranges, resolution, fixed=(), refine=0):
    """A regular grid on the slice of two coordinates, the other states at ``fixed`` (default 0).

    ``refine = 0``: ``resolution`` points from low to high (``numpy.linspace``). ``refine = K > 0``:
    the centres of ``resolution · 2^K`` equal cells (the effective grid of ``refine.py``), on which a
    coarse cell of level 0 covers 2^K x 2^K of them.
    """
    n = len(state_names)
    if refine:
        axes = [cell_centres(lo, hi, num * 2**refine) for (lo, hi), num in zip(ranges, resolution, strict=False)]
    else:
        axes = [np.linspace(lo, hi, num) for (lo, hi), num in zip(ranges, resolution, strict=False)]
    base = np.zeros(n)
    fixed = dict(fixed)
    for name, value in fixed.items():
        base[state_names.index(name)] = value
    return InitialConditions(
        "grid",
        int(len(axes[0]) * len(axes[1])),
        tuple(coordinates),
        dict(zip(coordinates, axes, strict=False)),
        tuple(state_names),
        fixed={s: float(base[i]) for i, s in enumerate(state_names) if s not in coordinates},
        _grid=(base, state_names.index(coordinates[0]), state_names.index(coordinates[1])),
    )


def uniform_box(state_names, low, high, count, seed):
    """``count`` states uniform in the box [low, high] (seeded PCG64; made by range, see ``rows``)."""
    return InitialConditions(
        "samples",
        int(count),
        ("sample",),
        {"sample": np.arange(count)},
        tuple(state_names),
        _box=(np.asarray(low, float), np.asarray(high, float), seed),
    )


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
    return InitialConditions(
        "samples",
        int(count),
        ("sample",),
        {"sample": np.arange(count)},
        tuple(state_names),
        weights=tuple(weights.tolist()),
        _x0=x0,
    )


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
        "rays",
        int(len(unit) * len(radii)),
        ("direction", "radius"),
        {"direction": np.arange(len(unit)), "radius": radii},
        tuple(state_names),
        weights=tuple(np.asarray(weights, float).tolist()),
        directions=unit,
        _x0=x0.reshape(-1, len(state_names)),
    )


def from_spec(ic_spec, state_names, weights=None) -> InitialConditions:
    """Build the initial conditions of a validated ``InitialConditionsSpec``."""
    kind = ic_spec.kind
    if kind == "grid":
        return slice_grid(
            state_names, ic_spec.coordinates, ic_spec.ranges, ic_spec.resolution, ic_spec.fixed, ic_spec.refine
        )
    if kind == "box":
        return uniform_box(state_names, ic_spec.low, ic_spec.high, ic_spec.count, ic_spec.seed)
    weights = ic_spec.weights if ic_spec.weights is not None else weights
    if weights is None:
        raise ValueError(f"initial_conditions.weights: needed for kind {kind!r}")
    if kind == "ball":
        return uniform_homogeneous_ball(state_names, ic_spec.radius, weights, ic_spec.count, ic_spec.seed)
    return rays(state_names, weights, ic_spec.directions, ic_spec.radii, ic_spec.seed)
