"""Chunked runs: resuming after an interruption gives the file of an uninterrupted run."""

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from _sweep_fakes import fake_simulate
from test_sweep_spec import GOOD, write

from stabjax.sweep import SpecError, load_spec, open_result, partial_path, plan_sweep, run_sweep, sweep_to_file
from stabjax.sweep.run import checkpoint
from stabjax.sweep.store import partial as partial_module

SMALL_CHUNKS = GOOD.replace("periods = 1", "periods = 1\nchunk_size = 10")


class Interrupt(Exception):
    pass


def interrupt_after(k):
    def hook(computed):
        if computed >= k:
            raise Interrupt

    return hook


@pytest.fixture
def fixed_clock(monkeypatch):
    monkeypatch.setattr(partial_module, "now", lambda: "2026-01-01T00:00:00+00:00")
    monkeypatch.setattr(checkpoint, "now", lambda: "2026-01-01T00:00:00+00:00")


def test_resume_gives_identical_file(tmp_path, fixed_clock):
    spec = write(tmp_path, SMALL_CHUNKS)
    plan = plan_sweep(load_spec(spec))
    assert len(plan.chunks) > 3
    whole = tmp_path / "whole.nc"
    sweep_to_file(spec, whole, simulate=fake_simulate)

    out = tmp_path / "resumed.nc"
    with pytest.raises(Interrupt):
        sweep_to_file(spec, out, simulate=fake_simulate, after_chunk=interrupt_after(2))
    assert not out.exists()  # a partial output never looks complete
    assert len(list(partial_path(out).glob("L0_*.npz"))) == 2
    calls = []

    def counting(*args, **kwargs):
        calls.append(1)
        return fake_simulate(*args, **kwargs)

    sweep_to_file(spec, out, simulate=counting)
    assert len(calls) == len(plan.chunks) - 2  # finished chunks are not recomputed
    assert not partial_path(out).exists()
    assert out.read_bytes() == whole.read_bytes()


def test_created_comes_from_the_first_start(tmp_path, monkeypatch):
    spec = write(tmp_path, SMALL_CHUNKS)
    out = tmp_path / "out.nc"
    monkeypatch.setattr(partial_module, "now", lambda: "2026-01-01T00:00:00+00:00")
    with pytest.raises(Interrupt):
        sweep_to_file(spec, out, simulate=fake_simulate, after_chunk=interrupt_after(1))
    monkeypatch.setattr(partial_module, "now", lambda: "2027-06-01T00:00:00+00:00")
    dataset = sweep_to_file(spec, out, simulate=fake_simulate)
    assert dataset.attrs["created"] == "2026-01-01T00:00:00+00:00"
    assert open_result(out).attrs["history"].startswith("2026-01-01")


def test_refuses_to_resume_a_different_spec(tmp_path):
    spec = write(tmp_path, SMALL_CHUNKS)
    out = tmp_path / "out.nc"
    with pytest.raises(Interrupt):
        sweep_to_file(spec, out, simulate=fake_simulate, after_chunk=interrupt_after(1))
    other = write(tmp_path, SMALL_CHUNKS.replace("k1 = 10", "k1 = 11"), "other.toml")
    with pytest.raises(SpecError, match="different content"):
        sweep_to_file(other, out, simulate=fake_simulate)


def test_refuses_to_resume_chunks_of_another_stabjax_source(tmp_path, monkeypatch):
    spec = write(tmp_path, SMALL_CHUNKS)
    out = tmp_path / "out.nc"
    with pytest.raises(Interrupt):
        sweep_to_file(spec, out, simulate=fake_simulate, after_chunk=interrupt_after(1))
    manifest = json.loads((partial_path(out) / partial_module.MANIFEST).read_text())
    assert manifest["source_digest"] == partial_module.source_digest()
    monkeypatch.setattr(partial_module, "source_digest", lambda: "0" * 64)  # as if a .py file had changed
    with pytest.raises(SpecError, match="stabjax source.*--restart"):
        sweep_to_file(spec, out, simulate=fake_simulate)
    calls = []

    def counting(*args, **kwargs):
        calls.append(1)
        return fake_simulate(*args, **kwargs)

    sweep_to_file(spec, out, simulate=counting, restart=True)
    assert len(calls) == len(plan_sweep(load_spec(spec)).chunks)  # nothing reused


