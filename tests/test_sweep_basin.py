"""Basin measures and initial-condition generators against independent computations."""

import numpy as np
import pytest
from scipy import stats

from stabjax.norms import dilate, homogeneous_norm
from stabjax.sweep.measures import basin
from stabjax.sweep.plan.initial_conditions import rays, slice_grid, uniform_homogeneous_ball, unit_directions


@pytest.mark.parametrize("k, n", [(0, 10), (3, 10), (10, 10), (37, 441), (440, 441)])
def test_wilson_interval_matches_scipy(k, n):
    lower, upper = basin.wilson_interval(k, n)
    expected = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert lower == pytest.approx(expected.low, abs=1e-12)
    assert upper == pytest.approx(expected.high, abs=1e-12)


def test_basin_fraction_reduces_trailing_axes():
    converged = np.zeros((2, 4, 5), bool)
    converged[0, :2] = True  # 10 of 20
    fraction, lower, upper = basin.basin_fraction(converged, n_ic_axes=2)
    np.testing.assert_allclose(fraction, [0.5, 0.0])
    assert lower[0] < 0.5 < upper[0] and lower[1] == 0.0 and upper[1] > 0


def test_settled_by_fraction_and_quantiles():
    times = np.array([[0.5, 1.5, 2.5, np.inf]])
    converged = np.isfinite(times)
    assert basin.settled_by_fraction(times, converged, np.array([2.0]), 1)[0] == pytest.approx(0.5)
    q = basin.settling_time_quantiles(times, converged, [0.5], 1)
    assert q[0, 0] == pytest.approx(1.5)
    none = basin.settling_time_quantiles(np.full((1, 3), np.inf), np.zeros((1, 3), bool), [0.5], 1)
    assert np.isnan(none[0, 0])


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
    from stabjax.sweep.measures.basin import settling_time_quantile_intervals

    rng = np.random.default_rng(11)
    quantiles = np.array([0.1, 0.5, 0.9])
    truth = -np.log1p(-quantiles)
    samples = rng.exponential(size=(2000, 60))
    converged = rng.uniform(size=samples.shape) < 0.9  # some points did not converge: left out
    lower, upper = settling_time_quantile_intervals(samples, converged, quantiles, 1)
    assert np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))
    coverage = np.mean((lower <= truth) & (truth <= upper), axis=0)
    # order-statistic intervals are conservative: at least 95 % (binomial noise of 2,000 draws: ±1 %)
    assert np.all(coverage >= 0.94) and np.all(coverage <= 0.995), coverage
    # too few points for a 95 % interval of the 0.9-quantile: NaN, not a made-up bound
    few_lower, few_upper = settling_time_quantile_intervals(samples[:1, :10], np.ones((1, 10), bool), [0.9], 1)
    assert np.isnan(few_upper[0, 0]) and np.isfinite(few_lower[0, 0])
