"""The T-periodic small-time stabilizing law of the slider (Theorem ``thm:slider_LFTS``).

Weights (``derri``): r1 = 1, r2 = 1+κ1, r3 = 1, r4 = r3+κ2, r5 = (r4+κ2)(1-μ), r6 = r5+κ2,
r7 = r6+κ2. Virtual controls:
    x̄4 = -k3{x3}^{r4/r3}                                   (``defbarx4``)
    x̄5 = -k4{{x4}^{r3/r4} - {x̄4}^{r3/r4}}^{r5/r3}          (``defbarx5``)
    x̄6 = -k5{{x5}^{r3/r5} - {x̄5}^{r3/r5}}^{r6/r3}          (``defbarx6``)
Phase 1, t ∈ [kT, kT + T/2]:
    u1 = |{x4}^{r3/r4} - {x̄4}^{r3/r4}|^{μ r5/r3}             (``def_u-1-part-1``)
    u2 = -k6{{x6}^{r3/r6} - {x̄6}^{r3/r6}}^{(r6+κ2)/r3}       (``def_u-2-part-1``)
Phase 2, t ∈ (kT + T/2, (k+1)T):
    u1 = -k1{x1}^{(r2+κ1)/r1} - k2{x2}^{(r2+κ1)/r2}          (``def_u-1-part-2``)
    u2 = 0                                                  (``def_u-2-part-2``)

u2 follows the theorem's statement ``def_u-2-part-1``; the proof (``x-3-x-4-x-5-x-6``)
writes the exponents r5/r6 and (r6+κ2)/r5 instead (equally homogeneous).

As written, the phase-1 closed loop is *not* r-homogeneous: ẋ4 = u1 x5 has degree
μ r5 + r5 = (r4+κ2)(1-μ²), not r4+κ2, so ẋ4 has degree (r4+κ2)(1-μ²) - r4 instead of
κ2 (``stabjax audit`` measures it; ``docs/homogeneity.md``). The variant
``slider_homogeneous`` raises the same base to μ(r4+κ2)/r3 = μ r5/((1-μ) r3), which
gives u1 the degree μ(r4+κ2) and makes ẋ4 homogeneous of degree κ2 with the paper's
weights; everything else is unchanged.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..control_forms import independent_of_component, power_gap_form
from ..signed_power import abspow, spow
from ..theory import TheoryReport, condition, in_interval, slider_k4_bound, unknown_condition
from .base import PhaseHomogeneity, TwoPhasePeriodicLaw, concrete, parameter

U1_AS_WRITTEN = "as_written"
U1_HOMOGENEOUS = "homogeneous"


def slider_weights(kappa1, kappa2, mu):
    """The weights r1 … r7 of ``derri``."""
    r1, r2, r3 = 1.0, 1 + kappa1, 1.0
    r4 = r3 + kappa2
    r5 = (r4 + kappa2) * (1 - mu)
    r6 = r5 + kappa2
    r7 = r6 + kappa2
    return r1, r2, r3, r4, r5, r6, r7


class SliderLaw(TwoPhasePeriodicLaw):
    """Theorem ``thm:slider_LFTS`` law (see the module docstring for the formulas)."""

    T: jnp.ndarray = parameter()
    kappa1: jnp.ndarray = parameter(exponent=True)
    kappa2: jnp.ndarray = parameter(exponent=True)
    mu: jnp.ndarray = parameter(exponent=True)
    k1: jnp.ndarray = parameter()
    k2: jnp.ndarray = parameter()
    k3: jnp.ndarray = parameter()
    k4: jnp.ndarray = parameter()
    k5: jnp.ndarray = parameter()
    k6: jnp.ndarray = parameter()
    u1_exponent: str = eqx.field(static=True, default=U1_AS_WRITTEN)

    law_name = "slider"
    theorem = "thm:slider_LFTS"
    systems = ("slider", "slider_approx")
    n_states = 6
    n_controls = 2
    #: gains found by the cascade study of docs/numerics.md: with them slider_homogeneous settles
    #: by 2T from the 1e-4 box on both systems (the paper gives no K5, K6; k6 = 64 is below K6(64))
    defaults = dict(T=2.0, kappa1=-0.25, kappa2=-0.1, mu=0.5, k1=4.0, k2=4.0, k3=4.0, k4=12.0, k5=64.0, k6=128.0)
    #: settled by 2T (thm:slider_LFTS: phase 1 of the first period, phase 2 of the second)
    promised_periods = 2

    @property
    def name(self):
        return "slider" if self.u1_exponent == U1_AS_WRITTEN else "slider_homogeneous"

    @property
    def label(self):
        return "def_u-1-part-1" if self.u1_exponent == U1_AS_WRITTEN else "def_u-1-part-1 (homogeneous variant)"

    def __check_init__(self):
        if self.u1_exponent not in (U1_AS_WRITTEN, U1_HOMOGENEOUS):
            raise ValueError(
                f"slider: u1_exponent must be {U1_AS_WRITTEN!r} or {U1_HOMOGENEOUS!r}, got {self.u1_exponent!r}"
            )
        self._require_finite()
        self._require("T", self.T, lambda v: v > 0, "T > 0", "u1u2-eriodic")
        self._require("kappa1", self.kappa1, lambda k: 1 + 2 * k > 0, "r2+κ1 = 1+2κ1 > 0 (κ1 > -1/2)", "def_u-1-part-2")
        self._require("mu", self.mu, lambda m: m >= 0, "μ >= 0", "def_u-1-part-1")
        self._require("mu", self.mu, lambda m: m < 1, "μ < 1 (r5 > 0)", "derri")
        kappa2, mu = concrete(self.kappa2), concrete(self.mu)
        if kappa2 is None or mu is None:
            return
        names = ("r4", "r5", "r6", "r7")
        for name, value in zip(names, slider_weights(0.0, kappa2, mu)[3:], strict=False):
            self._require(
                "kappa2",
                kappa2,
                lambda _k, v=value: v > 0,
                f"{name} > 0 (derri), here {name} = {float(value.min()):.6g}",
                "defbarx4-defbarx6, def_u-2-part-1",
                also=("mu",),
            )

    def _weights(self):
        return slider_weights(self.kappa1, self.kappa2, self.mu)

    def virtual_controls(self, x):
        """(e4, x̄4, x̄5, x̄6) with e4 = {x4}^{r3/r4} - {x̄4}^{r3/r4}."""
        _, _, r3, r4, r5, r6, _ = self._weights()
        x3, x4, x5 = x[..., 2], x[..., 3], x[..., 4]
        x4_bar = -self.k3 * spow(x3, r4 / r3)  # defbarx4
        e4 = spow(x4, r3 / r4) - spow(x4_bar, r3 / r4)
        x5_bar = -self.k4 * spow(e4, r5 / r3)  # defbarx5
        x6_bar = -self.k5 * spow(spow(x5, r3 / r5) - spow(x5_bar, r3 / r5), r6 / r3)  # defbarx6
        return e4, x4_bar, x5_bar, x6_bar

    def u1_power(self):
        """Exponent of |e4| in phase-1 u1: μ r5/r3 as written, μ(r4+κ2)/r3 in the variant."""
        _, _, r3, r4, r5, _, _ = self._weights()
        if self.u1_exponent == U1_AS_WRITTEN:
            return self.mu * r5 / r3
        return self.mu * (r4 + self.kappa2) / r3

    def phase_1(self, x):
        _, _, r3, _, _, r6, _ = self._weights()
        e4, _, _, x6_bar = self.virtual_controls(x)
        u1 = abspow(e4, self.u1_power())  # def_u-1-part-1
        gap = spow(x[..., 5], r3 / r6) - spow(x6_bar, r3 / r6)
        u2 = -self.k6 * spow(gap, (r6 + self.kappa2) / r3)  # def_u-2-part-1
        return jnp.stack(jnp.broadcast_arrays(u1, u2), axis=-1)

    def phase_2(self, x):
        r1, r2 = 1.0, 1 + self.kappa1
        u1 = -self.k1 * spow(x[..., 0], (r2 + self.kappa1) / r1) - self.k2 * spow(
            x[..., 1], (r2 + self.kappa1) / r2
        )  # def_u-1-part-2
        return jnp.stack([u1, jnp.zeros_like(u1)], axis=-1)

    def phase_1_forms(self, x, j):
        # u1 = |e4|^{…} does not depend on x2; u2: inner r3/r6, target {x̄6}^{r3/r6}, outer (r6+κ2)/r3
        _, _, r3, _, _, r6, _ = self._weights()
        e4, _, _, x6_bar = self.virtual_controls(x)
        if j == 1:
            return independent_of_component(abspow(e4, self.u1_power())), None
        if j == 5:
            return None, power_gap_form(x[..., 5], self.k6, r3 / r6, spow(x6_bar, r3 / r6), (r6 + self.kappa2) / r3)
        return None

    def phase_2_forms(self, x, j):
        # def_u-1-part-2 as offset − k2{x2}^{(r2+κ1)/r2} (outer power 1); u2 = 0
        r1, r2 = 1.0, 1 + self.kappa1
        if j == 1:
            offset = -self.k1 * spow(x[..., 0], (r2 + self.kappa1) / r1)
            return power_gap_form(x[..., 1], self.k2, (r2 + self.kappa1) / r2, 0.0, 1.0, offset=offset), None
        if j == 5:
            return None, independent_of_component(jnp.zeros_like(x[..., 0]))
        return None

    def homogeneity(self):
        _, _, r3, r4, r5, r6, _ = self._weights()
        kappa1, kappa2 = self.kappa1, self.kappa2
        u1_degree = self.u1_power() * r3
        r2_phase1 = u1_degree - kappa2
        return (
            PhaseHomogeneity(
                (r2_phase1 - kappa2, r2_phase1, r3, r4, r5, r6),
                kappa2,
                "(r3, r4, r5, r6) stated (derri); (r1, r2) derived from ẋ1 = x2, ẋ2 = u1; of slider-simp1",
            ),
            PhaseHomogeneity(
                (1.0, 1 + kappa1, 3.0, 3 + kappa1, 2.0, 2 + kappa1),
                kappa1,
                "(r1, r2) = (1, 1+κ1) stated (slider-surT2T); (r3 … r6) derived, r5 = 2 chosen",
            ),
        )

    def theory(self):
        kappa2, mu = self.kappa2, self.mu
        positive = tuple(
            condition(f"{k}_positive", "thm:slider_LFTS", k, getattr(self, k), ">", "0", 0.0)
            for k in ("k1", "k2", "k3", "k4")
        )
        return TheoryReport(
            self.theorem,
            self.name,
            (
                condition("T_positive", "thm:slider_LFTS", "T", self.T, ">", "0", 0.0),
                *in_interval("kappa1", "thm:slider_LFTS", "κ1", self.kappa1, -0.5, 0.0),
                *in_interval("mu", "thm:slider_LFTS", "μ", mu, 0.0, 1.0),
                *in_interval("kappa2", "assumption-kappa", "κ2", kappa2, -(1 - mu) / (2 * (2 - mu)), 0.0),
                *positive,
                condition(
                    "k4_bound",
                    "condition-k4",
                    "k4",
                    self.k4,
                    ">",
                    "2^{-2κ2} k3^{1/(1+κ2)}",
                    slider_k4_bound(kappa2, self.k3),
                ),
                unknown_condition(
                    "k5_large", "thm:slider_LFTS", "k5", self.k5, "k5 >= K5 for some K5 the paper does not give"
                ),
                unknown_condition(
                    "k6_large", "thm:slider_LFTS", "k6", self.k6, "k6 >= K6(k5) for some K6 the paper does not give"
                ),
            ),
        )


class SliderHomogeneousLaw(SliderLaw):
    """The slider law with u1 = |e4|^{μ(r4+κ2)/r3}: phase 1 r-homogeneous of degree κ2 (module docstring)."""

    u1_exponent: str = eqx.field(static=True, default=U1_HOMOGENEOUS)

    law_name = "slider_homogeneous"


def slider(T, kappa1, kappa2, mu, k1, k2, k3, k4, k5, k6) -> SliderLaw:
    """Theorem ``thm:slider_LFTS`` law, exactly as written in the paper."""
    return SliderLaw(T=T, kappa1=kappa1, kappa2=kappa2, mu=mu, k1=k1, k2=k2, k3=k3, k4=k4, k5=k5, k6=k6)


def slider_homogeneous(T, kappa1, kappa2, mu, k1, k2, k3, k4, k5, k6) -> SliderLaw:
    """The slider law with u1 = |e4|^{μ(r4+κ2)/r3}, which makes phase 1 r-homogeneous of degree κ2."""
    return SliderHomogeneousLaw(T=T, kappa1=kappa1, kappa2=kappa2, mu=mu, k1=k1, k2=k2, k3=k3, k4=k4, k5=k5, k6=k6)
