"""Explicit Runge–Kutta steppers: Euler (order 1), Heun (order 2), classical RK4 (order 4)."""

from __future__ import annotations

from .base import AbstractStepper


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


class Euler(AbstractStepper):
    """Explicit Euler, one field evaluation per step."""

    method_name = "euler"
    order = 1

    def step(self, field, x, h):
        return euler(field, x, h)

    def field_evaluations(self, system) -> int:
        return 1


class Heun(AbstractStepper):
    """Heun's method, two field evaluations per step."""

    method_name = "heun"
    order = 2

    def step(self, field, x, h):
        return heun(field, x, h)

    def field_evaluations(self, system) -> int:
        return 2


class RK4(AbstractStepper):
    """Classical RK4, four field evaluations per step."""

    method_name = "rk4"
    order = 4

    def step(self, field, x, h):
        return rk4(field, x, h)

    def field_evaluations(self, system) -> int:
        return 4
