"""Sweeps of the implemented loop: the ``[implementation]`` table, implementation axes under ``[sweep]``,
the loop metrics' quantiles, and every sweep path, against direct ``simulate`` calls."""

import numpy as np
import pytest
from _quiet import quiet
from test_streaming import assert_same_result
from test_sweep_spec import write

import stabjax
from stabjax import Implementation, laws, systems
from stabjax.sweep import load_spec, open_result, sweep_to_file
from stabjax.sweep.measures.base import Context, evaluate
from stabjax.sweep.measures.loop import LOOP_QUANTILES, FieldQuantiles
from stabjax.sweep.plan.preflight import calls_and_values
from stabjax.sweep.plan.sweep_plan import plan_sweep
from stabjax.sweep.spec.checker import SpecError

#: ẋ = -k{x}^{1/2} held over Ts with noise: 2 gains x 2 sample periods x 24 states
SAMPLED = """
law = "integrator_power"
[parameters]
kappa = -0.5
[sweep]
k = [1.0, 2.0]
implementation.sample_period = [0.01, 0.02]
[implementation]
noise = 1e-3
noise_seed = 3
[initial_conditions]
kind = "box"
low = [-1.0]
high = [1.0]
count = 24
seed = 5
[integration]
method = "rk4"
dt = 0.005
t1 = 2.0
tol = 1e-3
chunk_size = 64
[measures]
quantiles = [0.5, 0.9]
"""
#: the same, one parameter point per chunk (chunks of two points hold two sample periods)
ONE_POINT_CHUNKS = SAMPLED.replace("chunk_size = 64", "chunk_size = 24")
#: the fields compared with direct simulate calls
COMPARED = ("settling_time", "status", "final_norm", "max_norm", "floor")
LOOP = ("ultimate_bound", "practical_settling_time", "peak_control", "control_effort", "control_variation")


@pytest.fixture(scope="module")
def sampled(tmp_path_factory):
    """The sampled sweep to NetCDF (chunks of two points, two sample periods in each) and to Zarr."""
    folder = tmp_path_factory.mktemp("sampled")
    spec = write(folder, SAMPLED)
    quiet(sweep_to_file, spec, folder / "out.nc")
    quiet(sweep_to_file, spec, folder / "out.zarr")
    return folder, open_result(folder / "out.nc"), open_result(folder / "out.zarr")


def test_sample_period_axis_equals_direct_simulate(sampled):
    folder, nc, zarr = sampled
    assert nc.sample_period.attrs["units"] == "s" and "zero-order hold" in nc.sample_period.attrs["long_name"]
    assert nc.attrs["implementation_noise"] == 1e-3 and nc.attrs["implementation_swept"] == "sample_period"
    assert nc.settling_time.dims == ("k", "sample_period", "sample")
    assert_same_result(nc, zarr)  # the Zarr store streams the same values and measures
    x0 = nc.initial_state.values
    plan = plan_sweep(load_spec(folder / "spec.toml"))
    for period in (0.01, 0.02):  # both gains in one call: the shape of the sweep's chunks, compiled once
        options = plan.simulate_kwargs(implementation={"sample_period": period})
        del options["implementation"]  # given below, built here independently
        result = quiet(
            stabjax.simulate,
            systems.integrator(),
            # as the sweep runs it: the gains batched, the exponent, one value over the batch, a number
            laws.integrator_power(kappa=-0.5, k=np.array([1.0, 2.0])),
            x0,
            **options,
            implementation=Implementation(sample_period=period, noise=1e-3, noise_seed=3),
            state_index=np.arange(len(x0)),
        )
        point = nc.sel(sample_period=period)
        for name in COMPARED + LOOP:
            np.testing.assert_array_equal(point[name].values, np.asarray(getattr(result, name)), err_msg=name)
    # a coarser hold ends in a larger cycle: the ultimate bound grows with Ts at every gain
    median = nc.ultimate_bound_quantile.sel(quantile=0.5)
    assert np.all(median.sel(sample_period=0.02) > median.sel(sample_period=0.01))


def test_loop_quantiles_are_numpy_quantiles_of_the_field(sampled):
    _, nc, _ = sampled
    for name in LOOP:
        values = nc[name].values
        counted = np.isfinite(values) & (nc.status.values != stabjax.Status.DIVERGED)
        for i, q in enumerate(nc["quantile"].values):
            expected = [
                [np.quantile(values[a, b][counted[a, b]], q) for b in range(values.shape[1])]
                for a in range(values.shape[0])
            ]
            np.testing.assert_array_equal(nc[f"{name}_quantile"].values[..., i], expected, err_msg=name)
        lower, upper = nc[f"{name}_quantile_lower"].values, nc[f"{name}_quantile_upper"].values
        quantile = nc[f"{name}_quantile"].values
        assert np.all(lower <= quantile) and np.all((quantile <= upper) | np.isnan(upper))  # NaN: too few


