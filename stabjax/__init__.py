"""stabjax: JAX batch simulation and gain sweeps of explicit small-time stabilizing feedback laws.

The systems and laws are those of d'Andréa-Novel, Coron and Perruquetti, *Small-time
stabilization of nonholonomic or underactuated mechanical systems: the unicycle and the
slider examples*; equation labels in docstrings refer to that paper.

Importing stabjax changes no JAX global state. stabjax computes in float64 by default, which
JAX allows only once the program opts in: call :func:`configure` first (float64 on, one JAX CPU
device per core; ``stabjax.config``).
"""

from . import integrators, laws, systems, theory
from ._version import __version__
from .config import configure
from .homogeneity import HomogeneityAudit, LawAudit, audit, audit_law
from .implementation import Implementation
from .norms import dilate, homogeneous_norm
from .options import Certification, Horizon, Settling, Step
from .settling import Status
from .signed_power import abspow, spow
from .simulation import SimulationResult, Trajectory, simulate, trajectory
from .theory import TheoryReport, g, g2_bound, h, slider_k4_bound

__all__ = [
    "Certification",
    "HomogeneityAudit",
    "Horizon",
    "Implementation",
    "LawAudit",
    "Settling",
    "SimulationResult",
    "Status",
    "Step",
    "TheoryReport",
    "Trajectory",
    "__version__",
    "abspow",
    "audit",
    "audit_law",
    "configure",
    "dilate",
    "g",
    "g2_bound",
    "h",
    "homogeneous_norm",
    "integrators",
    "laws",
    "simulate",
    "slider_k4_bound",
    "spow",
    "systems",
    "theory",
    "trajectory",
]
