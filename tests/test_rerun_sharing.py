"""Re-runs without waste: the discriminating run at dt/2 rides in certification's dt/2 call (one run at
dt/2 per pair, the same verdicts), re-run blocks come in few shapes, and a swept t0's calls are padded
to that t0's points, not to the whole batch's."""

import numpy as np
import pytest

from stabjax import Certification, Status, laws, systems
from stabjax.options import DEFAULT_CHUNK_SIZE
from stabjax.simulation import driver
from stabjax.simulation.pairs import MIN_BLOCK, block_for, rerun_chunk

GAINS = dict(T=2.0, nu=0.5, kappa1=-0.5, l=4.0, k1=10.0, k2=5.0, k3=1200.0)
RUN = dict(periods=1, steps_per_half_period=2000, method="semi_implicit_euler", tol=1e-4)


@pytest.mark.parametrize("total", [6, 20, 256, 2700, 4096])
def test_rerun_blocks_hold_the_rows_in_few_shapes_of_whole_vectors(total):
    blocks = {count: block_for(count, total) for count in range(1, total + 1)}
    chunk = rerun_chunk(DEFAULT_CHUNK_SIZE)
    assert all(block >= count for count, block in blocks.items())
    # at most four times the rows needed (or the smallest block); beyond a chunk, whole chunks
    assert all(block <= max(4 * count, MIN_BLOCK) or block == total for count, block in blocks.items())
    assert all(block - count < chunk for count, block in blocks.items() if count > chunk)
    assert all(block % chunk == 0 for count, block in blocks.items() if count > chunk)
    # the compiled shapes: a chunk and its quarters (blocks of more rows run a chunk at a time)
    shapes = sorted({min(block, chunk) for block in blocks.values()})
    assert len(shapes) <= 1 + max(0, int(np.ceil(np.log(min(total, chunk) / MIN_BLOCK) / np.log(4))))
    # below the call's size every block is whole vectors on each of two devices
    assert all(block % MIN_BLOCK == 0 for block in shapes if block < total)
    assert (block_for(1, 256), block_for(17, 256), block_for(65, 256)) == (16, 64, 256)
    assert (block_for(129, 2700), block_for(513, 2700), block_for(2700, 2700)) == (512, 1024, 3072)


@pytest.fixture(scope="module")
def runs_at_half_step():
    """16 states above the k3 bound (κ2 = -0.1: phase 1 leaves residuals) and below it (κ2 = -0.2:
    they arrive), with 4 of 16 states certified, and without certification; every compiled call's
    step count and rows recorded."""
    from _quiet import quiet

    from stabjax.sweep.plan.initial_conditions import uniform_homogeneous_ball

    x0 = uniform_homogeneous_ball(("x1", "x2", "x3"), 0.1, (1, 2, 1), 16, 0).x0
    law = laws.unicycle(**{**GAINS, "kappa2": np.array([-0.1, -0.2])})
    calls = []
    original = driver.simulate_batch

    def recording(params, constants, x, **keywords):
        calls.append((keywords["plan"].steps_per_phase, x.shape[0]))
        return original(params, constants, x, **keywords)

    driver.simulate_batch = recording
    try:
        certified = quiet(driver.simulate, systems.unicycle(), law, x0, certification=Certification(sample=4), **RUN)
        with_certification = list(calls)
        calls.clear()
        alone = quiet(driver.simulate, systems.unicycle(), law, x0, **RUN)
    finally:
        driver.simulate_batch = original
    return certified, with_certification, alone, list(calls)


