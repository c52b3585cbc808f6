"""Bad input: a clear message naming the parameter or the file and key, never a traceback."""

import warnings

import numpy as np
import pytest
from click.testing import CliRunner
from test_sweep_cli import TINY
from test_sweep_spec import write

from stabjax import laws, simulate, systems
from stabjax.cli import main
from stabjax.sweep import load_spec, plan_sweep, sweep_to_file

UNICYCLE_SPEC = """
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
kind = "box"
low = [-0.1, -0.1, -0.1]
high = [0.1, 0.1, 0.1]
count = 4
[integration]
dt = 0.3
periods = 1
"""


def test_check_runs_the_step_planning_and_names_the_key(tmp_path):
    spec = write(tmp_path, UNICYCLE_SPEC)  # dt = 0.3 does not divide T/2 = 1
    with pytest.raises(Exception, match=r"integration\.dt: .*not a whole number") as error:
        plan_sweep(load_spec(spec))
    assert type(error.value).__name__ == "SpecError"
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(tmp_path / "x.nc"), "--check"])
    assert result.exit_code == 2 and "integration.dt" in result.output and "Traceback" not in result.output
    assert not (tmp_path / "x.nc.partial").exists()


@pytest.mark.parametrize(
    "options, named",
    [
        (dict(periods=-2, steps_per_half_period=100), "periods must be a finite positive number"),
        (dict(periods=0, steps_per_half_period=100), "periods must be a finite positive number"),
        (dict(periods=1, dt=-0.01), "dt must be a finite positive number"),
        (dict(periods=1, steps_per_half_period=100, blowup=0.0), "blowup must be a finite positive"),
    ],
)
def test_signs_are_named_before_anything_runs(options, named):
    law = laws.default_law("unicycle")
    with pytest.raises(ValueError, match=named):
        simulate(systems.unicycle(), law, [[0.01, 0.01, 0.01]], **options)


def test_parameters_outside_the_hypotheses_warn_and_run():
    law = laws.default_law("unicycle", kappa2=0.3, k2=-5.0)
    with pytest.warns(UserWarning, match=r"outside the hypotheses of thm:unicycle_LFTS_1: .*kappa2.*k2_positive"):
        result = simulate(systems.unicycle(), law, [[0.01, 0.01, 0.01]], periods=1, steps_per_half_period=50)
    assert result.status.shape == (1,)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # inside the hypotheses: no such warning
        simulate(
            systems.unicycle(),
            laws.default_law("unicycle"),
            [[0.0, 0.0, 0.0]],
            periods=1,
            steps_per_half_period=50,
            tol=1e-3,
        )


def test_outputs_of_another_format_are_refused(tmp_path):
    spec = write(tmp_path, TINY)
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(tmp_path / "x.csv"), "-q"])
    assert result.exit_code == 2 and "must end in .nc" in result.output
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "x.csv.partial").exists()
    with pytest.raises(ValueError, match="must end in .nc"):
        sweep_to_file(spec, tmp_path / "y.h5")


def test_plot_of_something_that_is_not_a_result_names_it(tmp_path):
    fake = tmp_path / "notes.nc"
    fake.write_text("just text")
    folder = tmp_path / "folder.nc"
    folder.mkdir()
    for target in (fake, folder):
        result = CliRunner().invoke(main, ["plot", str(target), "-o", str(tmp_path / "f.png")])
        assert result.exit_code == 2, result.output
        assert str(target) in result.output and "Traceback" not in result.output


def test_simulate_rejects_bad_trajectory_options_before_simulating(tmp_path):
    base = ["simulate", "unicycle", "--x0", "0.01,0.01,0.01", "--periods", "1"]
    bad_every = CliRunner().invoke(main, [*base, "--trajectory", str(tmp_path / "t.nc"), "--save-every", "0"])
    assert bad_every.exit_code == 2 and "--save-every" in bad_every.output
    missing = tmp_path / "no" / "such" / "t.nc"
    bad_path = CliRunner().invoke(main, [*base, "--trajectory", str(missing)])
    assert bad_path.exit_code == 2 and "--trajectory" in bad_path.output
    assert "settling_time" not in bad_path.output  # refused before the table, i.e. before simulating


