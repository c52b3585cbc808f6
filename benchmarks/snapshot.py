"""Results snapshot: every array a restructuring must leave bit-identical.

    python -m benchmarks.snapshot write DIR     # run the cases, store their arrays under DIR
    python -m benchmarks.snapshot compare A B   # exit 1 unless every array of A equals B's bit for bit

The cases cover four fixed-step methods with certification, parameter batches over padded
chunks, a batch of T, default tolerances, the reference solver on the double integrator and
the unicycle, the slider, a start time t0, ``trajectory``, and sweeps written to NetCDF and to
Zarr (uniform, adaptive refinement, sequential sampling, a t0 axis). Only public entry points
are called, so the same script runs on the code before and after a change. Attributes are
compared too and their differences printed; the provenance attributes (time, host, versions,
source digest) are left out.
"""

from __future__ import annotations

import json
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

import stabjax

PROVENANCE = {
    "created",
    "history",
    "host",
    "source_digest",
    "stabjax_version",
    "versions",
    "command",
    "law_source",
    "law_digest",
    "spec_file",
}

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
certify = 10
"""

SEQUENTIAL = (
    TINY.replace("count = 40", "count = 1024").replace("certify = 10\n", "")
    + "[measures]\nquantiles = [0.5]\nbasin_halfwidth = 0.05\nsampling_batch = 128\n"
)

SLICE = """
system = "unicycle"
law = "unicycle"
[parameters]
T = 2.0
nu = 0.5
kappa1 = -0.5
kappa2 = -0.1
l = 3.0
k1 = 10.0
k2 = 5.0
[sweep]
k3 = [5.0, 50.0]
[initial_conditions]
kind = "grid"
coordinates = ["x2", "x3"]
ranges = [[-0.3, 0.3], [-0.3, 0.3]]
resolution = 8
refine = REFINE
fixed = { x1 = 0.0 }
[integration]
method = "semi_implicit_euler"
steps_per_half_period = 100
periods = 3
tol = 1e-4
certify = 16
[measures]
quantiles = [0.5, 0.9]
"""

T0 = """
system = "unicycle"
law = "unicycle"
[parameters]
T = 2.0
nu = 0.5
kappa1 = -0.5
kappa2 = -0.2
l = 4.0
k1 = 10.0
k2 = 5.0
[sweep]
k3 = [1200.0]
t0 = [0.0, 0.5, 1.25]
[initial_conditions]
kind = "ball"
radius = 0.1
count = 24
seed = 0
[integration]
method = "semi_implicit_euler"
steps_per_half_period = 400
periods = 1
tol = 1e-4
certify = 8
[measures]
quantiles = [0.5]
"""

DI = """
system = "auto"
law = ["di_g2", "di_desingularized", "di_modified"]
[parameters]
kappa = -0.2
nu = 0.3
l = 3.0
k1 = 1.0
[sweep]
k2 = [2.0, 5.0]
[initial_conditions]
kind = "grid"
coordinates = ["x1", "x2"]
ranges = [[-1.0, 1.0], [-1.0, 1.0]]
resolution = 5
[integration]
method = "rk4"
dt = 0.01
t1 = 8.0
tol = 1e-4
certify = true
chunk_size = 16
[measures]
quantiles = [0.5, 0.9]
"""


def _result_arrays(result) -> dict:
    out = {}
    for name, value in result.to_dict().items():
        if value is None:
            continue
        array = np.asarray(value)
        if array.dtype.kind in "biufc":
            out[name] = array
        else:
            out[name] = np.asarray(str(value))
    return out


def _simulate_cases():
    from stabjax import laws, systems

    rng = np.random.default_rng(1234)
    uni = laws.unicycle(T=2, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3, k1=10, k2=5, k3=5)
    stiff = laws.unicycle(T=2, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4, k1=10, k2=5, k3=1200)
    box = rng.uniform(-0.1, 0.1, size=(48, 3))
    for method in ("euler", "heun", "rk4", "semi_implicit_euler"):
        yield (
            f"unicycle_{method}",
            lambda m=method: stabjax.simulate(
                systems.unicycle(), uni, box, periods=3, steps_per_half_period=150, method=m, tol=1e-4, certify=True
            ),
        )
    yield (
        "stiff_declared",
        lambda: stabjax.simulate(
            systems.unicycle(),
            stiff,
            box[:24],
            periods=1,
            steps_per_half_period=500,
            method=stabjax.integrators.SemiImplicitEuler(components="declared"),
            tol=1e-4,
            certify=True,
        ),
    )
    yield (
        "batch_k3_padded",
        lambda: stabjax.simulate(
            systems.unicycle(),
            uni.replace(k3=np.array([5.0, 50.0, 1200.0])),
            box,
            periods=2,
            steps_per_half_period=100,
            method="rk4",
            tol=1e-4,
            certify=12,
            chunk_size=20,
        ),
    )
    yield (
        "batch_T",
        lambda: stabjax.simulate(
            systems.unicycle(),
            uni.replace(T=np.array([1.0, 2.0, 4.0])),
            box[:16],
            periods=2,
            steps_per_half_period=100,
            method="semi_implicit_euler",
            tol=1e-4,
        ),
    )
    yield (
        "t0",
        lambda: stabjax.simulate(
            systems.unicycle(),
            stiff,
            box[:16],
            periods=1,
            steps_per_half_period=400,
            t0=1.25,
            method="semi_implicit_euler",
            tol=1e-4,
            certify=True,
        ),
    )
    di = laws.di_desingularized(kappa=-0.2, l=2.0, k1=1.0, k2=5.0)
    grid = rng.uniform(-1, 1, size=(32, 2))
    yield "di_default_tol", lambda: stabjax.simulate(systems.double_integrator(), di, grid, t1=6.0, dt=0.01)
    yield (
        "di_max_norm_float32",
        lambda: stabjax.simulate(
            systems.double_integrator(), di, grid, t1=6.0, dt=0.01, norm="max", dtype="float32", tol=1e-3
        ),
    )
    yield (
        "di_reference",
        lambda: stabjax.simulate(
            systems.double_integrator(), di, grid[:6], t1=6.0, dt=0.01, method="reference", tol=1e-4
        ),
    )
    yield (
        "unicycle_reference",
        lambda: stabjax.simulate(
            systems.unicycle(), uni, box[:4], periods=3, steps_per_half_period=150, method="reference", tol=1e-4
        ),
    )
    power = laws.integrator_power(kappa=-0.3, k=np.array([0.5, 2.0]))
    yield (
        "integrator_power",
        lambda: stabjax.simulate(
            systems.integrator(), power, rng.uniform(-1, 1, size=(20, 1)), t1=4.0, dt=0.01, tol=1e-5, certify=True
        ),
    )
    slider_law = laws.slider_homogeneous(**laws.LAWS["slider_homogeneous"].defaults)
    tiny_box = rng.uniform(-1e-4, 1e-4, size=(4, 6))
    yield (
        "slider_homogeneous",
        lambda: stabjax.simulate(
            systems.slider(),
            slider_law,
            tiny_box,
            periods=2,
            steps_per_half_period=400,
            method="rk4",
            norm="max",
            tol=1e-5,
            certify=True,
        ),
    )


def _trajectory_arrays():
    from stabjax import laws, systems

    uni = laws.unicycle(T=2, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3, k1=10, k2=5, k3=5)
    traj = stabjax.trajectory(
        systems.unicycle(),
        uni,
        np.array([[0.1, 0.1, 0.1], [0.05, -0.02, 0.03]]),
        periods=2,
        steps_per_half_period=100,
        save_every=5,
        method="rk4",
    )
    return {"t": traj.t, "x": traj.x, "u": traj.u, "phase": traj.phase}


def _sweep_cases():
    yield "tiny", TINY, ("nc", "zarr")
    yield "sequential", SEQUENTIAL, ("nc", "zarr")
    yield "uniform_slice", SLICE.replace("refine = REFINE\n", ""), ("nc", "zarr")
    yield "refined_slice", SLICE.replace("REFINE", "2"), ("nc", "zarr")
    yield "t0", T0, ("nc", "zarr")
    yield "di", DI, ("nc", "zarr")


def _dataset_arrays(ds) -> tuple[dict, dict]:
    arrays, attrs = {}, {"": {k: v for k, v in ds.attrs.items() if k not in PROVENANCE}}
    for name in list(ds.data_vars) + list(ds.coords):
        values = np.asarray(ds[name].values)
        arrays[name] = (
            values
            if values.dtype.kind in "biufcM"
            else np.array([str(v) for v in values.ravel().tolist()]).reshape(values.shape)
        )
        attrs[name] = dict(ds[name].attrs)
    return arrays, attrs


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value if isinstance(value, (str, int, float, bool, type(None))) else str(value)


def write(folder: Path) -> None:
    from stabjax.sweep import open_result, sweep_to_file

    stabjax.configure()
    folder.mkdir(parents=True, exist_ok=True)
    attrs_all = {}
    for name, run in _simulate_cases():
        result = run()
        np.savez(folder / f"simulate_{name}.npz", **_result_arrays(result))
        attrs_all[f"simulate_{name}"] = _jsonable(result.attrs())
        print("simulate", name, flush=True)
    np.savez(folder / "trajectory.npz", **_trajectory_arrays())
    with tempfile.TemporaryDirectory() as tmp:
        for name, text, formats in _sweep_cases():
            spec = Path(tmp) / f"{name}.toml"
            spec.write_text(text)
            for fmt in formats:
                out = Path(tmp) / f"{name}.{fmt}"
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    sweep_to_file(spec, out)
                    ds = open_result(out)
                arrays, attrs = _dataset_arrays(ds)
                np.savez(folder / f"sweep_{name}_{fmt}.npz", **arrays)
                attrs_all[f"sweep_{name}_{fmt}"] = _jsonable(attrs)
                print("sweep", name, fmt, flush=True)
    (folder / "attrs.json").write_text(json.dumps(attrs_all, indent=1, sort_keys=True))


def compare(a: Path, b: Path) -> int:
    failures = 0
    names = sorted(p.name for p in a.glob("*.npz"))
    missing = sorted(set(names) ^ {p.name for p in b.glob("*.npz")})
    if missing:
        print("cases in one snapshot only:", missing)
        failures += len(missing)
    arrays = 0
    for name in names:
        if not (b / name).exists():
            continue
        with np.load(a / name) as x, np.load(b / name) as y:
            for key in sorted(set(x.files) | set(y.files)):
                if key not in x.files or key not in y.files:
                    print(f"{name}: {key} in one snapshot only")
                    failures += 1
                    continue
                arrays += 1
                u, v = x[key], y[key]
                same = (
                    u.dtype == v.dtype
                    and u.shape == v.shape
                    and (
                        np.array_equal(u, v, equal_nan=u.dtype.kind in "fc")
                        if u.dtype.kind in "fc"
                        else np.array_equal(u, v)
                    )
                )
                if not same:
                    print(f"{name}: {key} differs ({u.dtype}{u.shape} vs {v.dtype}{v.shape})")
                    failures += 1
    attrs_a, attrs_b = (json.loads((p / "attrs.json").read_text()) for p in (a, b))
    for case in sorted(set(attrs_a) | set(attrs_b)):
        if attrs_a.get(case) != attrs_b.get(case):
            print(f"attributes differ in {case} (printed, not counted):")
            left, right = attrs_a.get(case) or {}, attrs_b.get(case) or {}
            for key in sorted(set(left) | set(right)):
                if left.get(key) != right.get(key):
                    print(f"   {key}: {left.get(key)!r} -> {right.get(key)!r}"[:400])
    print(f"{arrays} arrays compared in {len(names)} cases, {failures} differ")
    return 1 if failures else 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "write":
        write(Path(sys.argv[2]))
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        sys.exit(compare(Path(sys.argv[2]), Path(sys.argv[3])))
    else:
        sys.exit(__doc__)
