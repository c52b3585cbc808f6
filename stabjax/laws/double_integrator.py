"""Small-time stabilizing laws for the double integrator (``DI``) and its ν-modification.

All four closed loops are r-homogeneous of degree κ < 0 with weights (1, 1+κ), or
(1, 1+κ-ν) for ``DI_modif_nu``.
"""

from __future__ import annotations

import jax.numpy as jnp

from ..control_forms import power_gap_form
from ..signed_power import spow
from ..theory import TheoryReport, condition, g, g2_bound, h, in_interval
from .base import AutonomousLaw, PhaseHomogeneity, concrete, parameter


class DoubleIntegratorG1(AutonomousLaw):
    """u = -k1{x1}^{1+2κ} - k2{x2}^{(1+2κ)/(1+κ)} (``FLDIBP``, Theorem ``thmG1``)."""

    kappa: jnp.ndarray = parameter(exponent=True)
    k1: jnp.ndarray = parameter()
    k2: jnp.ndarray = parameter()

    law_name = "di_g1"
    defaults = dict(kappa=-0.25, k1=1.0, k2=1.5)
    label = "FLDIBP"
    theorem = "thmG1"
    systems = ("double_integrator",)
    n_states = 2

    def __check_init__(self):
        self._require_finite()
        self._require("kappa", self.kappa, lambda k: 1 + 2 * k > 0, "1+2κ > 0 (κ > -1/2)", "FLDIBP")

    def feedback(self, x):
        kappa = self.kappa
        u = -self.k1 * spow(x[..., 0], 1 + 2 * kappa) - self.k2 * spow(x[..., 1], (1 + 2 * kappa) / (1 + kappa))
        return u[..., None]

    def control_forms(self, x, j):
        if j != 1:
            return None
        # FLDIBP as offset − k2{x2}^{(1+2κ)/(1+κ)}: the outer power is 1, so no steep point
        kappa = self.kappa
        offset = -self.k1 * spow(x[..., 0], 1 + 2 * kappa)
        return (power_gap_form(x[..., 1], self.k2, (1 + 2 * kappa) / (1 + kappa), 0.0, 1.0, offset=offset),)

    def homogeneity(self):
        return (PhaseHomogeneity((1.0, 1 + self.kappa), self.kappa, "stated (proof of thmG1)"),)

    def theory(self):
        return TheoryReport(
            self.theorem,
            self.name,
            (
                *in_interval("kappa", "thmG1", "κ", self.kappa, -0.5, 0.0),
                condition("k1_positive", "thmG1", "k1", self.k1, ">", "0", 0.0),
                condition("k2_positive", "thmG1", "k2", self.k2, ">", "0", 0.0),
            ),
        )


class DoubleIntegratorG2(AutonomousLaw):
    """u = -k2{{x2}^{(1-κ)/(1+κ)} + k1^{(1-κ)/(1+κ)}{x1}^{1-κ}}^{(1+2κ)/(1-κ)} (``FLDIH``, ``thmG2``)."""

    kappa: jnp.ndarray = parameter(exponent=True)
    k1: jnp.ndarray = parameter()
    k2: jnp.ndarray = parameter()

    law_name = "di_g2"
    defaults = dict(kappa=-0.25, k1=1.0, k2=3.0)
    label = "FLDIH"
    theorem = "thmG2"
    systems = ("double_integrator",)
    n_states = 2

    def __check_init__(self):
        self._require_finite()
        self._require("kappa", self.kappa, lambda k: 1 + 2 * k > 0, "1+2κ > 0 (κ > -1/2)", "FLDIH")
        self._require("kappa", self.kappa, lambda k: k < 1, "1-κ > 0 (κ < 1)", "FLDIH")
        self._require("k1", self.k1, lambda k: k >= 0, "k1 >= 0 (k1 is raised to a real power)", "FLDIH")

    def feedback(self, x):
        kappa = self.kappa
        inner = spow(x[..., 1], (1 - kappa) / (1 + kappa)) + self.k1 ** ((1 - kappa) / (1 + kappa)) * spow(
            x[..., 0], 1 - kappa
        )
        return (-self.k2 * spow(inner, (1 + 2 * kappa) / (1 - kappa)))[..., None]

    def control_forms(self, x, j):
        if j != 1:
            return None
        # FLDIH: inner (1-κ)/(1+κ), target -k1^{(1-κ)/(1+κ)}{x1}^{1-κ}, outer (1+2κ)/(1-κ)
        kappa = self.kappa
        inner = (1 - kappa) / (1 + kappa)
        target = -(self.k1**inner) * spow(x[..., 0], 1 - kappa)
        return (power_gap_form(x[..., 1], self.k2, inner, target, (1 + 2 * kappa) / (1 - kappa)),)

    def homogeneity(self):
        return (PhaseHomogeneity((1.0, 1 + self.kappa), self.kappa, "stated (proof of thmG2)"),)

    def theory(self):
        return TheoryReport(
            self.theorem,
            self.name,
            (
                *in_interval("kappa", "thmG2", "κ", self.kappa, -0.5, 0.0),
                condition("k1_positive", "thmG2", "k1", self.k1, ">", "0", 0.0),
                condition("k2_bound", "thmG2", "k2", self.k2, ">", "bound(κ, k1)", g2_bound(self.kappa, self.k1)),
            ),
        )


