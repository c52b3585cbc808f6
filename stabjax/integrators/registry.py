"""The method table: name → stepper class, for specs, the command line and ``simulate``.

This module imports no JAX (a spec checker or a command's help can read ``METHOD_NAMES``
without starting JAX): the table (``stabjax.registry.Registry``) holds import paths and
imports a stepper's module when it is asked for one. Strings are accepted at every edge
(``simulate(method="rk4")``, a spec's ``integration.method``, ``--method``) and become stepper
objects here.
"""

from __future__ import annotations

from ..registry import Registry

#: method name -> its stepper class, imported when first asked for, in the order the documentation lists them
METHODS = Registry("method")
for _name, _path in (
    ("euler", "stabjax.integrators.explicit:Euler"),
    ("heun", "stabjax.integrators.explicit:Heun"),
    ("rk4", "stabjax.integrators.explicit:RK4"),
    ("semi_implicit_euler", "stabjax.integrators.semi_implicit:SemiImplicitEuler"),
    ("reference", "stabjax.integrators.reference:Reference"),
):
    METHODS.register(_name, _path)
METHOD_NAMES = tuple(METHODS)
#: the adaptive reference is not a fixed-step method (no ``trajectory``, no residual floor)
FIXED_STEP_METHODS = tuple(name for name in METHODS if name != "reference")


def check_method(name, choices=METHOD_NAMES) -> str:
    """``name`` itself, or ``ValueError`` naming the choices."""
    if not isinstance(name, str) or name not in choices:
        raise ValueError(f"method must be one of {choices}, got {name!r}")
    return name


def method_class(name: str):
    """The stepper class registered under ``name``."""
    return METHODS[check_method(name)]


def resolve_method(method):
    """A stepper object: ``method`` itself when it is one, else the default instance of its name.

    Args:
        method: a name in ``METHOD_NAMES`` or an :class:`~stabjax.integrators.AbstractStepper`.

    Returns:
        The stepper.
    """
    if isinstance(method, str):
        return method_class(method)()
    from .base import AbstractStepper  # here, not at the top: the table loads without JAX

    if isinstance(method, AbstractStepper):
        return method
    raise ValueError(f"method must be one of {METHOD_NAMES} or a stepper object, got {method!r}")
