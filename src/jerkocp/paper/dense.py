"""The paper's own route to the optimum, eqs. (15)-(31): dense, O(n^3), for cross-checks."""

from __future__ import annotations

import warnings

import numpy as np
from scipy.linalg import solveh_banded

from .._spline import ClampedCubicSpline, jerk_of_accelerations, rhs, stiffness_banded
from .._validation import as_joint_values, as_times
from ..exceptions import IllConditionedWarning

__all__ = ["minimize_jerk_dense", "jerk_cost_of_nodes"]


# ----------------------------------------------------------------------------------------
def minimize_jerk_dense(times, q_start, q_end, v_start=0.0, v_end=0.0, *, literal=False):
    """The optimum of section 5 by the paper's own dense route, eqs. (23)-(31).

    Forms ``K^{-1}`` (eq. 23), ``G`` (26) and ``H`` (27) densely and solves
    ``G q* = -H^T`` (30)-(31), with ``B0*`` of eq. (21) as corrected in docs/theory.md.
    O(n^3) time and O(n^2) memory: a cross-check of :func:`minimize_jerk` and a
    benchmark baseline, not for large grids.

    With ``literal=True`` eqs. (26)-(31) are evaluated as printed (``G`` formed and
    solved); its condition number grows like n^6 and the optimum loses digits
    (about 1e-5 in positions at n = 200). The default uses ``E = D^T W D`` to write
    ``G = C^T C`` and solves eq. (30) as the least-squares problem it is the normal
    equation of: the same optimum with the square root of the condition number.

    Returns a :class:`ClampedCubicSpline` through the optimal nodes. When the dense
    system is too ill-conditioned for the result to hold six digits (``eps`` times its
    condition number above 1e-6: strongly graded grids, or ``literal=True`` beyond
    about 60 nodes) an :class:`~jerkocp.exceptions.IllConditionedWarning` says so.

    Examples
    --------
    >>> import numpy as np
    >>> from jerkocp import minimize_jerk_dense
    >>> round(minimize_jerk_dense(np.linspace(0.0, 2.0, 101), 0.2, 0.8).jerk_cost, 10)
    1.3501125004
    """
    t = as_times(times)
    jd = as_joint_values(q_start=q_start, q_end=q_end, v_start=v_start, v_end=v_end)
    v = jd.values
    q1, qn, v1, vn = v["q_start"], v["q_end"], v["v_start"], v["v_end"]
    n = t.size
    h = np.diff(t)
    if n == 2:
        q = np.stack([q1, qn])
    else:
        K = _dense_K(h)  # eq. (8)
        E = _dense_E(h)  # eq. (13)
        Bfull = -E  # eq. (18)
        Bstar = Bfull[:, 1:-1]  # eq. (22)
        B0 = np.zeros((n, jd.n_dof))  # eq. (21), corrected
        B0[0] = -q1 / h[0] - v1
        B0[1] += q1 / h[0]
        B0[-2] += qn / h[-1]
        B0[-1] = -qn / h[-1] + vn
        Kinv = np.linalg.inv(K)  # eq. (23)
        A = Kinv @ Bstar
        A0 = Kinv @ B0
        if literal:
            G = A.T @ E @ A  # eq. (26)
            H = A0.T @ E @ A  # eq. (27)
            qstar = np.linalg.solve(G, -H.T)  # eq. (31)
            cond = np.linalg.cond(G)
        else:
            # E = D^T W D with D the difference matrix and W = diag(1/h): G = C^T C and
            # H^T = C^T C0, so eq. (30) is the normal equation of min |C q* + C0|,
            # solved by least squares with the square root of G's condition number.
            w = np.sqrt(1.0 / h)[:, None]
            C = w * np.diff(A, axis=0)
            C0 = w * np.diff(A0, axis=0)
            qstar, _, _, sv = np.linalg.lstsq(C, -C0, rcond=None)
            cond = sv[0] / sv[-1] if sv[-1] > 0 else np.inf
        _warn_if_ill_conditioned(cond, h, literal)
        q = np.vstack([q1, qstar, qn])
    alpha = np.linalg.solve(_dense_K(h), rhs(h, q, v1, vn))
    if jd.scalar:
        q, alpha = q[:, 0], alpha[:, 0]
    return ClampedCubicSpline.from_nodes(t, q, alpha)


#: the estimated relative error of the interior positions above which the result is
#: flagged (``eps * cond``: the backward-stable solve's forward error bound)
TRUSTED = 1e-6


def _warn_if_ill_conditioned(cond, h, literal):
    err = np.finfo(float).eps * cond
    if not err <= TRUSTED:
        system = "G of eq. (26)" if literal else "the least-squares form of eq. (30)"
        warnings.warn(
            f"minimize_jerk_dense: {system} is ill-conditioned on this grid (condition "
            f"number {cond:.2g}, step ratio {h.max() / h.min():.2g}): the positions may be "
            f"wrong by up to {err:.2g} relative; minimize_jerk solves the same problem in "
            "O(n) without this loss.", IllConditionedWarning, stacklevel=3)


def _dense_K(h):
    ab = stiffness_banded(h)
    return np.diag(ab[1]) + np.diag(ab[0, 1:], 1) + np.diag(ab[0, 1:], -1)


def _dense_E(h):
    w = 1.0 / h
    diag = np.r_[w, 0.0] + np.r_[0.0, w]
    return np.diag(diag) - np.diag(w, 1) - np.diag(w, -1)


def jerk_cost_of_nodes(times, positions, v_start=0.0, v_end=0.0):
    """``J(q)`` of eq. (12) for node positions (the objective of eqs. 25 and 29)."""
    t = np.asarray(times, dtype=float)
    h = np.diff(t)
    alpha = solveh_banded(stiffness_banded(h), rhs(h, np.asarray(positions, float),
                                                  v_start, v_end), check_finite=False)
    return jerk_of_accelerations(h, alpha)