def assert_same_but_chunking(reference, other):
    """Every variable and attribute of ``reference`` in ``other``, whose spec has one point per chunk."""
    assert other.attrs["spec"] == reference.attrs["spec"].replace('"chunk_size":64', '"chunk_size":24')
    other.attrs["spec"] = reference.attrs["spec"]
    assert_same_result(reference, other)


@pytest.mark.slow  # the default run checks the chunking on a Dask worker (test_dask_worker_...)
def test_noise_does_not_depend_on_chunking(tmp_path, sampled):
    _, nc, _ = sampled
    one_point = quiet(sweep_to_file, write(tmp_path, ONE_POINT_CHUNKS), tmp_path / "c.nc")
    assert_same_but_chunking(nc, one_point)


def test_calls_and_compiles_per_value():
    """--check: a chunk of two points with two sample periods is two compiled calls; each value compiles once."""
    import tomllib

    from stabjax.sweep import parse_spec

    plan = plan_sweep(parse_spec(tomllib.loads(SAMPLED)))
    assert len(plan.chunks) == 2 and calls_and_values(plan) == (4, 2)
    plan = plan_sweep(parse_spec(tomllib.loads(ONE_POINT_CHUNKS)))
    assert len(plan.chunks) == 4 and calls_and_values(plan) == (4, 2)


def test_a_swept_exponent_compiles_once_per_value_where_a_batch_has_one():
    """--check: sequential sampling runs one point per batch, so its two κ2 values are compiled in, each once
    (``sweep.run.batch``); a chunk of points with several κ2 values traces it (one setting)."""
    from pathlib import Path

    from stabjax.sweep.plan.preflight import exponent_settings

    shipped = Path(__file__).resolve().parent.parent / "sweeps"
    for name, settings in (("unicycle_gains", 2), ("unicycle_paper", 1)):
        plan = plan_sweep(load_spec(shipped / f"{name}.toml"))
        assert [exponent_settings(plan, law_plan) for law_plan in plan.laws] == [settings], name


BAD = [
    ("noise = 1e-3\n", "noise = -1e-3\n", "implementation.noise", ">= 0"),
    ("noise = 1e-3\n", "noise = [1e-3, 1e-3]\n", "implementation.noise", "a list of 1 items"),
    (
        "noise = 1e-3\n",
        "noise = 1e-3\ndelay = 1\nsample_period = 0.01\n",
        "sweep.implementation.sample_period",
        "also fixed",
    ),
    (
        "implementation.sample_period = [0.01, 0.02]",
        "implementation.delay = [1, 2]",
        "sweep.implementation.delay",
        "sample_period",
    ),
    (
        "implementation.sample_period = [0.01, 0.02]",
        "implementation.sample_period = [0.01, 0.0125]",
        "sweep.implementation.sample_period",
        "whole multiple",
    ),
    ("implementation.sample_period = [0.01, 0.02]", "sample_period = [0.01, -0.02]", "sweep.sample_period", "> 0"),
    (
        "noise = 1e-3\n",
        'noise = 1e-3\ndisturbance = 0.1\ndisturbance_kind = "sinusoidal"\n',
        "implementation.disturbance_kind",
        "disturbance_frequency",
    ),
    ("noise = 1e-3\n", "noise = 1e-3\ndisturbance_period = 0.5\n", "implementation.disturbance_period", "disturbance"),
    ("noise = 1e-3\n", 'noise = 1e-3\nnoise_kind = "gaussian"\n', "implementation.noise_kind", "homogeneous"),
    ("noise = 1e-3\n", "noise = 1e-3\njitter = 1\n", "implementation.jitter", "unknown key"),
    (
        "implementation.sample_period = [0.01, 0.02]",
        "implementation.sample_period = [0.01, 0.02]\nimplementation.noise_seed = [0.5]",
        "sweep.implementation.noise_seed",
        "whole numbers",
    ),
]


@pytest.mark.parametrize(("old", "new", "key", "words"), BAD)
def test_spec_errors_name_file_and_key(tmp_path, old, new, key, words):
    assert old in SAMPLED
    path = write(tmp_path, SAMPLED.replace(old, new))
    with pytest.raises(SpecError) as raised:
        plan_sweep(load_spec(path))
    assert raised.value.key == key and raised.value.source == str(path)
    assert words in raised.value.message, raised.value.message


