"""The start time t0: durations from t0 of the periodic laws against exact phase-2 arrival times."""

import warnings

import _unicycle_reference as reference
import numpy as np
import pytest

import stabjax
from stabjax import laws, systems
from stabjax.integrators import SemiImplicitEuler

LAW = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)


def exact_from(t0, x1, T=2.0, k1=10.0):
    """x2 = x3 = 0: phase 1 (kT, kT + T/2) moves nothing, phase 2 runs ẋ1 = -k1{x1}^{1/2}, under which
    |x1|^{1/2} falls at k1/2 per unit time (READING.md, scalar check). Durations from t0, by hand."""
    root = np.sqrt(np.abs(x1))
    t, out = t0, np.full(x1.shape, np.nan)
    remaining = root.copy()
    while np.any(np.isnan(out)):
        phase_start = np.floor(t / (T / 2)) * (T / 2)
        phase_end = phase_start + T / 2
        in_phase_2 = int(np.floor(t / (T / 2) + 1e-12)) % 2 == 1
        if in_phase_2:
            needed = remaining / (k1 / 2)
            done = np.isnan(out) & (needed <= phase_end - t)
            out[done] = t + needed[done] - t0
            remaining = np.maximum(remaining - (phase_end - t) * k1 / 2, 0)
        t = phase_end
    return out


def _run(t0, steps=400, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        x1 = np.array([0.5, 0.04, 0.2])
        x0 = np.stack([x1, 0 * x1, 0 * x1], -1)
        return x1, stabjax.simulate(
            systems.unicycle(),
            laws.unicycle(**LAW),
            x0,
            periods=2,
            steps_per_half_period=steps,
            t0=t0,
            tol=1e-6,
            **{"method": "rk4", **options},
        )


@pytest.mark.parametrize("t0", [0.0, 0.3, 1.0, 1.9, 2.3])
def test_settling_durations_from_t0_match_the_exact_arrival(t0):
    x1, result = _run(t0)
    exact = exact_from(t0, x1)
    assert np.all(result.converged)
    # each bar contains the exact duration; the times are within 0.03 s (8 steps of 2.5e-3 at most)
    assert np.all(np.abs(result.settling_time - exact) <= result.settling_time_error), (result.settling_time, exact)
    assert np.all(np.abs(result.settling_time - exact) < 0.03)
    assert result.attrs()["t0"] == t0 if t0 else "t0" not in result.attrs()


def test_only_t0_mod_T_matters_and_t0_must_be_on_the_step_grid():
    _, first = _run(0.3)
    _, later = _run(2.3)
    np.testing.assert_array_equal(first.status, later.status)
    np.testing.assert_allclose(first.settling_time, later.settling_time, rtol=1e-12)
    with pytest.raises(ValueError, match=r"t0 = 0.001 is not on the step grid .* nearest start times are 0 and 0.0025"):
        _run(0.001)
    with pytest.raises(ValueError, match="t0 must be a finite time >= 0"):
        _run(-1.0)


def test_certification_at_half_the_step_keeps_t0():
    x1, result = _run(1.9, certify=True)
    exact = exact_from(1.9, x1)
    # the dt/2 run starts at the same t0 (twice the start step): its times are durations from t0 too
    assert np.all(np.abs(result.settling_time_refined - exact) < 0.03)


T0_SWEEP = """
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
k1 = [10.0, 20.0]
t0 = [0.0, 0.3, 1.0, 1.9]
[initial_conditions]
kind = "grid"
coordinates = ["x1", "x2"]
ranges = [[-0.5, 0.5], [0.0, 0.0001]]
resolution = [5, 2]
fixed = { x3 = 0.0 }
[integration]
method = "rk4"
steps_per_half_period = 400
periods = 2
tol = 1e-6
chunk_size = 7
"""


def test_a_t0_dimension_in_a_sweep_with_its_worst_case(tmp_path):
    from test_streaming import assert_same_result
    from test_sweep_spec import write

    from stabjax.sweep import sweep_to_file

    spec = write(tmp_path, T0_SWEEP)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = sweep_to_file(spec, tmp_path / "t0.nc")
        streamed = sweep_to_file(spec, tmp_path / "t0.zarr").load()
    assert_same_result(ds, streamed)
    assert ds["settling_time"].dims == ("k1", "t0", "x1", "x2") and ds["t0"].attrs["units"] == "s"
    line = ds.sel(x2=0.0)
    for k1 in line.k1.values:
        for t0 in line.t0.values:
            x1 = line.x1.values
            times = line["settling_time"].sel(k1=k1, t0=t0).values
            moving = x1 != 0
            exact = exact_from(float(t0), x1[moving], k1=float(k1))
            np.testing.assert_array_less(np.abs(times[moving] - exact), 0.03)
    worst = ds["settling_time_worst_t0"]
    assert worst.dims == ("k1", "x1", "x2")
    np.testing.assert_array_equal(worst.values, ds["settling_time"].max("t0").values)
    np.testing.assert_array_equal(ds["basin_fraction_worst_t0"].values, ds["basin_fraction"].min("t0").values)
    # the worst case over t0 against the largest exact duration over the four start times
    x1 = line.x1.values[line.x1.values != 0]
    exact_worst = np.max([exact_from(t0, x1, k1=10.0) for t0 in (0.0, 0.3, 1.0, 1.9)], axis=0)
    np.testing.assert_array_less(np.abs(worst.sel(k1=10.0, x2=0.0).values[line.x1.values != 0] - exact_worst), 0.03)


def test_the_reference_solver_names_what_it_cannot_do_with_t0():
    with pytest.raises(ValueError, match=r"t0 = 1.0: the reference solver starts at t = 0 \(mod T\) only"):
        _run(1.0, method="reference")


# the stiff gains (k3 = 1200 > h ≈ 1126), as in test_periodic_settling
STIFF = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)


