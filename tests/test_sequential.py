"""Sequential sampling: states drawn in batches until the basin fraction's Wilson interval is narrow."""

import numpy as np
import pytest
from _quiet import quiet
from test_streaming import assert_same_result
from test_sweep_cli import TINY
from test_sweep_spec import write

from stabjax.sweep import open_result, sweep_to_file
from stabjax.sweep.sampling.sequential import halfwidth

# ẋ = -k{x}^{1/2} arrives at the origin at 2|x0|^{1/2}/k, within t1 = 3 iff |x0| <= (3k/2)^2: the exact
# basin fraction (arrivals) of x0 uniform in [-1, 1] is min(1, (3k/2)^2) = 0.5625, 0.81, 1 for k = 0.5,
# 0.6, 1; those inside tol = 1e-3 at t1 but not yet at the origin, up to (3k/2 + tol^{1/2})^2, are in_tol
SEQUENTIAL = (
    TINY.replace("count = 40", "count = 4000").replace("k = [0.5, 1.0, 2.0]", "k = [0.5, 0.6, 1.0]")
    + "[measures]\nquantiles = [0.5]\nbasin_halfwidth = 0.03\nsampling_batch = 128\n"
)


@pytest.fixture(scope="module")
def sequential(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sequential")
    spec = write(folder, SEQUENTIAL)
    return quiet(sweep_to_file, spec, folder / "seq.nc"), spec, folder


def test_each_point_samples_until_its_interval_is_narrow(sequential):
    ds, _, _ = sequential
    exact = np.minimum(1.0, (1.5 * ds["k"].values) ** 2)
    n = ds["n_sampled"].values
    assert np.all(n % 128 == 0) and np.all(n < 4000)  # stopped early, after whole batches
    np.testing.assert_array_equal(n, ds["sampled"].values.sum(axis=-1))
    lower, upper = ds["basin_fraction_lower"].values, ds["basin_fraction_upper"].values
    assert np.all((upper - lower) / 2 <= 0.03)
    assert np.all((lower <= exact) & (exact <= upper)), (lower, exact, upper)
    # and not one batch later than needed: one batch fewer was still too wide
    for index, count in enumerate(n):
        if count > 128:
            converged = int(ds["converged"].values[index, : count - 128].sum())
            assert halfwidth(converged, count - 128) > 0.03
    assert n[2] < n[0]  # a fraction of 1 is pinned down with fewer states than one of 0.56
    assert np.all(ds["status"].values[ds["sampled"].values == 0] == -1)


def test_the_sampled_states_are_the_full_sample_s_first_rows(sequential, tmp_path):
    ds, _, _ = sequential
    full = quiet(
        sweep_to_file, write(tmp_path, SEQUENTIAL.replace("basin_halfwidth = 0.03\n", "")), tmp_path / "full.nc"
    )
    for index, count in enumerate(ds["n_sampled"].values):
        np.testing.assert_array_equal(ds["status"].values[index, :count], full["status"].values[index, :count])
        np.testing.assert_allclose(
            ds["settling_time"].values[index, :count], full["settling_time"].values[index, :count], rtol=1e-12
        )


def test_sequential_zarr_equals_netcdf_and_resumes(sequential, tmp_path):
    ds, spec, _ = sequential
    assert_same_result(ds, quiet(sweep_to_file, spec, tmp_path / "seq.zarr").load())
    out = tmp_path / "again.nc"

    def stop(point):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        quiet(sweep_to_file, spec, out, after_chunk=stop)
    calls = []

    def counting(*args, **kwargs):
        calls.append(1)
        from stabjax import simulate

        return simulate(*args, **kwargs)

    assert_same_result(ds, quiet(sweep_to_file, spec, out, simulate=counting))
    # the first point's batches were kept: only the other two points ran again
    assert len(calls) == sum(int(n) // 128 for n in ds["n_sampled"].values[1:])
    assert_same_result(ds, open_result(out))


@pytest.mark.slow  # 10 s; the sequential path stays in the default run (sampled rows, narrow intervals, Zarr)
def test_the_basin_map_draws_only_the_sampled_states(tmp_path):
    from stabjax import plots

    spec = write(
        tmp_path,
        """
system = "double_integrator"
law = "di_g2"
[parameters]
kappa = -0.25
k1 = 1.0
k2 = 3.0
[initial_conditions]
kind = "box"
low = [-1.0, -1.0]
high = [1.0, 1.0]
count = 2048
[integration]
method = "rk4"
dt = 0.01
t1 = 2.0
tol = 1e-3
[measures]
basin_halfwidth = 0.05
sampling_batch = 128
""",
    )
    ds = quiet(sweep_to_file, spec, tmp_path / "di.nc")
    n = int(ds["n_sampled"])
    assert 128 <= n < 2048
    arrived = int((((ds["status"] == 0) | (ds["status"] == 5)) & (ds["sampled"] == 1)).sum())
    fig = plots.plot(ds, "basin")
    assert f"arrived {arrived}/{n}" in fig.axes[0].get_title()
    assert sum(len(collection.get_offsets()) for collection in fig.axes[0].collections) == n
    with pytest.raises(ValueError, match="basin map needs two state components; this system has 1"):
        plots.plot(quiet(sweep_to_file, write(tmp_path, SEQUENTIAL, "one.toml"), tmp_path / "one.nc"), "basin")


def test_gain_plane_measures_count_only_the_sampled_states(sequential):
    from stabjax.plots import _data

    ds, _, _ = sequential
    fraction, lower, upper = _data.settled_by_horizon_fraction(ds)
    np.testing.assert_allclose(fraction.values, ds["settled_by_horizon_fraction"].values, rtol=1e-12)
    fraction, lower, upper = _data.basin_fraction(ds)
    np.testing.assert_array_equal(upper.values, ds["basin_fraction_upper"].values)
