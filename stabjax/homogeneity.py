"""Weighted dilations, the homogeneous "norm", and a numerical homogeneity audit.

The dilation and the norm themselves live in ``stabjax.norms``. With weights r = (r_1, …, r_n) > 0,
the dilation is Λ_r(λ, x) = (λ^{r_1} x_1, …, λ^{r_n} x_n)
(``deflambdar``) and ρ̄(x) = Σ_i |x_i|^{1/r_i} (``defrhobar``) is r-homogeneous of degree 1.
A vector field F is r-homogeneous of degree κ when every F_i is r-homogeneous of degree
κ + r_i, i.e. F_i(Λ_r(λ, x)) = λ^{κ+r_i} F_i(x) (``defhomo1``, ``defhomo2``).

:func:`audit` estimates those degrees numerically: on random states x and dilation
factors λ it computes d_i = log(|F_i(Λ_r(λ, x))| / |F_i(x)|) / log λ - r_i (in float64),
so that d_i = κ for every sample and component exactly when F is r-homogeneous of degree
κ. :func:`audit_law` does it for every phase of a feedback law's closed loop.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax.numpy as jnp
import numpy as np

from .config import require_x64
from .norms import check_weights
from .systems import resolve_system

#: default range of the state magnitudes |x_i| (log-uniform, random signs)
MAGNITUDE_RANGE = (1e-3, 1e1)
#: default range of the dilation factors λ (log-uniform)
LAMBDA_RANGE = (1e-3, 1e3)
#: dilation factors closer to 1 than this (in |log10 λ|) are not drawn: log λ ≈ 0 would
#: amplify rounding errors in the degree estimate d_i
MIN_LOG10_LAMBDA = 0.25


@dataclasses.dataclass(frozen=True)
class HomogeneityAudit:
    """What :func:`audit` measured for one vector field and one set of weights.

    Per component i (arrays of shape ``(n,)``): ``component_degrees`` is the median over the
    samples of d_i = log(|F_i(Λx)|/|F_i(x)|)/log λ - r_i, the estimate of κ_i where F_i has
    degree κ_i + r_i; ``spread`` is max - min of d_i over the samples (0 up to rounding for
    a homogeneous component); ``n_used`` counts the samples used (F_i(x) ≠ 0 and finite);
    ``zero_components`` flags components that vanished at every sample (they are
    homogeneous of every degree and are left out of the verdict); ``component_homogeneous``
    says whether F_i(Λx) = λ^{κ_i+r_i} F_i(x) to relative tolerance ``rtol`` at every sample.

    ``is_homogeneous`` is true when every non-zero component is homogeneous with the same
    κ (to ``rtol`` in the identity F_i(Λx) = λ^{κ+r_i} F_i(x)); ``degree`` is then κ
    (the median of the component estimates), otherwise ``None``.
    """

    weights: tuple
    component_degrees: np.ndarray
    spread: np.ndarray
    n_used: np.ndarray
    zero_components: tuple
    component_homogeneous: tuple
    is_homogeneous: bool
    degree: float | None
    max_relative_error: float
    rtol: float
    n_samples: int
    seed: int
    expected_degree: float | None = None
    name: str = ""

    @property
    def matches_expected(self):
        """Whether the measured degree equals ``expected_degree`` (``None`` when none was given)."""
        if self.expected_degree is None:
            return None
        return bool(self.is_homogeneous and abs(self.degree - self.expected_degree) <= _degree_tol(self.rtol))

    @property
    def verdict(self) -> str:
        if not self.is_homogeneous:
            return "NOT homogeneous"
        if self.matches_expected is False:
            return f"homogeneous of degree {self.degree:.6g}, NOT the expected {self.expected_degree:.6g}"
        return f"homogeneous of degree {self.degree:.6g}"

    def __str__(self) -> str:
        head = f"{self.name}: " if self.name else ""
        lines = [
            f"{head}weights r = ({', '.join(f'{w:.6g}' for w in self.weights)})"
            + ("" if self.expected_degree is None else f", expected degree {self.expected_degree:.6g}"),
        ]
        for i, (d, s, zero, ok) in enumerate(
            zip(self.component_degrees, self.spread, self.zero_components, self.component_homogeneous, strict=False)
        ):
            if zero:
                lines.append(f"  F{i + 1}: identically 0 (homogeneous of every degree)")
            else:
                status = "" if ok else "  (not homogeneous itself)"
                lines.append(f"  F{i + 1}: κ_{i + 1} = {d:.10g}  spread {s:.2e}  [{self.n_used[i]} samples]{status}")
        lines.append(f"  => {self.verdict} (max relative error {self.max_relative_error:.2e}, rtol {self.rtol:g})")
        return "\n".join(lines)


def _degree_tol(rtol):
    # a relative error rtol in F(Λx)/F(x) moves d by about rtol/|log λ| <= rtol/(0.25 log 10)
    return 2.0 * rtol / (MIN_LOG10_LAMBDA * np.log(10.0))


def sample_states(n, n_samples, rng, magnitude_range=MAGNITUDE_RANGE):
    """Random states: log-uniform magnitudes in ``magnitude_range``, random signs, shape ``(n_samples, n)``."""
    low, high = np.log10(magnitude_range[0]), np.log10(magnitude_range[1])
    magnitudes = 10.0 ** rng.uniform(low, high, size=(n_samples, n))
    return magnitudes * rng.choice([-1.0, 1.0], size=(n_samples, n))


def sample_dilations(n_samples, rng, lambda_range=LAMBDA_RANGE):
    """Random λ, log-uniform in ``lambda_range`` with |log10 λ| >= ``MIN_LOG10_LAMBDA``."""
    low, high = np.log10(lambda_range[0]), np.log10(lambda_range[1])
    draws = rng.uniform(low, high, size=4 * n_samples + 16)
    draws = draws[np.abs(draws) >= MIN_LOG10_LAMBDA]
    if draws.size < n_samples:
        raise ValueError(f"lambda_range {lambda_range} leaves too few λ with |log10 λ| >= {MIN_LOG10_LAMBDA}")
    return 10.0 ** draws[:n_samples]


def _evaluate(field, x):
    value = np.asarray(field(jnp.asarray(x, dtype=jnp.float64)), dtype=float)
    if value.shape != x.shape:
        raise ValueError(f"field must map states of shape {x.shape} to the same shape, got {value.shape}")
    return value


def audit(
    field: Callable,
    weights,
    *,
    n_samples: int = 1000,
    seed: int = 0,
    rtol: float = 1e-8,
    expected_degree=None,
    magnitude_range=MAGNITUDE_RANGE,
    lambda_range=LAMBDA_RANGE,
    name: str = "",
) -> HomogeneityAudit:
    """Estimate numerically the homogeneity degree of each component of a vector field (``defhomo2``).

    Args:
        field: ``x -> F(x)``, batched: shape ``(N, n)`` to ``(N, n)``.
        weights: the weights r, shape ``(n,)``.
        n_samples: number of random pairs (x, λ).
        seed: seed of the random draws.
        rtol: relative tolerance on F_i(Λ_r(λ, x)) = λ^{κ+r_i} F_i(x) for the verdict.
        expected_degree: the degree the field should have (reported, and compared).
        magnitude_range: range of the |x_i| (log-uniform, random signs).
        lambda_range: range of λ (log-uniform, |log10 λ| >= ``MIN_LOG10_LAMBDA``).
        name: a label printed with the report.

    Returns:
        A :class:`HomogeneityAudit`.
    """
    require_x64("the homogeneity audit")
    if not isinstance(n_samples, (int, np.integer)) or n_samples < 2:
        raise ValueError(f"n_samples must be an integer >= 2, got {n_samples!r}")
    if not (np.isfinite(rtol) and rtol > 0):
        raise ValueError(f"rtol must be > 0, got {rtol!r}")
    r = check_weights(weights)
    rng = np.random.default_rng(seed)
    x = sample_states(r.size, n_samples, rng, magnitude_range)
    lam = sample_dilations(n_samples, rng, lambda_range)
    log_lam = np.log(lam)[:, None]
    f_x = _evaluate(field, x)
    f_dilated = _evaluate(field, lam[:, None] ** r * x)

    # samples where F_i(x) is 0 (or not finite) say nothing about the degree of F_i
    used = (f_x != 0) & np.isfinite(f_x) & np.isfinite(f_dilated)
    zero = tuple(bool(np.all(f_x[:, i] == 0) and np.all(f_dilated[:, i] == 0)) for i in range(r.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = f_dilated / f_x
        d = np.log(np.abs(ratio)) / log_lam - r
    d = np.where(used & (ratio > 0), d, np.nan)
    n_used = used.sum(axis=0)
    if any(n_used[i] == 0 and not zero[i] for i in range(r.size)):
        bad = [i + 1 for i in range(r.size) if n_used[i] == 0 and not zero[i]]
        raise ValueError(f"field components {bad} are 0 or not finite at every sample; cannot estimate degrees")

    component_degrees = np.full(r.size, np.nan)
    spread = np.full(r.size, np.nan)
    component_ok = []
    for i in range(r.size):
        if zero[i]:
            component_ok.append(True)
            continue
        column = d[used[:, i], i]
        sign_flip = np.any(ratio[used[:, i], i] <= 0)
        component_degrees[i] = np.nanmedian(column) if np.any(np.isfinite(column)) else np.nan
        spread[i] = np.nanmax(column) - np.nanmin(column) if np.any(np.isfinite(column)) else np.inf
        error = _relative_error(ratio[used[:, i], i], lam[used[:, i]], component_degrees[i] + r[i])
        component_ok.append(bool(not sign_flip and np.all(error <= rtol)))

    nonzero = [i for i in range(r.size) if not zero[i]]
    if nonzero:
        degree = float(np.median(component_degrees[nonzero]))
        errors = [_relative_error(ratio[used[:, i], i], lam[used[:, i]], degree + r[i]) for i in nonzero]
        max_error = float(max(np.max(e) for e in errors))
    else:  # F ≡ 0 is homogeneous of every degree; report the expected one if any
        degree, max_error = (None if expected_degree is None else float(expected_degree)), 0.0
    homogeneous = bool(all(component_ok) and max_error <= rtol)
    return HomogeneityAudit(
        weights=tuple(float(w) for w in r),
        component_degrees=component_degrees,
        spread=spread,
        n_used=n_used,
        zero_components=zero,
        component_homogeneous=tuple(component_ok),
        is_homogeneous=homogeneous,
        degree=degree if homogeneous else None,
        max_relative_error=max_error,
        rtol=float(rtol),
        n_samples=int(n_samples),
        seed=int(seed),
        expected_degree=None if expected_degree is None else float(expected_degree),
        name=name,
    )


def _relative_error(ratio, lam, exponent):
    """|F(Λx) / (λ^{exponent} F(x)) - 1|; a sign change counts as an error of at least 1."""
    with np.errstate(over="ignore", invalid="ignore"):
        error = np.abs(ratio / lam**exponent - 1.0)
    return np.where(np.isfinite(error), error, np.inf)


# -- closed loops of feedback laws -------------------------------------------------------


def closed_loop(system, feedback):
    """The vector field x -> system(x, feedback(x))."""

    def field(x):
        return system(x, feedback(x))

    return field


@dataclasses.dataclass(frozen=True)
class LawAudit:
    """The audit of every phase of a law's closed loop (``phases[i]`` for phase i+1)."""

    law: str
    system: str
    phases: tuple

    @property
    def is_homogeneous(self) -> bool:
        """Every phase is homogeneous with the degree the law states."""
        return all(p.is_homogeneous and p.matches_expected is not False for p in self.phases)

    def __str__(self) -> str:
        lines = [f"homogeneity audit of {self.law} closed on {self.system}"]
        lines += [str(p) for p in self.phases]
        return "\n".join(lines)


