"""Feedback laws of the paper, as batchable ``equinox`` modules called as ``law(t, x)``.

``LAWS`` maps a law's name to its class; each class registers itself when its module is
imported (``registry``), so a new law is one new module plus one import line below. A law
outside stabjax derives from the public ``AutonomousLaw`` or ``TwoPhasePeriodicLaw`` and is
named by import path or entry point (``docs/extending.md``).
"""

from .backstepping import (
    BacksteppingLaw,
    BacksteppingStep,
    PowerVirtualControl,
    VirtualControl,
    backstepping_law,
    backstepping_step,
    chain_of_integrators_law,
)
from .base import AutonomousLaw, FeedbackLaw, LawParameterError, PhaseHomogeneity, TwoPhasePeriodicLaw, parameter
from .double_integrator import (
    DoubleIntegratorDesingularized,
    DoubleIntegratorG1,
    DoubleIntegratorG2,
    ModifiedDoubleIntegratorLaw,
    di_desingularized,
    di_g1,
    di_g2,
    di_modified,
)

# one import line per law module, in the order ``LAWS`` lists them
from .integrator import IntegratorPowerLaw, integrator_power  # noqa: I001
from .registry import DEFAULT_PARAMETERS, LAWS, default_law, law_class
from .slider import SliderHomogeneousLaw, SliderLaw, slider, slider_homogeneous, slider_weights
from .unicycle import UnicycleLaw, unicycle

__all__ = [
    "DEFAULT_PARAMETERS",
    "LAWS",
    "AutonomousLaw",
    "BacksteppingLaw",
    "BacksteppingStep",
    "DoubleIntegratorDesingularized",
    "DoubleIntegratorG1",
    "DoubleIntegratorG2",
    "FeedbackLaw",
    "LawParameterError",
    "IntegratorPowerLaw",
    "ModifiedDoubleIntegratorLaw",
    "PhaseHomogeneity",
    "PowerVirtualControl",
    "SliderHomogeneousLaw",
    "SliderLaw",
    "TwoPhasePeriodicLaw",
    "UnicycleLaw",
    "VirtualControl",
    "backstepping_law",
    "backstepping_step",
    "chain_of_integrators_law",
    "default_law",
    "di_desingularized",
    "di_g1",
    "di_g2",
    "di_modified",
    "integrator_power",
    "law_class",
    "parameter",
    "slider",
    "slider_homogeneous",
    "slider_weights",
    "unicycle",
]
