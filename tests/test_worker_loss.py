"""A worker without a nanny killed mid-sweep (a preempted batch job): on a scheduler and two
``--no-nanny`` workers started as separate processes, ``kill -9`` of one worker while it holds
chunks; the client resubmits them and the file equals the in-process one."""

import os
import signal
import subprocess
import sys
import time

import pytest
from _quiet import quiet
from test_distributed import CHUNKED
from test_streaming import assert_same_result
from test_sweep_spec import write

from stabjax.sweep import open_result, sweep_to_file

distributed = pytest.importorskip("distributed")


def _start(*args, log):
    return subprocess.Popen(
        [sys.executable, "-m", *args], stdout=log, stderr=subprocess.STDOUT, env=os.environ.copy(), cwd=os.getcwd()
    )


@pytest.fixture
def nannyless_cluster(tmp_path):
    """``(client, worker processes)``: a scheduler and two nanny-less one-thread workers, each its own process."""
    scheduler_file = tmp_path / "scheduler.json"
    log = open(tmp_path / "cluster.log", "w")
    processes = [
        _start(
            "distributed.cli.dask_scheduler",
            "--host=127.0.0.1",
            "--port=0",
            "--no-dashboard",
            f"--scheduler-file={scheduler_file}",
            log=log,
        )
    ]
    try:
        for _ in range(300):
            if scheduler_file.exists() and scheduler_file.stat().st_size:
                break
            time.sleep(0.1)
        workers = [
            _start(
                "distributed.cli.dask_worker",
                "--no-nanny",
                "--nthreads=1",
                "--no-dashboard",
                "--host=127.0.0.1",
                f"--scheduler-file={scheduler_file}",
                log=log,
            )
            for _ in range(2)
        ]
        processes += workers
        with distributed.Client(scheduler_file=str(scheduler_file), timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            yield client, workers
    finally:
        for process in reversed(processes):
            if process.poll() is None:
                process.kill()
            process.wait()
        log.close()


def test_a_nannyless_worker_killed_mid_sweep_loses_nothing(tmp_path, nannyless_cluster):
    client, workers = nannyless_cluster
    spec = write(tmp_path, CHUNKED)
    reference = quiet(sweep_to_file, spec, tmp_path / "in_process.nc")
    killed = []

    def kill_a_worker(computed):
        if computed == 2 and not killed:  # both workers hold chunks (four in flight)
            os.kill(workers[0].pid, signal.SIGKILL)
            killed.append(workers[0].pid)

    out = tmp_path / "killed.nc"
    quiet(sweep_to_file, spec, out, client=client, after_chunk=kill_a_worker)
    assert killed and workers[0].wait(timeout=10) == -signal.SIGKILL
    assert len(client.nthreads()) == 1  # nobody restarted it: the survivor computed the lost chunks
    assert_same_result(reference, open_result(out))
