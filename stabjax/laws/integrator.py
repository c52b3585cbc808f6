"""ẋ = u with u = -k{x}^{1+κ}: the scalar law with an exact settling time.

From x0 the solution of ẋ = -k{x}^a (a = 1+κ ∈ (0, 1)) reaches 0 at
|x0|^{1-a}/(k(1-a)) = |x0|^{-κ}/(-kκ) and stays there (READING.md, "Scalar check").
"""

from __future__ import annotations

import jax.numpy as jnp

from ..control_forms import power_gap_form
from ..signed_power import spow
from ..theory import TheoryReport, condition, in_interval
from .base import AutonomousLaw, PhaseHomogeneity, parameter


class IntegratorPowerLaw(AutonomousLaw):
    """u = -k{x}^{1+κ}; closed loop ẋ = -k{x}^{1+κ}, homogeneous of degree κ with r = 1."""

    kappa: jnp.ndarray = parameter(exponent=True)
    k: jnp.ndarray = parameter()

    law_name = "integrator_power"
    label = "scalar check"
    theorem = "cor2"
    systems = ("integrator",)
    n_states = 1
    defaults = dict(kappa=-0.5, k=1.0)

    def __check_init__(self):
        self._require_finite()
        self._require("kappa", self.kappa, lambda k: 1 + k > 0, "1+κ > 0 (κ > -1)", "ẋ = -k{x}^{1+κ}")

    def feedback(self, x):
        return (-self.k * spow(x[..., 0], 1 + self.kappa))[..., None]

    def control_forms(self, x, j):
        # u = -k{x}^{1+κ}: inner 1, target 0
        return (power_gap_form(x[..., 0], self.k, 1.0, 0.0, 1 + self.kappa),) if j == 0 else None

    def homogeneity(self):
        return (PhaseHomogeneity((1.0,), self.kappa, "r = 1"),)

    def theory(self):
        return TheoryReport(
            self.theorem,
            self.name,
            (
                *in_interval("kappa", "cor2", "κ", self.kappa, -1.0, 0.0),
                condition("k_positive", "cor2", "k", self.k, ">", "0", 0.0),
            ),
        )


def integrator_power(kappa, k) -> IntegratorPowerLaw:
    """The scalar law u = -k{x}^{1+κ} for ẋ = u."""
    return IntegratorPowerLaw(kappa=kappa, k=k)
