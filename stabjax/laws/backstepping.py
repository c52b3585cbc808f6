"""Homogeneous backstepping (Theorem ``thmcascaded``), usable recursively (Remark ``rem-Morin-Samson``).

For ẋ = f(x, y), ẏ = v (``eqcascaded``) with weights (r̄, r_{n+1}) and a virtual control ȳ(x)
that is r̄-homogeneous of degree r_{n+1}, the step

    v(x, y) = -k{{y}^l - {ȳ(x)}^l}^{(κ+r_{n+1})/(l r_{n+1})}          (``feedback-v(x,y)``)

is (r̄, r_{n+1})-homogeneous of degree r_{n+2} = r_{n+1} + κ (``homogeneity-vxy``, ``defrn+2``),
so it is itself a virtual control for the next integrator (``f-extended``). A
:class:`VirtualControl` maps the first ``n_inputs`` states to the next state's target;
:func:`backstepping_step` wraps one in one more integrator, and :func:`backstepping_law`
turns the last one into the feedback u of a chain of integrators.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..control_forms import power_gap_form
from ..signed_power import spow
from ..theory import TheoryReport, condition
from .base import AutonomousLaw, PhaseHomogeneity, concrete, parameter


class VirtualControl(eqx.Module):
    """A homogeneous virtual control ȳ(x) of the states x = (x1, …, x_n)."""

    @property
    def n_inputs(self) -> int:
        raise NotImplementedError

    @property
    def input_weights(self) -> tuple:
        """Weights (r1, …, r_n) of the states it reads."""
        raise NotImplementedError

    @property
    def degree(self):
        """Its homogeneity degree, the weight r_{n+1} of the state it steers."""
        raise NotImplementedError

    @property
    def c1_power(self):
        """The smallest L for which {ȳ}^L is C¹ (``new-assumption-l``, ``vpowerC1``)."""
        raise NotImplementedError

    def conditions(self) -> tuple:
        return ()

    def form(self, x):
        """Its power-gap form in the last state it reads (``stabjax.control_forms``)."""
        raise NotImplementedError

    def __call__(self, x):
        raise NotImplementedError


class PowerVirtualControl(VirtualControl):
    """ȳ(x1) = -k{x1}^a: with weight r1 = 1 it has degree a (``FLDI1`` with a = 1+κ)."""

    k: jnp.ndarray = parameter()
    exponent: jnp.ndarray = parameter(exponent=True)

    def __check_init__(self):
        value = concrete(self.exponent)
        if value is not None and not np.all(value > 0):
            raise ValueError(f"power virtual control: exponent a = {value} must be > 0 (continuity)")

    @property
    def n_inputs(self):
        return 1

    @property
    def input_weights(self):
        return (1.0,)

    @property
    def degree(self):
        return self.exponent

    @property
    def c1_power(self):
        return 1.0 / self.exponent

    def form(self, x):
        return power_gap_form(x[..., 0], self.k, 1.0, 0.0, self.exponent)

    def __call__(self, x):
        return -self.k * spow(x[..., 0], self.exponent)


class BacksteppingStep(VirtualControl):
    """v(x, y) = -k{{y}^l - {ȳ(x)}^l}^{(κ+r_{n+1})/(l r_{n+1})} (``feedback-v(x,y)``), r_{n+1} = ȳ's degree."""

    inner: VirtualControl
    l: jnp.ndarray = parameter(exponent=True)
    kappa: jnp.ndarray = parameter(exponent=True)
    k: jnp.ndarray = parameter()

    def __check_init__(self):
        l = concrete(self.l)
        if l is not None and not np.all(l > 0):
            raise ValueError(f"backstepping step: l = {l} must be > 0 (feedback-v(x,y))")
        kappa, r_next = concrete(self.kappa), concrete(self.inner.degree)
        if kappa is not None and r_next is not None and not np.all(kappa + r_next > 0):
            raise ValueError(
                f"backstepping step: κ + r_{{n+1}} = {kappa + r_next} must be > 0 for the exponent "
                f"(κ+r_{{n+1}})/(l r_{{n+1}}) of feedback-v(x,y) to be positive (kappagd, new-condition-k)"
            )

    @property
    def n_inputs(self):
        return self.inner.n_inputs + 1

    @property
    def input_weights(self):
        return (*self.inner.input_weights, self.inner.degree)

    @property
    def degree(self):
        return self.inner.degree + self.kappa  # defrn+2

    @property
    def c1_power(self):
        r_next = self.inner.degree
        return self.l * r_next / (self.kappa + r_next)  # vpowerC1 (needs l >= 1)

    def __call__(self, z):
        n = self.inner.n_inputs
        r_next = self.inner.degree
        gap = spow(z[..., n], self.l) - spow(self.inner(z[..., :n]), self.l)
        return -self.k * spow(gap, (self.kappa + r_next) / (self.l * r_next))

    def form(self, z):
        # feedback-v(x,y): inner l, target {ȳ(x)}^l, outer (κ+r_{n+1})/(l r_{n+1})
        n = self.inner.n_inputs
        r_next = self.inner.degree
        target = spow(self.inner(z[..., :n]), self.l)
        return power_gap_form(z[..., n], self.k, self.l, target, (self.kappa + r_next) / (self.l * r_next))

    def conditions(self):
        """Hypotheses of ``thmcascaded`` for this step, then those of the inner steps."""
        n = self.inner.n_inputs
        r_next = self.inner.degree
        weights = self.input_weights
        step = f"step {n}"
        own = [
            condition(f"{step}_kappagd_r{i + 1}", "kappagd", f"κ+r{i + 1}", self.kappa + r, ">", "0", 0.0)
            for i, r in enumerate(weights)
        ]
        own += [
            condition(f"{step}_lgrand_r{i + 1}", "lgrand", "l+1", self.l + 1, ">", f"r{i + 1}/r{n + 1}", r / r_next)
            for i, r in enumerate(weights[:-1])
        ]
        own.append(
            condition(f"{step}_C1", "new-assumption-l", "l", self.l, ">=", "min L with {ȳ}^L C¹", self.inner.c1_power)
        )
        own.append(condition(f"{step}_k_positive", "thmcascaded", "k", self.k, ">", "0", 0.0))
        if isinstance(self.inner, BacksteppingStep):
            own.append(condition(f"{step}_inner_l_ge_1", "rem-Morin-Samson", "inner l", self.inner.l, ">=", "1", 1.0))
        return (*self.inner.conditions(), *own)


