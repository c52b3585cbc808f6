"""Fixed-step one-step methods for a stationary field ẋ = F(x).

Within one phase of a time-piecewise stationary law the closed loop F(x) = f(x, u(x))
does not depend on t, so the steppers take F and x only. The simulator never lets a
step straddle a switching time, so every stage of a step uses the same phase.

``semi_implicit_euler`` is the scheme for stiff, nearly-sign-like last controls: the
actuated components (``system.actuated``) are advanced by implicit Euler, the others by
explicit Euler. Implicit Euler applied to ẏ = -k{y}^β (β < 1) contracts monotonically to
0 without the 2-cycle that explicit schemes leave at amplitude ~h^{1/(1-β)}: it is the
"consistent discretization" idea of Polyakov, Efimov and Brogliato (SIAM J. Control
Optim. 2019) applied componentwise. Each implicit component costs ``BISECTION_STEPS``
evaluations of F per step (safeguarded bisection; the scalar equation is monotone
because ẋ_j decreases with x_j for every law of the paper).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

BISECTION_STEPS = 48


def euler(field, x, h):
    """Explicit Euler: x + h F(x)."""
    return x + h * field(x)


def heun(field, x, h):
    """Heun's method (explicit trapezoid), order 2."""
    k1 = field(x)
    k2 = field(x + h * k1)
    return x + 0.5 * h * (k1 + k2)


def rk4(field, x, h):
    """Classical fourth-order Runge–Kutta."""
    k1 = field(x)
    k2 = field(x + 0.5 * h * k1)
    k3 = field(x + 0.5 * h * k2)
    k4 = field(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _implicit_component(field, y, x_old_j, j, h):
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


def make_semi_implicit_euler(implicit_components):
    """Semi-implicit Euler, implicit in ``implicit_components`` (Gauss–Seidel order), explicit elsewhere."""
    implicit_components = tuple(int(j) for j in implicit_components)

    def semi_implicit_euler(field, x, h):
        y = x + h * field(x)
        for j in implicit_components:
            y = y.at[j].set(_implicit_component(field, y, x[j], j, h))
        return y

    return semi_implicit_euler


#: explicit steppers by name, with the number of field evaluations per step
EXPLICIT_METHODS = {"euler": (euler, 1), "heun": (heun, 2), "rk4": (rk4, 4)}
METHODS = (*EXPLICIT_METHODS, "semi_implicit_euler", "reference")


def stepper_for(method: str, system):
    """The one-step function for ``method`` (``ValueError`` naming the choices otherwise)."""
    if method in EXPLICIT_METHODS:
        return EXPLICIT_METHODS[method][0]
    if method == "semi_implicit_euler":
        return make_semi_implicit_euler(j for j, _ in system.actuated)
    raise ValueError(f"method must be one of {METHODS}, got {method!r}")


def field_evaluations_per_step(method: str, system) -> int:
    """How many evaluations of the closed-loop field one step costs."""
    if method in EXPLICIT_METHODS:
        return EXPLICIT_METHODS[method][1]
    if method == "semi_implicit_euler":
        return 1 + len(system.actuated) * (2 + BISECTION_STEPS)
    raise ValueError(f"method must be one of {METHODS}, got {method!r}")
