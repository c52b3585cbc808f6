"""Control systems ẋ = f(x, u) of the paper, as pure JAX vector fields.

Every system is an immutable ``equinox.Module`` called as ``system(x, u)``, with ``x``
of shape ``(..., n)`` and ``u`` of shape ``(..., m)`` (leading axes broadcast), returning
ẋ of shape ``(..., n)``.

``actuated`` lists the pairs (state index, control index) for which ẋ_i is driven
directly by u_j (near the origin ẋ_i increases with u_j): the semi-implicit integrator
treats those components implicitly (see ``stabjax.integrators``).
"""

import equinox as eqx
import jax.numpy as jnp

from .signed_power import abspow


class ControlSystem(eqx.Module):
    """Base class: a vector field f(x, u) with ``n_states`` states and ``n_controls`` controls."""

    name: str = eqx.field(static=True)
    n_states: int = eqx.field(static=True)
    n_controls: int = eqx.field(static=True)
    state_names: tuple[str, ...] = eqx.field(static=True)
    control_names: tuple[str, ...] = eqx.field(static=True)
    actuated: tuple[tuple[int, int], ...] = eqx.field(static=True)
    label: str = eqx.field(static=True)

    def __call__(self, x, u):
        raise NotImplementedError

    def check_shapes(self, x, u):
        """Raise ``ValueError`` when the last axes of ``x`` or ``u`` do not fit the system."""
        if jnp.shape(x)[-1:] != (self.n_states,):
            raise ValueError(
                f"{self.name}: state x must have last axis {self.n_states}, got shape {jnp.shape(x)}"
            )
        if jnp.shape(u)[-1:] != (self.n_controls,):
            raise ValueError(
                f"{self.name}: control u must have last axis {self.n_controls}, got shape {jnp.shape(u)}"
            )


def _stack(*components):
    return jnp.stack(jnp.broadcast_arrays(*components), axis=-1)


class _Integrator(ControlSystem):
    def __call__(self, x, u):
        return jnp.broadcast_to(u[..., :1], jnp.broadcast_shapes(x.shape, u.shape[:-1] + (1,)))


class _ChainOfIntegrators(ControlSystem):
    def __call__(self, x, u):
        return _stack(*(x[..., i + 1] for i in range(self.n_states - 1)), u[..., 0])


class _ModifiedDoubleIntegrator(ControlSystem):
    nu: jnp.ndarray = eqx.field(converter=jnp.asarray)

    def __call__(self, x, u):
        # DI_modif_nu: ẋ1 = |x1|^ν x2, ẋ2 = u
        return _stack(abspow(x[..., 0], self.nu) * x[..., 1], u[..., 0])


class _Unicycle(ControlSystem):
    def __call__(self, x, u):
        # unicyclexcossin: ẋ1 = u1 cos x3, ẋ2 = u1 sin x3, ẋ3 = u2
        return _stack(u[..., 0] * jnp.cos(x[..., 2]), u[..., 0] * jnp.sin(x[..., 2]), u[..., 1])


class _UnicycleApprox(ControlSystem):
    def __call__(self, x, u):
        # unicycle-simp1: ẋ1 = u1, ẋ2 = u1 x3, ẋ3 = u2
        return _stack(u[..., 0], u[..., 0] * x[..., 2], u[..., 1])


class _Slider(ControlSystem):
    def __call__(self, x, u):
        # sliderxcossin: ẋ1 = x2, ẋ2 = u1 cos x5, ẋ3 = x4, ẋ4 = u1 sin x5, ẋ5 = x6, ẋ6 = u2
        return _stack(
            x[..., 1],
            u[..., 0] * jnp.cos(x[..., 4]),
            x[..., 3],
            u[..., 0] * jnp.sin(x[..., 4]),
            x[..., 5],
            u[..., 1],
        )


class _SliderApprox(ControlSystem):
    def __call__(self, x, u):
        # slider-simp1: ẋ1 = x2, ẋ2 = u1, ẋ3 = x4, ẋ4 = u1 x5, ẋ5 = x6, ẋ6 = u2
        return _stack(x[..., 1], u[..., 0], x[..., 3], u[..., 0] * x[..., 4], x[..., 5], u[..., 1])


def integrator() -> ControlSystem:
    """The scalar integrator ẋ = u (a test bed with exact settling times)."""
    return _Integrator("integrator", 1, 1, ("x",), ("u",), ((0, 0),), "ẋ = u")


def chain_of_integrators(n: int) -> ControlSystem:
    """ẋ1 = x2, …, ẋ_{n-1} = x_n, ẋ_n = u (Remark ``rem-Morin-Samson``, ``f-extended``)."""
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"chain_of_integrators: n must be an integer >= 1, got {n!r}")
    if n == 1:
        return integrator()
    names = tuple(f"x{i + 1}" for i in range(n))
    return _ChainOfIntegrators(
        f"chain_of_integrators_{n}", n, 1, names, ("u",), ((n - 1, 0),), "f-extended"
    )


def double_integrator() -> ControlSystem:
    """ẋ1 = x2, ẋ2 = u (``DI``)."""
    return _ChainOfIntegrators("double_integrator", 2, 1, ("x1", "x2"), ("u",), ((1, 0),), "DI")


def modified_double_integrator(nu) -> ControlSystem:
    """ẋ1 = |x1|^ν x2, ẋ2 = u with 0 <= ν < 1 (``DI_modif_nu``)."""
    return _ModifiedDoubleIntegrator(
        "modified_double_integrator", 2, 1, ("x1", "x2"), ("u",), ((1, 0),), "DI_modif_nu", nu
    )


def unicycle() -> ControlSystem:
    """The unicycle ẋ1 = u1 cos x3, ẋ2 = u1 sin x3, ẋ3 = u2 (``unicyclexcossin``)."""
    return _Unicycle(
        "unicycle", 3, 2, ("x1", "x2", "x3"), ("u1", "u2"), ((0, 0), (2, 1)), "unicyclexcossin"
    )


def unicycle_approx() -> ControlSystem:
    """Homogeneous approximation ẋ1 = u1, ẋ2 = u1 x3, ẋ3 = u2 (``unicycle-simp1``)."""
    return _UnicycleApprox(
        "unicycle_approx", 3, 2, ("x1", "x2", "x3"), ("u1", "u2"), ((0, 0), (2, 1)), "unicycle-simp1"
    )


_SLIDER_STATES = ("x1", "x2", "x3", "x4", "x5", "x6")


def slider() -> ControlSystem:
    """The slider (``sliderxcossin``): positions x1, x3, heading x5, with their velocities."""
    return _Slider("slider", 6, 2, _SLIDER_STATES, ("u1", "u2"), ((1, 0), (5, 1)), "sliderxcossin")


def slider_approx() -> ControlSystem:
    """Homogeneous approximation of the slider (``slider-simp1``)."""
    return _SliderApprox(
        "slider_approx", 6, 2, _SLIDER_STATES, ("u1", "u2"), ((1, 0), (5, 1)), "slider-simp1"
    )


SYSTEMS = {
    "integrator": integrator,
    "chain_of_integrators": chain_of_integrators,
    "double_integrator": double_integrator,
    "modified_double_integrator": modified_double_integrator,
    "unicycle": unicycle,
    "unicycle_approx": unicycle_approx,
    "slider": slider,
    "slider_approx": slider_approx,
}