def test_noise_and_sample_period_swept_together(tmp_path):
    """A swept noise needs the sample period that is swept beside it (each value is checked with the others')."""
    both = SAMPLED.replace("[implementation]\nnoise = 1e-3\n", "[implementation]\n").replace(
        "implementation.sample_period = [0.01, 0.02]", "sample_period = [0.01, 0.02]\nnoise = [0.0, 1e-3]"
    )
    spec = load_spec(write(tmp_path, both))
    assert spec.swept_names == ("k", "sample_period", "noise")
    assert spec.implementation.build({"sample_period": 0.02, "noise": 1e-3}) == Implementation(
        sample_period=0.02, noise=1e-3, noise_seed=3
    )


def test_flat_name_is_the_same_axis(tmp_path):
    dotted = load_spec(write(tmp_path, SAMPLED, "a.toml"))
    flat = load_spec(write(tmp_path, SAMPLED.replace("implementation.sample_period", "sample_period"), "b.toml"))
    assert dotted.swept_names == flat.swept_names == ("k", "sample_period")
    assert dotted.implementation.build({"sample_period": 0.02}) == Implementation(
        sample_period=0.02, noise=1e-3, noise_seed=3
    )


def test_field_quantiles_count_finite_not_diverged_sampled_in_any_blocks():
    rng = np.random.default_rng(1)
    values = rng.lognormal(size=(2, 37))
    values[0, :3] = np.nan
    values[1, 5] = np.inf
    status = rng.integers(0, 5, size=(2, 37)).astype(np.int8)
    sampled = (rng.random((2, 37)) < 0.8).astype(np.int8)
    measure = FieldQuantiles("peak_control", "1", "peak control")
    data = {"peak_control": values, "status": status, "sampled": sampled}
    context = Context(type("Spec", (), {"quantiles": (0.25, 0.5, 0.9)}), 2, 37, tuple(data), {})
    whole = evaluate([measure], context, lambda names: [{n: data[n] for n in names}])
    blocks = evaluate(
        [measure], context, lambda names: ({n: data[n][:, i : i + 5] for n in names} for i in range(0, 37, 5))
    )
    for name in whole:
        np.testing.assert_array_equal(whole[name], blocks[name])
    counted = np.isfinite(values) & (status != stabjax.Status.DIVERGED) & sampled.astype(bool)
    expected = [np.quantile(values[p][counted[p]], (0.25, 0.5, 0.9)) for p in range(2)]
    np.testing.assert_array_equal(whole["peak_control_quantile"], expected)
    assert {m.value_field for m in LOOP_QUANTILES} == set(LOOP)


def _sweep_on_cluster(workers, spec, out):
    """``spec`` swept to ``out`` on a LocalCluster of ``workers`` real worker processes, closed afterwards."""
    distributed = pytest.importorskip("distributed")
    from stabjax.sweep.run.distributed import local_cluster

    cluster = local_cluster(workers)
    try:
        with distributed.Client(cluster) as client:
            return quiet(sweep_to_file, spec, out, client=client)
    finally:
        cluster.close()


@pytest.mark.slow  # 15 s; the sample-period axis against simulate and the Dask path stay in the default run
def test_dask_worker_runs_the_sample_period_axis_in_other_chunks(tmp_path, sampled):
    """A real worker process, one point per chunk: the file of the in-process run, two points per chunk
    (the noise follows the state index, not the chunking)."""
    _, nc, _ = sampled
    on_cluster = _sweep_on_cluster(1, write(tmp_path, ONE_POINT_CHUNKS), tmp_path / "cluster.nc")
    assert on_cluster.attrs["device"].startswith("dask: 1 worker(s)")
    assert_same_but_chunking(nc, on_cluster)


@pytest.mark.slow
def test_sequential_sampling_gives_each_state_its_own_noise(tmp_path, sampled):
    """A sampled state has the values the uniform sweep gives the same index (its noise follows the index)."""
    _, nc, _ = sampled
    text = SAMPLED + "basin_halfwidth = 0.2\nsampling_batch = 8\n"
    sequential = quiet(sweep_to_file, write(tmp_path, text), tmp_path / "seq.nc")
    ran = sequential.sampled.values.astype(bool)
    assert ran.any() and not ran.all()
    for name in COMPARED + LOOP:
        np.testing.assert_array_equal(sequential[name].values[ran], nc[name].values[ran], err_msg=name)


@pytest.mark.slow
def test_restart_from_partial_gives_the_same_file(tmp_path, sampled):
    from test_sweep_runner import Interrupt, interrupt_after

    _, nc, _ = sampled
    spec = write(tmp_path, ONE_POINT_CHUNKS)
    out = tmp_path / "resumed.zarr"
    with pytest.raises(Interrupt):
        quiet(sweep_to_file, spec, out, after_chunk=interrupt_after(2))
    assert_same_but_chunking(nc, quiet(sweep_to_file, spec, out))


