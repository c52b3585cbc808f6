"""Homogeneity's scaling law: the fit (stabjax.scaling) on synthetic power laws, and the sampled
double integrator's ultimate bound against Ts^{1/(-κ)} in an independent numpy transcription."""

import numpy as np
import pytest
import xarray as xr

from stabjax import scaling
from tests._sampled_reference import sampled_di

KAPPA, K1, K2 = -0.25, 1.0, 1.5
PERIODS = np.array([0.004, 0.008, 0.016, 0.032])
X0 = np.array([[0.5, 0.2], [-0.3, 0.4], [1.0, -1.0]])


def test_fit_recovers_an_exact_power_law_along_any_axis():
    x = np.geomspace(1e-3, 1e-1, 5)
    exponents = np.array([0.5, 2.0, 4.0])
    y = 3.0 * x[None, :, None] ** exponents[:, None, None] * np.ones((1, 1, 2))  # (3, 5, 2), x on axis 1
    fit = scaling.fit_power_law(x, y, axis=1)
    np.testing.assert_allclose(fit.exponent, np.repeat(exponents[:, None], 2, axis=1), rtol=1e-12)
    np.testing.assert_allclose(fit.prefactor, 3.0, rtol=1e-10)
    np.testing.assert_allclose(fit.upper - fit.lower, 0.0, atol=1e-9)
    assert (fit.n_points == 5).all()


def test_fit_interval_covers_the_true_exponent_at_its_level():
    # log y = log c + p log x + Gaussian error: the Student-t interval covers p in 95% of the series
    # (a normal quantile instead of Student's with 3 degrees of freedom would cover about 86%)
    rng = np.random.default_rng(7)
    x = np.geomspace(0.01, 0.16, 5)
    p = 2.5
    y = 0.7 * x**p * np.exp(0.05 * rng.standard_normal((2000, 5)))
    fit = scaling.fit_power_law(x, y)
    covered = np.mean((fit.lower <= p) & (p <= fit.upper))
    assert 0.935 < covered < 0.965
    assert abs(np.median(fit.exponent) - p) < 0.01


def test_fit_leaves_out_zero_and_non_finite_points():
    x = np.array([0.0, 0.01, 0.02, 0.04, 0.08])
    y = np.array([[1.0, 1e-4, 4e-4, np.nan, 6.4e-3], [0.0, 0.0, 0.0, 0.0, 1.0]])
    fit = scaling.fit_power_law(x, y)
    np.testing.assert_allclose(fit.exponent[0], 2.0, rtol=1e-12)
    assert fit.n_points.tolist() == [3, 1]
    assert np.isnan(fit.exponent[1]) and np.isnan(fit.lower[1])


def test_predicted_exponents_of_the_double_integrator():
    r = (1.0, 1 + KAPPA)
    assert scaling.exponent_from_homogeneity(r, KAPPA, r) == pytest.approx(4.0)  # ρ̄ ~ Ts^{1/(-κ)}
    assert scaling.exponent_from_homogeneity(r, KAPPA, None) == pytest.approx(3.0)  # |x|_inf: x2 ~ Ts^{r2/(-κ)}
    assert scaling.exponent_from_homogeneity(r, KAPPA, r, along="noise") == pytest.approx(1.0)
    assert scaling.exponent_from_homogeneity(r, KAPPA, r, "noise", "uniform") == pytest.approx(1.0)
    # a batch of degrees broadcasts
    kappas = np.array([-0.1, -0.2, -0.4])
    np.testing.assert_allclose(
        scaling.exponent_from_homogeneity((1.0, 1 + kappas), kappas, (1.0, 1 + kappas)), [10, 5, 2.5]
    )


def test_predicted_exponent_of_the_laws():
    from stabjax import laws

    assert scaling.predicted_exponent(laws.di_g1(kappa=KAPPA, k1=K1, k2=K2)) == pytest.approx(4.0)
    unicycle = laws.unicycle(T=2, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4, k1=10, k2=5, k3=1200)
    assert scaling.predicted_exponent(unicycle) == pytest.approx(5.0)  # its first phase: 1/(-κ2)


@pytest.fixture(scope="module")
def sampled_bounds():
    return np.array([sampled_di(X0, ts, 20.0, KAPPA, K1, K2)[2] for ts in PERIODS])


def test_sampled_di_ultimate_bound_scales_as_predicted(sampled_bounds):
    """The required check, on the transcription: the fitted exponent within 2 % of 1/(-κ)."""
    fit = scaling.fit_power_law(PERIODS, sampled_bounds, axis=0)
    np.testing.assert_allclose(fit.exponent, 1 / -KAPPA, rtol=0.02)
    # every initial state ends in the same cycle: one prefactor
    np.testing.assert_allclose(sampled_bounds / PERIODS[:, None] ** 4, 0.774, rtol=0.01)


