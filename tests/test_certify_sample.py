"""The certification sample (``certify`` = a sample size) is drawn from the initial-state index
with a seed: the same states at every parameter point, whatever the chunking."""

import numpy as np
import pytest
from _quiet import quiet
from test_sweep_real import GRID
from test_sweep_spec import write

from stabjax import laws, simulate, systems
from stabjax.sweep import run_sweep


def test_the_sample_is_a_function_of_the_index_alone():
    from stabjax.simulation.certify import certified_states

    everything = certified_states(np.arange(1000), 1000, 37, seed=3)
    assert everything.sum() == 37
    # any split of the index range into blocks draws the same states
    parts = [certified_states(np.arange(a, b), 1000, 37, seed=3) for a, b in ((0, 7), (7, 500), (500, 1000))]
    np.testing.assert_array_equal(np.concatenate(parts), everything)
    assert not np.array_equal(certified_states(np.arange(1000), 1000, 37, seed=4), everything)
    assert certified_states(np.arange(5), 5, 37, seed=3).all()  # a sample as large as the population: all


def test_a_sweeps_certification_does_not_depend_on_chunk_size(tmp_path):
    small = quiet(run_sweep, write(tmp_path, GRID))  # chunk_size = 7, certify = 8
    other = quiet(run_sweep, write(tmp_path, GRID.replace("chunk_size = 7", "chunk_size = 50"), "b.toml"))
    for name in ("certified", "status_refined"):
        np.testing.assert_array_equal(small[name].values, other[name].values, err_msg=name)
    # another chunk size is another compiled shape: XLA's vector loops may round the last digit apart
    for name in ("settling_time_refined", "floor_refined", "settling_time_error"):
        np.testing.assert_allclose(small[name].values, other[name].values, rtol=1e-12, atol=0, err_msg=name)
    checked = (small["certified"].values >= 0).reshape(2, 25)  # (law, k1, x1, x2): two points of 25 states
    # the same 8 of the 25 states at both parameter points
    assert np.all(checked.sum(axis=-1) == 8)
    np.testing.assert_array_equal(checked[0], checked[1])


@pytest.mark.slow  # 19 s; the sample by index stays in the default run (chunk-size and index tests)
def test_simulate_checks_the_same_states_at_every_point():
    law = laws.integrator_power(k=np.array([1.0, 2.0, 3.0]), kappa=-0.5)
    x0 = np.linspace(-1, 1, 40)[:, None]
    result = quiet(simulate, systems.integrator(), law, x0, t1=4.0, dt=0.01, certify=5, chunk_size=16)
    checked = result.certified >= 0
    assert checked.shape == (3, 40) and np.all(checked.sum(axis=-1) == 5)
    assert np.all(checked == checked[0])
    again = quiet(simulate, systems.integrator(), law, x0, t1=4.0, dt=0.01, certify=5, chunk_size=7)
    np.testing.assert_array_equal(result.certified, again.certified)
