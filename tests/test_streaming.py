"""Zarr output that streams: box-shaped chunks, states made by range, exact streamed quantiles,
and a store equal, variable for variable, to the file the in-memory path writes."""

import numpy as np
import pytest
import xarray as xr
from _quiet import quiet
from test_sweep_real import GRID, RAYS
from test_sweep_spec import write

import stabjax.sweep.store.zarr_output as zarr_output
from stabjax.sweep import load_spec, open_result, partial_path, plan_sweep, sweep_to_file
from stabjax.sweep.measures.base import Context, evaluate
from stabjax.sweep.measures.quantiles import SettlingTimeQuantiles
from stabjax.sweep.plan.initial_conditions import slice_grid, uniform_box
from stabjax.sweep.plan.layout import box_index, flat_boxes

pytest.importorskip("zarr")

#: attributes that say when and where a file was written, not what it holds
WHEN_AND_WHERE = {"created", "history", "device", "spec_file"}


def assert_same_result(a: xr.Dataset, b: xr.Dataset):
    """Every variable, coordinate and attribute equal (NaN = NaN), dtypes and dimensions included."""
    assert set(a.data_vars) == set(b.data_vars)
    for name in a.data_vars:
        x, y = a[name], b[name]
        assert x.dims == y.dims and x.dtype == y.dtype, name
        np.testing.assert_array_equal(x.values, y.values, err_msg=name)
        assert {k: np.asarray(v).tolist() for k, v in x.attrs.items()} == {
            k: np.asarray(v).tolist() for k, v in y.attrs.items()
        }, name
    for name in a.coords:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    strip = lambda attrs: {k: v for k, v in attrs.items() if k not in WHEN_AND_WHERE}  # noqa: E731
    assert strip(a.attrs) == strip(b.attrs)


def stream_quantiles(values, quantiles, block):
    """The quantile measure over ``values`` (all converged) read ``block`` at a time."""

    class Spec:
        pass

    Spec.quantiles = quantiles
    data = {"converged": np.ones((1, len(values)), np.int8), "settling_time": np.asarray(values)[None]}
    context = Context(Spec, 1, len(values), ("converged", "settling_time"), {})
    blocks = lambda names: ({n: data[n][:, i : i + block] for n in names} for i in range(0, len(values), block))  # noqa: E731
    return evaluate([SettlingTimeQuantiles()], context, blocks)["settling_time_quantile"][0]


def test_stream_quantiles_equal_numpy_bit_for_bit(rng):
    for trial in range(60):
        n = int(rng.integers(1, 2000))
        values = rng.exponential(size=n) * 10 ** rng.uniform(-3, 3)
        if trial % 3 == 0:
            values = np.round(values, 1)  # ties
        if trial % 4 == 0:
            values = -values
        q = np.concatenate([[0.0, 1.0], rng.uniform(size=3)])
        np.testing.assert_array_equal(stream_quantiles(values, q, 97), np.quantile(values, q))
    assert np.all(np.isnan(stream_quantiles(np.zeros(0), [0.5], 97)))


@pytest.mark.parametrize(
    "shape, block",
    [((5000, 5000), 16384), ((7,), 3), ((3, 4, 5), 7), ((3, 4, 5), 25), ((2, 3), 100), ((4, 1000), 999), ((), 5)],
)
def test_chunks_are_boxes_that_tile_the_layout(shape, block):
    ranges = flat_boxes(shape, block)
    assert ranges[0][0] == 0 and ranges[-1][1] == int(np.prod(shape))
    assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:], strict=False)) and all(
        b - a <= block for a, b in ranges
    )
    covered = np.zeros(shape, int)
    for start, stop in ranges[:50]:
        box = box_index(shape, start, stop)
        covered[box] += 1
        flat = np.arange(int(np.prod(shape))).reshape(shape)[box].ravel()
        np.testing.assert_array_equal(flat, np.arange(start, stop))  # the box is exactly that range
    with pytest.raises(ValueError, match="not a box"):
        box_index((3, 4), 2, 7)


