"""Homogeneity's prediction as a measured law: power-law exponents of the implemented loop.

An r-homogeneous closed loop ẋ = f(x) of degree κ < 0 (``defhomo2``) sampled with a zero-order hold
at Ts has this symmetry: if x(t) is a solution at Ts, then Λ_r(λ, x(λ^κ t)) (``deflambdar``) is a
solution at λ^{-κ} Ts (the held control u(Λx) = λ^{κ+r_j} u(x) of each driven coordinate keeps its
hold intervals, stretched by λ^{-κ}). The set the sampled loop ends in is dilated with it, so its size
in ρ̄ (``defrhobar``, weights r) is C·Ts^{1/(-κ)} and coordinate i is C_i·Ts^{r_i/(-κ)}. Homogeneous
measurement noise of amplitude σ^{r_i} in coordinate i dilates as σ ↦ λσ: the bound is
Ts^{1/(-κ)} F(σ / Ts^{1/(-κ)}), proportional to σ along Ts ∝ σ^{-κ} (exponent 1); at a fixed Ts the
independent draws of successive samples average out and the measured exponent is lower
(``docs/numerics.md``, "Sampling and homogeneity"). The periodic laws are homogeneous phase by phase,
and T does not dilate: :func:`predicted_exponent` gives the first phase's exponent (the phase whose
weights the settling norm uses), which holds while each phase completes its transient within T/2.

:func:`fit_power_law` is the pure-array core (least squares of log y on log x, a Student-t interval);
:func:`fit_scaling` the labelled wrapper over one dimension of a sweep dataset.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: the implementation numbers an exponent is fitted along, and what is predicted for each
AXES = ("sample_period", "noise")
#: confidence level of the exponent's interval
CONFIDENCE = 0.95
#: how the prediction is made, per axis (the ``predicted_rule`` attribute)
PREDICTED_RULES = {
    "sample_period": "dilation (deflambdar) of the sampled loop: rho_bar ~ Ts^(1/-kappa), coordinate i ~ "
    "Ts^(r_i/-kappa); a periodic law: its first phase's weights and degree",
    "noise": "dilation with homogeneous noise sigma^r_i: bound ~ sigma along Ts ~ sigma^(-kappa) "
    "(uniform noise a per coordinate: a^(1/max r_i)); at a fixed Ts the measured exponent is lower",
}


class PowerLawFit(NamedTuple):
    """y ≈ prefactor · x^exponent, fitted by least squares in log-log.

    Attributes:
        exponent: the fitted slope of log y against log x.
        lower: lower end of its ``CONFIDENCE`` interval (NaN with fewer than 3 points).
        upper: upper end.
        prefactor: exp of the fitted intercept.
        n_points: the points used (x > 0 and y finite and > 0).
    """

    exponent: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    prefactor: np.ndarray
    n_points: np.ndarray


def fit_power_law(x, y, axis: int = -1, confidence: float = CONFIDENCE) -> PowerLawFit:
    """Fit y = c·x^p along ``axis`` of ``y``, one fit per series (every other index).

    Ordinary least squares of log y on log x over the points where x > 0 and y is finite and
    positive; the interval is the slope's Student-t interval with n - 2 degrees of freedom. The
    residuals of a sampled loop are not noise but the departure from a pure power law over the
    range (a crossover), so the interval says how far the fitted range is from one power law.

    Args:
        x: the swept values, shape ``(n,)``.
        y: the measured values, ``n`` along ``axis``.
        axis: the axis of ``y`` that ``x`` labels.
        confidence: the interval's level, in (0, 1).

    Returns:
        A :class:`PowerLawFit` of arrays of ``y``'s shape without ``axis`` (NaN where fewer than 2 points).
    """
    from scipy.stats import t as student_t

    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    x = np.asarray(x, dtype=float)
    y = np.moveaxis(np.asarray(y, dtype=float), axis, -1)
    if x.ndim != 1 or x.shape[0] != y.shape[-1]:
        raise ValueError(f"x must be one value per entry along the axis ({y.shape[-1]}), got shape {x.shape}")
    with np.errstate(divide="ignore", invalid="ignore"):
        used = (x > 0) & np.isfinite(y) & (y > 0)
        log_x = np.where(used, np.log(np.where(x > 0, x, 1.0)), 0.0)
        log_y = np.where(used, np.log(np.where(used, y, 1.0)), 0.0)
        n = used.sum(axis=-1)
        mean_x = log_x.sum(axis=-1) / n
        mean_y = log_y.sum(axis=-1) / n
        dx = np.where(used, log_x - mean_x[..., None], 0.0)
        dy = np.where(used, log_y - mean_y[..., None], 0.0)
        sxx = (dx * dx).sum(axis=-1)
        slope = (dx * dy).sum(axis=-1) / sxx
        residual = np.where(used, dy - slope[..., None] * dx, 0.0)
        dof = n - 2
        scale = np.sqrt((residual * residual).sum(axis=-1) / np.where(dof > 0, dof, np.nan) / sxx)
        half = student_t.ppf(0.5 + confidence / 2, np.where(dof > 0, dof, 1)) * scale
    slope = np.where((n >= 2) & (sxx > 0), slope, np.nan)
    half = np.where(dof > 0, half, np.nan)
    prefactor = np.exp(mean_y - slope * mean_x)
    return PowerLawFit(slope, slope - half, slope + half, prefactor, n)


def exponent_from_homogeneity(weights, degree, norm_weights=None, along="sample_period", noise_kind="homogeneous"):
    """The exponent homogeneity predicts for the ultimate bound in the settling norm (module docstring).

    Args:
        weights: the closed loop's weights r, shape ``(..., n)`` (or a sequence of n arrays).
        degree: its degree κ < 0, shape ``(...)``.
        norm_weights: the weights w of ρ̄ = Σ|x_i|^{1/w_i} (``defrhobar``); ``None``: |x|_inf.
        along: ``"sample_period"`` or ``"noise"``.
        noise_kind: ``"homogeneous"`` (σ^{r_i}) or ``"uniform"`` (one amplitude in every coordinate).

    Returns:
        The exponent p of bound ∝ along^p: the smallest of the coordinates' exponents (the term that
        dominates as the axis value goes to 0), each r_i/(-κ) (sample period) or r_i (σ), over w_i.
    """
    if along not in AXES:
        raise ValueError(f"along must be one of {AXES}, got {along!r}")
    r = np.stack(np.broadcast_arrays(*[np.asarray(w, float) for w in weights]), axis=-1)
    kappa = np.asarray(degree, float)
    if along == "sample_period":
        coordinate = r / (-kappa[..., None])
    elif noise_kind == "homogeneous":
        coordinate = r
    else:  # a in every coordinate: the largest weight's noise dominates, σ = a^(1/max r)
        coordinate = r / r.max(axis=-1, keepdims=True)
    if norm_weights is not None:
        w = np.stack(np.broadcast_arrays(*[np.asarray(v, float) for v in norm_weights]), axis=-1)
        coordinate = coordinate / w
    return coordinate.min(axis=-1)


def predicted_exponent(law, along="sample_period", norm="homogeneous", noise_kind="homogeneous"):
    """:func:`exponent_from_homogeneity` for ``law`` (batched parameters broadcast): its first phase.

    Args:
        law: a feedback law (``stabjax.laws``), whose ``homogeneity()`` gives weights and degree.
        along: ``"sample_period"`` or ``"noise"``.
        norm: ``"homogeneous"`` (ρ̄ with ``law.settling_weights()``) or ``"max"``.
        noise_kind: see :func:`exponent_from_homogeneity`.
    """
    phase = law.homogeneity()[0]
    norm_weights = law.settling_weights() if norm == "homogeneous" else None
    return exponent_from_homogeneity(phase.weights, phase.degree, norm_weights, along, noise_kind)


def fit_scaling(
    dataset, along="sample_period", variable="ultimate_bound_quantile", predicted=None, confidence=CONFIDENCE
):
    """The fitted exponent of ``variable`` along the dimension ``along``, per other point of ``dataset``.

    Args:
        dataset: an ``xarray.Dataset`` (a sweep result) with ``along`` as a dimension.
        along: the dimension to fit over (``"sample_period"``, ``"noise"``, or any positive axis).
        variable: the variable whose power law is fitted (its values at x > 0, finite and > 0).
        predicted: the predicted exponent, broadcastable to the result (optional).
        confidence: the interval's level.

    Returns:
        An ``xarray.Dataset`` with ``{base}_exponent``, ``..._lower``, ``..._upper`` and, with
        ``predicted``, ``..._predicted``, on ``variable``'s dimensions without ``along``; ``base``
        is ``variable`` without a trailing ``_quantile``, and ``_noise`` is added along the noise axis.
    """
    import xarray as xr

    if along not in dataset.dims:
        raise ValueError(
            f"fit_scaling: {along!r} is not a dimension of the dataset; dimensions are {list(dataset.dims)}"
        )
    if variable not in dataset:
        raise ValueError(f"fit_scaling: the dataset has no variable {variable!r}")
    source = dataset[variable]
    if along not in source.dims:
        raise ValueError(f"fit_scaling: {variable!r} does not vary along {along!r}")
    x = np.asarray(dataset[along].values, float)
    fit = fit_power_law(x, source.values, axis=source.dims.index(along), confidence=confidence)
    dims = tuple(d for d in source.dims if d != along)
    coords = {name: c for name, c in source.coords.items() if along not in c.dims}
    name = exponent_name(variable, along)
    used = x[x > 0]
    span = f"{used.min():g} to {used.max():g}" if used.size else "none"
    what = source.attrs.get("long_name", variable)
    common = {
        "units": "1",
        "fitted_along": along,
        "fit": f"least squares of log {variable} on log {along} over {along} = {span} (values > 0)",
        "confidence": confidence,
    }
    out = {
        name: (dims, fit.exponent, {**common, "long_name": f"fitted exponent p of {what} ~ {along}^p"}),
        f"{name}_lower": (
            dims,
            fit.lower,
            {**common, "long_name": f"lower end of the exponent's {confidence:.0%} interval"},
        ),
        f"{name}_upper": (
            dims,
            fit.upper,
            {**common, "long_name": f"upper end of the exponent's {confidence:.0%} interval"},
        ),
    }
    if predicted is not None:
        value = np.broadcast_to(np.asarray(predicted, float), fit.exponent.shape)
        rule = PREDICTED_RULES.get(along, "given")
        out[f"{name}_predicted"] = (dims, value, {"units": "1", "long_name": f"exponent homogeneity predicts ({rule})"})
    return xr.Dataset(out, coords=coords)


def exponent_name(variable: str, along: str) -> str:
    """``ultimate_bound_quantile`` along ``sample_period`` → ``ultimate_bound_exponent``;
    along ``noise`` → ``ultimate_bound_noise_exponent``; another axis → ``..._<axis>_exponent``."""
    base = variable.removesuffix("_quantile")
    return f"{base}_exponent" if along == "sample_period" else f"{base}_{along}_exponent"
