"""Feedback laws of the paper, as batchable ``equinox`` modules called as ``law(t, x)``."""

from ._base import AutonomousLaw, FeedbackLaw, PhaseHomogeneity, TwoPhasePeriodicLaw
from .backstepping import (
    BacksteppingLaw,
    BacksteppingStep,
    PowerVirtualControl,
    VirtualControl,
    backstepping_law,
    backstepping_step,
    chain_of_integrators_law,
)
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
from .defaults import DEFAULT_PARAMETERS, default_law
from .integrator import IntegratorPowerLaw, integrator_power
from .slider import SliderLaw, slider, slider_homogeneous, slider_weights
from .unicycle import UnicycleLaw, unicycle

#: factories by name, as used in sweep spec files and on the command line
LAWS = {
    "integrator_power": integrator_power,
    "di_g1": di_g1,
    "di_g2": di_g2,
    "di_desingularized": di_desingularized,
    "di_modified": di_modified,
    "unicycle": unicycle,
    "slider": slider,
    "slider_homogeneous": slider_homogeneous,
}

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
    "IntegratorPowerLaw",
    "ModifiedDoubleIntegratorLaw",
    "PhaseHomogeneity",
    "PowerVirtualControl",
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
    "slider",
    "slider_homogeneous",
    "slider_weights",
    "unicycle",
]