class DoubleIntegratorDesingularized(AutonomousLaw):
    """u = -k2{{x2}^l - {x̄2}^l}^{(1+2κ)/(l(1+κ))}, x̄2 = -k1{x1}^{1+κ} (``FLDI``, ``FLDI1``, ``thmDI``)."""

    kappa: jnp.ndarray = parameter(exponent=True)
    l: jnp.ndarray = parameter(exponent=True)
    k1: jnp.ndarray = parameter()
    k2: jnp.ndarray = parameter()

    law_name = "di_desingularized"
    defaults = dict(kappa=-0.25, l=2.0, k1=1.0, k2=3.0)
    label = "FLDI"
    theorem = "thmDI"
    systems = ("double_integrator",)
    n_states = 2

    def __check_init__(self):
        self._require_finite()
        self._require("kappa", self.kappa, lambda k: 1 + 2 * k > 0, "1+2κ > 0 (κ > -1/2)", "FLDI")
        self._require("l", self.l, lambda v: v > 0, "l > 0", "FLDI")

    def feedback(self, x):
        kappa, l = self.kappa, self.l
        x2_bar = -self.k1 * spow(x[..., 0], 1 + kappa)  # FLDI1
        gap = spow(x[..., 1], l) - spow(x2_bar, l)
        return (-self.k2 * spow(gap, (1 + 2 * kappa) / (l * (1 + kappa))))[..., None]

    def control_forms(self, x, j):
        if j != 1:
            return None
        # FLDI: inner l, target {x̄2}^l (FLDI1), outer (1+2κ)/(l(1+κ))
        kappa, l = self.kappa, self.l
        target = spow(-self.k1 * spow(x[..., 0], 1 + kappa), l)
        return (power_gap_form(x[..., 1], self.k2, l, target, (1 + 2 * kappa) / (l * (1 + kappa))),)

    def homogeneity(self):
        return (PhaseHomogeneity((1.0, 1 + self.kappa), self.kappa, "stated (proof of thmDI)"),)

    def theory(self):
        return TheoryReport(
            self.theorem,
            self.name,
            (
                *in_interval("kappa", "thmDI", "κ", self.kappa, -0.5, 0.0),
                condition("l_bound", "thmDI", "l", self.l, ">=", "1/(1+κ)", 1 / (1 + self.kappa)),
                condition("k1_positive", "thmDI", "k1", self.k1, ">", "0", 0.0),
                condition(
                    "k2_bound", "eq:condition_gain", "k2", self.k2, ">", "g(l, κ, k1)", g(self.l, self.kappa, self.k1)
                ),
            ),
        )


