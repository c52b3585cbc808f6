"""stabjax: JAX batch simulation and gain sweeps of explicit small-time stabilizing feedback laws.

The systems and laws are those of d'Andréa-Novel, Coron and Perruquetti, *Small-time
stabilization of nonholonomic or underactuated mechanical systems: the unicycle and the
slider examples*; equation labels in docstrings refer to that paper.
"""

from . import _config  # noqa: F401  (enables float64 before any array is built)
from . import laws, systems, theory
from .homogeneity import HomogeneityAudit, LawAudit, audit, audit_law, dilate, homogeneous_norm
from .settling import Status
from .signed_power import abspow, spow
from .simulate import SimulationResult, Trajectory, simulate, trajectory
from .theory import TheoryReport, g, g2_bound, h, slider_k4_bound

__version__ = "0.1.0"

__all__ = [
    "SimulationResult",
    "Status",
    "Trajectory",
    "simulate",
    "trajectory",
    "HomogeneityAudit",
    "LawAudit",
    "audit",
    "audit_law",
    "dilate",
    "homogeneous_norm",
    "TheoryReport",
    "abspow",
    "g",
    "g2_bound",
    "h",
    "laws",
    "slider_k4_bound",
    "spow",
    "systems",
    "theory",
]