def audit_law(law, system=None, *, n_samples: int = 1000, seed: int = 0, rtol: float = 1e-8) -> LawAudit:
    """Audit every phase of ``law`` closed on ``system`` with the weights of ``law.homogeneity()``.

    Args:
        law: a feedback law with scalar parameters.
        system: a ``ControlSystem``, a name in ``stabjax.systems.SYSTEMS``, or ``None`` for the
            law's homogeneous approximation.
        n_samples, seed, rtol: as in :func:`audit`.
    """
    system = resolve_system(law, system, homogeneous=True)
    for key, value in law.parameters.items():
        if np.ndim(value) != 0 and not hasattr(value, "n_inputs"):
            raise ValueError(f"audit_law needs scalar parameters; {law.name}.{key} has shape {np.shape(value)}")
    phases = []
    for index, stated in enumerate(law.homogeneity()):
        weights = np.asarray([float(w) for w in stated.weights])
        if not np.all(np.isfinite(weights) & (weights > 0)):
            parameters = ", ".join(f"{k} = {float(v):g}" for k, v in law.parameters.items() if np.ndim(v) == 0)
            raise ValueError(
                f"{law.name}: the weights of phase {index + 1} ({stated.stated}) are "
                f"{weights.tolist()}, not all > 0 (deflambdar), at {parameters}: the closed loop has no "
                "homogeneity to audit there"
            )
    for index, (feedback, stated) in enumerate(zip(law.phase_feedbacks(), law.homogeneity(), strict=False)):
        phases.append(
            audit(
                closed_loop(system, feedback),
                [float(w) for w in stated.weights],
                n_samples=n_samples,
                seed=seed + index,
                rtol=rtol,
                expected_degree=float(stated.degree),
                name=f"phase {index + 1}",
            )
        )
    return LawAudit(law.name, system.name, tuple(phases))


__all__ = [
    "HomogeneityAudit",
    "LawAudit",
    "audit",
    "audit_law",
    "closed_loop",
]