def test_states_made_by_range_equal_the_whole_sample():
    names = ("x1", "x2", "x3")
    grid = slice_grid(names, ["x2", "x3"], [[-0.3, 0.3], [-1, 1]], [7, 9], {"x1": 0.5})
    a, b = np.meshgrid(np.linspace(-0.3, 0.3, 7), np.linspace(-1, 1, 9), indexing="ij")
    whole = np.stack([np.full(a.size, 0.5), a.ravel(), b.ravel()], axis=-1)
    np.testing.assert_array_equal(grid.x0, whole)
    np.testing.assert_array_equal(grid.rows(10, 31), whole[10:31])
    box = uniform_box(names, [-1, -2, -3], [1, 2, 3], 1000, 5)
    sample = np.random.default_rng(5).uniform([-1, -2, -3], [1, 2, 3], size=(1000, 3))
    np.testing.assert_array_equal(box.x0, sample)
    np.testing.assert_array_equal(box.rows(123, 456), sample[123:456])


@pytest.mark.parametrize("text", [GRID, RAYS], ids=["grid-law-dimension-certify", "rays-bisection"])
@pytest.mark.parametrize("budget", [7, 2**22], ids=["streamed-measures", "block-measures"])
def test_zarr_stream_equals_the_in_memory_file(tmp_path, monkeypatch, text, budget):
    spec = write(tmp_path, text)
    netcdf = quiet(sweep_to_file, spec, tmp_path / "memory.nc")
    monkeypatch.setattr(zarr_output, "MEASURE_BUDGET", budget)  # 7: every point streams its initial conditions
    quiet(sweep_to_file, spec, tmp_path / "stream.zarr")
    assert_same_result(netcdf, open_result(tmp_path / "stream.zarr"))
    assert not partial_path(tmp_path / "stream.zarr").exists()


def test_an_interrupted_stream_resumes_to_the_same_store(tmp_path):
    spec = write(tmp_path, GRID)
    out = tmp_path / "out.zarr"
    whole = quiet(sweep_to_file, spec, tmp_path / "whole.zarr")

    def interrupt(computed):
        if computed == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        quiet(sweep_to_file, spec, out, after_chunk=interrupt)
    assert not out.exists() and len(list(partial_path(out).glob("*.npz"))) == 3
    quiet(sweep_to_file, spec, out)
    assert_same_result(whole.load(), open_result(out))


def test_a_streamed_plan_is_only_checked_for_a_chunk(tmp_path, monkeypatch):
    # 20 million states of a box: too much for memory as a NetCDF result on a small machine, fine streamed
    text = GRID.replace(
        'kind = "grid"\ncoordinates = ["x1", "x2"]\nranges = [[-0.2, 0.2], [-0.2, 0.2]]\nresolution = 5\n'
        "fixed = { x3 = 0.0 }",
        'kind = "box"\nlow = [-0.1, -0.1, -0.1]\nhigh = [0.1, 0.1, 0.1]\ncount = 20000000',
    ).replace("chunk_size = 7", "chunk_size = 4096")
    spec = load_spec(write(tmp_path, text))
    import stabjax.sweep.plan.memory as memory

    # as if 3 GiB were free: 2 points x 2e7 states x 104 bytes = 4.2 GiB of results
    monkeypatch.setattr(memory, "_available_memory", lambda: 3 * 2**30)
    with pytest.raises(Exception, match=r"initial_conditions\.count.*write a Zarr output") as error:
        plan_sweep(spec)
    assert type(error.value).__name__ == "SpecError"
    plan = plan_sweep(spec, streaming=True)
    assert plan.n_trajectories == 40_000_000
    assert plan.initial_conditions.rows(19_999_998, 20_000_000).shape == (2, 3)
    too_big = load_spec(write(tmp_path, text.replace("chunk_size = 4096", "chunk_size = 40000000"), "big.toml"))
    with pytest.raises(Exception, match=r"integration\.chunk_size: a chunk that fits in memory: 40000000 trajectories"):
        plan_sweep(too_big, streaming=True)