def test_source_digest_follows_the_python_files_only(tmp_path):
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    (package / "sub" / "b.py").write_text("y = 2\n")
    first = partial_module.source_digest(package)
    (package / "notes.txt").write_text("not source")
    (package / "sub" / "__pycache__").mkdir()
    (package / "sub" / "__pycache__" / "b.cpython-312.py").write_text("cache")
    assert partial_module.source_digest(package) == first
    (package / "sub" / "b.py").write_text("y = 3\n")
    assert partial_module.source_digest(package) != first
    (package / "sub" / "b.py").write_text("y = 2\n")
    assert partial_module.source_digest(package) == first
    (package / "sub" / "b.py").rename(package / "b.py")  # same bytes, another module
    assert partial_module.source_digest(package) != first
    # the default is the installed package, whose simulator is among the hashed files
    import stabjax

    installed = Path(stabjax.__file__).parent
    assert partial_module.source_digest() == partial_module.source_digest(installed)
    assert partial_module.source_digest(installed) != partial_module.source_digest(installed / "sweep")


def test_chunking_does_not_change_results(tmp_path):
    a = run_sweep(write(tmp_path, SMALL_CHUNKS), simulate=fake_simulate)
    b = run_sweep(write(tmp_path, GOOD, "big.toml"), simulate=fake_simulate)
    xr.testing.assert_identical(a.drop_attrs(), b.drop_attrs())


def test_dataset_layout_and_measures(tmp_path):
    ds = run_sweep(write(tmp_path, GOOD), simulate=fake_simulate)
    assert ds["settling_time"].dims == ("k3", "kappa2", "x2", "x3")
    assert ds["converged"].dtype == np.int8 and ds["status"].attrs["flag_meanings"].startswith("settled")
    assert ds["k3"].attrs["swept"] == 1 and ds["x2"].attrs["units"] == "1"
    assert json.loads(ds.attrs["spec"])["law"] == "unicycle" and ds.attrs["ic_kind"] == "grid"
    # fake: converges iff (sum of parameters) * |x0|_inf < 3
    x0 = ds["initial_state"].values
    for i, k3 in enumerate(ds.k3.values):
        for j, kappa2 in enumerate(ds.kappa2.values):
            total = 2.0 + 0.5 - 0.5 + 3 + 10 + 5 + k3 + kappa2
            expected = (total * np.abs(x0).max(-1) < 3).mean()
            assert ds["basin_fraction"].values[i, j] == pytest.approx(expected)
    # the sufficient condition k3 > h(l, κ2, ν, k2) (def.h), transcribed independently
    l, nu, k2 = 3.0, 0.5, 5.0
    s = 1 + ds.kappa2.values - nu
    h = (
        2
        * l
        * s**2
        / ((l + 1) * s + ds.kappa2.values)
        * 2 ** ((l - 1) * ((l + 1) * s + ds.kappa2.values) / (l * s))
        * k2 ** (1 / s)
    )
    np.testing.assert_allclose(ds["condition_k3_bound_rhs"].values[0], h)
    np.testing.assert_array_equal(ds["condition_k3_bound"].values, ds.k3.values[:, None] > h[None, :])


LAW_LIST = """
law = ["di_g1", "di_desingularized"]
[parameters]
k1 = 1.0
k2 = 5.0
[sweep]
kappa = [-0.3, -0.2]
l = [2, 3]
[initial_conditions]
kind = "box"
low = [-1, -1]
high = [1, 1]
count = 50
seed = 3
[integration]
dt = 0.01
t1 = 5
"""


def test_law_dimension(tmp_path):
    ds = run_sweep(write(tmp_path, LAW_LIST), simulate=fake_simulate)
    assert ds["converged"].dims == ("law", "kappa", "l", "sample")
    # di_g1 has no l: constant along l; di_desingularized differs with l
    g1 = ds["basin_fraction"].sel(law="di_g1").values
    np.testing.assert_array_equal(g1[:, 0], g1[:, 1])
    assert ds["condition_l_bound"].sel(law="di_g1").values.tolist() == [[-1, -1], [-1, -1]]
    assert set(ds["condition_l_bound"].sel(law="di_desingularized").values.ravel()) <= {0, 1}


def test_rays_basin_radius_by_bisection(tmp_path):
    text = GOOD.replace(
        'kind = "grid"\ncoordinates = ["x2", "x3"]\nranges = [[-0.5, 0.5], [-0.5, 0.5]]\nresolution = 5',
        'kind = "rays"\ndirections = [[0, 1, 0], [1, 0, 0]]\nradii = [0.01, 0.1, 1.0]\nbisection_steps = 20',
    )
    ds = run_sweep(write(tmp_path, text), simulate=fake_simulate)
    assert ds["converged"].dims == ("k3", "kappa2", "direction", "radius")
    # weights of the last phase (1, 2, 1): direction (0, 1, 0) has x = (0, ρ², 0), (1, 0, 0) has x = (ρ, 0, 0)
    total = 2.0 + 0.5 - 0.5 + 3 + 10 + 5 + ds.k3.values[:, None] + ds.kappa2.values[None, :]
    np.testing.assert_allclose(ds["basin_radius"].values[..., 0], np.sqrt(3 / total), rtol=1e-5)
    np.testing.assert_allclose(ds["basin_radius"].values[..., 1], 3 / total, rtol=1e-5)


