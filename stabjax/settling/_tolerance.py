"""Settling tolerances: the defaults by dtype and norm, and the a priori residual of a step.

The one rule every entry point uses (``simulate``, the sweep runner): without an explicit
``tol``, ``default_tolerance`` = the default for the dtype and norm, raised to 10 × the a priori
residual where the scheme leaves an explicit scheme's 2-cycle near the origin at the step. The
semi-implicit scheme implicit in every component that carries a non-Lipschitz control leaves
none: its floors at the default steps lie at 1e-16 or below in ρ̄ (``docs/numerics.md``,
"Defaults"), so the default itself is above them.
"""

from __future__ import annotations

import numpy as np

#: default settling tolerance by dtype and norm. In ρ̄ it is lower than in |x|_inf: ρ̄ raises
#: the coordinates of weight r < 1 to 1/r > 1, so the same number is a larger ball (for di_g1 at
#: κ = -0.25 a ρ̄ tolerance of 1e-6 allows |x2| ≤ 3e-5; the measured effect: docs/numerics.md).
#: The homogeneous norm is the default norm because an explicit scheme's residual is
#: c_i h^{r_i/(-κ)} in coordinate i (READING.md), i.e. about h^{1/(-κ)} in ρ̄ for every
#: coordinate: one tolerance sits above all of them, whereas in the max-norm the coordinates
#: of small weight (x3 of the unicycle, r3 = 1+κ2-ν) dominate with a floor far above the others.
DEFAULT_TOLS = {"float64": {"homogeneous": 1e-8, "max": 1e-6}, "float32": {"homogeneous": 1e-3, "max": 1e-3}}
#: dtypes ``simulate`` computes in
DTYPES = tuple(DEFAULT_TOLS)
#: the default tolerance is at least this many times the a priori residual
RESIDUAL_FACTOR = 10.0


def residual_estimate(law, dt, norm: str = "homogeneous") -> float:
    """A priori size, in the settling norm, of the residual an explicit scheme leaves near the origin.

    Coordinate i is left at about c_i h^{r_i/(-κ)} (READING.md), taken over the phases of
    negative degree with c_i = 1; the constant, often large for stiff gains, is not known in
    advance: compare with the measured ``floor``. In ρ̄ the coordinates' residuals add up as
    Σ_i (h^{r_i/(-κ)})^{1/s_i}, with s the settling weights; in the max-norm, max_i.
    """
    h = float(np.max(dt))
    n = len(law.settling_weights())
    per_coordinate = np.zeros(n)
    for phase in law.homogeneity():
        degree = np.asarray(phase.degree, dtype=float)
        if np.all(degree < 0):
            for i, weight in enumerate(phase.weights):
                exponent = np.min(np.asarray(weight, dtype=float) / -degree)
                per_coordinate[i] = max(per_coordinate[i], h**exponent)
    if norm == "max":
        return float(per_coordinate.max())
    settle = [np.min(np.asarray(w, dtype=float)) for w in law.settling_weights()]
    return float(sum(c ** (1.0 / w) for c, w in zip(per_coordinate, settle, strict=False)))


def default_tolerance(law, dt, dtype: str = "float64", norm: str = "homogeneous", explicit_floor: bool = True) -> float:
    """The settling tolerance when none is given: above the floor the scheme leaves at step ``dt``.

    Args:
        law: the law (its homogeneity gives the residual's exponents).
        dt: the step (an array: its largest value counts).
        dtype: ``"float64"`` or ``"float32"``.
        norm: the settling norm.
        explicit_floor: whether the scheme leaves an explicit 2-cycle near the origin
            (``stepper.leaves_explicit_floor(system)``: explicit schemes, and the semi-implicit one
            with an explicit component such as the unicycle's x2 under ``components="actuated"``).

    Returns:
        max(``DEFAULT_TOLS[dtype][norm]``, ``RESIDUAL_FACTOR`` × :func:`residual_estimate`) with an
        explicit floor, else ``DEFAULT_TOLS[dtype][norm]``.
    """
    if not explicit_floor:
        return DEFAULT_TOLS[dtype][norm]
    return max(DEFAULT_TOLS[dtype][norm], RESIDUAL_FACTOR * residual_estimate(law, dt, norm))
