"""Sweeps on a real Dask cluster: a LocalCluster of worker processes, the same file as in-process,
a worker killed mid-sweep and a client interrupted mid-sweep losing nothing."""

import os
import signal

import pytest
from _quiet import quiet
from click.testing import CliRunner
from test_streaming import assert_same_result
from test_sweep_real import GRID
from test_sweep_spec import write

from stabjax.cli import main
from stabjax.sweep import open_result, partial_path, sweep_to_file
from stabjax.sweep.run.distributed import local_cluster

distributed = pytest.importorskip("distributed")

#: a unicycle grid of 2 x 25 trajectories in 10 chunks of one row, each long enough (a few tenths of
#: a second) for a worker to die while it holds some of them
CHUNKED = GRID.replace("steps_per_half_period = 200", "steps_per_half_period = 400").replace(
    "chunk_size = 7", "chunk_size = 5"
)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The in-process result of ``CHUNKED`` (NetCDF)."""
    folder = tmp_path_factory.mktemp("reference")
    return quiet(sweep_to_file, write(folder, CHUNKED), folder / "in_process.nc")


@pytest.fixture(scope="module")
def client():
    cluster = local_cluster(2)
    with distributed.Client(cluster) as connection:
        yield connection
    cluster.close()


def test_two_worker_processes_write_the_in_process_file(tmp_path, reference, client):
    assert len(client.nthreads()) == 2 and set(client.nthreads().values()) == {1}
    pids = client.run(os.getpid)
    assert os.getpid() not in pids.values() and len(set(pids.values())) == 2  # real worker processes
    spec = write(tmp_path, CHUNKED)
    quiet(sweep_to_file, spec, tmp_path / "cluster.nc", client=client)
    quiet(sweep_to_file, spec, tmp_path / "cluster.zarr", client=client)
    assert_same_result(reference, open_result(tmp_path / "cluster.nc"))
    assert_same_result(reference, open_result(tmp_path / "cluster.zarr"))
    assert open_result(tmp_path / "cluster.nc").attrs["device"].startswith("dask: 2 worker(s), 2 thread(s)")


@pytest.mark.slow  # 11 s; test_worker_loss kills a worker without a nanny in the default run
def test_a_worker_killed_mid_sweep_loses_nothing(tmp_path, reference, client):
    before = client.run(os.getpid)
    victim = sorted(before.values())[0]
    killed = []

    def kill_a_worker(computed):
        if computed == 2 and not killed:  # chunks are in flight on both workers (four submitted at once)
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    out = tmp_path / "killed.zarr"
    quiet(sweep_to_file, write(tmp_path, CHUNKED), out, client=client, after_chunk=kill_a_worker)
    assert killed
    client.wait_for_workers(2, timeout=60)
    assert victim not in client.run(os.getpid).values()  # the nanny started a new worker process
    assert_same_result(reference, open_result(out))


def test_an_interrupted_client_resumes_from_the_finished_chunks(tmp_path, reference, client):
    spec = write(tmp_path, CHUNKED)
    out = tmp_path / "resumed.nc"

    def interrupt(computed):
        if computed == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        quiet(sweep_to_file, spec, out, client=client, after_chunk=interrupt)
    kept = len(list(partial_path(out).glob("L0_*.npz")))
    assert kept == 4 and not out.exists()
    computed = []
    quiet(sweep_to_file, spec, out, client=client, after_chunk=computed.append)
    assert len(computed) == 10 - kept  # only the unfinished chunks ran again
    assert_same_result(reference, open_result(out))


def test_cli_workers_and_scheduler(tmp_path, reference, client):
    spec = write(tmp_path, CHUNKED)
    address = client.scheduler.address
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(tmp_path / "cli.nc"), "--scheduler", address])
    assert result.exit_code == 0, result.output
    assert "dask: 2 worker(s), 2 thread(s) at tcp://" in result.output
    assert_same_result(reference, open_result(tmp_path / "cli.nc"))
    both = CliRunner().invoke(
        main, ["sweep", str(spec), "-o", str(tmp_path / "x.nc"), "--workers", "2", "--scheduler", address]
    )
    assert both.exit_code == 2 and "give one" in both.output
    nobody = CliRunner().invoke(
        main, ["sweep", str(spec), "-o", str(tmp_path / "y.nc"), "--scheduler", "tcp://127.0.0.1:9"]
    )
    assert nobody.exit_code == 2 and "no Dask scheduler answers there" in nobody.output
    assert "Traceback" not in nobody.output and not (tmp_path / "y.nc.partial").exists()


@pytest.mark.slow  # 19 s; workers keep the uniform, killed-worker, resume and CLI cases by default
def test_a_refined_sweep_on_workers_writes_the_in_process_file(tmp_path, client):
    """Through the CLI (``--scheduler``): each parameter point's levels are tasks, two points at once."""
    from test_sweep_layout import SLICE_TWO_POINTS

    spec = write(tmp_path, SLICE_TWO_POINTS.replace("resolution = 12", "resolution = 6"))
    in_process = quiet(sweep_to_file, spec, tmp_path / "here.nc")
    address = client.scheduler.address
    result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(tmp_path / "cluster.nc"), "--scheduler", address])
    assert result.exit_code == 0, result.output
    on_workers = open_result(tmp_path / "cluster.nc")
    assert on_workers.attrs["device"].startswith("dask: 2 worker(s)")
    assert int(on_workers["refinement_level"].max()) == 2  # both levels refined something
    assert_same_result(in_process, on_workers)


@pytest.mark.slow  # 8 s; as the refined one
def test_a_sequential_sweep_on_workers_writes_the_in_process_file(tmp_path, client):
    from test_sequential import SEQUENTIAL

    spec = write(tmp_path, SEQUENTIAL)
    in_process = quiet(sweep_to_file, spec, tmp_path / "here.nc")
    on_workers = quiet(sweep_to_file, spec, tmp_path / "cluster.zarr", client=client).load()
    assert on_workers.attrs["device"].startswith("dask: 2 worker(s)")
    assert len(set(on_workers["n_sampled"].values.tolist())) > 1  # points stopped after different batches
    assert_same_result(in_process, on_workers)
