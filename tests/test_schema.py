"""One field table, one measure interface: a field and a measure declared here, outside the package,
appear in ``SimulationResult``, in the sweep's chunks and, identical, in the NetCDF and Zarr outputs."""

import numpy as np
import pytest
from _quiet import quiet
from test_sweep_real import GRID
from test_sweep_spec import write

from stabjax import laws, schema, simulate, systems
from stabjax.sweep import Context, Measure, Output, open_result, register_measure, sweep_to_file, unregister_measure
from stabjax.sweep.measures.base import evaluate


def initial_sup_norm(result, x0):
    """|x0|_inf of every trajectory: a known function of the initial state."""
    return np.broadcast_to(np.abs(x0).max(axis=-1), result.status.shape)


SUP_NORM = schema.Field("initial_sup_norm", "float64", "1", "sup norm of the initial state", value=initial_sup_norm)


class SmallestFailing(Measure):
    """The smallest |x0|_inf of an initial state that does not converge (inf when all do): a basin radius."""

    outputs = (Output("smallest_failing_sup_norm", "1", "smallest sup norm of an initial state that fails"),)
    reads = ("converged", "initial_sup_norm")

    def init(self, context):
        return np.full(context.n_points, np.inf)

    def update(self, state, block):
        values = np.where(block["converged"].astype(bool), np.inf, block["initial_sup_norm"])
        return np.minimum(state, values.min(axis=-1, initial=np.inf))

    def finalize(self, state):
        return {"smallest_failing_sup_norm": state}


#: a small real sweep: two gains, 25 grid states, certification of 8, a law dimension, chunks of 7
SPEC = GRID.replace("steps_per_half_period = 200", "steps_per_half_period = 60")


@pytest.fixture(scope="module")
def extended():
    """The field and the measure registered for this module's tests, removed after them."""
    schema.register_field(SUP_NORM)
    measure = register_measure(SmallestFailing())
    yield measure
    unregister_measure(measure)
    schema.unregister_field(SUP_NORM.name)


@pytest.fixture(scope="module")
def outputs(extended, tmp_path_factory):
    """The sweep of ``SPEC`` to NetCDF and to a Zarr store that reads every point's states in blocks."""
    import stabjax.sweep.store.zarr_output as zarr_store

    pytest.importorskip("zarr")
    tmp_path = tmp_path_factory.mktemp("schema")
    spec = write(tmp_path, SPEC)
    netcdf = quiet(sweep_to_file, spec, tmp_path / "out.nc")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(zarr_store, "MEASURE_BUDGET", 7)  # every point reads its 25 states in 4 blocks
        quiet(sweep_to_file, spec, tmp_path / "streamed.zarr")
    return netcdf, open_result(tmp_path / "streamed.zarr").load()


def test_a_registered_field_is_an_attribute_of_the_result(extended):
    x0 = np.array([[0.5], [-2.0], [1.0]])
    result = simulate(systems.integrator(), laws.integrator_power(k=1.0, kappa=-0.5), x0, t1=4.0, dt=0.01, method="rk4")
    np.testing.assert_array_equal(result.initial_sup_norm, [0.5, 2.0, 1.0])
    assert result.to_dict()["initial_sup_norm"] is result.initial_sup_norm
    # ẋ = -{x}^{1/2}: T(x0) = 2 sqrt|x0|, the built-in fields unchanged beside it
    np.testing.assert_allclose(result.settling_time, 2 * np.sqrt([0.5, 2.0, 1.0]), rtol=1e-3)


def test_a_field_and_a_measure_from_outside_appear_identical_in_both_formats(outputs):
    netcdf, streamed = outputs
    # the field: |x0|_inf of each grid state, at every parameter point
    sup = np.abs(netcdf["initial_state"].values).max(axis=-1)
    field = netcdf["initial_sup_norm"]
    assert field.dims == ("law", "k1", "x1", "x2") and field.dtype == np.float64
    np.testing.assert_array_equal(field.values, np.broadcast_to(sup, field.shape))
    assert field.attrs == {"units": "1", "long_name": "sup norm of the initial state"}
    # the measure: the smallest failing |x0|_inf, from the file's own converged flags
    converged = netcdf["converged"].values.astype(bool)
    assert 0 < converged.sum() < converged.size  # something to tell apart
    measure = netcdf["smallest_failing_sup_norm"]
    assert measure.dims == ("law", "k1") and measure.attrs["long_name"].startswith("smallest sup norm")
    np.testing.assert_array_equal(measure.values, np.where(converged, np.inf, sup).min(axis=(2, 3)))
    assert np.any(np.isfinite(measure.values))
    # the Zarr store, its measures read in blocks: the same variables, values, dims, dtypes, attributes
    assert set(streamed.data_vars) == set(netcdf.data_vars)
    for name in netcdf.data_vars:
        np.testing.assert_array_equal(streamed[name].values, netcdf[name].values, err_msg=name)
        assert streamed[name].dims == netcdf[name].dims and streamed[name].dtype == netcdf[name].dtype, name
        assert streamed[name].attrs.keys() == netcdf[name].attrs.keys(), name


