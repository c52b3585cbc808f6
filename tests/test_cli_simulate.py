"""``stabjax simulate``: the table against the exact settling time of ẋ = -k{x}^{1+κ}."""

import numpy as np
import xarray as xr
from click.testing import CliRunner

from stabjax.cli import main


def test_simulate_table_and_trajectory(tmp_path):
    out = tmp_path / "traj.nc"
    result = CliRunner().invoke(
        main,
        [
            "simulate",
            "integrator_power",
            "--param",
            "kappa=-0.5",
            "--param",
            "k=1",
            "--x0",
            "0.25",
            "--x0",
            "-0.64",
            "--t1",
            "3",
            "--dt",
            "0.001",
            "--tol",
            "1e-4",
            "--method",
            "rk4",
            "--trajectory",
            str(out),
            "--save-every",
            "10",
        ],
    )
    assert result.exit_code == 0, result.output
    rows = [line.split() for line in result.output.splitlines()[2:4]]
    # exact: |x0|^{1/2} / (k/2) = 1.0 and 1.6 (READING.md, scalar check)
    assert [r[4] for r in rows] == ["settled", "settled"]
    np.testing.assert_allclose([float(r[5]) for r in rows], [1.0, 1.6], atol=5e-3)
    traj = xr.open_dataset(out, engine="h5netcdf")
    exact = np.maximum(np.sqrt(0.25) - traj.time.values / 2, 0) ** 2
    np.testing.assert_allclose(traj.x.values[0, :, 0], exact, atol=1e-4)


def test_simulate_bad_input_exit_2():
    runner = CliRunner()
    for args in (
        ["unicycle", "--param", "kappa1=-2", "--x0", "0,0,0"],
        ["unicycle", "--param", "nope=1", "--x0", "0,0,0"],
        ["unicycle", "--x0", "0,0"],
        ["unicycle", "--system", "slider", "--x0", "0,0,0"],
    ):
        result = runner.invoke(main, ["simulate", *args])
        assert result.exit_code == 2, (args, result.output)
        assert "Traceback" not in result.output


def test_help_mentions_options():
    expected = {
        "simulate": ("--x0", "--param", "--system", "--certify", "import path"),
        "sweep": ("--restart", "--overwrite", "--workers", "--scheduler", "--check"),
    }
    for command, options in expected.items():
        result = CliRunner().invoke(main, [command, "--help"])
        assert result.exit_code == 0, result.output
        assert [o for o in options if o not in result.output] == []
