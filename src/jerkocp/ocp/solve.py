"""The result of :meth:`jerkocp.JerkProblem.solve`."""

from __future__ import annotations

import numpy as np

from .._validation import as_array
from . import check as _verify

__all__ = ["Solution"]


class Solution:
    """The result of :meth:`JerkProblem.solve`.

    Attributes
    ----------
    trajectory : ClampedCubicSpline
        The optimal spline (on the solved grid, in real time).
    jerk_cost : float or ndarray (n_dof,)
        The exact jerk integral of each joint (eq. 12), unweighted.
    objective : float
        The value of the objective: weighted jerk integrals, plus ``time_weight * T``
        and any added cost terms.
    success : bool
        True: the solver converged and every limit holds on the analytic extrema and a
        dense sampling (relative tolerance ``1e-6``). A solve that fails raises instead.
    status : str
        The solver's return status (e.g. Ipopt's ``Solve_Succeeded``).
    iterations : int or None
    solve_time : float
        Wall time of the solver calls in seconds (all refinement rounds).
    stats : dict
        The solver's statistics of the last round.
    duration : float
    times : ndarray
        The node times of the solution (scaled when the duration is free).
    check : LimitCheck
        Peaks of velocity, acceleration, jerk, position (and torque) against the limits.
    refinements : int
        Torque refinement rounds that were needed (0 when the first solve held).
    method, solver : str
    """

    def __init__(self, **kw):
        self._torque_fn = kw.pop("torque_fn", None)
        for k, v in kw.items():
            setattr(self, k, v)

    def torque(self, t):
        """Joint torques (N, n_dof) along the trajectory at times ``t`` (real time)."""
        if self._torque_fn is None:
            raise ValueError("this problem has no `robot`: torques are not defined.")
        t = np.atleast_1d(as_array(t, "t"))
        return _verify.torque_along(self._torque_fn, self.trajectory, t)

    def __repr__(self):
        return (f"Solution(success={self.success}, status={self.status!r}, "
                f"jerk_cost={self.jerk_cost!r}, iterations={self.iterations}, "
                f"solve_time={self.solve_time:.4g})")
