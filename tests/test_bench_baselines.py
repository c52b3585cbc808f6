"""The benchmark baselines: each agrees with the others and with stabjax (tiny sizes, no timing)."""

import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.baselines import diffrax_const, numba_rk4, numpy_rk4, scipy_ivp  # noqa: E402
from benchmarks.unicycle_throughput import compare, stabjax_run  # noqa: E402
from benchmarks.workload import Workload, relative_difference, settling_from_norms  # noqa: E402

# one period, tol reached by part of the batch: settling times are finite and well conditioned
SMALL = Workload(n_trajectories=24, periods=1, steps_per_half_period=500, tol=1e-3)
RUNNERS = {
    "numpy": numpy_rk4.run,
    "numba": numba_rk4.run,
    "diffrax": lambda w, x: diffrax_const.run(w, x, chunk_size=16),  # two chunks, last one padded
}


@pytest.fixture(scope="module")
def small_results():
    x0 = SMALL.initial_states()
    results = {name: run(SMALL, x0) for name, run in RUNNERS.items()}
    results["stabjax"] = stabjax_run(SMALL, x0)
    results["scipy"] = scipy_ivp.run(SMALL, x0[:3])  # per-trajectory Python: a few suffice
    return results


def test_small_workload_is_not_vacuous(small_results):
    settling = small_results["numpy"].settling_time_at_tol
    assert 0 < np.isfinite(settling).sum() < settling.size  # both settled and unsettled cases
    assert np.all(settling[np.isfinite(settling)] > 0)


@pytest.mark.parametrize("name", ["numpy", "numba", "diffrax", "scipy"])
def test_baseline_agrees_with_stabjax(small_results, name):
    result = small_results[name]
    n = len(result.max_norm)
    agreement = compare(result, small_results["stabjax"].take(slice(0, n)))
    assert agreement["inf_mismatch"] == 0
    assert agreement["settling_max_rel"] <= 1e-9
    assert agreement["max_norm_max_rel"] <= 1e-9
    # one period stays before the regime where rounding is amplified (see RESULTS.md)
    assert agreement["final_state_frac_within_rtol"] == 1.0


def test_baselines_agree_with_each_other(small_results):
    numpy_result = small_results["numpy"]
    for name in ("numba", "diffrax"):
        other = small_results[name]
        assert relative_difference(other.settling_time_at_tol, numpy_result.settling_time_at_tol).max() <= 1e-9
        assert relative_difference(other.final_state, numpy_result.final_state).max() <= 1e-9


@pytest.mark.parametrize("name", ["numpy", "numba", "diffrax", "scipy", "stabjax"])
def test_exact_settling_time_of_phase_two(name):
    """x2 = x3 = 0: phase 1 holds x still, phase 2 gives ẋ1 = -k1{x1}^{1/2}, so
    √|x1(t)| = √|x1(0)| - (k1/2)(t - T/2) and |x1| = tol at t = T/2 + 2(√|x1(0)| - √tol)/k1."""
    workload = Workload(n_trajectories=2, periods=1, steps_per_half_period=1000, tol=1e-3)
    x0 = np.array([[0.09, 0.0, 0.0], [-0.04, 0.0, 0.0]])
    exact = workload.T / 2 + 2 * (np.sqrt(np.abs(x0[:, 0])) - np.sqrt(workload.tol)) / workload.k1
    run = {**RUNNERS, "scipy": scipy_ivp.run, "stabjax": stabjax_run}[name]
    result = run(workload, x0)
    # RK4 is exact to ~1e-12 here; the linear interpolation within a step errs by ~h^2 x''/(8|x'|)
    np.testing.assert_allclose(result.settling_time_at_tol, exact, rtol=1e-4)
    np.testing.assert_array_equal(result.max_norm, np.abs(x0[:, 0]))
    np.testing.assert_array_equal(result.final_state[:, 1:], 0.0)


def test_settling_from_norms_definition():
    dt = 0.1
    norms = np.array(
        [
            [3.0, 2.0, 1.0, 0.5, 0.0],  # last above tol at k = 2: 0.2 + 0.1 (1 - 0.75)/(1 - 0.5)
            [0.5, 2.0, 0.5, 0.4, 0.3],  # re-exit: last above at k = 1
            [0.1, 0.2, 0.3, 0.2, 0.1],  # never above: 0
            [0.1, 0.2, 0.3, 0.2, 0.9],  # above at the end: inf
        ]
    )
    expected = [0.25, 0.1 + 0.1 * (2.0 - 0.75) / 1.5, 0.0, np.inf]
    np.testing.assert_allclose(settling_from_norms(norms, dt, 0.75), expected, rtol=1e-15)


def test_fixed_step_solver_takes_exactly_the_requested_steps():
    from scipy.integrate import solve_ivp

    solution = solve_ivp(lambda t, y: -y, (0.0, 1.0), [1.0], method=scipy_ivp.FixedStepRK4, n_steps=250)
    assert solution.t.size == 251 and solution.t[-1] == 1.0
    np.testing.assert_allclose(np.diff(solution.t), 1 / 250, rtol=1e-12)
    # classical RK4 on ẏ = -y: y1 = (1 - h + h²/2 - h³/6 + h⁴/24)^n exactly
    h = 1 / 250
    np.testing.assert_allclose(solution.y[0, -1], (1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24) ** 250, rtol=1e-13)


def test_workload_rejects_bad_sizes():
    with pytest.raises(ValueError, match="n_trajectories"):
        Workload(n_trajectories=0)
    with pytest.raises(ValueError, match="tol"):
        Workload(tol=-1.0)


def test_bench_cli_help_and_bad_option():
    from benchmarks.unicycle_throughput import main

    runner = CliRunner()
    help_result = runner.invoke(main, ["--help"])
    assert help_result.exit_code == 0 and "--trajectories" in help_result.output
    bad = runner.invoke(main, ["--only", "stabjax,fortran", "--devices", "1", "-n", "2"])
    assert bad.exit_code == 2 and "fortran" in bad.output
    assert "Traceback" not in bad.output


@pytest.mark.slow
def test_bench_cli_end_to_end(tmp_path):
    from benchmarks.unicycle_throughput import main

    arguments = [
        "-n",
        "8",
        "--periods",
        "1",
        "--steps-per-half-period",
        "100",
        "--repeats",
        "1",
        "--scipy-sample",
        "2",
        "--diffrax-sample",
        "8",
        "--check-sample",
        "8",
        "--devices",
        "1",
        "--json",
        str(tmp_path / "r.json"),
    ]
    result = CliRunner().invoke(main, arguments)
    assert result.exit_code == 0, result.output
    assert "M traj-steps/s" in result.output and (tmp_path / "r.json").is_file()
