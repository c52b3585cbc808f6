"""Basin measures and initial-condition generators against independent computations."""

import numpy as np
import pytest
from scipy import stats

from stabjax.norms import dilate, homogeneous_norm
from stabjax.sweep.measures import basin
from stabjax.sweep.measures.base import Context, evaluate
from stabjax.sweep.measures.registry import all_measures
from stabjax.sweep.measures.statistics import wilson_interval
from stabjax.sweep.plan.initial_conditions import rays, slice_grid, uniform_homogeneous_ball, unit_directions


@pytest.mark.parametrize("k, n", [(0, 10), (3, 10), (10, 10), (37, 441), (440, 441)])
def test_wilson_interval_matches_scipy(k, n):
    lower, upper = wilson_interval(k, n)
    expected = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert lower == pytest.approx(expected.low, abs=1e-12)
    assert upper == pytest.approx(expected.high, abs=1e-12)


def measures_of(arrays, horizon=1.0, quantiles=(0.5,)):
    """Every built-in measure that applies, on (points, states) ``arrays`` in one block."""

    class Spec:
        pass

    Spec.quantiles = quantiles
    n_points, n_ics = arrays["converged"].shape
    context = Context(Spec, n_points, n_ics, tuple(arrays), {"settled_by_horizon": np.full(n_points, horizon)})
    measures = [m for m in all_measures() if m.applies(Spec, tuple(arrays))]
    return evaluate(measures, context, lambda names: [{n: arrays[n] for n in names}])


def test_basin_fraction_counts_every_state():
    converged = np.zeros((2, 20), np.int8)
    converged[0, :10] = 1  # 10 of 20
    found = measures_of({"converged": converged, "settling_time": np.where(converged, 1.0, np.inf)})
    np.testing.assert_allclose(found["basin_fraction"], [0.5, 0.0])
    lower, upper = found["basin_fraction_lower"], found["basin_fraction_upper"]
    assert lower[0] < 0.5 < upper[0] and lower[1] == 0.0 and upper[1] > 0


def test_settled_by_fraction_and_quantiles():
    times = np.array([[0.5, 1.5, 2.5, np.inf], [np.inf] * 4])
    found = measures_of({"converged": np.isfinite(times).astype(np.int8), "settling_time": times}, horizon=2.0)
    assert found["settled_by_horizon_fraction"][0] == pytest.approx(0.5)
    assert found["settling_time_quantile"][0, 0] == pytest.approx(1.5)
    assert np.isnan(found["settling_time_quantile"][1, 0])


def test_basin_radius_from_grid_and_bisection():
    radii = np.array([0.1, 0.2, 0.3, 0.4])
    converged = np.array([[1, 1, 0, 1], [1, 1, 1, 1], [0, 1, 1, 1]], bool)
    lower, upper = basin.basin_radius_from_grid(converged, radii)
    np.testing.assert_allclose(lower, [0.2, 0.4, 0.0])
    np.testing.assert_allclose(upper, [0.3, np.inf, 0.1])
    # bisection on a known threshold 0.237 converges to it from below
    lo, hi = lower[:1], upper[:1]
    for _ in range(30):
        lo, hi = basin.bisection_step(lo, hi, 0.5 * (lo + hi) < 0.237)
    assert lo[0] == pytest.approx(0.237, abs=1e-8) and lo[0] <= 0.237 <= hi[0]


def test_homogeneous_norm_scales_under_dilation():
    weights = (0.6, 1.0, 0.4)
    x = np.array([0.3, -0.2, 0.05])
    assert homogeneous_norm(weights, x) == pytest.approx(0.3 ** (1 / 0.6) + 0.2 + 0.05 ** (1 / 0.4))
    assert homogeneous_norm(weights, dilate(weights, 2.5, x)) == pytest.approx(2.5 * homogeneous_norm(weights, x))


def test_ball_samples_are_uniform_in_the_homogeneous_ball():
    weights = np.array([1.0, 2.0, 1.0])
    ics = uniform_homogeneous_ball(("x1", "x2", "x3"), 0.5, weights, 40000, seed=1)
    rho = homogeneous_norm(weights, ics.x0)
    assert rho.max() <= 0.5 + 1e-12
    # Lebesgue volume of {ρ̄ <= λR} is λ^{Σ r_i} times that of {ρ̄ <= R}
    share = np.mean(rho <= 0.25)
    assert share == pytest.approx(0.5 ** weights.sum(), abs=4 * np.sqrt(0.0625 / 40000))
    # symmetric: each coordinate has mean zero
    assert np.all(np.abs(ics.x0.mean(axis=0)) < 4 * ics.x0.std(axis=0) / np.sqrt(40000))


def test_rays_have_the_requested_homogeneous_radius():
    weights = (1.0, 2.0, 1.0)
    ics = rays(("x1", "x2", "x3"), weights, 5, [0.1, 0.3], seed=0)
    rho = homogeneous_norm(weights, ics.grid_shaped)
    np.testing.assert_allclose(rho, np.broadcast_to([0.1, 0.3], (5, 2)))
    explicit = unit_directions(weights, [[1.0, 0.0, 0.0], [0.0, 4.0, 0.0]], 0)
    np.testing.assert_allclose(explicit, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def test_slice_grid_layout():
    ics = slice_grid(("x1", "x2", "x3"), ("x3", "x1"), ((-1, 1), (0, 2)), (3, 2), fixed={"x2": 0.7})
    assert ics.dims == ("x3", "x1") and ics.shape == (3, 2)
    grid = ics.grid_shaped
    np.testing.assert_allclose(grid[..., 1], 0.7)
    np.testing.assert_allclose(grid[:, 0, 2], [-1, 0, 1])
    np.testing.assert_allclose(grid[0, :, 0], [0, 2])


def test_quantile_intervals_cover_the_true_quantile_95_percent_of_the_time():
    # exponential samples: the true q-quantile is -log(1-q); 2,000 repetitions of n = 60
    rng = np.random.default_rng(11)
    quantiles = np.array([0.1, 0.5, 0.9])
    truth = -np.log1p(-quantiles)
    samples = rng.exponential(size=(2000, 60))
    converged = rng.uniform(size=samples.shape) < 0.9  # some points did not converge: left out
    arrays = {"converged": converged.astype(np.int8), "settling_time": samples}
    found = measures_of(arrays, quantiles=quantiles)
    lower, upper = found["settling_time_quantile_lower"], found["settling_time_quantile_upper"]
    assert np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))
    coverage = np.mean((lower <= truth) & (truth <= upper), axis=0)
    # order-statistic intervals are conservative: at least 95 % (binomial noise of 2,000 draws: ±1 %)
    assert np.all(coverage >= 0.94) and np.all(coverage <= 0.995), coverage
    # too few points for a 95 % interval of the 0.9-quantile: NaN, not a made-up bound
    few = measures_of({"converged": np.ones((1, 10), np.int8), "settling_time": samples[:1, :10]}, quantiles=(0.9,))
    assert np.isnan(few["settling_time_quantile_upper"][0, 0]) and np.isfinite(
        few["settling_time_quantile_lower"][0, 0]
    )