def test_sampled_di_dilation_maps_the_loop_onto_itself():
    """x(t) at Ts ↦ Λ(λ, x(λ^κ t)) at λ^{-κ}Ts, sample for sample, with the noise dilated (σ ↦ λσ)."""
    lam, ts = 2.0, 0.01
    draws = np.random.default_rng(0).uniform(-1, 1, size=(400, 2, 2))
    x0 = X0[:2]
    a1, a2, peak_a = sampled_di(x0, ts, 4.0, KAPPA, K1, K2, noise=(1e-3, draws))
    dilate = np.array([lam, lam ** (1 + KAPPA)])
    b1, b2, peak_b = sampled_di(
        x0 * dilate, ts * lam**-KAPPA, 4.0 * lam**-KAPPA, KAPPA, K1, K2, noise=(lam * 1e-3, draws)
    )
    np.testing.assert_allclose(b1, lam * a1, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(b2, lam ** (1 + KAPPA) * a2, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(peak_b, lam * peak_a, rtol=1e-9)


def test_fit_scaling_on_a_dataset(sampled_bounds):
    ds = xr.Dataset(
        {"ultimate_bound_quantile": (("kappa", "sample_period", "quantile"), sampled_bounds[None, :, :2])},
        coords={"kappa": [KAPPA], "sample_period": PERIODS, "quantile": [0.5, 0.9]},
    )
    out = scaling.fit_scaling(ds, along="sample_period", predicted=4.0)
    assert set(out) == {f"ultimate_bound_exponent{s}" for s in ("", "_lower", "_upper", "_predicted")}
    assert out["ultimate_bound_exponent"].dims == ("kappa", "quantile")
    np.testing.assert_allclose(out["ultimate_bound_exponent"], 4.0, rtol=0.02)
    assert "0.004 to 0.032" in out["ultimate_bound_exponent"].attrs["fit"]
    with pytest.raises(ValueError, match="noise"):
        scaling.fit_scaling(ds, along="noise")


SAMPLED_SWEEP = """
title = "sampled di_g1 over Ts"
system = "double_integrator"
law = "di_g1"

[parameters]
kappa = -0.25
k1 = 1.0
k2 = 1.5

[sweep]
sample_period = [0.004, 0.008, 0.016]

[initial_conditions]
kind = "grid"
coordinates = ["x1", "x2"]
ranges = [[-1.0, 1.0], [0.2, 0.4]]
resolution = 2

[integration]
method = "rk4"
dt = 0.002
t1 = 10.0
tol = 1e-4
norm = "homogeneous"

[measures]
quantiles = [0.5]
"""


def _sampled_sweep(tmp_path, suffix):
    from stabjax.sweep import open_result, sweep_to_file

    tmp_path.mkdir(parents=True, exist_ok=True)
    spec = tmp_path / "sampled.toml"
    spec.write_text(SAMPLED_SWEEP)
    out = tmp_path / f"sampled.{suffix}"
    sweep_to_file(spec, out)
    return open_result(out)


def test_sweep_fits_the_predicted_exponent_of_the_sampled_di(tmp_path):
    """Issue 20's check through the sweep: the DI law's ultimate bound scales as Ts^{1/(-κ)} to 2 %,
    each trajectory's bound equals the transcription's, and the dataset carries fit and prediction."""
    ds = _sampled_sweep(tmp_path, "nc")
    fitted = ds["ultimate_bound_exponent"].sel(quantile=0.5)
    np.testing.assert_allclose(fitted, 4.0, rtol=0.02)
    np.testing.assert_allclose(ds["ultimate_bound_exponent_predicted"], 4.0)
    assert ds["ultimate_bound_exponent_lower"] <= fitted <= ds["ultimate_bound_exponent_upper"]
    x0 = ds["initial_state"].values.reshape(-1, 2)
    for ts in PERIODS[:3]:
        expected = sampled_di(x0, ts, 10.0, KAPPA, K1, K2, substeps=int(round(ts / 0.002)))[2]
        got = ds["ultimate_bound"].sel(sample_period=ts).values.reshape(-1)
        np.testing.assert_allclose(got, expected, rtol=1e-6)
    again = scaling.fit_scaling(ds, along="sample_period")
    np.testing.assert_allclose(again["ultimate_bound_exponent"], ds["ultimate_bound_exponent"], rtol=1e-12)


@pytest.mark.slow
def test_zarr_sweep_writes_the_same_exponents(tmp_path):
    """The streamed Zarr store carries the exponent variables of the in-memory NetCDF path, value for value."""
    netcdf = _sampled_sweep(tmp_path / "nc", "nc")
    zarr = _sampled_sweep(tmp_path / "zarr", "zarr")
    for name in ("ultimate_bound_exponent", "ultimate_bound_exponent_lower", "ultimate_bound_exponent_predicted"):
        np.testing.assert_array_equal(zarr[name].values, netcdf[name].values)
        assert zarr[name].attrs["long_name"] == netcdf[name].attrs["long_name"]