class ModifiedDoubleIntegratorLaw(AutonomousLaw):
    """u = -k2{{x2}^l - {x̄2}^l}^{(1+2κ-ν)/(l(1+κ-ν))}, x̄2 = -k1{x1}^{1+κ-ν} (``FLDImodif``, ``eq:FLDImdif``).

    For the modified double integrator ẋ1 = |x1|^ν x2 (``DI_modif_nu``), Theorem
    ``thm:DI_modif_nu``. (The theorem's proof writes φ = {x1}^l - {x̄2}^l; the law
    itself, as implemented, uses {x2}^l.)
    """

    nu: jnp.ndarray = parameter(exponent=True)
    kappa: jnp.ndarray = parameter(exponent=True)
    l: jnp.ndarray = parameter(exponent=True)
    k1: jnp.ndarray = parameter()
    k2: jnp.ndarray = parameter()

    law_name = "di_modified"
    defaults = dict(nu=0.3, kappa=-0.2, l=3.0, k1=1.0, k2=5.0)
    label = "FLDImodif"
    theorem = "thm:DI_modif_nu"
    systems = ("modified_double_integrator",)
    n_states = 2

    def __check_init__(self):
        self._require_finite()
        self._require("nu", self.nu, lambda v: v >= 0, "ν >= 0", "DI_modif_nu")
        self._require_exponents()
        self._require("l", self.l, lambda v: v > 0, "l > 0", "FLDImodif")

    def _require_exponents(self):
        nu, kappa = concrete(self.nu), concrete(self.kappa)
        if nu is None or kappa is None:
            return
        self._require(
            "kappa",
            kappa,
            lambda k: 1 + k - nu > 0,
            f"1+κ-ν > 0 (κ > ν-1 = {float((nu - 1).max()):.6g})",
            "eq:FLDImdif",
            also=("nu",),
        )
        self._require(
            "kappa",
            kappa,
            lambda k: 1 + 2 * k - nu > 0,
            f"1+2κ-ν > 0 (κ > (ν-1)/2 = {float(((nu - 1) / 2).max()):.6g})",
            "FLDImodif",
            also=("nu",),
        )

    def feedback(self, x):
        nu, kappa, l = self.nu, self.kappa, self.l
        x2_bar = -self.k1 * spow(x[..., 0], 1 + kappa - nu)  # eq:FLDImdif
        gap = spow(x[..., 1], l) - spow(x2_bar, l)
        return (-self.k2 * spow(gap, (1 + 2 * kappa - nu) / (l * (1 + kappa - nu))))[..., None]

    def control_forms(self, x, j):
        if j != 1:
            return None
        # FLDImodif: inner l, target {x̄2}^l (eq:FLDImdif), outer (1+2κ-ν)/(l(1+κ-ν))
        nu, kappa, l = self.nu, self.kappa, self.l
        target = spow(-self.k1 * spow(x[..., 0], 1 + kappa - nu), l)
        return (power_gap_form(x[..., 1], self.k2, l, target, (1 + 2 * kappa - nu) / (l * (1 + kappa - nu))),)

    def homogeneity(self):
        return (PhaseHomogeneity((1.0, 1 + self.kappa - self.nu), self.kappa, "stated (proof of thm:DI_modif_nu)"),)

    def theory(self):
        nu, kappa = self.nu, self.kappa
        return TheoryReport(
            self.theorem,
            self.name,
            (
                *in_interval("nu", "thm:DI_modif_nu", "ν", nu, 0.0, 1.0, low_closed=True),
                *in_interval("kappa", "thm:DI_modif_nu", "κ", kappa, -(1 - nu) / 2, 0.0),
                condition("l_bound", "thm:DI_modif_nu", "l", self.l, ">", "1/(1+κ-ν)", 1 / (1 + kappa - nu)),
                condition("k1_positive", "thm:DI_modif_nu", "k1", self.k1, ">", "0", 0.0),
                condition("k2_bound", "def.h", "k2", self.k2, ">", "h(l, κ, ν, k1)", h(self.l, kappa, nu, self.k1)),
            ),
        )


def di_g1(kappa, k1, k2) -> DoubleIntegratorG1:
    """Theorem ``thmG1`` law ``FLDIBP`` for the double integrator."""
    return DoubleIntegratorG1(kappa=kappa, k1=k1, k2=k2)


def di_g2(kappa, k1, k2) -> DoubleIntegratorG2:
    """Theorem ``thmG2`` law ``FLDIH`` for the double integrator."""
    return DoubleIntegratorG2(kappa=kappa, k1=k1, k2=k2)


def di_desingularized(kappa, l, k1, k2) -> DoubleIntegratorDesingularized:
    """Theorem ``thmDI`` law ``FLDI``/``FLDI1`` for the double integrator."""
    return DoubleIntegratorDesingularized(kappa=kappa, l=l, k1=k1, k2=k2)


def di_modified(nu, kappa, l, k1, k2) -> ModifiedDoubleIntegratorLaw:
    """Theorem ``thm:DI_modif_nu`` law ``FLDImodif`` for ẋ1 = |x1|^ν x2, ẋ2 = u."""
    return ModifiedDoubleIntegratorLaw(nu=nu, kappa=kappa, l=l, k1=k1, k2=k2)
