"""The scaling and Pareto figures from synthetic datasets with known exponents and a known front."""

import json

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from stabjax import plots
from stabjax.cli import main

PERIODS = np.array([0.005, 0.01, 0.02, 0.04])
NOISE = np.array([0.0, 1e-4])


def swept(name, values, units="1"):
    return (name, np.asarray(values, float), {"long_name": name.replace("_", " "), "units": units, "swept": 1})


def sampled_dataset():
    """di_g1 at κ = -0.25 over (noise, sample_period, k2) × 8 states: bound = 0.8 Ts^4 (1 + state/100)
    without noise, ten times that with; peak control 1/k2, practical settling time k2 / 10 + 1."""
    k2 = np.array([1.0, 2.0, 4.0])
    shape = (NOISE.size, PERIODS.size, k2.size, 8)
    spread = 1 + np.arange(8) / 100
    bound = 0.8 * PERIODS[None, :, None, None] ** 4 * spread * np.where(NOISE > 0, 10.0, 1.0)[:, None, None, None]
    bound = np.broadcast_to(bound, shape)
    peak = np.broadcast_to((1 / k2)[None, None, :, None] * spread, shape)
    time = np.broadcast_to((k2 / 10 + 1)[None, None, :, None] * spread, shape)
    dims = ("noise", "sample_period", "k2", "sample")
    return xr.Dataset(
        {
            "ultimate_bound": (dims, bound, {"units": "1"}),
            "peak_control": (dims, peak, {"units": "1"}),
            "practical_settling_time": (dims, time, {"units": "s"}),
            "settling_time": (dims, np.full(shape, np.inf), {"units": "s"}),
            "status": (dims, np.full(shape, 1, np.int8)),
        },
        coords={
            "noise": swept("noise", NOISE),
            "sample_period": swept("sample_period", PERIODS, "s"),
            "k2": swept("k2", k2),
        },
        attrs={
            "law": "di_g1",
            "ic_kind": "samples",
            "title": "synthetic sampled di_g1",
            "implementation_noise_kind": "homogeneous",
            "spec": json.dumps({"law": "di_g1", "parameters": {"kappa": -0.25, "k1": 1.0}}),
        },
    )


def labels(fig):
    return [line.get_label() for line in fig.axes[0].get_lines()]


def test_scaling_plot_draws_the_fitted_and_the_predicted_slope(tmp_path):
    fig = plots.scaling_plot(sampled_dataset(), sel={"k2": 2.0})
    text = " ".join(labels(fig))
    assert "noise = 0: fitted p = 4 " in text and "noise = 0.0001: fitted p = 4 " in text
    # 1/(-κ) from the law rebuilt from the dataset, for the loop without noise only
    assert "noise = 0: homogeneity: p = 4" in text and "noise = 0.0001: homogeneity" not in text
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    points = [line for line in ax.get_lines() if line.get_marker() == "o"][0]
    np.testing.assert_allclose(points.get_ydata(), 0.8 * PERIODS**4 * 1.035, rtol=1e-12)  # the median of 8 states
    out = plots.save_figure(fig, tmp_path / "scaling.png")
    assert open(out, "rb").read(8).startswith(b"\x89PNG")


def test_scaling_plot_refuses_an_axis_not_swept():
    with pytest.raises(ValueError, match="'delay' is not swept"):
        plots.scaling_plot(sampled_dataset(), x="delay")


def test_pareto_front_known_points():
    cost = np.array([1.0, 2.0, 3.0, 1.5, 2.5, np.nan])
    time = np.array([5.0, 3.0, 1.0, 6.0, 3.5, 0.1])
    assert plots.pareto_front(cost, time).tolist() == [0, 1, 2]


def test_pareto_plot_and_cli_write_a_png(tmp_path):
    ds = sampled_dataset()
    fig = plots.pareto_plot(ds, sel={"noise": 0.0, "sample_period": 0.01})
    ax = fig.axes[0]
    assert "practical settling time" in ax.get_ylabel()  # a sampled loop: practical settling
    front = [line for line in ax.get_lines() if line.get_label() == "Pareto front"][0]
    # time = k2/10 + 1 rises and peak control = 1/k2 falls with k2: every point is on the front
    np.testing.assert_allclose(front.get_xdata(), np.array([0.25, 0.5, 1.0]) * 1.035)
    path = tmp_path / "sampled.nc"
    ds.to_netcdf(path)
    for kind in ("pareto", "scaling"):
        out = tmp_path / f"{kind}.png"
        result = CliRunner().invoke(main, ["plot", str(path), "--kind", kind, "--sel", "k2=2", "-o", str(out)])
        assert result.exit_code == 0, result.output
        assert out.read_bytes()[:8].startswith(b"\x89PNG") and out.stat().st_size > 5000
