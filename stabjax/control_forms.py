"""The power-gap form of one control, as a function of the state component it drives.

Every actuated control of the paper's laws is, as a function of the component x_j it drives
(``system.actuated``), of the desingularized form of ``thmcascaded``:

    u_c = offset − gain · {{x_j}^inner − target}^outer,

with offset, gain ≥ 0 and target computed from the other components only. Examples:
``FLDI`` (u = -k2{{x2}^l - {x̄2}^l}^{(1+2κ)/(l(1+κ))}: inner l, target {x̄2}^l), ``FLDIBP``
(u = -k1{x1}^{1+2κ} - k2{x2}^{(1+2κ)/(1+κ)}: inner (1+2κ)/(1+κ), target -(k1/k2){x1}^{1+2κ},
outer 1), the unicycle's phase-2 u1 = -k1{x1}^{1+κ1} (inner 1, target 0), and a control that
does not depend on x_j at all (gain 0, the control is its offset). The semi-implicit scheme
uses the form to solve its implicit equation for x_j in closed-form pieces
(:func:`stabjax.integrators.power_gap.solve_power_gap`) instead of by bisection on the field.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .signed_power import spow


class ControlForm(NamedTuple):
    """u_c = offset − gain · {{x_j}^inner − target}^outer (see the module docstring)."""

    offset: jnp.ndarray
    gain: jnp.ndarray
    inner: jnp.ndarray
    target: jnp.ndarray
    outer: jnp.ndarray


def power_gap_form(like, gain, inner, target, outer, offset=0.0) -> ControlForm:
    """u_c = offset − gain·{{x_j}^inner − target}^outer; offset, gain, target broadcast to ``like``.

    The exponents are kept as given: a Python number (an unbatched law parameter, see
    ``stabjax.signed_power``) keeps the powers of the solve on their specialised path.
    """
    like = jnp.asarray(like)

    def broadcast(value):
        return jnp.broadcast_to(jnp.asarray(value, like.dtype), like.shape)

    return ControlForm(broadcast(offset), broadcast(gain), inner, broadcast(target), outer)


def independent_of_component(value) -> ControlForm:
    """The form of a control that does not depend on the component it drives.

    Its gain is the Python number 0, so that a solver can see at trace time that there is
    nothing to solve (:func:`is_independent`).
    """
    value = jnp.asarray(value)
    return ControlForm(value, 0.0, 1.0, jnp.zeros_like(value), 1.0)


def is_independent(form: ControlForm) -> bool:
    """Whether the form is known, at trace time, not to depend on its component (gain 0)."""
    return isinstance(form.gain, (int, float)) and form.gain == 0


def form_value(form: ControlForm, component):
    """u_c at x_j = ``component`` (to check a law's form against its feedback)."""
    return form.offset - form.gain * spow(spow(component, form.inner) - form.target, form.outer)
