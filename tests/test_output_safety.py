"""Every output stabjax writes: no file clobbered, no link followed, no run deleted, nothing half-written
that reads as a result (issue 21 items 1-6). Real files, real processes, a real small filesystem."""

import json
import os
import shutil
import socket
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from _sweep_fakes import fake_simulate
from click.testing import CliRunner
from test_sweep_cli import TINY as CLI_TINY
from test_sweep_spec import GOOD, write

import stabjax
from stabjax.cli import main
from stabjax.sweep import SpecError, load_spec, open_result, partial_path, plan_sweep, sweep_to_file
from stabjax.sweep.run import checkpoint
from stabjax.sweep.store import partial as partial_module

SMALL_CHUNKS = GOOD.replace("periods = 1", "periods = 1\nchunk_size = 10")

#: ẋ = -k{x}^{1/2}: a sweep of 3 points x 40 states, 4 chunks
# the command-line test spec in chunks of 30, so that a sweep has several chunks to lose or keep
TINY = CLI_TINY.replace("tol = 1e-3\n", "tol = 1e-3\nchunk_size = 30\n")

SIMULATE = ["simulate", "integrator_power", "--x0", "0.5", "--t1", "2", "--dt", "0.01"]
FIXED_TIME = "2026-01-01T00:00:00+00:00"


class Interrupt(Exception):
    pass


def interrupt_after(k):
    def hook(computed):
        if computed >= k:
            raise Interrupt

    return hook


@pytest.fixture
def fixed_clock(monkeypatch):
    monkeypatch.setattr(partial_module, "now", lambda: FIXED_TIME)
    monkeypatch.setattr(checkpoint, "now", lambda: FIXED_TIME)


def _interrupted(tmp_path, spec, name, chunks=2):
    out = tmp_path / name
    with pytest.raises(Interrupt):
        sweep_to_file(spec, out, simulate=fake_simulate, after_chunk=interrupt_after(chunks))
    return out


