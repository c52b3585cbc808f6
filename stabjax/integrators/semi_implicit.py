"""Semi-implicit Euler: implicit in the actuated components, explicit elsewhere.

The scheme for stiff, nearly-sign-like last controls: the actuated components
(``system.actuated``) are advanced by implicit Euler, the others by explicit Euler.
Implicit Euler applied to ẏ = -k{y}^β (β < 1) contracts monotonically to 0 without the
2-cycle that explicit schemes leave at amplitude ~h^{1/(1-β)}: it is the "consistent
discretization" idea of Polyakov, Efimov and Brogliato (SIAM J. Control Optim. 2019)
applied componentwise. Each implicit component costs ``BISECTION_STEPS`` evaluations of
F per step (safeguarded bisection; the scalar equation is monotone because ẋ_j
decreases with x_j for every law of the paper).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .base import AbstractStepper

BISECTION_STEPS = 48


def implicit_component(field, y, x_old_j, j, h):
    """Solve z = x_old_j + h F_j(y with y_j = z) by bisection on a bracket that contains the root.

    With F_j non-increasing in z, g(z) = z - x_old_j - h F_j(z) is increasing, and the root lies
    between x_old_j and the explicit prediction x_old_j + h F_j(x_old_j).
    """

    def residual(z):
        return z - x_old_j - h * field(y.at[j].set(z))[j]

    a = x_old_j
    b = x_old_j + h * field(y.at[j].set(x_old_j))[j]
    low, high = jnp.minimum(a, b), jnp.maximum(a, b)

    def bisect(_, bracket):
        lo, hi = bracket
        mid = 0.5 * (lo + hi)
        go_low = residual(mid) > 0
        return jnp.where(go_low, lo, mid), jnp.where(go_low, mid, hi)

    low, high = jax.lax.fori_loop(0, BISECTION_STEPS, bisect, (low, high))
    return 0.5 * (low + high)


class SemiImplicitEuler(AbstractStepper):
    """Semi-implicit Euler, implicit in ``implicit_components`` (Gauss–Seidel order), explicit elsewhere.

    ``implicit_components = None`` (the default) means: the system's actuated components,
    filled in by :meth:`for_system`.
    """

    implicit_components: tuple | None = eqx.field(static=True, default=None)

    method_name = "semi_implicit_euler"
    order = 1

    def __check_init__(self):
        if self.implicit_components is not None and not all(
            isinstance(j, int) and j >= 0 for j in self.implicit_components
        ):
            raise ValueError(f"implicit_components must be state indices >= 0, got {self.implicit_components!r}")

    def for_system(self, system) -> "SemiImplicitEuler":
        if self.implicit_components is not None:
            return self
        return SemiImplicitEuler(tuple(int(j) for j, _ in system.actuated))

    def step(self, field, x, h):
        if self.implicit_components is None:
            raise ValueError("SemiImplicitEuler: call for_system(system) first, or give implicit_components")
        y = x + h * field(x)
        for j in self.implicit_components:
            y = y.at[j].set(implicit_component(field, y, x[j], j, h))
        return y

    def field_evaluations(self, system) -> int:
        return 1 + len(self.for_system(system).implicit_components) * (2 + BISECTION_STEPS)
