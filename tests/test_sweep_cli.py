"""End to end: ``stabjax sweep`` with the real simulator."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner
from test_sweep_spec import write

import stabjax
from stabjax.cli import main
from stabjax.sweep import open_result, partial_path

TINY = """
title = "tiny integrator sweep"
system = "integrator"
law = "integrator_power"
[parameters]
kappa = -0.5
[sweep]
k = [0.5, 1.0, 2.0]
[initial_conditions]
kind = "box"
low = [-1.0]
high = [1.0]
count = 40
seed = 7
[integration]
method = "rk4"
dt = 0.005
t1 = 3.0
tol = 1e-3
"""


def test_cli_round_trip_and_agreement_with_simulate(tmp_path):
    spec = write(tmp_path, TINY)
    out = tmp_path / "tiny.nc"
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    ds = open_result(out)
    assert ds["settling_time"].dims == ("k", "sample")
    x0 = ds["initial_state"].values
    # exact settling time of ẋ = -k{x}^{1/2}: 2|x0|^{1/2}/k (READING.md, scalar check)
    exact = 2 * np.sqrt(np.abs(x0[:, 0]))[None, :] / ds.k.values[:, None]
    # away from the horizon, and from the origin where the settling ladder has few levels
    settles = (exact < 3.0 - 0.1) & (np.abs(x0[:, 0]) > 0.2)[None, :]
    np.testing.assert_array_equal(ds["converged"].values.astype(bool)[settles], True)
    np.testing.assert_allclose(ds["settling_time"].values[settles], exact[settles], rtol=1e-5)  # measured 7.3e-7
    assert ds["basin_fraction"].values == pytest.approx(ds["converged"].values.mean(-1))
    # the same points simulated directly
    law = stabjax.laws.integrator_power(kappa=-0.5, k=ds.k.values)
    direct = stabjax.simulate(stabjax.systems.integrator(), law, x0, t1=3.0, dt=0.005, tol=1e-3, method="rk4")
    # kappa is a compile-time constant in the direct call (a scalar) but traced in the sweep (a batch
    # axis): the powers are evaluated differently (sqrt against exp(a log)), so equal to rounding
    np.testing.assert_allclose(ds["settling_time"].values, direct.settling_time, rtol=1e-12)
    np.testing.assert_array_equal(ds["status"].values, direct.status)
    assert ds.attrs["norm"].startswith("rho_bar")  # the simulator's default settling norm


DI_MAX_NORM = """
system = "double_integrator"
law = "di_g2"
[parameters]
kappa = -0.25
k1 = 1.0
[sweep]
k2 = [3.0, 6.0]
[initial_conditions]
kind = "box"
low = [-1.0, -1.0]
high = [1.0, 1.0]
count = 8
seed = 3
[integration]
method = "rk4"
dt = 0.01
t1 = 6.0
tol = 1e-3
norm = "max"
"""


def test_spec_norm_reaches_the_simulator(tmp_path):
    out = tmp_path / "di.nc"
    result = CliRunner().invoke(main, ["sweep", str(write(tmp_path, DI_MAX_NORM)), "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    ds = open_result(out)
    assert ds.attrs["norm"] == "max_i |x_i|"
    law = stabjax.laws.di_g2(kappa=-0.25, k1=1.0, k2=ds.k2.values)
    kwargs = dict(t1=6.0, dt=0.01, tol=1e-3, method="rk4")
    x0 = ds["initial_state"].values
    direct = {
        norm: stabjax.simulate(stabjax.systems.double_integrator(), law, x0, norm=norm, **kwargs)
        for norm in ("max", "homogeneous")
    }
    np.testing.assert_array_equal(ds["settling_time"].values, direct["max"].settling_time)
    np.testing.assert_array_equal(ds["final_norm"].values, direct["max"].final_norm)
    # and the option matters: ρ̄ = |x1| + |x2|^(4/3) is not |x|_inf
    assert not np.array_equal(direct["homogeneous"].settling_time, direct["max"].settling_time)


def _spec_for_kill(tmp_path):
    text = TINY.replace("count = 40", "count = 400").replace("tol = 1e-3", "tol = 1e-3\nchunk_size = 50")
    text = text.replace("k = [0.5, 1.0, 2.0]", "k = [0.5, 1.0, 2.0, 4.0]")
    return write(tmp_path, text, "kill.toml")


@pytest.mark.slow
def test_kill_9_then_resume_gives_identical_file(tmp_path):
    spec = _spec_for_kill(tmp_path)
    env = dict(os.environ)
    command = [sys.executable, "-m", "stabjax", "sweep", str(spec), "-q", "-o"]
    whole, out = tmp_path / "whole.nc", tmp_path / "out.nc"
    subprocess.run(command + [str(whole)], check=True, env=env)
    process = subprocess.Popen(command + [str(out)], env=env)
    partial = partial_path(out)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(partial.glob("L0_*.npz"))) < 3:
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert not out.exists()
    done_before = len(list(partial.glob("L0_*.npz")))
    assert done_before >= 3
    subprocess.run(command + [str(out)], check=True, env=env)
    # identical up to the start time (a fresh run started later; bytes are compared in
    # test_sweep_runner with a fixed clock)
    resumed, fresh = open_result(out), open_result(whole)
    for ds in (resumed, fresh):
        del ds.attrs["created"], ds.attrs["history"]
    xr.testing.assert_identical(resumed, fresh)


@pytest.mark.slow
def test_two_devices_match_one(tmp_path):
    spec = write(tmp_path, TINY)
    outputs = []
    for count in (1, 2):
        out = tmp_path / f"dev{count}.nc"
        env = {**os.environ, "XLA_FLAGS": f"--xla_force_host_platform_device_count={count}"}
        subprocess.run([sys.executable, "-m", "stabjax", "sweep", str(spec), "-q", "-o", str(out)], check=True, env=env)
        outputs.append(open_result(out))
    assert outputs[1].attrs["device"] == "cpu x2" and outputs[0].attrs["device"] == "cpu x1"
    for name in ("settling_time", "status", "max_norm", "final_norm"):
        np.testing.assert_array_equal(outputs[0][name].values, outputs[1][name].values)


def test_an_existing_output_is_refused_and_a_foreign_one_never_replaced(tmp_path):
    spec = write(tmp_path, TINY)
    runner = CliRunner()
    # a folder named like a Zarr output, holding someone's files: never removed
    foreign = tmp_path / "mine.zarr"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("not stabjax's")
    for extra in ([], ["--overwrite"]):
        result = runner.invoke(main, ["sweep", str(spec), "-o", str(foreign), "-q", *extra])
        assert result.exit_code == 2, result.output
        assert str(foreign) in result.output and "Traceback" not in result.output
        assert (foreign / "notes.txt").read_text() == "not stabjax's"
    assert not (tmp_path / "mine.zarr.partial").exists()  # refused before any work
    # a foreign file under a NetCDF name: refused with and without --overwrite
    text = tmp_path / "table.nc"
    text.write_text("x,y\n1,2\n")
    for extra in ([], ["--overwrite"]):
        result = runner.invoke(main, ["sweep", str(spec), "-o", str(text), "-q", *extra])
        assert result.exit_code == 2 and str(text) in result.output, result.output
        assert text.read_text() == "x,y\n1,2\n"
    # our own result: refused without --overwrite, replaced with it
    out = tmp_path / "tiny.nc"
    assert runner.invoke(main, ["sweep", str(spec), "-o", str(out), "-q"]).exit_code == 0
    stamp = out.stat().st_mtime_ns
    again = runner.invoke(main, ["sweep", str(spec), "-o", str(out), "-q"])
    assert again.exit_code == 2 and "--overwrite" in again.output and out.stat().st_mtime_ns == stamp
    replaced = runner.invoke(main, ["sweep", str(spec), "-o", str(out), "-q", "--overwrite"])
    assert replaced.exit_code == 0, replaced.output
    assert open_result(out)["settling_time"].shape == (3, 40)


def test_a_foreign_partial_directory_is_never_removed(tmp_path):
    spec = write(tmp_path, TINY)
    partial = tmp_path / "tiny.nc.partial"
    partial.mkdir()
    (partial / "keep.me").write_text("data")
    for extra in ([], ["--restart"]):
        result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(tmp_path / "tiny.nc"), "-q", *extra])
        assert result.exit_code == 2 and "not a stabjax partial" in result.output
        assert (partial / "keep.me").read_text() == "data"


def test_settling_time_quantile_intervals_contain_the_exact_quantiles(tmp_path):
    # ẋ = -k{x}^{1/2} from x0 uniform in [-1, 1]: T = 2|x0|^{1/2}/k, so the q-quantile of T is 2√q/k;
    # 400 states, k = 1 and 2 (every state settles within t1 = 3)
    text = (
        TINY.replace("count = 40", "count = 400").replace("k = [0.5, 1.0, 2.0]", "k = [1.0, 2.0]")
        + "[measures]\nquantiles = [0.1, 0.5, 0.9]\n"
    )
    spec = write(tmp_path, text)
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(tmp_path / "q.nc"), "-q"])
    assert result.exit_code == 0, result.output
    ds = open_result(tmp_path / "q.nc")
    exact = 2 * np.sqrt(ds["quantile"].values)[None, :] / ds["k"].values[:, None]
    lower, upper = ds["settling_time_quantile_lower"].values, ds["settling_time_quantile_upper"].values
    assert np.all(lower <= exact) and np.all(exact <= upper), (lower, exact, upper)
    assert np.all(lower <= ds["settling_time_quantile"].values) and np.all(ds["settling_time_quantile"].values <= upper)
    assert np.all(upper - lower < 0.5 * exact)  # 400 points: measured 8 % (q = 0.9) to 46 % (q = 0.1) of exact
