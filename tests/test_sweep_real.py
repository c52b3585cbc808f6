"""The sweep runner with the real simulator behind it: a periodic law, semi-implicit Euler,
certification, tol = "auto", a law dimension, padded chunks and rays with bisection, against
direct ``simulate`` calls and the exact phase-2 times of the x2 = x3 = 0 line."""

import warnings

import numpy as np
import pytest
from test_sweep_spec import write

from stabjax import laws, simulate, systems
from stabjax.settling import default_tolerance
from stabjax.sweep import run_sweep

GRID = """
system = "unicycle"
law = ["unicycle"]
[parameters]
T = 2.0
nu = 0.5
kappa1 = -0.5
kappa2 = -0.1
l = 3.0
k2 = 5.0
k3 = 5.0
[sweep]
k1 = [5.0, 10.0]
[initial_conditions]
kind = "grid"
coordinates = ["x1", "x2"]
ranges = [[-0.2, 0.2], [-0.2, 0.2]]
resolution = 5
fixed = { x3 = 0.0 }
[integration]
method = "semi_implicit_euler"
steps_per_half_period = 200
periods = 1
tol = "auto"
certify = 8
chunk_size = 7
"""

RAYS = """
system = "unicycle"
law = "unicycle"
[parameters]
T = 2.0
nu = 0.5
kappa1 = -0.5
kappa2 = -0.1
l = 3.0
k1 = 10.0
k2 = 5.0
k3 = 5.0
[initial_conditions]
kind = "rays"
directions = 3
radii = [0.001, 0.3, 3.0]
bisection_steps = 3
seed = 2
[integration]
method = "semi_implicit_euler"
steps_per_half_period = 100
periods = 3
tol = 1e-4
chunk_size = 5
"""

PARAMS = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k2=5.0, k3=5.0)


@pytest.fixture(scope="module")
def grid_sweep(tmp_path_factory):
    path = write(tmp_path_factory.mktemp("grid"), GRID)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_sweep(path)


def test_real_sweep_matches_direct_simulate(grid_sweep):
    ds = grid_sweep.sel(law="unicycle")
    k1 = ds.k1.values
    law = laws.unicycle(**PARAMS, k1=k1)
    x0 = ds["initial_state"].values.reshape(-1, 3)
    # tol = "auto": the simulator's rule applied once to the sweep
    tol = max(default_tolerance(laws.unicycle(**PARAMS, k1=k), np.array(1 / 200)) for k in k1)
    assert grid_sweep.attrs["tol"] == pytest.approx(tol)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        direct = simulate(
            systems.unicycle(), law, x0, periods=1, steps_per_half_period=200, method="semi_implicit_euler", tol=tol
        )
    swept = ds["settling_time"].values.reshape(len(k1), -1)
    # the sweep's chunks of 7 pad and cut differently from one direct call: the same numbers
    np.testing.assert_array_equal(ds["status"].values.reshape(len(k1), -1), direct.status)
    np.testing.assert_allclose(swept, direct.settling_time, rtol=1e-12)
    # certify = 8: the same 8 of the 25 states at both points, whatever the chunks of 7 hold
    certified = ds["certified"].values.reshape(len(k1), -1)
    checked = certified >= 0
    assert np.all(checked.sum(axis=-1) == 8) and np.all(checked == checked[0])
    np.testing.assert_array_equal(certified[checked], direct_certified(law, x0, tol)[checked])


def direct_certified(law, x0, tol):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(
            systems.unicycle(),
            law,
            x0,
            periods=1,
            steps_per_half_period=200,
            method="semi_implicit_euler",
            tol=tol,
            certify=True,
        ).certified


def test_real_sweep_gives_the_exact_phase_2_times_on_the_x1_axis(grid_sweep):
    # x2 = x3 = 0: phase 1 moves nothing (u1 = |x2|^ν = 0, x̄3 = 0, u2 = 0); in phase 2
    # ẋ1 = -k1{x1}^{1/2}, so x1 arrives at T/2 + 2|x1|^{1/2}/k1 (READING.md, scalar check)
    ds = grid_sweep.sel(law="unicycle", x2=0.0)
    x1 = ds.x1.values
    for k1 in ds.k1.values:
        times = ds.sel(k1=k1)["settling_time"].values
        moving = x1 != 0
        exact = 1.0 + 2 * np.sqrt(np.abs(x1[moving])) / k1
        # semi-implicit Euler is first order: 1.4 % at h = 5e-3 (0.0109, 0.0044, 0.0025, 0.0013 s at 200 … 1600 steps)
        np.testing.assert_allclose(times[moving], exact, rtol=2e-2)
        errors = ds.sel(k1=k1)["settling_time_error"].values[moving]
        checked = ds.sel(k1=k1)["certified"].values[moving] >= 0
        # where certified, the bar (3 |t(h) - t(h/2)| at least) contains the exact time; the sample
        # (8 of the 25 states, by index) holds no moving state of this row, so here only agreement
        assert np.all(np.abs(times[moving] - exact)[checked] <= errors[checked])
        assert np.all(ds.sel(k1=k1)["converged"].values == 1)


def test_real_sweep_rays_bisection_brackets_the_basin_radius(tmp_path):
    path = write(tmp_path, RAYS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = run_sweep(path)
    lower, upper = ds["basin_radius"].values, ds["basin_radius_upper"].values
    directions = ds["direction_vector"].values
    weights = np.asarray(laws.unicycle(**PARAMS, k1=10.0).weights, float)
    law = laws.unicycle(**PARAMS, k1=10.0)
    for d in range(len(directions)):
        assert 0.001 <= lower[d] <= 3.0
        probes = [lower[d]] + ([upper[d]] if np.isfinite(upper[d]) else [])
        x0 = np.array([probe**weights * directions[d] for probe in probes])  # dilation Λ_r(ρ, d)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            direct = simulate(
                systems.unicycle(),
                law,
                x0,
                periods=3,
                steps_per_half_period=100,
                method="semi_implicit_euler",
                tol=1e-4,
            )
        assert direct.converged[0]  # converges at the lower end
        if len(probes) > 1:
            assert not direct.converged[1]  # and not at the upper end
