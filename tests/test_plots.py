"""Plots render headless from small datasets, show the right numbers, and carry labels and units.

Datasets are synthetic, built here to the ``docs/DATASET.md`` schema, so the expected
numbers (medians, fractions, boundaries) are known independently of the code under test.
"""

import json

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner
from matplotlib.colors import to_rgb

import stabjax
from stabjax import plots
from stabjax.cli import main
from stabjax.plots._style import CATEGORY_COLOURS

UNICYCLE_FIXED = {"T": 2.0, "nu": 0.5, "kappa1": -0.5, "kappa2": -0.1, "l": 3.0, "k1": 10.0}
SLIDER_FIXED = {"T": 2.0, "kappa1": -0.2, "kappa2": -0.1, "mu": 0.1, "k1": 4.0, "k2": 4.0, "k5": 20.0, "k6": 40.0}


def h_paper(l, kappa, nu, k1):
    """``def.h``, written again from the paper: s = 1+κ-ν,
    h = 2 l s² / ((l+1)s+κ) · 2^{(l-1)((l+1)s+κ)/(l s)} · k1^{1/s}."""
    s = 1 + kappa - nu
    return 2 * l * s * s / ((l + 1) * s + kappa) * 2 ** ((l - 1) * ((l + 1) * s + kappa) / (l * s)) * k1 ** (1 / s)


def param_coord(name, values):
    return (name, np.asarray(values, float), {"long_name": f"gain {name}", "units": "1", "swept": 1})


def grid_dataset(params, fixed, law, n=(11, 13), seed=0, certify=True):
    """Grid-of-initial-states dataset: settling time 0.5 + 2ρ, status set by ρ = |x2| + |x3|."""
    rng = np.random.default_rng(seed)
    names = list(params)
    x2 = np.linspace(-0.5, 0.5, n[0])
    x3 = np.linspace(-0.4, 0.4, n[1])
    shape = tuple(len(v) for v in params.values()) + (n[0], n[1])
    radius = np.broadcast_to(np.abs(x2)[:, None] + np.abs(x3)[None, :], shape)
    status = np.zeros(shape, np.int8)
    status[radius > 0.5] = 2
    status[radius > 0.6] = 1
    status[radius > 0.75] = 3
    settling = np.where(status == 0, 0.5 + 2 * radius + 0.05 * rng.random(shape), np.inf)
    dims = tuple(names) + ("x2", "x3")
    ds = xr.Dataset(
        {
            "settling_time": (dims, settling, {"units": "s", "long_name": "settling time"}),
            "converged": (dims, (status == 0).astype(np.int8), {"units": "1"}),
            "status": (dims, status, {"flag_values": [0, 1, 2, 3]}),
        },
        coords={
            **{k: param_coord(k, v) for k, v in params.items()},
            "x2": ("x2", x2, {"long_name": "initial x2", "units": "1"}),
            "x3": ("x3", x3, {"long_name": "initial x3", "units": "rad"}),
        },
        attrs={
            "law": law,
            "ic_kind": "grid",
            "title": f"synthetic {law}",
            "spec": json.dumps({"law": law, "parameters": fixed}),
        },
    )
    if certify:
        ds["certified"] = (dims, np.where(rng.random(shape) < 0.05, 0, 1).astype(np.int8))
    return ds


def samples_dataset(k3_values, per_point=60, seed=1):
    """Samples dataset along k3 with known settling times: converged where index % 4 != 0."""
    rng = np.random.default_rng(seed)
    k3 = np.asarray(k3_values, float)
    settling = rng.uniform(0.2, 2.0, (k3.size, per_point))
    converged = (np.arange(per_point) % 4 != 0)[None, :].repeat(k3.size, 0)
    settling = np.where(converged, settling, np.inf)
    status = np.where(converged, 0, 1).astype(np.int8)
    holds = (k3 > h_paper(3.0, -0.1, 0.5, 5.0)).astype(np.int8)
    ds = xr.Dataset(
        {
            "settling_time": (("k3", "sample"), settling, {"units": "s"}),
            "converged": (("k3", "sample"), converged.astype(np.int8)),
            "status": (("k3", "sample"), status),
            "theory_holds": (("k3",), holds),
            "initial_state": (("sample", "state"), rng.uniform(-0.2, 0.2, (per_point, 3))),
        },
        coords={"k3": param_coord("k3", k3), "state": ["x1", "x2", "x3"]},
        attrs={
            "law": "unicycle",
            "ic_kind": "samples",
            "spec": json.dumps({"law": "unicycle", "parameters": {**UNICYCLE_FIXED, "k2": 5.0}}),
        },
    )
    return ds


