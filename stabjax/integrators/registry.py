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
#: the method the law chooses (:func:`auto_method`): the default of ``simulate``, ``trajectory``, specs and the CLI
AUTO = "auto"
#: what ``method="auto"`` takes for a sampled loop: the input is held between samples, so the plant is smooth in x
SAMPLED_AUTO_METHOD = "rk4"
#: the ``method_choice`` attribute of that choice
SAMPLED_CHOICE = (
    f"auto: {SAMPLED_AUTO_METHOD}, as the sampled loop holds the input between samples (the plant is smooth in x)"
)
#: what every edge accepts as a method name: ``"auto"`` and the table's names
METHOD_CHOICES = (AUTO, *METHOD_NAMES)
#: what ``auto`` takes (name, options): for laws with sign-like or non-Lipschitz controls the semi-implicit
#: scheme implicit in every component of ``system.implicit_pairs`` (``components="declared"``: its certified
#: times agree with an independent reference more often, ``docs/numerics.md``, "Defaults"), else RK4
AUTO_NON_LIPSCHITZ = ("semi_implicit_euler", {"components": "declared"})
AUTO_SMOOTH = ("rk4", {})


def auto_method(law):
    """The stepper ``"auto"`` takes for ``law``: the semi-implicit scheme where a control is sign-like or
    non-Lipschitz at the origin (``law.has_non_lipschitz_controls()``: a phase of negative homogeneity
    degree, or the class's ``non_lipschitz`` flag), where an explicit scheme leaves a 2-cycle floor;
    RK4 elsewhere."""
    name, options = AUTO_NON_LIPSCHITZ if law.has_non_lipschitz_controls() else AUTO_SMOOTH
    return method_class(name)(**options)


def auto_choice(law) -> str:
    """What results files say about an automatic choice (attribute ``method_choice``)."""
    if law.has_non_lipschitz_controls():
        name, options = AUTO_NON_LIPSCHITZ
        reason = "sign-like or non-Lipschitz controls (a phase of negative degree)"
    else:
        (name, options), reason = AUTO_SMOOTH, "Lipschitz controls"
    detail = "".join(f", {key} = {value}" for key, value in options.items())
    return f"auto: {name}{detail}, as the law {law.name} has {reason}"


def check_method(name, choices=METHOD_NAMES) -> str:
    """``name`` itself, or ``ValueError`` naming the choices."""
    if not isinstance(name, str) or name not in choices:
        raise ValueError(f"method must be one of {choices}, got {name!r}")
    return name


def method_class(name: str):
    """The stepper class registered under ``name``."""
    return METHODS[check_method(name)]


def resolve_method(method, law=None):
    """A stepper object: ``method`` itself when it is one, else the default instance of its name.

    Args:
        method: ``"auto"``, a name in ``METHOD_NAMES`` or an :class:`~stabjax.integrators.AbstractStepper`.
        law: the law ``"auto"`` chooses for (:func:`auto_method`); required with ``"auto"``.

    Returns:
        The stepper.
    """
    if isinstance(method, str) and method == AUTO:
        if law is None:
            raise ValueError('method="auto" chooses from the law: give the law')
        return auto_method(law)
    if isinstance(method, str):
        return method_class(method)()
    from .base import AbstractStepper  # here, not at the top: the table loads without JAX

    if isinstance(method, AbstractStepper):
        return method
    raise ValueError(f"method must be one of {METHOD_CHOICES} or a stepper object, got {method!r}")
