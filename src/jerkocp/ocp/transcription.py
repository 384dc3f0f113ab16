"""The spline as CasADi expressions: node values as decision variables, eqs. (1)-(14).

Everything here is linear in the decision variables (interior node positions and node
accelerations) with numeric coefficients from the grid, built as sparse matrices once:
evaluation at any instant, the relations ``K alpha = B`` (eqs. 7-10) and the Bernstein
control points that bound velocity and position in continuous time.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .._spline import stiffness_banded

__all__ = ["SplineSymbols", "evaluation_matrices"]


def evaluation_matrices(t, instants, nu):
    """Sparse (N, n) matrices ``Wq, Wa`` with ``d^nu q/dt^nu (instants) = Wq q + Wa alpha``.

    From eqs. (1)-(4) (velocity as corrected in docs/theory.md); an instant on a node belongs
    to the interval on its right, the last node to the last interval.
    """
    instants = np.atleast_1d(np.asarray(instants, dtype=float))
    n = t.size
    i = np.clip(np.searchsorted(t, instants, side="right") - 1, 0, n - 2)
    h = t[i + 1] - t[i]
    b = instants - t[i]
    a = t[i + 1] - instants
    if nu == 0:
        cq = (a / h, b / h)
        ca_ = (a**3 / (6 * h) - h * a / 6, b**3 / (6 * h) - h * b / 6)
    elif nu == 1:
        cq = (-1.0 / h, 1.0 / h)
        ca_ = (-(a**2) / (2 * h) + h / 6, b**2 / (2 * h) - h / 6)
    elif nu == 2:
        cq = (np.zeros_like(h), np.zeros_like(h))
        ca_ = (a / h, b / h)
    elif nu == 3:
        cq = (np.zeros_like(h), np.zeros_like(h))
        ca_ = (-1.0 / h, 1.0 / h)
    else:
        raise ValueError(f"`nu` must be 0, 1, 2 or 3, got {nu!r}.")
    rows = np.arange(instants.size)
    shape = (instants.size, n)

    def mat(c):
        return sp.csc_matrix((np.r_[c[0], c[1]], (np.r_[rows, rows], np.r_[i, i + 1])),
                             shape=shape)

    return mat(cq), mat(ca_)


def _dm(m):
    return ca.DM(sp.csc_matrix(m))


class SplineSymbols:
    """Decision variables and parameters of the spline on grid ``t`` for ``m`` joints.

    Attributes
    ----------
    kind : casadi.SX or casadi.MX  the symbol type (MX keeps inverse-dynamics calls whole)
    q_inner : SX (n-2, m)     interior node positions (decision variables)
    alpha : SX (n, m)         node accelerations (decision variables)
    scale : SX or float       time scale of the grid (a variable when the duration is free)
    x : SX column             all decision variables, ``vec(q_inner)``, ``vec(alpha)``, scale
    p : SX column             parameters: q_start, q_end, v_start, v_end, a_start, a_end,
                              then the via positions, each ``m`` long
    q : SX (n, m)             all node positions (ends from the parameters)
    """

    def __init__(self, t, m, n_via=0, free_time=False, kind=ca.SX):
        self.kind = kind
        self.t = t
        self.n = n = t.size
        self.m = m
        self.h = np.diff(t)
        self.q_inner = kind.sym("q", n - 2, m)
        self.alpha = kind.sym("alpha", n, m)
        parts = [ca.vec(self.q_inner), ca.vec(self.alpha)]
        if free_time:
            self.scale = kind.sym("scale")
            parts.append(self.scale)
        else:
            self.scale = 1.0
        self.free_time = free_time
        self.x = ca.vertcat(*parts)
        self.p = kind.sym("p", (6 + n_via) * m)
        rows = [self.p[k * m:(k + 1) * m].T for k in range(6 + n_via)]
        self.q_start, self.q_end, self.v_start, self.v_end, self.a_start, self.a_end = rows[:6]
        self.via_q = rows[6:]
        self.q = ca.vertcat(self.q_start, self.q_inner, self.q_end)

    # -- index helpers for bounds on the decision vector ---------------------------------
    @property
    def n_x(self):
        return self.x.numel()

    def q_inner_index(self):
        return np.arange((self.n - 2) * self.m)

    def alpha_index(self):
        return (self.n - 2) * self.m + np.arange(self.n * self.m)

    def pack(self, q_nodes, alpha, scale=1.0):
        """Decision vector from node positions (n, m) and accelerations (n, m)."""
        parts = [np.asarray(q_nodes)[1:-1].ravel(order="F"), np.asarray(alpha).ravel(order="F")]
        if self.free_time:
            parts.append([scale])
        return np.concatenate(parts)

    def unpack(self, x):
        """(interior positions (n-2, m), accelerations (n, m), scale) from a solution."""
        x = np.asarray(x, dtype=float).ravel()
        k = (self.n - 2) * self.m
        q_inner = x[:k].reshape((self.n - 2, self.m), order="F")
        alpha = x[k:k + self.n * self.m].reshape((self.n, self.m), order="F")
        scale = float(x[-1]) if self.free_time else 1.0
        return q_inner, alpha, scale

    # -- expressions ---------------------------------------------------------------------
    def linear(self, Wq, Wa):
        """``Wq q + Wa alpha`` for numeric matrices (N, n): an SX (N, m)."""
        return ca.mtimes(_dm(Wq), self.q) + ca.mtimes(_dm(Wa), self.alpha)

    def at(self, instants, nu=0):
        """The ``nu``-th derivative at ``instants`` of the reference grid, in real units:
        SX (N, m). With a free duration, time derivatives are divided by scale^nu."""
        Wq, Wa = evaluation_matrices(self.t, instants, nu)
        expr = self.linear(Wq, Wa)
        return expr if nu == 0 or not self.free_time else expr / self.scale**nu

    def stiffness(self):
        """``K`` of eq. (8) as a sparse (n, n) matrix."""
        ab = stiffness_banded(self.h)
        return sp.diags([ab[1], ab[0, 1:], ab[0, 1:]], [0, 1, -1], shape=(self.n, self.n))

    def rhs(self):
        """``B`` of eq. (10), SX (n, m): ``B = -E q + (-v_1, 0, ..., 0, v_n)``, eqs. (15)-(18).

        End velocities are on the reference grid (real velocity times scale).
        """
        n, w = self.n, 1.0 / self.h
        E = sp.diags([np.r_[w, 0] + np.r_[0, w], -w, -w], [0, 1, -1], shape=(n, n))
        bv = ca.vertcat(-self.v_start * self.scale, self.kind.zeros(n - 2, self.m),
                        self.v_end * self.scale)
        return bv - ca.mtimes(_dm(E), self.q)

    def spline_relations(self):
        """``K alpha - B`` of eqs. (7)-(10), SX (n, m); zero on a valid spline."""
        return ca.mtimes(_dm(self.stiffness()), self.alpha) - self.rhs()

    def jerk_integrals(self):
        """The exact global jerk of eq. (12) for each joint, SX (1, m), in real units."""
        d = self.alpha[1:, :] - self.alpha[:-1, :]
        w = _dm(np.diag(1.0 / self.h))
        J = ca.sum1(d * ca.mtimes(w, d))
        return J if not self.free_time else J / self.scale**5

    def jerks(self):
        """Constant jerk of each interval (reference grid), SX (n-1, m)."""
        w = _dm(sp.diags(1.0 / self.h))
        return ca.mtimes(w, self.alpha[1:, :] - self.alpha[:-1, :])

    def velocity_control_points(self):
        """Bernstein coefficients of the velocity, SX (2n-1, m) on the reference grid.

        On each interval the velocity is a quadratic with Bernstein coefficients
        ``v_i``, ``v_i + h_i alpha_i / 2``, ``v_{i+1}``; by the convex-hull property,
        bounding these bounds the velocity for all t. The node values come first (n
        rows), then the interval midpoints (n-1 rows).
        """
        t, h = self.t, self.h
        Wq_n, Wa_n = evaluation_matrices(t, t, 1)
        Wq_s, Wa_s = evaluation_matrices(t, t[:-1], 1)
        n = self.n
        mid_a = Wa_s + sp.csc_matrix((h / 2, (np.arange(n - 1), np.arange(n - 1))),
                                     shape=(n - 1, n))
        return self.linear(sp.vstack([Wq_n, Wq_s]), sp.vstack([Wa_n, mid_a]))

    def position_control_points(self):
        """The inner Bernstein coefficients of the position, SX (2(n-1), m).

        The cubic on interval i has coefficients ``q_i``, ``q_i + h v_i / 3``,
        ``q_{i+1} - h v_{i+1} / 3``, ``q_{i+1}``; with the nodes bounded too, the
        position stays within bounds for all t.
        """
        t, h = self.t, self.h
        n = self.n
        idx = np.arange(n - 1)
        Wq_s, Wa_s = evaluation_matrices(t, t[:-1], 1)  # v at interval starts
        Wq_e, Wa_e = _left_limit_velocity(t)  # v at interval ends, from the same cubic
        sel0 = sp.csc_matrix((np.ones(n - 1), (idx, idx)), shape=(n - 1, n))
        sel1 = sp.csc_matrix((np.ones(n - 1), (idx, idx + 1)), shape=(n - 1, n))
        H3 = sp.diags(h / 3.0)
        P1q, P1a = sel0 + H3 @ Wq_s, H3 @ Wa_s
        P2q, P2a = sel1 - H3 @ Wq_e, -(H3 @ Wa_e)
        return self.linear(sp.vstack([P1q, P2q]), sp.vstack([P1a, P2a]))


def _left_limit_velocity(t):
    """Velocity at the right end of each interval from that interval's cubic."""
    n = t.size
    h = np.diff(t)
    i = np.arange(n - 1)
    rows = np.r_[i, i]
    Wq = sp.csc_matrix((np.r_[-1.0 / h, 1.0 / h], (rows, np.r_[i, i + 1])), shape=(n - 1, n))
    Wa = sp.csc_matrix((np.r_[h / 6.0, h / 3.0], (rows, np.r_[i, i + 1])), shape=(n - 1, n))
    return Wq, Wa
