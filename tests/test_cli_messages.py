"""Messages and exit codes on the way in and out: a binary spec, Ctrl-C while a cluster starts and
during shutdown, a stale lock, ``simulate`` under ``jax.jit``."""

import json
import os
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
from _quiet import quiet
from _sweep_fakes import fake_simulate
from click.testing import CliRunner
from test_sweep_real import GRID
from test_sweep_spec import write

from stabjax import laws, simulate, systems
from stabjax.cli import main
from stabjax.sweep import SpecError, partial_path, sweep_to_file


def test_a_binary_spec_names_the_file_and_says_it_is_not_toml_text(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(tmp_path / "out.nc")])
    assert result.exit_code == 2
    assert str(spec) in result.output and "not TOML text" in result.output
    assert "Traceback" not in result.output


def test_simulate_under_jit_says_what_to_jit_instead():
    law = laws.integrator_power(kappa=-0.5, k=1.0)

    def settling_time(x0):
        return simulate(systems.integrator(), law, x0, t1=2.0, dt=0.01).settling_time

    with pytest.raises(TypeError, match="not traceable") as caught:
        jax.jit(settling_time)(np.array([[0.5]]))
    assert "stabjax.simulation" in str(caught.value) or "law(t, x)" in str(caught.value)


def test_a_stale_lock_says_how_old_it_is_and_how_to_remove_it(tmp_path):
    spec = write(tmp_path, GRID.replace("certify = 8", "certify = false"))
    out = tmp_path / "out.nc"

    def interrupt(computed):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep_to_file(spec, out, simulate=fake_simulate, after_chunk=interrupt)
    lock = partial_path(out) / "lock"
    lock.write_text(json.dumps({"host": "a-batch-node-that-is-gone", "pid": 4242}))
    two_hours_ago = time.time() - 2 * 3600 - 60
    os.utime(lock, (two_hours_ago, two_hours_ago))
    with pytest.raises(SpecError) as caught:
        sweep_to_file(spec, out, simulate=fake_simulate)
    message = str(caught.value)
    assert "a-batch-node-that-is-gone" in message and "4242" in message
    assert "2.0 h ago" in message  # taken 2 h 1 min ago
    assert str(lock) in message and "remove" in message


def _children(pid):
    """Process ids whose parent is ``pid`` (from /proc)."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as handle:
                    fields = handle.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry))
    return found


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="finds the worker processes in /proc")
def test_ctrl_c_while_the_cluster_starts_exits_130_in_one_line(tmp_path):
    pytest.importorskip("distributed")
    spec = write(tmp_path, GRID)
    command = [sys.executable, "-m", "stabjax", "sweep", str(spec), "-o", str(tmp_path / "o.nc"), "--workers", "2"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(_children(process.pid)) < 2:  # the cluster's processes are starting
        time.sleep(0.05)
    time.sleep(0.5)
    os.killpg(process.pid, signal.SIGINT)  # a terminal's Ctrl-C reaches the whole process group
    out, err = process.communicate(timeout=120)
    err = err.decode()
    assert process.returncode == 130, err
    assert "Traceback" not in err and "AssertionError" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "interrupted" in lines[0], err
    assert not (tmp_path / "o.nc").exists()


def test_ctrl_c_during_shutdown_after_a_complete_write_exits_0(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    import stabjax.sweep.run.distributed as executor

    class ClusterInterruptedOnClose:
        def close(self):
            raise KeyboardInterrupt

    client = distributed.Client(
        processes=False,
        n_workers=1,
        threads_per_worker=1,
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": ":0"},
    )
    monkeypatch.setattr(executor, "connect", lambda scheduler=None, workers=None: (client, ClusterInterruptedOnClose()))
    spec = write(tmp_path, GRID.replace("certify = 8", "certify = false"))
    out = tmp_path / "o.nc"
    try:
        result = quiet(CliRunner().invoke, main, ["sweep", str(spec), "-o", str(out), "--workers", "1", "-q"])
    finally:
        client.close()
    assert result.exit_code == 0, result.output
    assert out.exists() and "complete" in result.output
