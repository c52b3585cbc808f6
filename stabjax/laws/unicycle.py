"""The T-periodic small-time stabilizing law of the unicycle (Theorem ``thm:unicycle_LFTS_1``).

Phase 1, t ∈ [kT, kT + T/2] (``u1_FTS_unicycle_1``, ``unicycle-u-2-0-T/2``):
    u1 = |x2|^ν,
    u2 = -k3{{x3}^l - {x̄3}^l}^{(1+2κ2-ν)/(l(1+κ2-ν))},  x̄3 = -k2{x2}^{1+κ2-ν};
phase 2, t ∈ (kT + T/2, (k+1)T):
    u1 = -k1{x1}^{1+κ1},  u2 = 0;
T-periodic (``u1u2_unicycle_en0_fast4``). The same law serves the real unicycle
(``unicyclexcossin``, Theorem ``thm:vrai-unicycle_LFTS_1``) and its homogeneous
approximation (``unicycle-simp1``).
"""

from __future__ import annotations

import jax.numpy as jnp

from ..control_forms import independent_of_component, power_gap_form
from ..signed_power import abspow, spow
from ..theory import TheoryReport, condition, h, in_interval
from .base import PhaseHomogeneity, TwoPhasePeriodicLaw, concrete, parameter


class UnicycleLaw(TwoPhasePeriodicLaw):
    """Theorem ``thm:unicycle_LFTS_1`` law (see the module docstring for the formulas)."""

    T: jnp.ndarray = parameter()
    nu: jnp.ndarray = parameter(exponent=True)
    kappa1: jnp.ndarray = parameter(exponent=True)
    kappa2: jnp.ndarray = parameter(exponent=True)
    l: jnp.ndarray = parameter(exponent=True)
    k1: jnp.ndarray = parameter()
    k2: jnp.ndarray = parameter()
    k3: jnp.ndarray = parameter()

    law_name = "unicycle"
    label = "u1u2_unicycle_en0_fast4"
    theorem = "thm:unicycle_LFTS_1"
    systems = ("unicycle", "unicycle_approx")
    n_states = 3
    n_controls = 2
    #: the paper's planned figure (T = 2, ν = 0.5, κ1 = -0.5, κ2 = -0.1, l = 3, k1 = 10) except
    #: k2 = 1, k3 = 5: the figure's k2 = k3 = 5 violate k3 > h(l, κ2, ν, k2) ≈ 202.4 (``def.h``),
    #: while with k2 = 1 the bound is ≈ 3.62
    defaults = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=1.0, k3=5.0)
    #: settled by T (thm:unicycle_LFTS_1)
    promised_periods = 1

    def __check_init__(self):
        self._require_finite()
        self._require("T", self.T, lambda v: v > 0, "T > 0", "u1u2_unicycle_en0_fast4")
        self._require("nu", self.nu, lambda v: v >= 0, "ν >= 0", "u1_FTS_unicycle_1")
        self._require("kappa1", self.kappa1, lambda k: 1 + k > 0, "1+κ1 > 0 (κ1 > -1)", "thm:unicycle_LFTS_1, phase 2")
        self._require("l", self.l, lambda v: v > 0, "l > 0", "unicycle-u-2-0-T/2")
        nu, kappa2 = concrete(self.nu), concrete(self.kappa2)
        if nu is not None and kappa2 is not None:
            self._require("kappa2", kappa2, lambda k: 1 + k - nu > 0, "1+κ2-ν > 0", "unicycle-u-2-0-T/2", also=("nu",))
            self._require(
                "kappa2",
                kappa2,
                lambda k: 1 + 2 * k - nu > 0,
                "1+2κ2-ν > 0 (κ2 > (ν-1)/2)",
                "unicycle-u-2-0-T/2",
                also=("nu",),
            )

    def x3_bar(self, x):
        """The virtual control x̄3 = -k2{x2}^{1+κ2-ν}."""
        return -self.k2 * spow(x[..., 1], 1 + self.kappa2 - self.nu)

    def phase_1(self, x):
        nu, kappa2, l = self.nu, self.kappa2, self.l
        u1 = abspow(x[..., 1], nu)
        gap = spow(x[..., 2], l) - spow(self.x3_bar(x), l)
        u2 = -self.k3 * spow(gap, (1 + 2 * kappa2 - nu) / (l * (1 + kappa2 - nu)))
        return jnp.stack(jnp.broadcast_arrays(u1, u2), axis=-1)

    def phase_2(self, x):
        u1 = -self.k1 * spow(x[..., 0], 1 + self.kappa1)
        return jnp.stack([u1, jnp.zeros_like(u1)], axis=-1)

    def tail_exponent(self, norm: str = "homogeneous"):
        """p = -κ1 (ν - κ2) in ρ̄ (0.35 at ν = 0.5, κ2 = -0.2, κ1 = -0.5), -κ1 in |x|_inf.

        Phase 2 holds x3 (u2 = 0) and moves x1 alone by ẋ1 = -k1 cos(x3) {x1}^{1+κ1}
        (``cl2_unicycle-simp1``), so the time left is |x1|^{-κ1}/(-κ1 k1 cos x3) exactly, and ρ̄'s
        term |x1|^{1/(ν-κ2)} gives the exponent (x2 moves by x3 Δx1, at x3's floor).
        """
        return self.homogeneous_tail_exponent(norm)

    def phase_1_forms(self, x, j):
        nu, kappa2, l = self.nu, self.kappa2, self.l
        if j == 0:  # u1 = |x2|^ν does not depend on x1
            return independent_of_component(abspow(x[..., 1], nu)), None
        if j == 1:  # u1 = |x2|^ν = sign(x2){x2}^ν on the side of x2 (implicit Euler does not cross 0)
            return power_gap_form(x[..., 1], -jnp.sign(x[..., 1]), 1.0, 0.0, nu), None
        if j == 2:  # u2: inner l, target {x̄3}^l, outer (1+2κ2-ν)/(l(1+κ2-ν))
            outer = (1 + 2 * kappa2 - nu) / (l * (1 + kappa2 - nu))
            return None, power_gap_form(x[..., 2], self.k3, l, spow(self.x3_bar(x), l), outer)
        return None

    def phase_2_forms(self, x, j):
        if j == 0:  # u1 = -k1{x1}^{1+κ1}: inner 1, target 0
            return power_gap_form(x[..., 0], self.k1, 1.0, 0.0, 1 + self.kappa1), None
        if j == 1:  # u1 does not depend on x2
            return independent_of_component(-self.k1 * spow(x[..., 0], 1 + self.kappa1)), None
        if j == 2:  # u2 = 0
            return None, independent_of_component(jnp.zeros_like(x[..., 0]))
        return None

    def homogeneity(self):
        nu, kappa2 = self.nu, self.kappa2
        return (
            PhaseHomogeneity(
                (nu - kappa2, 1.0, 1 + kappa2 - nu),
                kappa2,
                "(r2, r3) = (1, 1+κ2-ν) stated for the (x2, x3) subsystem (thm:DI_modif_nu); "
                "r1 = ν-κ2 derived from ẋ1 = |x2|^ν; of the approximation unicycle-simp1",
            ),
            PhaseHomogeneity(
                (1.0, 2.0, 1.0),
                self.kappa1,
                "r1 = 1, degree κ1 stated for ẋ1 = -k1{x1}^{1+κ1} (cl2_unicycle-simp1); "
                "(r2, r3) = (1+r3, r3) derived, r3 = 1 chosen",
            ),
        )

    def theory(self):
        nu, kappa2 = self.nu, self.kappa2
        return TheoryReport(
            self.theorem,
            self.name,
            (
                condition("T_positive", "thm:unicycle_LFTS_1", "T", self.T, ">", "0", 0.0),
                *in_interval("nu", "thm:unicycle_LFTS_1", "ν", nu, 0.0, 1.0),
                *in_interval("kappa1", "thm:unicycle_LFTS_1", "κ1", self.kappa1, -1.0, 0.0),
                *in_interval("kappa2", "thm:unicycle_LFTS_1", "κ2", kappa2, -(1 - nu) / 2, 0.0),
                condition("l_bound", "thm:unicycle_LFTS_1", "l", self.l, ">", "1/(1+κ2-ν)", 1 / (1 + kappa2 - nu)),
                condition("k1_positive", "thm:unicycle_LFTS_1", "k1", self.k1, ">", "0", 0.0),
                condition("k2_positive", "thm:unicycle_LFTS_1", "k2", self.k2, ">", "0", 0.0),
                condition("k3_bound", "def.h", "k3", self.k3, ">", "h(l, κ2, ν, k2)", h(self.l, kappa2, nu, self.k2)),
            ),
        )


def unicycle(T, nu, kappa1, kappa2, l, k1, k2, k3) -> UnicycleLaw:
    """Theorem ``thm:unicycle_LFTS_1`` law for the unicycle and its approximation."""
    return UnicycleLaw(T=T, nu=nu, kappa1=kappa1, kappa2=kappa2, l=l, k1=k1, k2=k2, k3=k3)