def backstepping_step(virtual_control: VirtualControl, *, l, kappa, k) -> BacksteppingStep:
    """One more integrator: the feedback ``feedback-v(x,y)`` built on ``virtual_control``."""
    return BacksteppingStep(inner=virtual_control, l=l, kappa=kappa, k=k)


class BacksteppingLaw(AutonomousLaw):
    """The feedback u = v(x) of a chain of integrators, v built by backstepping steps."""

    virtual: VirtualControl
    kappa: jnp.ndarray = parameter(exponent=True)

    law_name = "backstepping"
    label = "feedback-v(x,y)"
    theorem = "thmcascaded"
    systems = ("chain_of_integrators",)
    n_controls = 1

    @property
    def n_states(self):
        return self.virtual.n_inputs

    def feedback(self, x):
        return self.virtual(x)[..., None]

    def control_forms(self, x, j):
        return (self.virtual.form(x),) if j == self.virtual.n_inputs - 1 else None

    def homogeneity(self):
        return (PhaseHomogeneity(tuple(self.virtual.input_weights), self.kappa, "stated (homogeneity-vxy)"),)

    def theory(self):
        conditions = (
            condition("kappa_negative", "thmcascaded", "κ", self.kappa, "<", "0", 0.0),
            *self.virtual.conditions(),
        )
        return TheoryReport(self.theorem, self.name, conditions)


def backstepping_law(virtual_control: VirtualControl, kappa) -> BacksteppingLaw:
    """The law u = v(x) for the chain of integrators of length ``virtual_control.n_inputs``."""
    return BacksteppingLaw(virtual=virtual_control, kappa=kappa)


def chain_of_integrators_law(kappa, gains, ls) -> BacksteppingLaw:
    """Small-time law for ẋ1 = x2, …, ẋ_n = u by n-1 recursive steps (Remark ``rem-Morin-Samson``).

    x̄2 = -k1{x1}^{1+κ}, then one ``feedback-v(x,y)`` step per further integrator with gain
    ``gains[i]`` and exponent ``ls[i-1]``. Weights (1, 1+κ, …, 1+(n-1)κ); the exponents stay
    positive while 1 + nκ > 0 (``new-condition-k``).
    """
    gains, ls = tuple(gains), tuple(ls)
    if len(gains) < 2 or len(ls) != len(gains) - 1:
        raise ValueError(
            f"chain_of_integrators_law: need n >= 2 gains and n-1 exponents l, got {len(gains)} gains and {len(ls)} l"
        )
    virtual: VirtualControl = PowerVirtualControl(k=gains[0], exponent=1 + jnp.asarray(kappa))
    for gain, l in zip(gains[1:], ls, strict=False):
        virtual = backstepping_step(virtual, l=l, kappa=kappa, k=gain)
    return backstepping_law(virtual, kappa)
