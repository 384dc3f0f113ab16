"""jerkocp: jerk-optimal robot joint motion planning.

Cubic-spline joint trajectories on a time grid whose global jerk (the integral of
squared jerk) is minimised exactly in O(n), and the same problem with velocity,
acceleration, jerk, position and torque limits as a CasADi/Ipopt NLP.
See ``docs/`` and the paper (Lupu & Negroiu) for the mathematics.
"""

from . import io, laws, paper, plotting, robots
from ._closed_form import JerkPlanner, minimize_jerk, minimize_jerk_dense
from ._dynamics import inverse_dynamics
from ._limits import Limits
from ._problem import JerkProblem, Solution
from ._spline import ClampedCubicSpline
from ._time_problem import TimeJerkProblem
from .exceptions import InfeasibleError, JerkOCPError, SolverError

__version__ = "0.1.0"

__all__ = [
    "ClampedCubicSpline",
    "minimize_jerk",
    "minimize_jerk_dense",
    "JerkPlanner",
    "Limits",
    "JerkProblem",
    "Solution",
    "TimeJerkProblem",
    "inverse_dynamics",
    "robots",
    "io",
    "plotting",
    "laws",
    "paper",
    "JerkOCPError",
    "InfeasibleError",
    "SolverError",
]