def _listing(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


# -- 1. every output: refuse an existing file, never through a link, replace only stabjax's ------------------


def test_simulate_trajectory_refuses_a_foreign_file_and_a_link_and_replaces_its_own(tmp_path):
    runner = CliRunner()
    notes = tmp_path / "notes.txt"
    notes.write_text("keep")
    for extra in ([], ["--overwrite"]):
        result = runner.invoke(main, [*SIMULATE, "--trajectory", str(notes), *extra])
        assert result.exit_code == 2, result.output
        assert str(notes) in result.output and "Traceback" not in result.output
        assert notes.read_text() == "keep"
    target = tmp_path / "target.nc"
    target.write_text("someone's")
    link = tmp_path / "link.nc"
    link.symlink_to(target)
    dangling = tmp_path / "dangling.nc"
    dangling.symlink_to(tmp_path / "nowhere.nc")
    for path in (link, dangling):
        result = runner.invoke(main, [*SIMULATE, "--trajectory", str(path), "--overwrite"])
        assert result.exit_code == 2 and "link" in result.output, result.output
        assert path.is_symlink()
    assert target.read_text() == "someone's" and not (tmp_path / "nowhere.nc").exists()
    # our own trajectory file: refused without --overwrite, replaced with it, never half-written
    own = tmp_path / "traj.nc"
    assert runner.invoke(main, [*SIMULATE, "--trajectory", str(own)]).exit_code == 0
    assert xr.open_dataset(own, engine="h5netcdf").attrs["stabjax_version"] == stabjax.__version__
    stamp = own.stat().st_mtime_ns
    again = runner.invoke(main, [*SIMULATE, "--trajectory", str(own)])
    assert again.exit_code == 2 and "--overwrite" in again.output and own.stat().st_mtime_ns == stamp
    replaced = runner.invoke(main, [*SIMULATE, "--x0", "0.25", "--trajectory", str(own), "--overwrite"])
    assert replaced.exit_code == 0, replaced.output
    assert xr.open_dataset(own, engine="h5netcdf")["x"].shape[0] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling.nc", "link.nc", "notes.txt", "target.nc", "traj.nc"]


@pytest.fixture(scope="module")
def small_result(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plot")
    out = folder / "tiny.nc"
    sweep_to_file(write(folder, TINY), out, simulate=fake_simulate)
    return out


@pytest.mark.parametrize("extension", ["png", "pdf", "svg"])
def test_plot_refuses_a_foreign_file_and_a_link_and_replaces_its_own(tmp_path, small_result, extension):
    runner = CliRunner()
    plot = ["plot", str(small_result), "-o"]
    foreign = tmp_path / f"photo.{extension}"
    foreign.write_bytes(b"\x89PNG\r\n\x1a\n someone's picture")
    for extra in ([], ["--overwrite"]):
        result = runner.invoke(main, [*plot, str(foreign), *extra])
        assert result.exit_code == 2 and str(foreign) in result.output, result.output
        assert foreign.read_bytes() == b"\x89PNG\r\n\x1a\n someone's picture"
    link = tmp_path / f"link.{extension}"
    link.symlink_to(foreign)
    result = runner.invoke(main, [*plot, str(link), "--overwrite"])
    assert result.exit_code == 2 and "link" in result.output, result.output
    assert link.is_symlink() and foreign.read_bytes().endswith(b"someone's picture")
    own = tmp_path / f"fig.{extension}"
    assert runner.invoke(main, [*plot, str(own)]).exit_code == 0
    stamp = own.stat().st_mtime_ns
    again = runner.invoke(main, [*plot, str(own)])
    assert again.exit_code == 2 and "--overwrite" in again.output and own.stat().st_mtime_ns == stamp
    replaced = runner.invoke(main, [*plot, str(own), "--overwrite"])
    assert replaced.exit_code == 0, replaced.output
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([foreign.name, link.name, own.name])


# -- 2. --restart respects a live lock ---------------------------------------------------------------------


@pytest.mark.parametrize("where", ["this host", "another host"])
def test_restart_respects_a_live_lock(tmp_path, where):
    spec = write(tmp_path, SMALL_CHUNKS)
    out = _interrupted(tmp_path, spec, "locked.nc")
    partial = partial_path(out)
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        host = socket.gethostname() if where == "this host" else "node-17.cluster.example"
        (partial / "lock").write_text(json.dumps({"host": host, "pid": holder.pid}))
        before = _listing(partial)
        with pytest.raises(SpecError, match=f"pid {holder.pid}"):
            sweep_to_file(spec, out, simulate=fake_simulate, restart=True)
        assert _listing(partial) == before and not out.exists()
    finally:
        holder.kill()
        holder.wait()


# -- 3. a partial directory is stabjax's only if its manifest says so ----------------------------------------


def test_a_foreign_folder_with_a_manifest_json_is_never_removed(tmp_path):
    spec = write(tmp_path, TINY)
    partial = tmp_path / "w.nc.partial"
    partial.mkdir()
    (partial / "manifest.json").write_text("{}")
    (partial / "index.html").write_text("x")
    for extra in ([], ["--restart"]):
        result = CliRunner().invoke(main, ["sweep", str(spec), "-o", str(tmp_path / "w.nc"), "-q", *extra])
        assert result.exit_code == 2 and "not a stabjax partial" in result.output, result.output
        assert _listing(partial) == {"index.html": b"x", "manifest.json": b"{}"}


def test_restart_removes_only_what_stabjax_wrote_and_says_what_it_left(tmp_path, fixed_clock):
    spec = write(tmp_path, SMALL_CHUNKS)
    whole = tmp_path / "whole.nc"
    sweep_to_file(spec, whole, simulate=fake_simulate)
    out = _interrupted(tmp_path, spec, "mixed.nc")
    partial = partial_path(out)
    (partial / "notes.txt").write_text("mine")
    (partial / "L0_99999.npz").write_bytes(b"a file of the same pattern the manifest does not list")
    calls = []

    def counting(*args, **kwargs):
        calls.append(1)
        return fake_simulate(*args, **kwargs)

    with pytest.warns(UserWarning, match=r"notes\.txt") as caught:
        sweep_to_file(spec, out, simulate=counting, restart=True)
    assert any("L0_99999.npz" in str(w.message) for w in caught)
    n_chunks = len(plan_sweep(load_spec(spec)).chunks)
    assert len(calls) == n_chunks  # restarted: nothing of the old run was kept
    assert out.read_bytes() == whole.read_bytes()
    # the foreign files stay, and so does their folder; nothing of stabjax's is left in it
    assert _listing(partial) == {
        "L0_99999.npz": b"a file of the same pattern the manifest does not list",
        "notes.txt": b"mine",
    }


# -- 4. the lock is held until the output is in place ----------------------------------------------------------


# 14 s each: the NetCDF case in the slow set (the lock is held the same way for both formats)
@pytest.mark.parametrize("suffix", [pytest.param(".nc", marks=pytest.mark.slow), ".zarr"])
def test_a_second_run_during_the_final_write_is_refused(tmp_path, monkeypatch, suffix):
    if suffix == ".zarr":
        pytest.importorskip("zarr")
    spec = write(tmp_path, TINY)
    out = tmp_path / f"race{suffix}"
    seen = {}

    def second_run():
        seen["second"] = subprocess.run(
            [sys.executable, "-m", "stabjax", "sweep", str(spec), "-q", "-o", str(out)],
            capture_output=True,
            text=True,
            timeout=300,
        )

    # between the last chunk and the final rename: the final write of each format
    if suffix == ".zarr":
        from stabjax.sweep.store import zarr_output as sink

        finish = sink.ZarrSink.finish

        def finish_after_a_second_run(self, *args, **kwargs):
            second_run()
            return finish(self, *args, **kwargs)

        monkeypatch.setattr(sink.ZarrSink, "finish", finish_after_a_second_run)
    else:
        from stabjax.sweep import api as module

        write_dataset = module.write_dataset

        def write_after_a_second_run(*args, **kwargs):
            second_run()
            return write_dataset(*args, **kwargs)

        monkeypatch.setattr(module, "write_dataset", write_after_a_second_run)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sweep_to_file(spec, out, simulate=fake_simulate)
    second = seen["second"]
    assert second.returncode == 2, second.stderr
    assert f"pid {os.getpid()}" in second.stderr
    result = open_result(out)
    reference = sweep_to_file(spec, tmp_path / f"reference{suffix}", simulate=fake_simulate)
    np.testing.assert_array_equal(result["settling_time"].values, reference["settling_time"].values)
    assert not partial_path(out).exists() and not (tmp_path / f".race{suffix}.writing").exists()


# -- 5. a full disk: refused before HDF5 meets it, a failed write removed, resumed ----------------------------


@pytest.fixture
def small_disk(tmp_path):
    """A 3 MB tmpfs (mounted when this process may; skipped with the reason when it may not)."""
    folder = tmp_path / "disk"
    folder.mkdir()
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("a 3 MB tmpfs needs mount and root (the full-disk tests run on a real small filesystem)")
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(folder)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def _fill(folder: Path, leave: int) -> Path:
    """A filler file that leaves ``leave`` bytes free in ``folder``."""
    filler = folder / "filler.bin"
    filler.unlink(missing_ok=True)
    free = shutil.disk_usage(folder).free
    with open(filler, "wb") as handle:
        handle.write(b"\0" * max(0, free - leave))
    return filler


def test_a_small_sweep_runs_on_a_small_disk(small_disk, tmp_path):
    spec = write(tmp_path, TINY)
    out = sweep_to_file(spec, small_disk / "tiny.nc", simulate=fake_simulate)
    assert (small_disk / "tiny.nc").stat().st_size < 100_000 and out["settling_time"].shape == (3, 40)


#: a child process: the sweep, started at FIXED_TIME, whose disk fills after its last chunk but for ``leave`` bytes
FULL_DISK_RUN = """
import shutil, sys
from pathlib import Path
sys.path.insert(0, {tests!r})
from _sweep_fakes import fake_simulate
from stabjax.sweep import load_spec, plan_sweep, sweep_to_file
from stabjax.sweep.run import checkpoint
from stabjax.sweep.store import partial

partial.now = checkpoint.now = lambda: {clock!r}
if not {checked}:  # as if the space check had passed: the write itself meets the full disk
    for module in list(sys.modules.values()):
        if getattr(module, "__name__", "").startswith("stabjax") and hasattr(module, "require_disk_space"):
            module.require_disk_space = lambda *args, **kwargs: None
n_chunks = len(plan_sweep(load_spec({spec!r})).chunks)


def fill(computed):
    if computed == n_chunks:
        free = shutil.disk_usage({folder!r}).free
        Path({folder!r}, "filler.bin").write_bytes(bytes(max(0, free - {leave})))


sweep_to_file({spec!r}, {out!r}, simulate=fake_simulate, after_chunk=fill)
"""


@pytest.mark.parametrize("checked", [True, False], ids=["space-check", "write-fails"])
def test_a_full_disk_at_the_final_write_fails_cleanly_and_resumes(small_disk, tmp_path, fixed_clock, checked):
    text = TINY.replace("count = 40", "count = 1000").replace("chunk_size = 30", "chunk_size = 500")
    spec = write(tmp_path, text)
    whole = tmp_path / "whole.nc"
    sweep_to_file(spec, whole, simulate=fake_simulate)
    size = whole.stat().st_size
    assert 100_000 < size < 800_000
    out = small_disk / "out.nc"
    script = FULL_DISK_RUN.format(
        tests=str(Path(__file__).parent),
        clock=FIXED_TIME,
        checked=checked,
        spec=str(spec),
        out=str(out),
        folder=str(small_disk),
        leave=size // 2,
    )
    child = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert child.returncode == 1, (child.returncode, child.stderr[-2000:])  # an error, not a crash
    assert "No space left" in child.stderr or "not enough disk space" in child.stderr, child.stderr[-2000:]
    partial = partial_path(out)
    assert not out.exists() and not (small_disk / ".out.nc.writing").exists()
    n_chunks = len(plan_sweep(load_spec(spec)).chunks)
    assert not (partial / "lock").exists() and len(list(partial.glob("L0_*.npz"))) == n_chunks
    # room for the file (not for the chunks a second time): the resume writes what the first run would have
    _fill(small_disk, 2 * size)
    sweep_to_file(spec, out, simulate=fake_simulate)
    assert out.read_bytes() == whole.read_bytes() and not partial.exists()


# -- 6. an incomplete Zarr store never reads as a result -------------------------------------------------------


def test_an_incomplete_zarr_store_is_refused_and_its_missing_cells_are_not_computed(tmp_path):
    pytest.importorskip("zarr")
    spec = write(tmp_path, TINY)
    out = tmp_path / "out.zarr"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(Interrupt):
            sweep_to_file(spec, out, simulate=fake_simulate, after_chunk=interrupt_after(2))
    writing = tmp_path / ".out.zarr.writing"
    copied = tmp_path / "x.zarr"
    shutil.copytree(writing, copied)
    with pytest.raises(ValueError, match="incomplete"):
        open_result(copied)
    result = CliRunner().invoke(main, ["plot", str(copied), "-o", str(tmp_path / "x.png")])
    assert result.exit_code == 2 and "incomplete" in result.output and str(copied) in result.output, result.output
    assert not (tmp_path / "x.png").exists()
    # the chunks never written read as "not computed" (-1), not as settled (0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        status = xr.open_zarr(copied)["status"].values
    assert status.dtype == np.int8
    chunks = plan_sweep(load_spec(spec), streaming=True).chunks[:2]
    written = sum((c.points.stop - c.points.start) * (c.ics.stop - c.ics.start) for c in chunks)
    assert (status == -1).sum() == 3 * 40 - written and set(np.unique(status)) <= {-1, 0, 1}
    # finished, the same store opens
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        done = sweep_to_file(spec, out, simulate=fake_simulate)
    assert (done["status"].values >= 0).all() and "complete" not in " ".join(done.attrs)
