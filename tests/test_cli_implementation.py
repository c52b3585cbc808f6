"""``stabjax simulate`` with the implementation flags: the loop metrics in the table and in --json,
bad values as usage errors naming the option."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from _quiet import quiet
from click.testing import CliRunner

import stabjax
from stabjax import Implementation, laws, systems
from stabjax.cli import main

#: ẋ = -k{x}^{1/2}, k = 1, from x0 = 2 and -0.5, dt = 0.01 over 4 s
BASE = ["simulate", "integrator_power", "--param", "kappa=-0.5", "--param", "k=1"]
BASE += ["--x0", "2", "--x0", "-0.5", "--t1", "4", "--dt", "0.01", "--method", "rk4", "--tol", "1e-3"]
FLAGS = ["--sample-period", "0.02", "--noise", "1e-4", "--noise-kind", "homogeneous", "--saturation", "0.5"]
FLAGS += ["--disturbance", "0.01", "--disturbance-kind", "sinusoidal", "--disturbance-frequency", "3", "--delay", "1"]
IMPLEMENTATION = Implementation(
    sample_period=0.02,
    noise=1e-4,
    noise_kind="homogeneous",
    saturation=0.5,
    disturbance=0.01,
    disturbance_kind="sinusoidal",
    disturbance_frequency=3.0,
    delay=1,
)
LOOP = ("ultimate_bound", "practical_settling_time", "peak_control", "control_effort", "control_variation")


@pytest.fixture(scope="module")
def direct():
    return quiet(
        stabjax.simulate,
        systems.integrator(),
        laws.integrator_power(kappa=-0.5, k=1.0),
        np.array([[2.0], [-0.5]]),
        t1=4.0,
        dt=0.01,
        method="rk4",
        tol=1e-3,
        implementation=IMPLEMENTATION,
    )


def test_json_has_the_loop_metrics_of_simulate(direct):
    result = CliRunner().invoke(main, [*BASE, *FLAGS, "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["implementation"]["implementation_sample_period"] == 0.02
    for i, entry in enumerate(out["trajectories"]):
        for name in LOOP:
            value = float(np.asarray(getattr(direct, name))[i])
            assert entry[name] == (value if np.isfinite(value) else None), name
    # |u| = k |x|^(1/2) = 1.41 at x0 = 2 is clipped to the bound: the peak is the bound itself
    assert out["trajectories"][0]["peak_control"] == pytest.approx(0.5, rel=1e-12)


def test_table_shows_the_loop_metrics(direct):
    result = CliRunner().invoke(main, [*BASE, *FLAGS])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("implemented loop:"))
    assert "sample_period = 0.02" in lines[start] and "saturation = 0.5" in lines[start]
    header, first = lines[start + 1].split(), lines[start + 2].split()
    assert header[1:] == ["ultimate_bound", "practical_t", "peak_|u|", "int_|u|^2", "TV(u)"]
    assert float(first[3]) == pytest.approx(0.5, rel=1e-3)
    assert float(first[1]) == pytest.approx(float(np.asarray(direct.ultimate_bound)[0]), rel=1e-3)


@pytest.mark.parametrize(
    ("flags", "option"),
    [
        (["--sample-period", "0.015"], "--sample-period"),  # not a whole multiple of dt = 0.01
        (["--sample-period", "0"], "--sample-period"),
        (["--noise", "-1"], "--noise"),
        (["--noise", "1e-4,1e-4"], "--noise"),  # one state
        (["--saturation", "0"], "--saturation"),
        (["--delay", "1"], "--delay"),  # without a sample period
        (["--delay", "-1", "--sample-period", "0.02"], "--delay"),
        (["--disturbance-period", "1"], "--disturbance-period"),  # without a disturbance
        (["--noise-kind", "gaussian", "--noise", "1e-4"], "--noise-kind"),
    ],
)
def test_bad_values_are_usage_errors_naming_the_option(flags, option):
    result = CliRunner().invoke(main, [*BASE, *flags])
    assert result.exit_code == 2, result.output
    assert option in result.output and "Traceback" not in result.output


@pytest.mark.slow
def test_json_on_stdout_of_the_command():
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    command = [sys.executable, "-c", "from stabjax.cli import main; main()", *BASE, "--sample-period", "0.02", "--json"]
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert [t["status"] for t in out["trajectories"]] and set(LOOP) <= set(out["trajectories"][0])
