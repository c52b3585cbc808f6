"""stabjax: JAX batch simulation and gain sweeps of explicit small-time stabilizing feedback laws.

The systems and laws are those of d'Andréa-Novel, Coron and Perruquetti, *Small-time
stabilization of nonholonomic or underactuated mechanical systems: the unicycle and the
slider examples*; equation labels in docstrings refer to that paper.

Importing stabjax calls :func:`configure` with its defaults (float64 on, one JAX CPU device
per core where JAX has not started yet); that is the only configuration done at import.
"""

from ._version import __version__
from .config import configure

configure()  # before any array is built: float64 by default (stabjax.config)

from . import integrators, laws, systems, theory  # noqa: E402
from .homogeneity import HomogeneityAudit, LawAudit, audit, audit_law  # noqa: E402
from .norms import dilate, homogeneous_norm  # noqa: E402
from .options import Certification, Horizon, Settling, Step  # noqa: E402
from .signed_power import abspow, spow  # noqa: E402
from .simulation import SimulationResult, Trajectory, simulate, trajectory  # noqa: E402
from .status import Status  # noqa: E402
from .theory import TheoryReport, g, g2_bound, h, slider_k4_bound  # noqa: E402

__all__ = [
    "Certification",
    "HomogeneityAudit",
    "Horizon",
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
