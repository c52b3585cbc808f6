"""Integrators as values: fixed-step steppers and the adaptive reference, with the name table.

``simulate(..., method=...)`` takes a name from ``METHOD_NAMES`` or one of these objects
(e.g. ``Reference(rtol=1e-12)`` or ``SemiImplicitEuler(implicit_components=(1,))``).
"""

from .base import AbstractStepper
from .explicit import RK4, Euler, Heun, euler, heun, rk4
from .reference import Reference
from .registry import FIXED_STEP_METHODS, METHOD_NAMES, METHODS, check_method, method_class, resolve_method
from .semi_implicit import BISECTION_STEPS, SemiImplicitEuler

__all__ = [
    "AbstractStepper",
    "BISECTION_STEPS",
    "Euler",
    "FIXED_STEP_METHODS",
    "Heun",
    "METHODS",
    "METHOD_NAMES",
    "RK4",
    "Reference",
    "SemiImplicitEuler",
    "check_method",
    "euler",
    "heun",
    "method_class",
    "resolve_method",
    "rk4",
]
