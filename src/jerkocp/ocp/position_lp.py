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


def _rows(h, s, order):
    """The rows (K, 4) that evaluate ``order``-th derivatives of ``c0 + c1 s + c2 s^2 +
    c3 s^3`` at local times ``s`` (K,)."""
    s = np.asarray(s, dtype=float)
    one, zero = np.ones_like(s), np.zeros_like(s)
    return [np.stack([one, s, s * s, s**3], axis=-1),
            np.stack([zero, one, 2 * s, 3 * s * s], axis=-1),
            np.stack([zero, zero, 2 * one, 6 * s], axis=-1)][order]


def least_position_excess(u, q0, q1, a_start_zero, a_end_zero, via_u, via_q, lo, hi,
                          samples=SAMPLES):
    """The least ``e`` such that a C2 cubic spline on the grid ``u`` (increasing, any
    unit), at rest at both ends, with zero end accelerations where asked and through
    ``via_q`` at ``via_u``, stays within ``[lo - e, hi + e]`` at ``samples`` instants
    per interval (one joint; ``lo`` or ``hi`` may be infinite). ``e <= 0``: such a
    spline may exist."""
    u = np.asarray(u, dtype=float)
    n = u.size - 1
    h = np.diff(u)
    nv = 4 * n + 1  # the coefficients of every interval, then e

    def place(i, block):
        out = np.zeros((np.atleast_2d(block).shape[0], nv))
        out[:, 4 * i:4 * i + 4] = block
        return out

    eq, rhs = [], []
    for i in range(n - 1):  # C2 joins
        for k in range(3):
            eq.append(place(i, _rows(h[i], [h[i]], k)) - place(i + 1, _rows(0.0, [0.0], k)))
            rhs.append([0.0])
    ends = [(0, 0.0, 0, q0), (0, 0.0, 1, 0.0), (n - 1, h[-1], 0, q1), (n - 1, h[-1], 1, 0.0)]
    if a_start_zero:
        ends.append((0, 0.0, 2, 0.0))
    if a_end_zero:
        ends.append((n - 1, h[-1], 2, 0.0))
    for i, s, k, value in ends:
        eq.append(place(i, _rows(h[i], [s], k)))
        rhs.append([value])
    for tv, qv in zip(via_u, via_q, strict=True):
        i = min(int(np.searchsorted(u, tv, side="right")) - 1, n - 1)
        eq.append(place(i, _rows(h[i], [tv - u[i]], 0)))
        rhs.append([qv])
    ub, bound = [], []
    for i in range(n):
        rows = place(i, _rows(h[i], np.linspace(0.0, h[i], samples + 1), 0))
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
    if res.status != 0:  # (the equalities alone cannot be inconsistent here)
        return -np.inf
    return float(res.x[-1])
