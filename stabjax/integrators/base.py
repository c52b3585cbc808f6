"""The stepper abstraction: one fixed step of a stationary field ẋ = F(x).

Within one phase of a time-piecewise stationary law the closed loop F(x) = f(x, u(x))
does not depend on t, so a step takes F, x and h only. The simulator never lets a step
straddle a switching time, so every stage of a step uses the same phase.
"""

from __future__ import annotations

import equinox as eqx


class AbstractStepper(eqx.Module):
    """A one-step method: ``step(field, x, h)``, its ``order`` and its cost in field evaluations.

    Steppers are immutable and hold only static configuration, so they are compile-time
    constants of the simulator's compiled functions. ``for_system(system)`` returns the
    stepper configured for a system (e.g. which components a semi-implicit scheme treats
    implicitly); explicit methods return themselves.
    """

    method_name = "stepper"
    #: what a results file says about the method beyond its name (e.g. the implicit solver)
    detail = ""
    #: order of the global error for smooth fields
    order = 0
    #: whether the step tracks the residual floor of explicit schemes (see ``stabjax.tolerance``)
    fixed_step = True

    def step(self, field, x, h):
        raise NotImplementedError

    def for_system(self, system) -> "AbstractStepper":
        del system
        return self

    def field_evaluations(self, system) -> int:
        """Evaluations of the closed-loop field per step."""
        raise NotImplementedError

    def __call__(self, field, x, h):
        return self.step(field, x, h)
