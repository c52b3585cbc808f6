"""Control systems ẋ = f(x, u) of the paper, as pure JAX vector fields, and the system registry.

Every system is an immutable ``equinox.Module`` called as ``system(x, u)``, with ``x``
of shape ``(..., n)`` and ``u`` of shape ``(..., m)`` (leading axes broadcast), returning
ẋ of shape ``(..., n)``. Its metadata lives on the class (``system_name``, ``label``,
``state_names``, ``control_names``, ``actuated``, ``approximates``), and a class that
sets its own ``system_name`` registers itself in ``SYSTEMS`` (a name taken by another class is
refused); a system outside stabjax can also be named by import path
(``"package.module:ClassName"``) or by an entry point of group ``stabjax.systems``
(``docs/extending.md``).

``actuated`` lists the pairs (state index, control index) for which ẋ_i is driven
directly by u_j (near the origin ẋ_i increases with u_j): the semi-implicit integrator
treats those components implicitly (see ``stabjax.integrators``), with any further pairs of
``implicit_pairs``. ``actuation(x)`` says how, for each pair of ``implicit_pairs``:
ẋ_i = drift + input_gain·u_j, both from the other components.
"""

from __future__ import annotations

import abc
import dataclasses

import equinox as eqx
import jax.numpy as jnp

from .registry import Registry, import_path
from .signed_power import abspow