@pytest.mark.slow
def test_dask_workers_stream_the_axis_to_zarr(tmp_path, sampled):
    _, nc, _ = sampled
    assert_same_result(nc, _sweep_on_cluster(2, write(tmp_path, SAMPLED), tmp_path / "z.zarr"))


#: a DI law held over Ts with noise, its slice refined once from 4 x 4 coarse cells
REFINED = """
law = "di_g1"
[parameters]
kappa = -0.25
k1 = 1.0
k2 = 1.5
[implementation]
sample_period = 0.02
noise = 1e-3
[initial_conditions]
kind = "grid"
coordinates = ["x1", "x2"]
ranges = [[-1.0, 1.0], [-1.0, 1.0]]
resolution = 4
refine = 1
[integration]
method = "rk4"
dt = 0.01
t1 = 4.0
tol = 1e-3
"""


@pytest.mark.slow
def test_refinement_numbers_its_states_by_level(tmp_path):
    """The cells refinement did not split hold the coarse run's values, with the coarse cells' indices."""
    ds = quiet(sweep_to_file, write(tmp_path, REFINED), tmp_path / "refined.nc")
    assert ds.attrs["implementation_sample_period"] == 0.02
    coarse = -1.0 + (np.arange(4) + 0.5) * 0.5
    x0 = np.stack(np.meshgrid(coarse, coarse, indexing="ij"), -1).reshape(-1, 2)
    direct = quiet(
        stabjax.simulate,
        systems.double_integrator(),
        laws.di_g1(kappa=np.array([-0.25]), k1=np.array([1.0]), k2=np.array([1.5])),
        x0,
        t1=4.0,
        dt=0.01,
        method="rk4",
        tol=1e-3,
        implementation=Implementation(sample_period=0.02, noise=1e-3),
        state_index=np.arange(16),
    )
    level = ds.refinement_level.values
    i, j = np.nonzero(level == 0)
    assert len(i) and (level == 1).any()
    for name in ("final_norm", "ultimate_bound", "peak_control"):
        expected = np.asarray(getattr(direct, name)).reshape(4, 4)[i // 2, j // 2]
        np.testing.assert_array_equal(ds[name].values[i, j], expected, err_msg=name)


#: the unicycle held over Ts = 0.1 s at two periods T: two steps dt = T/40, so two steps per sample
PERIODS = """
law = "unicycle"
[parameters]
nu = 0.5
kappa1 = -0.5
kappa2 = -0.2
l = 4.0
k1 = 10.0
k2 = 5.0
k3 = 1200.0
[sweep]
T = [2.0, 4.0]
[implementation]
sample_period = 0.1
[initial_conditions]
kind = "box"
low = [-0.05, -0.05, -0.05]
high = [0.05, 0.05, 0.05]
count = 8
[integration]
method = "auto"
steps_per_half_period = 20
periods = 1
tol = 1e-3
"""


def test_a_swept_period_groups_the_sampled_points_by_step(tmp_path):
    """One compiled call holds one number of steps per sample: points of two T are two calls."""
    from stabjax.sweep.plan.sweep_plan import static_options

    plan = plan_sweep(load_spec(write(tmp_path, PERIODS)))
    (law_plan,) = plan.laws
    np.testing.assert_array_equal(law_plan.sampled_dt, [0.05, 0.1])
    assert [mask.tolist() for _, mask in static_options(law_plan, [0, 1])] == [[True, False], [False, True]]
    assert calls_and_values(plan) == (2, 2)
    assert plan.method_attrs()["method"] == "rk4"  # what simulate's auto takes for a sampled loop
    with pytest.raises(SpecError, match="whole multiple") as raised:
        plan_sweep(load_spec(write(tmp_path, PERIODS.replace("sample_period = 0.1", "sample_period = 0.15"))))
    assert raised.value.key == "implementation.sample_period"


@pytest.mark.slow
def test_a_swept_period_with_a_sample_period_runs_each_step(tmp_path):
    ds = quiet(sweep_to_file, write(tmp_path, PERIODS), tmp_path / "periods.nc")
    x0 = ds.initial_state.values
    for T in (2.0, 4.0):
        law = laws.unicycle(T=np.array([T]), nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)
        law = law.replace(**{p: np.atleast_1d(v) for p, v in law.parameters.items()})
        direct = quiet(
            stabjax.simulate,
            systems.unicycle(),
            law,
            x0,
            periods=1,
            steps_per_half_period=20,
            tol=1e-3,
            implementation=Implementation(sample_period=0.1),
            state_index=np.arange(len(x0)),
        )
        for name in ("final_norm", "ultimate_bound", "control_effort"):
            np.testing.assert_array_equal(ds[name].sel(T=T).values, np.asarray(getattr(direct, name)).reshape(-1))
