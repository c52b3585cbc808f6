"""Convergence orders of the fixed-step steppers on a smooth problem with an exact solution."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from stabjax import integrators, systems


def _field(x):
    # ẋ1 = x2, ẋ2 = -x1 (harmonic oscillator): x(t) = (cos t, -sin t) from (1, 0)
    return jnp.stack([x[1], -x[0]])


def _error(stepper, steps, t1=1.0):
    final = _integrate(stepper, jnp.asarray(steps), jnp.asarray(t1 / steps))
    return float(jnp.max(jnp.abs(final - jnp.array([np.cos(t1), -np.sin(t1)]))))


@jax.jit(static_argnums=0)
def _integrate(stepper, steps, h):
    return jax.lax.fori_loop(0, steps, lambda _, y: stepper(_field, y, h), jnp.array([1.0, 0.0]))


@pytest.mark.parametrize("name, order", [("euler", 1), ("heun", 2), ("rk4", 4)])
def test_explicit_orders(name, order):
    stepper = integrators.resolve_method(name).for_system(systems.double_integrator())
    errors = [_error(stepper, n) for n in (20, 40, 80)]
    observed = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.allclose(observed, order, atol=0.15), observed


def test_semi_implicit_euler_first_order_and_contracts_without_cycle():
    stepper = integrators.resolve_method("semi_implicit_euler").for_system(systems.double_integrator())
    errors = [_error(stepper, n) for n in (40, 80, 160)]
    observed = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.allclose(observed, 1.0, atol=0.15), observed

    # ẏ = -{y}^{1/3}: explicit Euler leaves a 2-cycle, implicit Euler reaches 0 monotonically
    def field(y):
        return -jnp.sign(y) * jnp.abs(y) ** (1 / 3)

    implicit = integrators.SemiImplicitEuler((0,))

    @jax.jit
    def both(y0):  # one compiled loop, not 400 eager Newton solves
        def step(_, pair):
            return implicit(field, pair[0], 0.01), integrators.euler(field, pair[1], 0.01)

        return jax.lax.fori_loop(0, 400, step, (y0, y0))

    y_implicit, y_explicit = both(jnp.array([1.0]))
    # Euler's 2-cycle of ẏ = -{y}^β has amplitude (h/2)^{1/(1-β)} (READING.md)
    assert abs(float(y_explicit[0])) == pytest.approx((0.01 / 2) ** 1.5, rel=1e-6)
    assert abs(float(y_implicit[0])) < 1e-12


def test_field_evaluation_counts_and_unknown_method():
    system = systems.unicycle()
    assert [integrators.resolve_method(m).field_evaluations(system) for m in ("euler", "heun", "rk4")] == [1, 2, 4]
    # power-gap Newton: the explicit prediction and one control-form evaluation per implicit component
    assert integrators.resolve_method("semi_implicit_euler").field_evaluations(system) == 1 + 2
    bisection = integrators.SemiImplicitEuler(solver="bisection")
    assert bisection.field_evaluations(system) == 1 + 2 * (2 + integrators.BISECTION_STEPS)
    with pytest.raises(ValueError, match="solver"):
        integrators.SemiImplicitEuler(solver="brent")
    with pytest.raises(ValueError, match="newton_iterations"):
        integrators.SemiImplicitEuler(newton_iterations=0)
    with pytest.raises(ValueError, match="method"):
        integrators.resolve_method("leapfrog")


def test_every_method_is_a_stepper_with_its_declared_interface():
    orders = {"euler": 1, "heun": 2, "rk4": 4, "semi_implicit_euler": 1, "reference": 5}
    for name in integrators.METHOD_NAMES:
        stepper = integrators.resolve_method(name)
        assert isinstance(stepper, integrators.AbstractStepper), name
        assert (stepper.method_name, stepper.order) == (name, orders[name])
        assert stepper.fixed_step == (name in integrators.FIXED_STEP_METHODS)


def test_a_stepper_without_its_interface_cannot_be_built_or_passed():
    class Nameless(integrators.AbstractStepper):
        def step(self, field, x, h):
            return x

        def field_evaluations(self, system):
            return 0

    with pytest.raises(TypeError, match="method_name"):
        Nameless()

    class Stepless(integrators.AbstractStepper):
        method_name = "stepless"
        order = 1

    with pytest.raises(TypeError, match="step"):
        Stepless()

    class LooksLikeOne:  # the attribute alone does not make a stepper
        method_name = "rk4"

    with pytest.raises(ValueError, match="stepper object"):
        integrators.resolve_method(LooksLikeOne())


def test_reference_step_is_one_adaptive_solve():
    reference = integrators.Reference()
    final = reference.step(_field, jnp.array([1.0, 0.0]), jnp.asarray(0.5))
    assert np.allclose(np.asarray(final), [np.cos(0.5), -np.sin(0.5)], rtol=0, atol=1e-9)
    assert reference.for_system(systems.double_integrator()) is reference