def test_every_stored_field_is_a_variable_with_the_table_attributes(outputs):
    netcdf, streamed = outputs
    for name in schema.chunk_fields(certify=True):
        for dataset in (netcdf, streamed):
            variable = dataset[name]
            assert variable.dtype == schema.dtype_of(name), name
            attrs = schema.field(name).attrs()
            assert {k: np.asarray(v).tolist() for k, v in variable.attrs.items()} == {
                k: np.asarray(v).tolist() for k, v in attrs.items()
            }, name
    assert "final_state" not in netcdf  # not stored: one value per state component
    assert netcdf["status"].attrs["flag_meanings"] == "settled not_settled chattering diverged in_tol boundary"


def test_one_block_and_many_blocks_agree_bit_for_bit(rng):
    from stabjax.sweep.measures.registry import all_measures

    class Spec:
        quantiles = (0.0, 0.1, 0.5, 0.9, 1.0)

    fields = ("converged", "settling_time", "certified", "sampled")
    n_points, n_ics = 5, 203
    converged = rng.uniform(size=(n_points, n_ics)) < np.array([[0.0], [0.01], [0.5], [0.9], [1.0]])
    data = {
        "converged": converged.astype(np.int8),
        "settling_time": np.where(converged, np.round(rng.exponential(size=converged.shape), 2), np.inf),
        "certified": rng.integers(-1, 2, size=converged.shape).astype(np.int8),
        "sampled": (np.arange(n_ics) < rng.integers(1, n_ics, size=(n_points, 1))).astype(np.int8),
    }
    data["converged"] &= data["sampled"]
    context = Context(Spec, n_points, n_ics, fields, {"settled_by_horizon": np.full(n_points, 1.0)})
    measures = [m for m in all_measures() if m.applies(Spec, fields)]
    one = evaluate(measures, context, lambda names: [{n: data[n] for n in names}])
    many = evaluate(
        measures, context, lambda names: ({n: data[n][:, i : i + 17] for n in names} for i in range(0, n_ics, 17))
    )
    for name, value in one.items():
        np.testing.assert_array_equal(many[name], value, err_msg=name)
    # independent transcriptions: counts, numpy's quantile, Wilson's interval at the extremes
    trials = data["sampled"].sum(axis=1)
    np.testing.assert_array_equal(one["n_sampled"], trials)
    np.testing.assert_array_equal(one["basin_fraction"], data["converged"].sum(axis=1) / trials)
    times = data["settling_time"]
    for p in range(1, n_points):
        valid = times[p][converged[p].astype(bool) & data["sampled"][p].astype(bool)]
        np.testing.assert_array_equal(one["settling_time_quantile"][p], np.quantile(valid, Spec.quantiles))
        ordered = np.sort(valid)
        lower = one["settling_time_quantile_lower"][p]
        assert np.all(np.isin(lower[np.isfinite(lower)], ordered))
    assert np.all(np.isnan(one["settling_time_quantile"][0])) and one["basin_fraction_lower"][0] == pytest.approx(
        0, abs=1e-15
    )
    checked = data["certified"] >= 0
    np.testing.assert_array_equal(one["certified_fraction"], (data["certified"] == 1).sum(1) / checked.sum(1))


def test_bad_declarations_name_the_parameter(extended):
    with pytest.raises(ValueError, match="dtype"):
        schema.Field("x", "float32", "1", "x")
    with pytest.raises(ValueError, match="group"):
        schema.Field("x", "float64", "1", "x", group="sometimes")
    with pytest.raises(ValueError, match="name"):
        schema.register_field(schema.Field("status", "int8", "1", "again", fill_value=-1, value=initial_sup_norm))
    with pytest.raises(ValueError, match="fill_value"):
        schema.Field("flag", "int8", "1", "an int8 field needs an integer fill value")
    with pytest.raises(ValueError, match="outputs"):
        register_measure(SmallestFailing())
    with pytest.raises(ValueError, match="dims"):
        Output("y", "1", "y", dims="quantile")