def pixels(fig):
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(float) / 255


def assert_not_blank(fig, min_colours=8):
    image = pixels(fig)
    assert image.std() > 0.05
    colours = np.unique((image * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) >= min_colours


def colour_at(fig, ax, x, y):
    image = pixels(fig)
    px, py = ax.transData.transform((x, y))
    return image[image.shape[0] - 1 - int(round(py)), int(round(px))]


def colorbar_labels(fig):
    return [ax.get_ylabel() for ax in fig.axes if ax.get_label() == "<colorbar>"]


# --- basin map --------------------------------------------------------------------------


def test_basin_map_shows_each_outcome_in_its_colour_and_says_what_it_selected():
    ds = grid_dataset({"k2": [2.0, 5.0], "k3": [100.0, 300.0]}, UNICYCLE_FIXED, "unicycle")
    fig = plots.basin_map(ds, sel={"k3": 300})
    ax = fig.axes[0]
    assert_not_blank(fig)
    assert ax.get_xlabel() == "initial x2 [1]" and ax.get_ylabel() == "initial x3 [rad]"
    assert colorbar_labels(fig) == ["settling time [s]"]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    status = ds["status"].isel(k2=0).sel(k3=300.0)
    for name, code in (("not settled", 1), ("chattering", 2), ("diverged", 3)):
        assert f"{name} ({int((status == code).sum())})" in legend
    assert any(text.startswith("uncertain") for text in legend)
    assert "k2 = 2 (first value)" in ax.get_title() and "k3 = 300" in ax.get_title()
    # a corner cell diverged (ρ = 0.9), a cell at ρ = 0.55 chatters: their pixels carry those colours
    assert np.allclose(colour_at(fig, ax, 0.5, -0.4), to_rgb(CATEGORY_COLOURS["diverged"]), atol=0.02)
    assert np.allclose(colour_at(fig, ax, 0.4, 0.2), to_rgb(CATEGORY_COLOURS["chattering"]), atol=0.02)


def test_basin_map_scatter_for_samples():
    fig = plots.basin_map(samples_dataset([10.0, 300.0]))
    assert_not_blank(fig, min_colours=4)
    assert fig.axes[0].get_xlabel().startswith("initial x") and "[1]" in fig.axes[0].get_xlabel()


def test_selection_errors_name_the_parameter():
    ds = grid_dataset({"k2": [2.0, 5.0], "k3": [100.0, 300.0]}, UNICYCLE_FIXED, "unicycle")
    with pytest.raises(ValueError, match="k3=200"):
        plots.basin_map(ds, sel={"k3": 200})
    with pytest.raises(ValueError, match="kappa9"):
        plots.basin_map(ds, sel={"kappa9": 1})


# --- settling time against a parameter --------------------------------------------------


def test_settling_curve_median_band_and_theorem_boundary():
    k3 = np.geomspace(20.0, 2000.0, 9)
    ds = samples_dataset(k3)
    fig = plots.settling_curve(ds, band=(0.1, 0.9))
    ax = fig.axes[0]
    assert_not_blank(fig)
    assert ax.get_xlabel() == "gain k3 [1]" and ax.get_ylabel() == "settling time [s]"
    assert ax.get_xscale() == "log"
    median_line = next(line for line in ax.get_lines() if line.get_label().startswith("median"))
    finite = np.where(np.isfinite(ds["settling_time"].values), ds["settling_time"].values, np.nan)
    np.testing.assert_allclose(median_line.get_ydata(), np.nanmedian(finite, axis=1))
    np.testing.assert_allclose(median_line.get_xdata(), k3)
    # the boundary of k3 > h(l, κ2, ν, k2) sits at h(3, -0.1, 0.5, 5) ≈ 202.4 (fine grid of 2001 points)
    bound = h_paper(3.0, -0.1, 0.5, 5.0)
    verticals = [
        line.get_xdata()[0]
        for line in ax.get_lines()
        if line.get_label() == "_child"
        or np.ndim(line.get_xdata())
        and len(line.get_xdata()) == 2
        and line.get_xdata()[0] == line.get_xdata()[1]
    ]
    assert any(abs(v / bound - 1) < 0.005 for v in verticals)
    twin = fig.axes[1]
    assert twin.get_ylabel() == "fraction converged [1]"
    np.testing.assert_allclose(twin.get_lines()[0].get_ydata(), 0.75)


def test_settling_curve_falls_back_to_theory_holds_without_spec():
    ds = samples_dataset(np.geomspace(20.0, 2000.0, 5))
    del ds.attrs["spec"]
    with pytest.warns(UserWarning, match="cannot rebuild"):
        fig = plots.settling_curve(ds)
    spans = [p for p in fig.axes[0].patches if p.get_label().startswith("theorem")]
    # the span starts half-way (geometrically, on a log axis: at the cell edge) below the first holding value
    assert len(spans) == 1
    first_holding = ds["k3"].values[ds["theory_holds"].values == 1][0]
    assert spans[0].get_x() < first_holding


# --- basin fraction over two parameters -------------------------------------------------


def test_fraction_map_values_confidence_and_unicycle_boundary():
    k2 = np.array([1.0, 2.0, 4.0, 8.0])
    k3 = np.array([50.0, 100.0, 200.0, 400.0, 800.0])
    ds = grid_dataset({"k2": k2, "k3": k3}, UNICYCLE_FIXED, "unicycle")
    # make the fraction vary over the plane: all diverge at the smallest k3
    ds["converged"][:, 0] = 0
    fig = plots.basin_fraction_map(ds, x="k2", y="k3")
    ax = fig.axes[0]
    assert_not_blank(fig)
    assert ax.get_xlabel() == "gain k2 [1]" and ax.get_ylabel() == "gain k3 [1]"
    assert sorted(colorbar_labels(fig)) == ["basin fraction [1]", "width of 95% Wilson interval [1]"]
    mesh = ax.collections[0]
    expected = ds["converged"].mean(("x2", "x3")).transpose("k3", "k2").values
    np.testing.assert_allclose(np.asarray(mesh.get_array()).reshape(expected.shape), expected)
    # every vertex of the drawn boundary satisfies k3 = h(l, κ2, ν, k2)
    contour = next(
        c
        for c in ax.collections
        if hasattr(c, "get_paths") and type(c).__name__ in ("QuadContourSet", "ContourSet") and not c.filled
    )
    vertices = np.concatenate([p.vertices for p in contour.get_paths() if len(p.vertices)])
    assert len(vertices) > 10
    np.testing.assert_allclose(vertices[:, 1], h_paper(3.0, -0.1, 0.5, vertices[:, 0]), rtol=0.02)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("k3 = h(l, κ2, ν, k2)" in text for text in labels)


def test_fraction_map_of_settled_by_horizon_counts_and_interval():
    k2 = np.array([1.0, 2.0, 4.0])
    k3 = np.array([50.0, 100.0])
    ds = grid_dataset({"k2": k2, "k3": k3}, UNICYCLE_FIXED, "unicycle")
    # settled by T: converged and settling time 0.5 + 2ρ (+ noise) <= T, T varying over k2
    horizon = np.array([[1.0, 1.0], [1.3, 1.3], [1.6, 1.6]])
    ds["settled_by_horizon"] = (("k2", "k3"), horizon, {"units": "s"})
    settled = (ds["converged"].values == 1) & (ds["settling_time"].values <= horizon[:, :, None, None])
    expected = settled.mean(axis=(-2, -1))
    assert 0 < expected.min() < expected.max() < 1  # the measure differs from cell to cell
    fig = plots.basin_fraction_map(ds, x="k2", y="k3", measure="settled_by_horizon")
    ax_fraction, ax_width = fig.axes[0], fig.axes[1]
    mesh = ax_fraction.collections[0]
    np.testing.assert_allclose(np.asarray(mesh.get_array()).reshape(2, 3), expected.T)
    # right panel: width of the Wilson interval of that count (143 trials)
    from scipy.stats import binomtest

    n = settled.shape[-1] * settled.shape[-2]
    count = int(settled[2, 1].sum())
    low, high = binomtest(count, n).proportion_ci(method="wilson")
    width = np.asarray(ax_width.collections[0].get_array()).reshape(2, 3)
    assert width[1, 2] == pytest.approx(high - low, rel=1e-6)
    assert any("settled by the horizon" in label for label in colorbar_labels(fig))
    with pytest.raises(ValueError, match="measure"):
        plots.basin_fraction_map(ds, x="k2", y="k3", measure="median")


def test_law_of_one_selected_law_is_rebuilt():
    from stabjax.plots._data import law_from_dataset

    ds = grid_dataset({"k3": np.array([5.0, 500.0])}, {**UNICYCLE_FIXED, "k2": 5.0}, "unicycle")
    ds.attrs["law"] = "unicycle, slider"  # a spec listing laws; one of them selected below
    ds = ds.assign_coords(law="unicycle")
    factory, parameters = law_from_dataset(ds)
    assert factory.law_name == "unicycle" and parameters["l"] == 3.0


def test_fraction_map_draws_slider_k4_bound():
    k3 = np.array([1.0, 2.0, 4.0])
    k4 = np.array([1.0, 3.0, 9.0])
    ds = grid_dataset({"k3": k3, "k4": k4}, SLIDER_FIXED, "slider")
    ax = plots.basin_fraction_map(ds).axes[0]
    contour = next(c for c in ax.collections if type(c).__name__ in ("QuadContourSet", "ContourSet") and not c.filled)
    vertices = np.concatenate([p.vertices for p in contour.get_paths() if len(p.vertices)])
    # condition-k4: k4 = 2^{-2κ2} k3^{1/(1+κ2)}, κ2 = -0.1
    np.testing.assert_allclose(vertices[:, 1], 2**0.2 * vertices[:, 0] ** (1 / 0.9), rtol=0.02)


def test_wilson_interval_known_values():
    from stabjax.plots._data import wilson_interval

    low, high = wilson_interval(50, 100)
    np.testing.assert_allclose([low, high], [0.4038, 0.5962], atol=1e-4)
    z = 1.959963984540054
    low, high = wilson_interval(0, 20)
    np.testing.assert_allclose([low, high], [0.0, z**2 / (20 + z**2)], atol=1e-12)


# --- trajectories -----------------------------------------------------------------------


class FakeTrajectory:
    def __init__(self, t, x, u, phase):
        self.t, self.x, self.u, self.phase = t, x, u, phase


def test_trajectory_plot_from_exact_solution():
    # ẋ = -{x}^{1/2} from x0: x(t) = sign(x0) (√|x0| - t/2)², zero after t = 2√|x0|
    t = np.linspace(0, 3, 301)
    x0 = np.array([1.0, -0.5])
    root = np.maximum(np.sqrt(np.abs(x0))[:, None] - t[None, :] / 2, 0.0)
    x = (np.sign(x0)[:, None] * root**2)[..., None]
    u = -np.sign(x) * np.sqrt(np.abs(x))
    phase = ((t % 1.0) > 0.5).astype(np.int8)
    fig = plots.trajectory_plot(
        {"exact": FakeTrajectory(t, x, u, phase)},
        weights=(1.0,),
        tol=1e-6,
        title="exact",
        ic_labels=["x0 = 1", "x0 = -0.5"],
    )
    assert_not_blank(fig)
    state_ax, control_ax, norm_ax = fig.axes[:3]
    assert state_ax.get_ylabel() == "x1 [1]" and control_ax.get_ylabel() == "u1 [1]"
    assert norm_ax.get_yscale() == "log" and norm_ax.get_ylabel().startswith("ρ̄(x)")
    assert norm_ax.get_xlabel() == "time t [s]"
    # after t = 2 the norm sits on the floor
    rho = norm_ax.get_lines()[0].get_ydata()
    assert rho[t > 2.01].max() == plots.trajectory.NORM_FLOOR
    np.testing.assert_allclose(rho[t < 1.9], np.abs(x[0, t < 1.9, 0]))
    # phase 2 shaded on (0.5, 1), (1.5, 2), (2.5, 3): three spans per axis
    assert len([p for p in state_ax.patches]) == 3


def test_homogeneous_norm_matches_definition():
    x = np.array([[0.5, -0.25, 0.1]])
    np.testing.assert_allclose(stabjax.homogeneous_norm((1.0, 2.0, 0.5), x), 0.5 + 0.5 + 0.01)


def test_trajectory_plot_of_the_real_unicycle():
    """End to end: stabjax.trajectory of the unicycle, real and approximation, drawn."""
    import stabjax
    from stabjax.laws import LAWS
    from stabjax.systems import SYSTEMS

    law = LAWS["unicycle"](T=1.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3, k1=10, k2=5, k3=300)
    x0 = np.array([[0.05, 0.05, 0.0], [-0.05, 0.02, 0.05]])
    runs = {
        name: stabjax.trajectory(SYSTEMS[name](), law, x0, periods=1, steps_per_half_period=100)
        for name in ("unicycle", "unicycle_approx")
    }
    fig = plots.trajectory_plot(runs, law=law, system=SYSTEMS["unicycle"]())
    assert_not_blank(fig)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "unicycle" in labels and "unicycle_approx" in labels
    assert any(text.startswith("phase 2") for text in labels)


# --- kind choice and the command line ----------------------------------------------------


def test_choose_kind():
    grid2 = grid_dataset({"k2": [1.0, 2.0], "k3": [100.0, 200.0]}, UNICYCLE_FIXED, "unicycle")
    assert plots.choose_kind(grid2) == "fraction"
    assert plots.choose_kind(grid2.isel(k2=0, drop=True)) == "basin"
    assert plots.choose_kind(samples_dataset([10.0, 20.0])) == "settling"


@pytest.mark.parametrize("extension", ["png", "pdf", "svg"])
def test_cli_plot_writes_each_format(tmp_path, extension):
    ds = grid_dataset({"k3": [100.0, 300.0]}, {**UNICYCLE_FIXED, "k2": 5.0}, "unicycle", n=(5, 5))
    path = tmp_path / "result.nc"
    ds.to_netcdf(path)
    out = tmp_path / f"basin.{extension}"
    result = CliRunner().invoke(main, ["plot", str(path), "--sel", "k3=300", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "basin plot" in result.output
    assert out.stat().st_size > 1000
    head = out.read_bytes()[:8]
    assert {"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml"}[extension] in head


def test_cli_plot_bad_input_is_a_usage_error(tmp_path):
    ds = grid_dataset({"k3": [100.0, 300.0]}, {**UNICYCLE_FIXED, "k2": 5.0}, "unicycle", n=(5, 5))
    path = tmp_path / "result.nc"
    ds.to_netcdf(path)
    runner = CliRunner()
    result = runner.invoke(main, ["plot", str(path), "--sel", "k3", "-o", str(tmp_path / "a.png")])
    assert result.exit_code == 2 and "NAME=VALUE" in result.output
    result = runner.invoke(main, ["plot", str(path), "-o", str(tmp_path / "a.jpg")])
    assert result.exit_code == 2 and ".png" in result.output
    result = runner.invoke(main, ["plot", str(path), "--kind", "fraction", "-o", str(tmp_path / "a.png")])
    assert result.exit_code == 2 and "two swept parameters" in result.output
    result = runner.invoke(main, ["plot", str(tmp_path / "missing.nc"), "-o", str(tmp_path / "a.png")])
    assert result.exit_code == 2 and "missing.nc" in result.output


def test_settling_curve_compares_laws_along_a_law_dimension():
    one = samples_dataset(np.geomspace(20.0, 2000.0, 4))
    two = one.copy(deep=True)
    two["settling_time"] = two["settling_time"] * 2
    ds = xr.concat([one, two], dim=xr.DataArray(["di_g1", "di_g2"], dims="law", name="law"))
    ds.attrs["law"] = "di_g1, di_g2"
    assert plots.choose_kind(ds) == "settling"
    fig = plots.settling_curve(ds)
    ax = fig.axes[0]
    medians = {line.get_label(): line.get_ydata() for line in ax.get_lines() if "median" in line.get_label()}
    np.testing.assert_allclose(medians["di_g2: median"], 2 * medians["di_g1: median"])
    fig = plots.settling_curve(ds, sel={"law": "di_g2"})
    assert "law = di_g2" in fig.axes[0].get_title()
