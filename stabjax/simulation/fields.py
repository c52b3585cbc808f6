"""The closed loop of one phase, x ↦ f(x, u(x)), with the structure a stepper may use."""

from __future__ import annotations


class PhaseField:
    """The field F(x) = system(x, feedback(x)) of one phase, callable as ``field(x)``.

    ``actuated_form(x, j)`` gives what the semi-implicit scheme needs to solve the implicit
    equation of component j (a pair (j, c) of ``system.implicit_pairs``) in closed-form pieces:
    ``(drift, input_gain, ControlForm)`` with ẋ_j = drift + input_gain·u_c (``system.actuation``)
    and the law's form of u_c with respect to x_j (``law.phase_control_forms()``), computed from
    x, whose x_j is the value at the start of the step; or ``None`` when the system or the law
    does not declare its part.
    """

    __slots__ = ("system", "feedback", "control_forms")

    def __init__(self, system, feedback, control_forms):
        self.system = system
        self.feedback = feedback
        self.control_forms = control_forms

    def __call__(self, x):
        return self.system(x, self.feedback(x))

    def actuated_form(self, x, j):
        pairs = dict(self.system.implicit_pairs)
        if j not in pairs or self.control_forms is None:
            return None
        actuation = self.system.actuation(x)
        forms = self.control_forms(x, j)
        if actuation is None or forms is None or forms[pairs[j]] is None:
            return None
        drift, input_gain = actuation[tuple(pairs).index(j)]
        return drift, input_gain, forms[pairs[j]]


def phase_fields(system, law):
    """The closed-loop field of each phase of ``law``, in time order (:class:`PhaseField`)."""
    return tuple(
        PhaseField(system, feedback, forms)
        for feedback, forms in zip(law.phase_feedbacks(), law.phase_control_forms(), strict=False)
    )
