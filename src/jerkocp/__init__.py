"""jerkocp: jerk-optimal robot joint motion planning.

Cubic-spline joint trajectories on a time grid whose global jerk (the integral of
squared jerk) is minimised exactly in O(n), and the same problem with velocity,
acceleration, jerk, position and torque limits as a CasADi/Ipopt NLP.
See ``docs/`` and the paper (Lupu & Negroiu) for the mathematics.
"""

from . import dynamics, io, laws, paper, plotting, robots
from ._closed_form import minimize_jerk
from ._planner import JerkPlanner
from ._spline import ClampedCubicSpline
from .batch import BatchError, solve_many
from .dynamics import inverse_dynamics
from .exceptions import IllConditionedWarning, InfeasibleError, JerkOCPError, SolverError
from .ocp.limits import Limits
from .ocp.problem import JerkProblem
from .ocp.solve import Solution
from .ocp.time_optimal import TimeOptimalProblem, time_optimal
from .ocp.time_problem import TimeJerkProblem
from .paper.dense import minimize_jerk_dense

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
    "TimeOptimalProblem",
    "time_optimal",
    "solve_many",
    "BatchError",
    "inverse_dynamics",
    "robots",
    "dynamics",
    "io",
    "plotting",
    "laws",
    "paper",
    "JerkOCPError",
    "InfeasibleError",
    "SolverError",
    "IllConditionedWarning",
]
