"""Status and advice that fit the case, and warnings that speak to the user, once."""

import subprocess
import sys
import warnings

import jax.numpy as jnp
import numpy as np
import pytest
from test_sweep_spec import write

from stabjax import Status, laws, simulate, systems
from stabjax import settling as settling_module

TOL = 1e-4


def _stuck(floor, max_norm):
    """A carry whose final window sits at ``floor`` (not decreasing) after a peak ``max_norm``."""
    levels = settling_module.levels_for(jnp.asarray(TOL))
    carry = settling_module.init_carry(jnp.asarray(max_norm), levels)
    carry = carry._replace(window_first=jnp.asarray(floor), window_second=jnp.asarray(floor))
    return carry, levels


@pytest.mark.parametrize(
    "floor, max_norm, expected",
    [
        (99.6, 2000.0, Status.NOT_SETTLED),  # stuck far from the origin: not a floor near it
        (4e-2, 1.0, Status.CHATTERING),  # 400 tol: the RK4 2-cycle of the stiff unicycle
        (0.2, 1.0, Status.NOT_SETTLED),  # beyond the ladder's top ball (1000 tol)
    ],
)
def test_chattering_only_on_a_floor_near_tol(floor, max_norm, expected):
    carry, levels = _stuck(floor, max_norm)
    assert settling_module.LEVELS == len(levels)
    status = settling_module.classify(carry, jnp.inf, floor_ceiling=levels[-1])
    assert int(status) == expected


def test_simulate_warns_at_the_users_line_with_advice_that_applies():
    law = laws.unicycle(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)
    x0 = np.array([[0.0, 0.0, 0.1]])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulate(systems.unicycle_approx(), law, x0, periods=1, dt=1e-4, method="rk4", norm="max", certify=True)
    (floor,) = [w for w in caught if "stalled on a floor" in str(w.message)]
    assert floor.filename == __file__
    assert "certify to tell" not in str(floor.message)  # it certified already


ZARR_SPEC = """
system = "integrator"
law = "integrator_power"
[parameters]
kappa = -0.5
[sweep]
k = [1.0, 2.0]
[initial_conditions]
kind = "box"
low = [-1.0]
high = [1.0]
count = 6
[integration]
method = "euler"
t1 = 3.0
dt = 0.01
"""


@pytest.mark.slow  # 14 s; the CLI warning test above runs a sweep in the default run
def test_a_zarr_sweep_on_the_command_line_prints_no_library_noise(tmp_path):
    spec = write(tmp_path, ZARR_SPEC)
    run = subprocess.run(
        [sys.executable, "-m", "stabjax", "sweep", str(spec), "-o", str(tmp_path / "o.zarr")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert "ZarrUserWarning" not in run.stderr and "Warning" not in run.stderr, run.stderr
    assert ".py:" not in run.stderr, run.stderr  # no source line of stabjax's internals


def _stabjax(*args):
    return subprocess.run([sys.executable, "-m", "stabjax", *args], capture_output=True, text=True, timeout=300)


def test_command_line_warnings_are_one_line_without_source_and_quiet_silences_them(tmp_path):
    from test_sweep_real import GRID  # k3 = 5 < h: outside the theorem's hypotheses, the run goes on

    spec = write(tmp_path, GRID)
    loud = _stabjax("sweep", str(spec), "-o", str(tmp_path / "a.nc"))
    assert loud.returncode == 0, loud.stderr
    warned = [line for line in loud.stderr.splitlines() if "outside the hypotheses" in line]
    assert len(warned) == 1 and warned[0].startswith("Warning: "), loud.stderr
    assert ".py:" not in loud.stderr and "simulate(" not in loud.stderr, loud.stderr
    silent = _stabjax("sweep", str(spec), "-o", str(tmp_path / "b.nc"), "-q")
    assert silent.returncode == 0 and silent.stderr == "", silent.stderr


@pytest.mark.slow  # 53 s: two cluster start-ups; -q in-process stays in the default run
def test_quiet_silences_the_workers_and_the_dashboard_says_nothing(tmp_path):
    pytest.importorskip("distributed")
    from test_sweep_real import GRID

    run = _stabjax("sweep", str(write(tmp_path, GRID)), "-o", str(tmp_path / "w.zarr"), "--workers", "1", "-q")
    assert run.returncode == 0, run.stderr
    assert run.stderr == "", run.stderr
    import socket

    with socket.socket() as taken:  # 8787, distributed's default HTTP port, held by "another cluster"
        try:
            taken.bind(("", 8787))
            taken.listen()
        except OSError:
            pass  # someone else holds it: the same case
        loud = _stabjax("sweep", str(write(tmp_path, GRID)), "-o", str(tmp_path / "x.zarr"), "--workers", "1")
    assert "8787" not in loud.stderr and "already in use" not in loud.stderr, loud.stderr