def test_the_discriminating_run_rides_in_certifications_call_with_the_same_verdicts(runs_at_half_step):
    certified, with_certification, alone, alone_calls = runs_at_half_step
    half = 2 * RUN["steps_per_half_period"]
    # the case is not vacuous: unchecked states need the run at dt/2, some are held (in_tol), some arrive
    unchecked = certified.certified == -1
    assert sum(steps == half for steps, _ in alone_calls) == 1
    assert np.sum((alone.status == Status.IN_TOL) & unchecked) >= 2
    assert np.sum(np.isfinite(alone.floor_ratio) & (alone.status == Status.SETTLED) & unchecked) >= 2
    # one call at dt/2 with certification: the checked states and the undecided unchecked ones together
    assert sum(steps == half for steps, _ in with_certification) == 1
    # the unchecked states' verdicts are those of the discriminating run alone (the same run at dt/2, in
    # a block of another size: equal up to the last bits XLA may change between compiled shapes)
    np.testing.assert_array_equal(certified.status[unchecked], alone.status[unchecked])
    for name in ("floor_ratio", "final_norm_ratio", "settling_time", "settling_time_lower"):
        np.testing.assert_allclose(
            getattr(certified, name)[unchecked], getattr(alone, name)[unchecked], rtol=1e-9, err_msg=name
        )
    # and those of the checked states dt/2 certified (their metrics are the run at dt's, as alone)
    first = certified.certify_level == 1
    assert first.sum() >= 2
    np.testing.assert_array_equal(certified.status[first], alone.status[first])
    np.testing.assert_allclose(certified.floor_ratio[first], alone.floor_ratio[first], rtol=1e-9)


T0_POINTS = """
system = "unicycle"
law = "unicycle"
[parameters]
T = 2.0
nu = 0.5
kappa1 = -0.5
kappa2 = -0.1
l = 3.0
k2 = 5.0
k3 = 5.0
[sweep]
k1 = [10.0, 20.0, 40.0]
t0 = [0.0, 0.5, 1.0, 1.5]
[initial_conditions]
kind = "grid"
coordinates = ["x1", "x2"]
ranges = [[-0.5, 0.5], [0.0, 0.0001]]
resolution = [3, 2]
fixed = { x3 = 0.0 }
[integration]
method = "rk4"
steps_per_half_period = 100
periods = 1
tol = 1e-6
"""


def test_a_swept_t0_runs_only_its_own_points_each_in_the_right_cell(tmp_path):
    from _sweep_fakes import fake_simulate
    from test_sweep_spec import write

    from stabjax.sweep import run_sweep

    rows = []

    def recording(system, law, x0, **options):
        rows.append((options["horizon"].t0, np.shape(law.k1)[0], np.shape(x0)[0]))
        return fake_simulate(system, law, x0, **options)

    ds = run_sweep(write(tmp_path, T0_POINTS), simulate=recording)
    # one batch of 12 points x 6 states: one call per t0 with its 3 points, not all 12 as padding
    assert sorted(rows) == [(t0, 3, 6) for t0 in (0.0, 0.5, 1.0, 1.5)]
    # every cell holds its own point's values: the stand-in's time is (sum of the parameters) |x0|_inf
    fixed = 2.0 + 0.5 - 0.5 - 0.1 + 3.0 + 5.0 + 5.0
    for k1 in (10.0, 20.0, 40.0):
        for t0 in (0.0, 0.5, 1.0, 1.5):
            times = ds["settling_time"].sel(k1=k1, t0=t0).transpose("x1", "x2").values
            product = (fixed + k1) * np.maximum.outer(np.abs(ds["x1"].values), np.abs(ds["x2"].values))
            expected = np.where(product < 3.0, product, np.inf)
            np.testing.assert_allclose(times, expected, rtol=1e-12)


def test_the_walltime_benchmarks_reduced_variants_are_the_shipped_specs_with_fewer_states(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks.sweep_walltime import REDUCED, SPECS, spec_text
    from stabjax.sweep.spec.sweep_spec import load_spec

    for name in SPECS:
        shipped = load_spec(Path(__file__).resolve().parents[1] / "sweeps" / f"{name}.toml")
        path = tmp_path / f"{name}.toml"
        path.write_text(spec_text(name, full=False))
        reduced = load_spec(path)
        for (section, key), value in REDUCED[name].items():
            if section == "initial_conditions":
                assert np.all(np.asarray(getattr(reduced.initial_conditions, key)) == value)
                assert np.all(value < np.asarray(getattr(shipped.initial_conditions, key)))
        # the same structure: the same axes (some with fewer values), step, horizon, method
        assert [k for k, _ in reduced.swept] == [k for k, _ in shipped.swept]
        assert all(set(v) <= set(dict(shipped.swept)[k]) for k, v in reduced.swept)
        assert reduced.integration.step == shipped.integration.step
        assert reduced.integration.horizon == shipped.integration.horizon
        assert reduced.integration.method == shipped.integration.method
