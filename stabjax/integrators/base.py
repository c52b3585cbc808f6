"""The stepper abstraction: one step of a stationary field ẋ = F(x).

Within one phase of a time-piecewise stationary law the closed loop F(x) = f(x, u(x))
does not depend on t, so a step takes F, x and h only. The simulator never lets a step
straddle a switching time, so every stage of a step uses the same phase.
"""

import abc
from typing import ClassVar

import equinox as eqx


class AbstractStepper(eqx.Module):
    """A one-step method: ``step(field, x, h)``, its ``order`` and its cost in field evaluations.

    Steppers are immutable and hold only static configuration, so they are compile-time
    constants of the simulator's compiled functions. A subclass sets the class attributes
    ``method_name`` and ``order`` (abstract here: a stepper without them cannot be built) and
    implements :meth:`step` and :meth:`field_evaluations`. ``for_system(system)`` returns the
    stepper configured for a system (e.g. which components a semi-implicit scheme treats
    implicitly); by default the stepper itself.

    Attributes:
        method_name: the name results files and ``simulate`` report (class attribute).
        order: order of the global error for smooth fields (class attribute).
        fixed_step: whether the stepper is a fixed-step method, whose residual floor the
            tolerance rule tracks (``stabjax.settling.default_tolerance``) and which the batched
            scan runs; ``False`` for the adaptive reference, run by its own path.
        detail: what a results file says about the method beyond its name (e.g. the implicit
            solver); a class attribute or a property.
        max_chunk: most trajectories per compiled call (``None``: no limit beyond ``chunk_size``).
    """

    method_name: eqx.AbstractClassVar[str]
    order: eqx.AbstractClassVar[int]
    fixed_step: ClassVar[bool] = True
    detail: ClassVar[str] = ""
    max_chunk: ClassVar[int | None] = None

    @abc.abstractmethod
    def step(self, field, x, h):
        """One step of length ``h`` of ẋ = ``field(x)`` from ``x``.

        Args:
            field: the closed-loop field of the current phase, ``field(x) -> ẋ``.
            x: the state, shape (n,).
            h: the step.

        Returns:
            The state after the step, shape (n,).
        """

    @abc.abstractmethod
    def field_evaluations(self, system) -> int:
        """Evaluations of the closed-loop field per step.

        Args:
            system: the control system the stepper runs on.

        Returns:
            The number of field evaluations (or their equivalent) per step.
        """

    def leaves_explicit_floor(self, system) -> bool:
        """Whether the scheme leaves an explicit scheme's 2-cycle near the origin on ``system``, of the
        a priori size h^{r_i/(-κ)} that the default tolerance stays above
        (``stabjax.settling.default_tolerance``); True unless a subclass says otherwise."""
        del system
        return True

    def for_system(self, system) -> "AbstractStepper":
        """This stepper configured for ``system``; the stepper itself unless a subclass needs more."""
        del system
        return self

    def __call__(self, field, x, h):
        return self.step(field, x, h)