def _interrupted(tmp_path, spec, name, chunks=3):
    out = tmp_path / name
    with pytest.raises(Interrupt):
        sweep_to_file(spec, out, simulate=fake_simulate, after_chunk=interrupt_after(chunks))
    return out, sorted(partial_path(out).glob("L0_*.npz"))


def test_damaged_or_foreign_chunks_are_recomputed_the_rest_kept(tmp_path, fixed_clock):
    spec = write(tmp_path, SMALL_CHUNKS)
    whole = tmp_path / "whole.nc"
    sweep_to_file(spec, whole, simulate=fake_simulate)
    out, chunks = _interrupted(tmp_path, spec, "damaged.nc")
    assert len(chunks) == 3
    data = chunks[0].read_bytes()
    chunks[0].write_bytes(data[: len(data) // 2])  # truncated
    flipped = bytearray(chunks[1].read_bytes())
    flipped[len(flipped) // 2] ^= 0x40  # one bit
    chunks[1].write_bytes(bytes(flipped))
    calls = []

    def counting(*args, **kwargs):
        calls.append(1)
        return fake_simulate(*args, **kwargs)

    with pytest.warns(UserWarning, match="recomputing chunk") as caught:
        sweep_to_file(spec, out, simulate=counting)
    named = {str(w.message).split(":")[0] for w in caught if "recomputing chunk" in str(w.message)}
    assert named == {f"recomputing chunk {chunks[0]}", f"recomputing chunk {chunks[1]}"}
    plan = plan_sweep(load_spec(spec))
    assert len(calls) == len(plan.chunks) - 1  # only the third chunk was kept
    assert out.read_bytes() == whole.read_bytes()

    # a chunk file copied over another (valid file, wrong place): detected by its identity
    out, chunks = _interrupted(tmp_path, spec, "copied.nc")
    chunks[1].write_bytes(chunks[0].read_bytes())
    manifest_path = partial_path(out) / partial_module.MANIFEST
    manifest = json.loads(manifest_path.read_text())
    manifest["chunks"][chunks[1].stem] = manifest["chunks"][chunks[0].stem]  # even with a matching checksum
    manifest_path.write_text(json.dumps(manifest))
    with pytest.warns(UserWarning, match="holds chunk L0_00000"):
        sweep_to_file(spec, out, simulate=fake_simulate)
    assert out.read_bytes() == whole.read_bytes()


def test_a_damaged_manifest_names_the_file(tmp_path, fixed_clock):
    spec = write(tmp_path, SMALL_CHUNKS)
    out, _ = _interrupted(tmp_path, spec, "manifest.nc")
    manifest = partial_path(out) / partial_module.MANIFEST
    manifest.write_text(manifest.read_text()[:40])
    with pytest.raises(SpecError, match="manifest.json"):
        sweep_to_file(spec, out, simulate=fake_simulate)


def test_a_second_run_on_the_same_output_is_refused_and_a_dead_lock_taken_over(tmp_path, fixed_clock):
    import os
    import socket
    import subprocess
    import sys

    spec = write(tmp_path, SMALL_CHUNKS)
    out, _ = _interrupted(tmp_path, spec, "locked.nc")
    lock = partial_path(out) / partial_module.LOCK
    # a live process of this host holds the lock: refused, nothing touched
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock.write_text(json.dumps({"host": socket.gethostname(), "pid": holder.pid}))
        before = sorted(p.name for p in partial_path(out).iterdir())
        with pytest.raises(SpecError, match=f"pid {holder.pid}"):
            sweep_to_file(spec, out, simulate=fake_simulate)
        assert sorted(p.name for p in partial_path(out).iterdir()) == before
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: its lock is taken over and the run completes
    sweep_to_file(spec, out, simulate=fake_simulate)
    assert out.exists() and not partial_path(out).exists()
    assert os.getpid() > 0


def test_a_run_that_fails_before_its_first_chunk_leaves_nothing(tmp_path):
    spec = write(tmp_path, SMALL_CHUNKS)
    out = tmp_path / "failed.nc"

    def broken(*args, **kwargs):
        raise ValueError("integration.dt: broken on purpose")

    with pytest.raises(ValueError, match="broken on purpose"):
        sweep_to_file(spec, out, simulate=broken)
    assert not partial_path(out).exists() and not out.exists()