def test_the_readme_cli_example_settles_as_shown():
    result = CliRunner().invoke(
        main,
        [
            "simulate",
            "unicycle",
            "--param",
            "kappa2=-0.2",
            "--param",
            "l=4",
            "--param",
            "k2=5",
            "--param",
            "k3=1200",
            "--x0",
            "0.05,0.02,-0.02",
            "--periods",
            "1",
            "--steps-per-half-period",
            "1000",
            "--method",
            "semi_implicit_euler",
            "--tol",
            "1e-4",
            "--certify",
        ],
    )
    assert result.exit_code == 0, result.output
    row = result.output.strip().splitlines()[-1].split()
    assert row[-3] == "settled" and row[-1] == "yes"
    assert float(row[-2]) == pytest.approx(1.0430, abs=5e-4)
    assert np.isfinite(float(row[-2]))


def test_a_sweep_too_large_for_memory_is_refused_under_check(tmp_path):
    spec = write(tmp_path, TINY.replace('kind = "box"', 'kind = "box"').replace("count = 40", "count = 10000000000"))
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(tmp_path / "big.nc"), "--check"])
    assert result.exit_code == 2, result.output
    assert "initial_conditions.count" in result.output and "GiB" in result.output and "Traceback" not in result.output


def test_audit_names_the_parameter_behind_non_positive_weights():
    result = CliRunner().invoke(main, ["audit", "unicycle", "--param", "kappa2=0.5"])
    assert result.exit_code == 2, result.output
    assert "kappa2 = 0.5" in result.output and "phase 1" in result.output


def test_an_unwritable_output_folder_is_named(tmp_path):
    spec = write(tmp_path, TINY)
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", "/proc/x.nc", "-q"])
    assert result.exit_code == 2 and "/proc" in result.output and ".partial" not in result.output


def test_a_bound_on_two_parameters_names_both_keys(tmp_path):
    # nu = 2 breaks 1+κ2-ν > 0 (unicycle-u-2-0-T/2) for every swept kappa2: the fixed nu is named too
    spec = write(
        tmp_path,
        UNICYCLE_SPEC.replace("dt = 0.3", "dt = 0.01").replace("nu = 0.5", "nu = 2.0").replace("kappa2 = -0.1\n", "")
        + "[sweep]\nkappa2 = [-0.2, -0.1]\n",
    )
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(tmp_path / "x.nc"), "--check"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "parameters.nu" in result.output and "sweep.kappa2" in result.output
    assert "kappa2 = [-0.2 -0.1] with nu = 2 violates 1+κ2-ν > 0" in result.output
    with pytest.raises(laws.LawParameterError, match="with nu = 2 violates") as error:
        laws.default_law("unicycle").replace(nu=2.0)
    assert error.value.parameters == ("kappa2", "nu")


def test_a_full_disk_is_refused_before_the_first_chunk(tmp_path, monkeypatch):
    # HDF5 segfaulted on a real full disk in the final write: stabjax checks the space first
    from collections import namedtuple

    import stabjax.output_files as dataset_module

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(dataset_module.shutil, "disk_usage", lambda folder: usage(2**30, 2**30 - 4096, 4096))
    spec = write(tmp_path, TINY)
    out = tmp_path / "full.nc"
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(out), "-q"])
    assert result.exit_code == 2, result.output
    assert str(out) in result.output and "not enough disk space" in result.output and "KiB free" in result.output
    assert not out.exists() and not (tmp_path / "full.nc.partial").exists()
    assert "Traceback" not in result.output
    monkeypatch.undo()
    again = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(out), "-q"])
    assert again.exit_code == 0, again.output


def test_check_prints_the_cost_with_a_calibrated_wall_time(tmp_path):
    spec = write(tmp_path, TINY.replace("[integration]", "[integration]\nchunk_size = 7"))
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(tmp_path / "x.zarr"), "--check", "--workers", "2"])
    assert result.exit_code == 0, result.output
    # 3 values of k x 40 states in chunks of one point x 7 states (6 per point, the last padded):
    # 18 chunks of 7 padded trajectories x 600 RK4 steps (t1 = 3, dt = 0.005), and the verdict's
    # discriminating run at dt/2 (twice the steps) for the share simulation.discriminate.SHIPPED_SHARE = 1
    assert "trajectories: 120 in 18 chunk(s)" in result.output
    assert f"steps: 600 per trajectory, {18 * (7 + 2 * 7) * 600:,} trajectory-steps in all" in result.output
    assert "results stream to the Zarr store" in result.output
    assert "with 2 worker(s) as fast as this machine, at" in result.output and "M trajectory-steps/s" in result.output
    assert "calibrated here on 7 states" in result.output
    assert "tasks: 18 simulate calls (one per chunk)" in result.output
    assert not (tmp_path / "x.zarr").exists() and not (tmp_path / "x.zarr.partial").exists()
