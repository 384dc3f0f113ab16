"""A proof that no duration makes a fixed grid's positions fit their limits.

At rest at both ends (end accelerations zero or free), the positions of the cubic
splines on a grid do not change when the grid is scaled uniformly: through its via
points, a spline of the grid's shape either fits the position limits at some duration
or at none. Sampling the limits relaxes them, so a linear program over the splines'
coefficients whose least excess over the sampled limits is positive proves that no
duration will do, in milliseconds, where Ipopt's proof of infeasibility of the
minimum-time problem takes seconds (and had "converged" at 1e9 s on such a case).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

__all__ = ["least_position_excess", "SAMPLES", "MAX_INTERVALS"]

#: instants per interval at which the program samples the position limits
SAMPLES = 64

#: the program is set up for grids of at most this many intervals (on finer grids the
#: hulls are close and the solver's own verdict comes quickly)
MAX_INTERVALS = 32


def _rows(tau, order):
    """The rows (K, 4) that evaluate the ``order``-th derivative, times ``h^order``, of
    an interval's cubic ``d0 + d1 tau + d2 tau^2 + d3 tau^3`` in its own time ``tau =
    (t - t_i) / h`` at ``tau`` (K,) (a basis on [0, 1] keeps the program well scaled:
    on 22 intervals of 1/22 the powers of ``t - t_i`` had made HiGHS fail)."""
    tau = np.asarray(tau, dtype=float)
    one, zero = np.ones_like(tau), np.zeros_like(tau)
    return [np.stack([one, tau, tau * tau, tau**3], axis=-1),
            np.stack([zero, one, 2 * tau, 3 * tau * tau], axis=-1),
            np.stack([zero, zero, 2 * one, 6 * tau], axis=-1)][order]


def least_position_excess(u, q0, q1, a_start_zero, a_end_zero, via_u, via_q, lo, hi,
                          samples=SAMPLES):
    """The least ``e`` such that a C2 cubic spline on the grid ``u`` (increasing, any
    unit), at rest at both ends, with zero end accelerations where asked and through
    ``via_q`` at ``via_u``, stays within ``[lo - e, hi + e]`` at ``samples`` instants
    per interval (one joint; ``lo`` or ``hi`` may be infinite). ``e <= 0``: such a
    spline may exist; ``-inf`` also when HiGHS finds no answer (no proof)."""
    # about the start and in units of the positions' own size
    finite = [abs(x - q0) for x in (q1, lo, hi, *np.ravel(via_q)) if np.isfinite(x)]
    unit = max(finite + [0.0]) or 1.0
    q1, lo, hi = (q1 - q0) / unit, (lo - q0) / unit, (hi - q0) / unit
    via_q = (np.asarray(via_q, dtype=float) - q0) / unit
    u = np.asarray(u, dtype=float)
    t0, span = u[0], u[-1] - u[0]
    u = (u - t0) / span
    via_u = (np.asarray(via_u, dtype=float).ravel() - t0) / span
    n = u.size - 1
    h = np.diff(u)
    nv = 4 * n + 1  # the coefficients of every interval, then e

    def place(i, block):
        out = np.zeros((np.atleast_2d(block).shape[0], nv))
        out[:, 4 * i:4 * i + 4] = block
        return out

    eq, rhs = [], []
    for i in range(n - 1):  # C2 joins, the k-th derivatives times h_i^k
        for k in range(3):
            eq.append(place(i, _rows([1.0], k))
                      - (h[i] / h[i + 1]) ** k * place(i + 1, _rows([0.0], k)))
            rhs.append([0.0])
    ends = [(0, 0.0, 0, 0.0), (0, 0.0, 1, 0.0), (n - 1, 1.0, 0, q1), (n - 1, 1.0, 1, 0.0)]
    if a_start_zero:
        ends.append((0, 0.0, 2, 0.0))
    if a_end_zero:
        ends.append((n - 1, 1.0, 2, 0.0))
    for i, tau, k, value in ends:
        eq.append(place(i, _rows([tau], k)))
        rhs.append([value])
    for tv, qv in zip(via_u, via_q, strict=True):
        i = min(int(np.searchsorted(u, tv, side="right")) - 1, n - 1)
        eq.append(place(i, _rows([(tv - u[i]) / h[i]], 0)))
        rhs.append([qv])
    ub, bound = [], []
    for i in range(n):
        rows = place(i, _rows(np.linspace(0.0, 1.0, samples + 1), 0))
        rows[:, -1] = -1.0
        if np.isfinite(hi):
            ub.append(rows)
            bound.append(np.full(rows.shape[0], hi))
        if np.isfinite(lo):
            low = -rows
            low[:, -1] = -1.0
            ub.append(low)
            bound.append(np.full(rows.shape[0], -lo))
    if not ub:
        return -np.inf
    cost = np.zeros(nv)
    cost[-1] = 1.0
    res = linprog(cost, A_ub=np.vstack(ub), b_ub=np.concatenate(bound),
                  A_eq=np.vstack(eq), b_eq=np.concatenate(rhs),
                  bounds=[(None, None)] * nv, method="highs")
    # HiGHS failed, or the equalities contradict each other (two via points at one
    # instant): no proof either way
    if res.status != 0:
        return -np.inf
    return float(res.x[-1]) * unit
