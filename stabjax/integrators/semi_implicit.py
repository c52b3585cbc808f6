"""Semi-implicit Euler: implicit in the actuated components, explicit elsewhere.

The scheme for stiff, nearly-sign-like last controls: the actuated components
(``system.actuated``; with ``components="declared"`` those of ``system.implicit_pairs``, for the
unicycle x2 too) are advanced by implicit Euler, the others by explicit Euler, in Gauss–Seidel
order. Implicit Euler applied to ẏ = -k{y}^β (β < 1) contracts monotonically
to 0 without the 2-cycle that explicit schemes leave at amplitude ~h^{1/(1-β)}: it is the
"consistent discretization" idea of Polyakov, Efimov and Brogliato (SIAM J. Control Optim.
2019) applied componentwise.

Two solvers for the scalar implicit equation of a component, with the same root:

- ``"power_gap"`` (the default): where the law declares the form of the control
  (``law.phase_control_forms()``, :class:`stabjax.control_forms.ControlForm`) and the
  system how the control enters (``system.actuation``), ``NEWTON_ITERATIONS`` Newton steps
  in the normalized control (:mod:`stabjax.integrators.power_gap`); no field evaluations.
  A component without a declared form falls back to bisection.
- ``"bisection"``: ``BISECTION_STEPS`` halvings of the bracket between x_j and the
  explicit prediction, each one evaluation of the field (the scalar equation is monotone
  because ẋ_j decreases with x_j for every law of the paper). Kept as the reference the
  Newton solver is checked against (``tests/test_power_gap.py``).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..control_forms import is_independent
from ..signed_power import spow
from .base import AbstractStepper
from .power_gap import NEWTON_ITERATIONS, solve_power_gap

BISECTION_STEPS = 48
SOLVERS = ("power_gap", "bisection")
COMPONENTS = ("actuated", "declared")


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


def power_gap_component(drift, input_gain, form, x_old_j, h, iterations=NEWTON_ITERATIONS):
    """Implicit Euler for ẋ_j = drift + input_gain·u_c with u_c of power-gap form ``form``.

    z + H{{z}^l − X}^q = A with H = h·input_gain·gain, A = x_j + h(drift + input_gain·offset)
    (``drift``, ``input_gain`` and ``form`` computed from the other components). Where H <= 0
    (an input gain that changed sign, e.g. cos x3 < 0 far from the origin) the equation need not
    be monotone and the component is advanced by explicit Euler instead.
    """
    A = x_old_j + h * (drift + input_gain * form.offset)
    if is_independent(form):
        return A
    H = h * input_gain * form.gain
    solved = solve_power_gap(A, H, form.inner, form.target, form.outer, iterations)
    explicit = A - H * spow(spow(x_old_j, form.inner) - form.target, form.outer)
    return jnp.where(H > 0, solved, explicit)


class SemiImplicitEuler(AbstractStepper):
    """Semi-implicit Euler, implicit in ``implicit_components`` (Gauss–Seidel order), explicit elsewhere.

    ``implicit_components = None`` (the default) means: the system's actuated components
    (``components="actuated"``) or its ``implicit_pairs`` (``components="declared"``: the
    unicycle's x2 too, whose explicit 2-cycle otherwise leaks into x3 and back, see
    ``docs/numerics.md``), filled in by :meth:`for_system`. ``solver``: ``"power_gap"`` (Newton
    in the normalized control where the law declares its control form, bisection elsewhere) or
    ``"bisection"`` everywhere; ``newton_iterations``: Newton steps per component.
    """

    implicit_components: tuple | None = eqx.field(static=True, default=None)
    solver: str = eqx.field(static=True, default="power_gap")
    newton_iterations: int = eqx.field(static=True, default=NEWTON_ITERATIONS)
    components: str = eqx.field(static=True, default="actuated")

    method_name = "semi_implicit_euler"
    order = 1

    def __check_init__(self):
        if self.implicit_components is not None and not all(
            isinstance(j, int) and j >= 0 for j in self.implicit_components
        ):
            raise ValueError(f"implicit_components must be state indices >= 0, got {self.implicit_components!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        if not (isinstance(self.newton_iterations, int) and self.newton_iterations >= 1):
            raise ValueError(f"newton_iterations must be an integer >= 1, got {self.newton_iterations!r}")
        if self.components not in COMPONENTS:
            raise ValueError(f"components must be one of {COMPONENTS}, got {self.components!r}")

    @property
    def detail(self) -> str:
        which = f"implicit in {self.implicit_components}" if self.implicit_components is not None else self.components
        if self.solver == "bisection":
            return f"{which}, by bisection ({BISECTION_STEPS} halvings)"
        return (
            f"{which}, by {self.newton_iterations} Newton steps in the normalized control "
            f"where the law declares its control form, else bisection ({BISECTION_STEPS} halvings)"
        )

    def for_system(self, system) -> "SemiImplicitEuler":
        if self.implicit_components is not None:
            return self
        pairs = system.actuated if self.components == "actuated" else system.implicit_pairs
        return SemiImplicitEuler(tuple(int(j) for j, _ in pairs), self.solver, self.newton_iterations, self.components)

    def leaves_explicit_floor(self, system) -> bool:
        """True while a component of ``system.implicit_pairs`` is explicit (the unicycle's x2 with
        ``components="actuated"``): its 2-cycle is then the floor; none where all are implicit."""
        implicit = set(self.for_system(system).implicit_components)
        return not {int(j) for j, _ in system.implicit_pairs} <= implicit

    def _component(self, field, y, x_old_j, j, h):
        if self.solver == "power_gap":
            declared = getattr(field, "actuated_form", None)
            # the form is taken at the step's start value of x_j (a form may depend on its sign)
            found = declared(y.at[j].set(x_old_j), j) if declared is not None else None
            if found is not None:
                drift, input_gain, form = found
                return power_gap_component(drift, input_gain, form, x_old_j, h, self.newton_iterations)
        return implicit_component(field, y, x_old_j, j, h)

    def step(self, field, x, h):
        if self.implicit_components is None:
            raise ValueError("SemiImplicitEuler: call for_system(system) first, or give implicit_components")
        y = x + h * field(x)
        for j in self.implicit_components:
            y = y.at[j].set(self._component(field, y, x[j], j, h))
        return y

    def field_evaluations(self, system) -> int:
        implicit = len(self.for_system(system).implicit_components)
        if self.solver == "power_gap":
            return 1 + implicit  # the control forms, about one field evaluation per component
        return 1 + implicit * (2 + BISECTION_STEPS)
