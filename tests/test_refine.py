"""Adaptive refinement of a grid slice against the uniform map at the same effective resolution."""

import numpy as np
import pytest
from _quiet import quiet
from test_streaming import assert_same_result
from test_sweep_spec import write

import stabjax
from stabjax.sweep import sweep_to_file
from stabjax.sweep.sampling.refine import differs

SLICE = """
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
kind = "grid"
coordinates = ["x2", "x3"]
ranges = [[-0.3, 0.3], [-0.3, 0.3]]
resolution = 12
refine = 2
fixed = { x1 = 0.0 }
[integration]
method = "semi_implicit_euler"
steps_per_half_period = 100
periods = 4
tol = 1e-4
[measures]
quantiles = [0.5]
"""


def _refined(tmp_path_factory, text):
    folder = tmp_path_factory.mktemp("refine")
    spec = write(folder, text)
    return quiet(sweep_to_file, spec, folder / "refined.nc"), spec, folder


@pytest.fixture(scope="module")
def refined(tmp_path_factory):
    """A 6 x 6 slice refined twice (24 x 24 effective): 36 coarse cells, one small compiled call each level."""
    return _refined(tmp_path_factory, SLICE.replace("resolution = 12", "resolution = 6"))


@pytest.mark.slow  # 90 s; the default run keeps the refined path end to end on the 6 x 6 slice below
def test_refined_map_against_the_uniform_map(tmp_path_factory):
    ds, _, _ = _refined(tmp_path_factory, SLICE)
    assert ds["status"].shape == (48, 48) and ds.attrs["refine"] == 2
    # the effective grid is the centres of 48 x 48 equal cells of [-0.3, 0.3]^2
    np.testing.assert_allclose(ds["x2"].values, -0.3 + (np.arange(48) + 0.5) * 0.6 / 48, rtol=0, atol=1e-15)
    law = stabjax.laws.unicycle(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)
    x0 = ds["initial_state"].values.reshape(-1, 3)
    uniform = quiet(
        stabjax.simulate,
        stabjax.systems.unicycle(),
        law,
        x0,
        periods=4,
        steps_per_half_period=100,
        method="semi_implicit_euler",
        tol=1e-4,
    )
    status, times = uniform.status.reshape(48, 48), uniform.settling_time.reshape(48, 48)
    level = ds["refinement_level"].values
    finest = level == 2
    # a cell simulated at the finest level is the uniform map's own cell: the same state, the same status and
    # time to rounding (batches of another size round differently: 1.7e-11 relative measured)
    np.testing.assert_array_equal(ds["status"].values[finest], status[finest])
    np.testing.assert_allclose(ds["settling_time"].values[finest], times[finest], rtol=1e-9)
    # cost and misses: fewer trajectories than the uniform map, and few cells whose period differs
    n_simulated = int(ds.attrs["n_simulated"])
    assert n_simulated == int(ds["n_simulated"].values)
    # 144 coarse cells, the level-1 children (each 4 fine cells, some split again) and the level-2 cells
    assert (
        144 + np.sum(level == 1) // 4 + np.sum(level == 2)
        <= n_simulated
        <= 144 + np.sum(level >= 1) // 4 + np.sum(level == 2)
    )
    # measured: 57 % of the uniform map's trajectories, no status and 0.09 % of settling periods differ
    # (from 8 x 8 coarse cells instead, a region of 8.6 % whose period differs hides inside the cells)
    assert n_simulated < 0.7 * 48 * 48
    period = np.floor(ds["settling_time"].values / 2.0) != np.floor(times / 2.0)
    assert np.mean(ds["status"].values != status) <= 0.005
    assert np.mean(period) <= 0.005


def test_refinement_marks_where_neighbours_differ():
    status = np.zeros((4, 4), np.int8)
    times = np.full((4, 4), 1.0)
    times[:, 2:] = 1.5  # a jump of 50 % between columns 1 and 2
    marked = differs(status, times, np.ones((4, 4), bool), period=None, rtol=0.05)
    np.testing.assert_array_equal(marked, np.array([[0, 1, 1, 0]] * 4, bool))
    assert not differs(status, times, np.ones((4, 4), bool), period=None, rtol=0.6).any()
    status[0, 0] = 2  # one cell that does not settle: it and its two neighbours are marked
    marked = differs(status, np.full((4, 4), 1.0), np.ones((4, 4), bool), period=None, rtol=0.05)
    assert marked.sum() == 3 and marked[0, 0] and marked[0, 1] and marked[1, 0]


def test_refined_zarr_equals_refined_netcdf_and_resumes(refined, tmp_path):
    ds, spec, _ = refined
    out = tmp_path / "refined.zarr"
    assert_same_result(ds, quiet(sweep_to_file, spec, out).load())

    # interrupted after its (only) point, the partial directory holds each level; a rerun loads them
    def stop(point):
        raise KeyboardInterrupt

    again = tmp_path / "again.nc"
    with pytest.raises(KeyboardInterrupt):
        quiet(sweep_to_file, spec, again, after_chunk=stop)
    levels = sorted(p.name for p in (tmp_path / "again.nc.partial").glob("*.npz"))
    assert levels == ["L0_P00000_refine00.npz", "L0_P00000_refine01.npz", "L0_P00000_refine02.npz"]
    calls = []
    resumed = quiet(sweep_to_file, spec, again, simulate=lambda *a, **k: calls.append(1))
    assert not calls  # nothing simulated again
    assert_same_result(ds, resumed)


def test_the_basin_map_draws_the_refinement_levels(refined, tmp_path):
    from stabjax import plots

    ds, _, _ = refined
    fig = plots.plot(ds, "basin")
    labels = [text.get_text() for text in fig.axes[0].get_legend().get_texts()]
    assert any(label.startswith("refinement levels 0-2 (") for label in labels)
    assert f"({int(ds.attrs['n_simulated'])} simulated)" in " ".join(labels)