def test_a_start_inside_phase_2_measures_the_floor_after_the_last_switch():
    # from t0 = 1.25 the run ends at 3.25, a quarter period into phase 2; the settling (x1 -> 0, 7 ms
    # after 3.0) must not be judged on a floor window that straddles 3.0: with the end of phase 1 in
    # it (x1 ≈ 6e-4 still) no level below 0.06 was usable and every error bar was 1.0 s
    x0 = np.random.default_rng(5).uniform(-0.1, 0.1, size=(24, 3))
    t0 = 1.25
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = stabjax.simulate(
            systems.unicycle_approx(),
            laws.unicycle(**STIFF),
            x0,
            t0=t0,
            periods=1,
            steps_per_half_period=1000,
            method=SemiImplicitEuler(components="declared"),
            tol=1e-4,
            certify=True,
        )
    # the rest of phase 2 by hand on the approximation: u2 = 0 holds x3, x1 reaches 0 (within
    # 2 |x1|^{1/2}/k1 <= 0.064 s < 0.75 s) and x2 moves by ∫ u1 x3 = -x1(t0) x3; then a period from 2.0
    at_period_start = np.stack([0 * x0[:, 0], x0[:, 1] - x0[:, 0] * x0[:, 2], x0[:, 2]], -1)
    expected = (STIFF["T"] - t0) + reference.sliding_settling_times(STIFF, at_period_start)
    assert np.all(np.isfinite(expected)) and np.all(result.converged)
    gap = np.abs(result.settling_time - expected)
    assert np.mean(gap <= result.settling_time_error) >= 0.95, (gap, result.settling_time_error)
    assert np.mean(gap <= 5e-3 * expected) >= 0.95
    assert np.median(result.settling_time_error) < 2e-2
    assert np.mean(result.certified[result.converged] == 1) >= 0.95


@pytest.mark.slow  # 23 s; the t0 path stays in the default run (t0 dimension, start inside phase 2)
def test_a_start_late_in_phase_1_uses_the_laws_tail_exponent():
    # from t0 = 0.25, phase 1 has 0.75 s to settle (x2, x3) and leaves x3 ~ 1e-4; in phase 2 only x1
    # moves, and the ladder sees two or three levels of its descent above the floor: too few for
    # Aitken. The law's exponent (ρ̄'s x1 term, p = -κ1 (ν - κ2) = 0.35) needs two. Before it: 0 of 24
    # within 0.5 % (median gap 6.8e-3 s, bars 2.0e-2 s, 19 tails flagged as spanning a switch)
    x0 = np.random.default_rng(7).uniform(-0.05, 0.05, size=(24, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = stabjax.simulate(
            systems.unicycle(),
            laws.unicycle(**STIFF),
            x0,
            t0=0.25,
            periods=1,
            steps_per_half_period=1000,
            method="semi_implicit_euler",
            tol=1e-4,
            certify=True,
        )
    # the rest of phase 1 by numpy RK4 at h = 1e-5, then phase 2's x1 arrival exactly:
    # |x1|^{-κ1}/(-κ1 k1 cos x3) with x3 held (u2 = 0)
    x = x0.copy()
    for _ in range(75_000):
        x = reference._rk4(x, 1e-5, STIFF, 0, False)
    assert np.abs(x[:, 1:]).max() < 2e-4
    kappa1, k1 = STIFF["kappa1"], STIFF["k1"]
    exact = 0.75 + np.abs(x[:, 0]) ** (-kappa1) / (-kappa1 * k1 * np.cos(x[:, 2]))
    assert np.all(result.converged)
    gap = np.abs(result.settling_time - exact)
    assert np.mean(gap <= result.settling_time_error) >= 0.95, (gap, result.settling_time_error)
    assert np.mean(gap <= 5e-3 * exact) >= 0.95, gap / exact
    assert np.median(result.settling_time_error) < 5e-3
    assert np.mean(result.certified == 1) >= 0.95