class ControlSystem(eqx.Module):
    """Base class: a vector field f(x, u); subclasses define ``__call__`` and ``state_names``,
    ``control_names`` (the sizes), and may set the other class metadata below."""

    #: the name the system is registered under (``None``: its import path, not registered)
    system_name = None
    #: the paper's label of the equations
    label = ""
    state_names = ()
    control_names = ()
    actuated = ()
    #: the system whose homogeneous approximation this is (``None``: not an approximation)
    approximates = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.__dict__.get("system_name") is not None:
            SYSTEMS.register(cls.system_name, cls)

    @property
    def name(self) -> str:
        """``system_name``, else the class's import path ``"module:ClassName"``."""
        return self.system_name or import_path(type(self))

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    @property
    def n_controls(self) -> int:
        return len(self.control_names)

    @classmethod
    def parameter_names(cls) -> tuple:
        """The constructor's parameters (e.g. ``nu`` of ``DI_modif_nu``, ``n`` of a chain)."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @abc.abstractmethod
    def __call__(self, x, u):
        """ẋ of shape ``(..., n_states)`` at ``x`` (``(..., n_states)``) and ``u`` (``(..., n_controls)``)."""

    @property
    def implicit_pairs(self) -> tuple:
        """The (state, control) pairs the semi-implicit scheme treats implicitly: ``actuated`` by default."""
        return tuple(self.actuated)

    def actuation(self, x):
        """(drift, input_gain) per ``implicit_pairs`` pair (i, j), with ẋ_i = drift + input_gain·u_j.

        Neither may depend on x_i. ``None``: not declared (the semi-implicit scheme then solves
        the component's implicit equation by bisection on the field).
        """
        del x
        return None

    def check_shapes(self, x, u):
        """Raise ``ValueError`` when the last axes of ``x`` or ``u`` do not fit the system."""
        if jnp.shape(x)[-1:] != (self.n_states,):
            raise ValueError(f"{self.name}: state x must have last axis {self.n_states}, got shape {jnp.shape(x)}")
        if jnp.shape(u)[-1:] != (self.n_controls,):
            raise ValueError(f"{self.name}: control u must have last axis {self.n_controls}, got shape {jnp.shape(u)}")


#: system name (or import path, or entry-point name) -> system class
SYSTEMS = Registry("system", group="stabjax.systems", base=ControlSystem)


def _stack(*components):
    return jnp.stack(jnp.broadcast_arrays(*components), axis=-1)


def _unit_gain_actuation(x):
    """(drift 0, input gain 1) for the one implicit pair of a system whose actuated ẋ_i is u_j itself."""
    one = jnp.ones_like(x[..., 0])
    return ((jnp.zeros_like(one), one),)


class Integrator(ControlSystem):
    """The scalar integrator ẋ = u (a test bed with exact settling times)."""

    system_name = "integrator"
    label = "ẋ = u"
    state_names = ("x",)
    control_names = ("u",)
    actuated = ((0, 0),)

    actuation = staticmethod(_unit_gain_actuation)

    def __call__(self, x, u):
        return jnp.broadcast_to(u[..., :1], jnp.broadcast_shapes(x.shape, u.shape[:-1] + (1,)))


class ChainOfIntegrators(ControlSystem):
    """ẋ1 = x2, …, ẋ_{n-1} = x_n, ẋ_n = u (Remark ``rem-Morin-Samson``, ``f-extended``)."""

    n: int = eqx.field(static=True)

    system_name = "chain_of_integrators"
    label = "f-extended"
    control_names = ("u",)

    def __check_init__(self):
        if not isinstance(self.n, int) or isinstance(self.n, bool) or self.n < 2:
            raise ValueError(f"chain_of_integrators: n must be an integer >= 2 (n = 1: integrator), got {self.n!r}")

    @property
    def name(self) -> str:
        return f"chain_of_integrators_{self.n}"

    @property
    def state_names(self) -> tuple:
        return tuple(f"x{i + 1}" for i in range(self.n))

    @property
    def actuated(self) -> tuple:
        return ((self.n - 1, 0),)

    actuation = staticmethod(_unit_gain_actuation)

    def __call__(self, x, u):
        return _stack(*(x[..., i + 1] for i in range(self.n - 1)), u[..., 0])


class DoubleIntegrator(ControlSystem):
    """ẋ1 = x2, ẋ2 = u (``DI``)."""

    system_name = "double_integrator"
    label = "DI"
    state_names = ("x1", "x2")
    control_names = ("u",)
    actuated = ((1, 0),)

    actuation = staticmethod(_unit_gain_actuation)

    def __call__(self, x, u):
        return _stack(x[..., 1], u[..., 0])


class ModifiedDoubleIntegrator(ControlSystem):
    """ẋ1 = |x1|^ν x2, ẋ2 = u with 0 <= ν < 1 (``DI_modif_nu``)."""

    nu: jnp.ndarray = eqx.field(converter=jnp.asarray, metadata={"exponent": True})

    system_name = "modified_double_integrator"
    label = "DI_modif_nu"
    state_names = ("x1", "x2")
    control_names = ("u",)
    actuated = ((1, 0),)

    actuation = staticmethod(_unit_gain_actuation)

    def __call__(self, x, u):
        # DI_modif_nu: ẋ1 = |x1|^ν x2, ẋ2 = u
        return _stack(abspow(x[..., 0], self.nu) * x[..., 1], u[..., 0])


class Unicycle(ControlSystem):
    """The unicycle ẋ1 = u1 cos x3, ẋ2 = u1 sin x3, ẋ3 = u2 (``unicyclexcossin``)."""

    system_name = "unicycle"
    label = "unicyclexcossin"
    state_names = ("x1", "x2", "x3")
    control_names = ("u1", "u2")
    actuated = ((0, 0), (2, 1))

    #: x2 too (``SemiImplicitEuler(components="declared")``): ẋ2 = sin(x3) u1 with u1 = |x2|^ν
    #: (phase 1). Explicit in x2, the scheme leaves a 2-cycle x2 = ±(k2 h/2)^{1/(-κ2)} (±1e-13 at
    #: κ2 = -0.2, h = 1e-3) that x̄3 = -k2{x2}^{1+κ2-ν} turns into x3 = ∓6e-4, which phase 2 feeds
    #: back into x2 (docs/numerics.md)
    implicit_pairs = ((0, 0), (2, 1), (1, 0))

    def actuation(self, x):
        zero = jnp.zeros_like(x[..., 0])
        return ((zero, jnp.cos(x[..., 2])), (zero, jnp.ones_like(zero)), (zero, jnp.sin(x[..., 2])))

    def __call__(self, x, u):
        return _stack(u[..., 0] * jnp.cos(x[..., 2]), u[..., 0] * jnp.sin(x[..., 2]), u[..., 1])


class UnicycleApprox(ControlSystem):
    """Homogeneous approximation ẋ1 = u1, ẋ2 = u1 x3, ẋ3 = u2 (``unicycle-simp1``)."""

    system_name = "unicycle_approx"
    label = "unicycle-simp1"
    state_names = ("x1", "x2", "x3")
    control_names = ("u1", "u2")
    actuated = ((0, 0), (2, 1))
    approximates = "unicycle"

    #: x2 too, as for the unicycle: ẋ2 = x3 u1
    implicit_pairs = ((0, 0), (2, 1), (1, 0))

    def actuation(self, x):
        zero = jnp.zeros_like(x[..., 0])
        return ((zero, jnp.ones_like(zero)), (zero, jnp.ones_like(zero)), (zero, x[..., 2]))

    def __call__(self, x, u):
        return _stack(u[..., 0], u[..., 0] * x[..., 2], u[..., 1])


_SLIDER_STATES = ("x1", "x2", "x3", "x4", "x5", "x6")


class Slider(ControlSystem):
    """The slider (``sliderxcossin``): positions x1, x3, heading x5, with their velocities.

    ẋ1 = x2, ẋ2 = u1 cos x5, ẋ3 = x4, ẋ4 = u1 sin x5, ẋ5 = x6, ẋ6 = u2.
    """

    system_name = "slider"
    label = "sliderxcossin"
    state_names = _SLIDER_STATES
    control_names = ("u1", "u2")
    actuated = ((1, 0), (5, 1))

    def actuation(self, x):
        zero = jnp.zeros_like(x[..., 0])
        return ((zero, jnp.cos(x[..., 4])), (zero, jnp.ones_like(zero)))

    def __call__(self, x, u):
        return _stack(
            x[..., 1],
            u[..., 0] * jnp.cos(x[..., 4]),
            x[..., 3],
            u[..., 0] * jnp.sin(x[..., 4]),
            x[..., 5],
            u[..., 1],
        )


class SliderApprox(ControlSystem):
    """Homogeneous approximation of the slider (``slider-simp1``).

    ẋ1 = x2, ẋ2 = u1, ẋ3 = x4, ẋ4 = u1 x5, ẋ5 = x6, ẋ6 = u2.
    """

    system_name = "slider_approx"
    label = "slider-simp1"
    state_names = _SLIDER_STATES
    control_names = ("u1", "u2")
    actuated = ((1, 0), (5, 1))
    approximates = "slider"

    def actuation(self, x):
        zero = jnp.zeros_like(x[..., 0])
        return ((zero, jnp.ones_like(zero)), (zero, jnp.ones_like(zero)))

    def __call__(self, x, u):
        return _stack(x[..., 1], u[..., 0], x[..., 3], u[..., 0] * x[..., 4], x[..., 5], u[..., 1])


def integrator() -> ControlSystem:
    """The scalar integrator ẋ = u."""
    return Integrator()


def chain_of_integrators(n: int) -> ControlSystem:
    """ẋ1 = x2, …, ẋ_{n-1} = x_n, ẋ_n = u (``f-extended``); n = 1 is the integrator."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"chain_of_integrators: n must be an integer >= 1, got {n!r}")
    return integrator() if n == 1 else ChainOfIntegrators(n)


def double_integrator() -> ControlSystem:
    """ẋ1 = x2, ẋ2 = u (``DI``)."""
    return DoubleIntegrator()


def modified_double_integrator(nu) -> ControlSystem:
    """ẋ1 = |x1|^ν x2, ẋ2 = u (``DI_modif_nu``)."""
    return ModifiedDoubleIntegrator(nu)


def unicycle() -> ControlSystem:
    """The unicycle (``unicyclexcossin``)."""
    return Unicycle()


def unicycle_approx() -> ControlSystem:
    """The unicycle's homogeneous approximation (``unicycle-simp1``)."""
    return UnicycleApprox()


def slider() -> ControlSystem:
    """The slider (``sliderxcossin``)."""
    return Slider()


def slider_approx() -> ControlSystem:
    """The slider's homogeneous approximation (``slider-simp1``)."""
    return SliderApprox()


def default_system_name(law, *, homogeneous: bool = False) -> str:
    """The system a law runs on when none is named: the first of ``law.systems`` (the one its
    theorem is written for), or with ``homogeneous=True`` the homogeneous approximation among
    them where there is one (``unicycle-simp1``, ``slider-simp1``; the homogeneity audit).
    ``ValueError`` when the law names no system (a law outside stabjax may leave it to the caller)."""
    names = tuple(law.systems)
    if not names:
        raise ValueError(f"law {law.name} names no system (its class sets no systems): name one")
    if homogeneous:
        approximations = [n for n in names if n in SYSTEMS and SYSTEMS[n].approximates is not None]
        if approximations:
            return approximations[0]
    return names[0]


def written_for(law, name: str, cls) -> bool:
    """Whether a law may close on system class ``cls`` named ``name``: it lists the name or the class's
    ``system_name``, lists no system at all, or the system is not one of stabjax's (named by the caller)."""
    listed = tuple(law.systems)
    return not listed or name in listed or cls.system_name in listed or not cls.__module__.startswith("stabjax.")


def resolve_system(law, system=None, *, homogeneous: bool = False) -> ControlSystem:
    """The ``ControlSystem`` to close ``law`` on: an instance, a name, or ``None`` (the law's own).

    The one rule used by ``simulate``'s command, the sweep specs and the audit: ``None``
    picks :func:`default_system_name`. A name (registered, an import path
    ``"package.module:ClassName"`` or an entry point of ``stabjax.systems``) gets its class's
    parameters (``nu`` of the modified double integrator, ``n`` of a chain) from the law.

    Args:
        law: the feedback law.
        system: a ``ControlSystem``, a name, or ``None``.
        homogeneous: prefer the law's homogeneous approximation (the audit).

    Returns:
        The system instance.

    Raises:
        ValueError: the name is unknown, the sizes do not fit, or the law is not written for that system.
    """
    if isinstance(system, ControlSystem):
        return system
    if system is None:
        system = default_system_name(law, homogeneous=homogeneous)
    cls = SYSTEMS.resolve(system)
    wanted = cls.parameter_names()
    params = dict(law.parameters)
    if "n" in wanted:
        params["n"] = int(law.n_states)
    missing = [p for p in wanted if p not in params]
    if missing:
        raise ValueError(f"system {system!r} needs parameter(s) {missing}, which law {law.name} does not have")
    instance = cls(**{p: params[p] for p in wanted})
    if instance.n_states != law.n_states:
        raise ValueError(f"law {law.name} has {law.n_states} states but system {system!r} has {instance.n_states}")
    if not written_for(law, system, cls):
        raise ValueError(f"law {law.name} is written for {list(law.systems)}, not {system!r}")
    return instance
