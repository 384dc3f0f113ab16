"""Timing through given waypoints on the shared transcription with free interval
durations: :class:`TimeJerkProblem` (Gasparetto and Zanotto's setting, ``min k_T T + k_J
sum J``) and :func:`time_optimal` (the shortest motion, then the smoothest within a
slack).

Between consecutive waypoints the spline has ``subdivisions`` intervals whose inner node
positions are free: the path between waypoints is the planner's to choose. Limits hold
in continuous time as in :class:`~jerkocp.JerkProblem`; torques are enforced at sample
instants and their true peaks checked.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .. import _budget
from .._spline import ClampedCubicSpline
from .._threads import single_blas_thread
from .._validation import (
    MAX_VALUE,
    as_array,
    as_count,
    as_flag,
    as_joint_values,
    as_positive,
    as_times,
)
from ..dynamics import robot_joints
from .check import Evaluation
from .constraints import Precheck
from .formulation import (
    MIN_SCALE,
    Formulation,
    Scaling,
    beyond_rounding,
    end_acceleration_rounding,
    scale_positions,
)
from .solve import deprecated_settings, solve_checked, split_settings
from .solvers import RETRIES, SolverSpec
from .transcription import FREE, Transcription

__all__ = ["TimeJerkProblem", "WaypointProblem", "spline_through"]


def as_waypoints(waypoints, robot):
    """Validated waypoints ``(q (n, m), scalar)``."""
    q = as_array(waypoints, "waypoints")
    if q.ndim not in (1, 2) or q.shape[0] < 2 or (q.ndim == 2 and q.shape[1] == 0):
        raise ValueError(f"`waypoints` must have shape (n,) or (n, n_dof) with n >= 2, "
                         f"got {q.shape}.")
    if not np.all(np.isfinite(q)):
        raise ValueError("`waypoints` must contain only finite values.")
    q2 = q[:, None] if q.ndim == 1 else q
    if np.abs(q2).max() > MAX_VALUE:
        raise ValueError(f"`waypoints` holds {float(np.abs(q2).max()):g}, beyond {MAX_VALUE:g} "
                         "in magnitude: the jerk integral (its square) would overflow.")
    span = float((q2.max(axis=0) - q2.min(axis=0)).max())
    if 0.0 < span < 2 * MIN_SCALE:
        raise ValueError(f"`waypoints` spans {span:g} at most, below {2 * MIN_SCALE:g}: "
                         "the jerk integral (its square over a time to the fifth) would "
                         "underflow and the timing lose its scale.")
    rm = robot_joints(robot)
    if rm is not None and rm != q2.shape[1]:
        raise ValueError(f"`robot` has {rm} joints but `waypoints` has {q2.shape[1]}.")
    return q2.astype(float), q.ndim == 1


def _tridiagonal(d0, d1):
    """(rows, cols, values) of the symmetric tridiagonal matrix with diagonal ``d0`` and
    off-diagonal ``d1``."""
    n = d0.size
    i = np.arange(n)
    k = np.arange(n - 1)
    cat = np.concatenate  # (np.r_ costs more than these small solves at their sizes)
    return cat((i, k, k + 1)), cat((i, k + 1, k)), cat((d0, d1, d1))


def _overdetermined(n, fixed, accelerations):
    """Whether fixed node values and end accelerations (``None``: free) exceed the
    freedom of the spline through them, its ``n`` node values."""
    return len(fixed) + sum(a is not None for a in accelerations) > n


def _through_kkt(t, fixed, a_start, a_end):
    """The KKT matrix of :func:`spline_through`'s problem, factorised, and the nodes
    whose accelerations are fixed; ``None`` when it is singular (over-determined).

    Unknowns ``(q, alpha)`` (n each), then the multipliers of ``K alpha + E q = b_v``
    (n), of the fixed positions and of the fixed accelerations; assembled as one COO
    matrix (the first guess evaluates it a few tens of times)."""
    n = t.size
    h = np.diff(t)
    inv = 1.0 / h
    zero = np.zeros(1)
    e0 = np.concatenate((inv, zero)) + np.concatenate((zero, inv))  # E = D^T diag(1/h) D
    k0 = np.concatenate((h / 3, zero)) + np.concatenate((zero, h / 3))  # eq. (7)'s K
    er, ec, ev = _tridiagonal(e0, -inv)
    kr, kc, kv = _tridiagonal(k0, h / 6)
    acc = [(i, a) for i, a in ((0, a_start), (n - 1, a_end)) if a is not None]
    nf, na = fixed.size, len(acc)
    if _overdetermined(n, fixed, (a_start, a_end)):  # by count, which a near-singular
        return None  # factorisation need not notice
    c0 = 2 * n  # first constraint row
    rows = [n + er, c0 + er, c0 + kr,
            c0 + n + np.arange(nf), c0 + n + nf + np.arange(na)]
    cols = [n + ec, ec, n + kc, fixed, n + np.array([i for i, _ in acc], dtype=int)]
    vals = [2 * ev, ev, kv, np.ones(nf), np.ones(na)]
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    v = np.concatenate(vals)
    size = c0 + n + nf + na
    lower = r >= c0  # the constraint rows, mirrored above the diagonal
    kkt = sp.csc_matrix((np.concatenate((v, v[lower])), (np.concatenate((r, c[lower])),
                                                         np.concatenate((c, r[lower])))),
                        shape=(size, size))
    try:
        return spla.splu(kkt), acc
    except RuntimeError:  # singular: over-determined
        return None


def _through_solutions(t, fixed, q_fixed, v_start, v_end, a_start, a_end, got=None):
    """Per joint, the KKT solution ``(q, alpha, multipliers)`` of the jerk-optimal spline
    through ``q_fixed`` at ``fixed`` (see :func:`spline_through`; ``got``: its
    :func:`_through_kkt`, if at hand); ``None`` when the conditions over-determine the
    grid."""
    fixed = np.asarray(fixed)
    if got is None:
        got = _through_kkt(t, fixed, a_start, a_end)
    if got is None:
        return None
    lu, acc = got
    n = t.size
    out = []
    for j in range(q_fixed.shape[1]):
        bv = np.zeros(n)  # the velocity terms of B, eq. (10)
        bv[0], bv[-1] = -v_start[j], v_end[j]
        rhs = np.concatenate((np.zeros(2 * n), bv, q_fixed[:, j],
                              np.array([a[j] for _, a in acc], dtype=float)))
        z = lu.solve(rhs)
        if not np.all(np.isfinite(z)):
            return None
        out.append((z[:n], z[n:2 * n], z[2 * n:3 * n]))
    return out


def spline_through(t, fixed, q_fixed, v_start, v_end, a_start=None, a_end=None):
    """The jerk-optimal spline on grid ``t`` through ``q_fixed`` (K, m) at the nodes
    ``fixed`` (both ends among them), the other nodes free: one sparse KKT solve of
    ``min alpha^T E alpha`` s.t. ``K alpha = B(q)`` (eqs. 7-13). ``None`` when the
    conditions over-determine the grid."""
    sols = _through_solutions(t, fixed, q_fixed, v_start, v_end, a_start, a_end)
    if sols is None:
        return None
    q = np.stack([z[0] for z in sols], axis=1)
    return ClampedCubicSpline(t, q, v_start, v_end)


def jerk_through(t, fixed, q_fixed, v_start, v_end, a_start=None, a_end=None):
    """The jerk integral of :func:`spline_through`'s spline, summed over joints, and its
    gradient with respect to the interval durations ``diff(t)``; ``None`` when the
    conditions over-determine the grid.

    By the envelope theorem the gradient is the durations' partial derivative of the
    Lagrangian ``alpha^T E alpha + lambda^T (K alpha + E q - b)`` at the optimum: with
    ``h``, ``dq``, ``dalpha`` and ``dlambda`` per interval,
    ``-(dalpha^2 + dlambda dq) / h^2 + (lambda_k (2 alpha_k + alpha_k+1)
    + lambda_k+1 (alpha_k + 2 alpha_k+1)) / 6``.
    """
    sols = _through_solutions(t, fixed, q_fixed, v_start, v_end, a_start, a_end)
    if sols is None:
        return None
    h = np.diff(t)
    J, g = 0.0, np.zeros(h.size)
    for q, al, lam in sols:
        dal, dq, dl = np.diff(al), np.diff(q), np.diff(lam)
        J += float(np.sum(dal**2 / h))
        g += ((-dal**2 - dl * dq) / h**2 + lam[:-1] * (2 * al[:-1] + al[1:]) / 6
              + lam[1:] * (al[:-1] + 2 * al[1:]) / 6)
    return J, g


def _bil_e(u, w, h):
    """``u^T (dE/dh_k) w`` for every interval ``k`` (``E = D^T diag(1/h) D``)."""
    return -np.diff(u) * np.diff(w) / h**2


def _bil_k(u, w):
    """``u^T (dK/dh_k) w`` for every interval ``k`` (eq. 7's tridiagonal ``K``)."""
    return u[:-1] * (w[:-1] / 3 + w[1:] / 6) + u[1:] * (w[:-1] / 6 + w[1:] / 3)


def acceleration_through(t, fixed, q_fixed, v_start, v_end, node):
    """The acceleration at ``node`` of :func:`spline_through`'s spline (end
    accelerations free), per joint, and its gradient with respect to the interval
    durations, ``(m, n-1)``; ``None`` when the conditions over-determine the grid.

    With ``M z = r`` the KKT system (``r`` free of the durations), ``dz/dh_k = -M^-1
    (dM/dh_k) z``, so the gradient of ``alpha_node = e^T z`` is ``-y^T (dM/dh_k) z`` with
    ``y = M^-1 e`` (``M`` is symmetric): one more solve, shared by the joints."""
    fixed = np.asarray(fixed)
    got = _through_kkt(t, fixed, None, None)
    sols = None if got is None else _through_solutions(t, fixed, q_fixed, v_start, v_end,
                                                      None, None, got)
    if sols is None:
        return None
    lu, _ = got
    n = t.size
    h = np.diff(t)
    e = np.zeros(lu.shape[0])
    e[n + node] = 1.0
    y = lu.solve(e)
    yq, ya, yl = y[:n], y[n:2 * n], y[2 * n:3 * n]
    vals, grads = [], []
    for q, al, lam in sols:
        vals.append(al[node])
        grads.append(-(2 * _bil_e(ya, al, h) + _bil_e(yl, q, h) + _bil_k(yl, al)
                       + _bil_e(yq, lam, h) + _bil_k(ya, lam)))
    return np.array(vals), np.array(grads)


#: restarts of the first guess's search for durations that give fixed end
#: accelerations, and the most segments for which they are made (each search on 100
#: segments takes seconds)
ENDS_RESTARTS = 5
ENDS_RESTART_SEGMENTS = 30


LAZY_NEAR = 0.9  # a first guess this near a lazily bounded limit bounds every interval
#: the most intervals per segment whose inner positions the NLP leaves out of its
#: variables (:meth:`WaypointProblem._hidden_layout`): each such position is a sum of
#: the steps from its segment's first node, and over longer runs Ipopt lost its way
#: (a helper's fuzz: at 5 intervals per segment, iteration limits where the full
#: layout took about 400 iterations)
MAX_HIDDEN_RUN = 4
#: how far from a position limit (a fraction of the joint's range) every waypoint lies
#: for the NLP to leave the positions inside segments out of its variables
HIDDEN_POSITION_MARGIN = 0.1
#: the Ipopt iterations a solve on that smaller NLP gets before the full layout takes
#: over (well-posed problems take 20-60; in a helper's fuzz a few hard ones wandered
#: for hundreds, one failing only after 3000 iterations and 200 s, where the full
#: layout gave up in 24 s)
HIDDEN_MAX_ITER = 200


class WaypointProblem(Formulation):
    """What the waypoint problems share: waypoints (fixed node positions) with
    ``subdivisions`` free intervals between them, free interval durations, end states,
    the first guess and the scaling."""

    timing = FREE
    lazy_hull = True
    default_subdivisions = 1

    def _init_waypoints(self, waypoints, v_start, v_end, a_start, a_end, limits, robot,
                        subdivisions, initial_times):
        q2, self._scalar = as_waypoints(waypoints, robot)
        nw, m = q2.shape
        jd = as_joint_values(m, "`waypoints`", v_start=v_start, v_end=v_end,
                             a_start=a_start, a_end=a_end)
        self.waypoints = q2
        self.n_dof = self.m = m
        self._v = jd.values
        if subdivisions is None:
            subdivisions = self.default_subdivisions
        self.subdivisions = as_count(subdivisions, "subdivisions", 1)
        self.n = (nw - 1) * self.subdivisions + 1
        _budget.check(self.n, m, "nlp node",
                      f"{nw} waypoints with `subdivisions={self.subdivisions}` make "
                      f"{_budget.format_count(self.n)} nodes of {m} joint(s) for the NLP")
        self._init_common(limits, robot, m)
        self._t0, self._h0 = self._initial(initial_times, nw)
        fixed_acc = sum(self._v[k] is not None for k in ("a_start", "a_end"))
        free = (nw - 1) + (self.n - nw)
        if fixed_acc > free:
            raise ValueError(f"{nw} waypoints with `subdivisions={self.subdivisions}` leave "
                             f"{free} free variables for {fixed_acc} fixed end accelerations; "
                             "raise `subdivisions`.")
        moves = bool(np.any(q2 != q2[0]))
        still = not (np.any(self._v["v_start"]) or np.any(self._v["v_end"]))
        accs = [self._v["a_start"], self._v["a_end"]]
        if (self.n - 1 <= 2 and moves and still
                and all(a is not None and not np.any(a) for a in accs)):
            raise ValueError(
                f"{nw} waypoints with `subdivisions={self.subdivisions}` give "
                f"{self.n - 1} spline interval(s): at rest with zero accelerations at "
                "both ends a move needs at least 3 (the jerk profile +j, -j, +j); raise "
                "`subdivisions`, or free `a_start` / `a_end`.")
        if not moves and still and all(a is None or not np.any(a) for a in accs):
            raise ValueError("`waypoints` are all equal and the ends are at rest: there is "
                             "no motion to time (the shortest takes no time).")
        self._guess_cache = self._start_cache = self._guess_spline = None

    @property
    def default_hull_splits(self):
        return max(1, math.ceil(4 / self.subdivisions))

    def _initial(self, initial_times, nw):
        if initial_times is not None:
            t = as_times(initial_times, "initial_times")
            if t.size != nw:
                raise ValueError(f"`initial_times` has {t.size} entries for {nw} waypoints.")
            return float(t[0]), np.diff(t)
        return 0.0, None

    # ------------------------------------------------------------------ the first guess
    def _segment_needs(self):
        """Per-segment durations each limit needs on its own (rest to rest), a shape for
        the first guess."""
        dq = np.abs(np.diff(self.waypoints, axis=0))
        need = [np.full(dq.shape[0], 1e-3)]
        for kind in self.kinds:
            if kind.order in (1, 2, 3):
                lim = kind.limit
                ok = np.isfinite(lim)
                if not np.any(ok):
                    continue
                x = dq[:, ok] / lim[ok]
                need.append({1: 1.5 * x, 2: np.sqrt(6 * x), 3: np.cbrt(32 * x)}[kind.order]
                            .max(axis=1))
        h = np.max(np.vstack(need), axis=0)
        if len(need) == 1:  # no kinematic limit: one second per radian, at least
            h = np.maximum(dq.max(axis=1), 1e-3)
        # a segment between equal (or nearly equal) waypoints still has to turn the
        # motion round: at least a fifth of a typical segment, not a vanishing one
        return np.maximum(h, 0.2 * np.median(h))

    def _grid(self, h):
        """Node times from segment durations (subdivided evenly)."""
        k = self.subdivisions
        tw = self._t0 + np.concatenate((np.zeros(1), np.cumsum(h)))
        frac = np.arange(k) / k
        return np.concatenate(((tw[:-1, None] + h[:, None] * frac).ravel(), tw[-1:]))

    def _through(self, h):
        """The jerk-optimal spline through the waypoints with segment durations ``h``."""
        t = self._grid(h)
        k = self.subdivisions
        v = self._v
        s = spline_through(t, np.arange(0, self.n, k), self.waypoints, v["v_start"],
                           v["v_end"], v["a_start"], v["a_end"])
        if s is None:
            s = spline_through(t, np.arange(0, self.n, k), self.waypoints, v["v_start"],
                               v["v_end"])
        return s

    def _balanced(self, h, time_weight, jerk_weight):
        """Segment durations that minimise ``time_weight T + jerk_weight J`` of the
        jerk-optimal spline through the waypoints, limits aside, from ``h``: L-BFGS on
        the logarithms of the durations with the exact gradient of :func:`jerk_through`
        (one sparse solve per evaluation). The first guess's shape: each segment gets
        the share of the time its jerk asks for, where a guess from the moves alone
        (or the limits alone) can be off by orders of magnitude between segments and
        send Ipopt's first steps far away. ``h`` itself when the conditions
        over-determine the grid."""
        import scipy.optimize as so

        k = self.subdivisions
        v = self._v
        fixed = np.arange(0, self.n, k)
        acc = (v["a_start"], v["a_end"])
        ends = []  # fixed end accelerations the spline through the waypoints cannot take
        if _overdetermined(self.n, fixed, acc):
            ends = [(node, a) for node, a in ((0, acc[0]), (self.n - 1, acc[1]))
                    if a is not None]
            acc = (None, None)
        scale = None

        def f(x):
            H = np.exp(x)
            got = jerk_through(self._grid(H), fixed, self.waypoints, v["v_start"],
                               v["v_end"], *acc)
            if got is None:
                return np.inf, np.zeros_like(x)
            J, g = got
            F = time_weight * H.sum() + jerk_weight * J
            dF = time_weight + jerk_weight * g.reshape(-1, k).sum(axis=1) / k
            return F / scale, H * dF / scale

        x0 = np.log(h)
        scale = 1.0
        F0 = f(x0)[0]
        if not np.isfinite(F0) or F0 <= 0:
            return h
        scale = F0
        with single_blas_thread():
            res = so.minimize(f, x0, jac=True, method="L-BFGS-B",
                              bounds=[(x - 10.0, x + 10.0) for x in x0],
                              options={"maxiter": 200, "ftol": 1e-12, "gtol": 1e-9})
        if not (np.isfinite(res.fun) and res.fun <= 1.0):
            return h
        if ends:
            met = self._meeting_ends(f, res.x, fixed, ends)
            if met is not None:  # durations that give the end accelerations: kept as
                return met  # they are, a floor would break the equality
        # a segment the optimum would collapse (between equal waypoints) keeps a
        # twentieth of a typical one: Ipopt starts badly from a vanishing interval
        H = np.exp(res.x)
        return np.maximum(H, 0.05 * np.median(H))

    def _meeting_ends(self, f, x0, fixed, ends):
        """With end accelerations fixed where every node is a waypoint, the spline
        through them has its end accelerations set by the durations: the balanced
        durations that also give those accelerations, or ``None`` when none are found.
        The start then meets them, where otherwise Ipopt began far from its constraints
        and reported feasible problems infeasible.

        SLSQP on the log-durations, the gradient by :func:`acceleration_through`. The
        equality is nonconvex in the durations: the search starts from the balanced
        durations ``x0``, then (few segments: each search is cheap) from seeded
        log-normal perturbations of them, and the first that meets it is taken."""
        import scipy.optimize as so

        k = self.subdivisions
        v = self._v
        want = np.concatenate([a for _, a in ends])
        first = self._through(np.exp(x0))
        unit = max(float(np.abs(first(first.x, 2)).max()), float(np.abs(want).max()),
                   1e-300)
        memo = {}

        def g(x):  # residuals and their Jacobian, once per point (SLSQP asks for both)
            key = x.tobytes()
            if key not in memo:
                memo.clear()
                memo[key] = residuals(np.exp(x))
            return memo[key]

        def residuals(H):
            out, jac = [], []
            for node, a in ends:
                got = acceleration_through(self._grid(H), fixed, self.waypoints,
                                           v["v_start"], v["v_end"], node)
                if got is None:
                    return np.full(want.size, np.inf), np.zeros((want.size, H.size))
                val, grad = got
                out.append((val - a) / unit)
                jac.append(H * grad.reshape(grad.shape[0], -1, k).sum(axis=2) / k / unit)
            return np.concatenate(out), np.vstack(jac)

        cons = [{"type": "eq", "fun": lambda x: g(x)[0], "jac": lambda x: g(x)[1]}]
        rng = np.random.default_rng(0)
        tries = 1 + (ENDS_RESTARTS if x0.size <= ENDS_RESTART_SEGMENTS else 0)
        for attempt in range(tries):
            start = x0 + (rng.normal(size=x0.size) if attempt else 0.0)
            with np.errstate(all="ignore"), single_blas_thread():
                res = so.minimize(f, start, jac=True, method="SLSQP", constraints=cons,
                                  bounds=[(x - 10.0, x + 10.0) for x in start],
                                  options={"maxiter": 40, "ftol": 1e-14})
            # met, and not by durations the objective finds absurd (ten times the
            # value at the start, or at the search's bounds: a start Ipopt cannot
            # even make consistent)
            if (np.isfinite(res.fun) and res.fun <= 10.0 * f(start)[0]
                    and np.all(np.abs(res.x - start) < 9.9)
                    and np.all(np.abs(g(res.x)[0]) <= 1e-10)):
                return np.exp(res.x)
        return None

    def _segment_ratios(self, s):
        """Per segment: the uniform slow-down (> 1) or speed-up (< 1) that would bring the
        segment's worst kinematic limit to exactly its bound."""
        ev = Evaluation(s)
        k = self.subdivisions
        nseg = self.waypoints.shape[0] - 1
        lam = np.zeros(nseg)
        for kind in self.kinds:
            if kind.order not in (1, 2, 3):
                continue
            lim = kind.limit
            if kind.order == 1:
                nodes = np.abs(ev.node_values(1))
                inner = np.nan_to_num(np.abs(ev.interior_extrema_velocity()))
                per = np.maximum(np.maximum(nodes[:-1], nodes[1:]), inner)
            elif kind.order == 2:
                nodes = np.abs(ev.node_values(2))
                per = np.maximum(nodes[:-1], nodes[1:])
            else:
                per = np.abs(ev.jerks())
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.where(np.isfinite(lim), per / lim, 0.0).max(axis=1)
            lam = np.maximum(lam, r.reshape(nseg, k).max(axis=1) ** (1.0 / kind.order))
        return lam

    def _stretched(self, h, f=None):
        """``h`` slowed down uniformly until the guess meets the kinematic limits."""
        for _ in range(4):
            lam = self._segment_ratios(self._through(h))
            worst = float(lam.max()) if lam.size else 0.0
            if worst <= 1.0:
                break
            h = h * worst * 1.001
        return h

    def initial_refinement(self, settings):
        """The velocity hulls of every interval when the first guess comes near the
        velocity limit (:data:`LAZY_NEAR` of it, anywhere between nodes), else of none
        (and the position hulls of none: the rounds add them where exceeded). Where
        the velocity limit binds, bounding only the intervals the check finds exceeded
        chases the peak round after round, as the durations move it to intervals not
        yet bounded: on 80 random waypoint problems (benchmarks/robustness.py), 6
        still exceeded it by 22-147 % after four rounds, and all 80 took 3x the time of
        bounding every interval from the start, which solved them all. Where it does
        not bind (the benchmark's UR5 paths: their guesses stay below 0.58 of the
        velocity limit), the lazy rows keep the NLP small: 0.9 s against 1.4 s through
        101 waypoints. With ``max_refinements=0`` (no round after
        the first solve) every interval's hulls are bounded from the start."""
        ref = super().initial_refinement(settings)
        if not ref.hull:
            return ref
        hidden = self._hidden_nodes()
        if settings.max_refinements == 0:  # no round after this solve: bound them all
            hull = {k: np.arange(self.n - 1) for k in ref.hull}
            nodes = {k.name: hidden for k in self.kinds
                     if k.name in ref.hull and k.order == 0 and hidden.size}
            return dataclasses.replace(ref, hull=hull, nodes=nodes)
        ev = Evaluation(self._guess(settings, None))
        hull, nodes = dict(ref.hull), dict(ref.nodes)
        for kind in self.kinds:
            if kind.name in hull and kind.order == 1:
                near = kind.violating_intervals(ev, LAZY_NEAR - 1.0)
                if near is not None and near.size:
                    hull[kind.name] = np.arange(self.n - 1)
            elif kind.name in hull and kind.order == 0 and hidden.size:
                # the hidden positions that start within a tenth of the range of a
                # limit are bounded from the start, the others once found exceeded
                near = kind.violating_nodes(ev, LAZY_NEAR - 1.0)
                nodes[kind.name] = np.intersect1d(near, hidden)
        return dataclasses.replace(ref, hull=hull, nodes=nodes)

    def restart(self, built, numbers, x, chk):
        """The last result slowed down uniformly until the limits it exceeded hold, with a
        margin for the conservativeness of the hull rows being added (velocity, jerk and
        acceleration fall as the 1st, 2nd and 3rd power of the slow-down): a feasible
        start, from which the refined problem converges where an infeasible one may not."""
        lam = 1.0
        for kind in self.kinds:
            if kind.order in (1, 2, 3):
                for key in kind.keys:
                    ratio = chk.ratios.get(key, 0.0)
                    if ratio > 1.0:
                        lam = max(lam, (1.05 * ratio) ** (1.0 / kind.order))
        if lam == 1.0:
            return x
        tr = built.tr
        out = np.array(x, dtype=float)
        for what, power in (("v", 1), ("a", 2), ("u", 3)):
            idx = tr.index(what).ravel()
            out[idx] = out[idx] / lam**power
        out[tr.index("d")] *= lam
        # the fixed end values stay where they are (at rest they are unchanged anyway)
        lbx, ubx = numbers.inputs["lbx"], numbers.inputs["ubx"]
        fixed = lbx == ubx
        out[fixed] = lbx[fixed]
        return out

    # ------------------------------------------------------------------ Formulation hooks
    def _new_transcription(self, hull_splits):
        if self._hidden_layout():
            return Transcription(self.n, self.m, FREE, None, hull_splits,
                                 inner=self.subdivisions, tied=self._tied)
        return super()._new_transcription(hull_splits)

    #: whether the positions inside each segment may be left out of the NLP's variables
    #: (:meth:`_hidden_layout`), and whether the intervals of a segment then share one
    #: duration variable (``time_optimal``)
    _hide_positions = False
    _tied = False
    #: set when a solve on the hidden layout failed: the attempts after it (Ipopt's
    #: other barrier strategies) run on the full layout
    _full_layout = False

    def _extra_blocks(self, tr):
        # the intervals of a segment equally long: one duration variable on the hidden
        # layout (Transcription(tied=True)), tie rows on the full one
        if self._tied:
            tr.tie_durations(self.subdivisions)

    def _hidden_layout(self):
        """Whether this problem's NLP leaves the positions inside each segment out of its
        variables (:class:`~jerkocp.ocp.transcription.Transcription`, ``inner``): for
        :attr:`_hide_positions` problems on 2 to :data:`MAX_HIDDEN_RUN` intervals per
        segment whose waypoints are clear of the position limits, unless a torque limit
        or a user's rows need every state a variable, and until a solve on it failed
        (:meth:`leave_hidden_layout`; docs/theory.md, "Free durations")."""
        return (self._hide_positions and not self._full_layout
                and 2 <= self.subdivisions <= MAX_HIDDEN_RUN
                and not self._user_g and not self._user_f
                and not any(kind.needs_robot for kind in self.kinds)
                and self._waypoints_clear_of_position_limits())

    def _waypoints_clear_of_position_limits(self):
        """Whether every waypoint lies at least :data:`HIDDEN_POSITION_MARGIN` of its
        joint's range (the limits' span, or with a one-sided limit the waypoints' own)
        from every finite position limit: near one the path presses against it, which
        the hidden positions meet only by rows added round after round, on a Newton
        path that wandered more than the full layout's (a helper's fuzz: 62 % more
        iterations over 55 problems with limits 0-5 % beyond the waypoints)."""
        for kind in self.kinds:
            if kind.order != 0:
                continue
            lo, hi = kind.lo, kind.hi
            q = self.waypoints
            span = np.where(np.isfinite(hi - lo), hi - lo, np.ptp(q, axis=0))
            room = HIDDEN_POSITION_MARGIN * np.maximum(span, 1e-300)
            with np.errstate(invalid="ignore"):
                near = (q - lo < room) | (hi - q < room)
            if np.any(near):
                return False
        return True

    def layout_options(self, spec):
        """On the hidden layout at most :data:`HIDDEN_MAX_ITER` Ipopt iterations (unless
        the caller set ``max_iter``) before the full layout takes over."""
        if self._hidden_layout():
            return spec.with_defaults(max_iter=HIDDEN_MAX_ITER)
        return spec

    def leave_hidden_layout(self):
        """After a failed solve: whether this problem was on the hidden layout, which
        it now leaves for the full one (its attempts start anew there)."""
        if not self._hidden_layout():
            return False
        self._full_layout = True
        return True

    def _hidden_nodes(self):
        if not self._hidden_layout():
            return super()._hidden_nodes()
        nodes = np.arange(self.n)
        return nodes[nodes % self.subdivisions != 0]

    def _fixed_nodes(self):
        n, k = self.n, self.subdivisions
        out = [("q", tuple(range(0, n, k))), ("v", (0, n - 1))]
        if self._v["a_start"] is not None:
            out.append(("a", (0,)))
        if self._v["a_end"] is not None:
            out.append(("a", (n - 1,)))
        return out

    def _fixed_values(self):
        v, n, k = self._v, self.n, self.subdivisions
        out = {("q", tuple(range(0, n, k))): self.waypoints,
               ("v", (0, n - 1)): np.stack([v["v_start"], v["v_end"]])}
        if v["a_start"] is not None:
            out["a", (0,)] = v["a_start"][None]
        if v["a_end"] is not None:
            out["a", (n - 1,)] = v["a_end"][None]
        return out

    def _structure(self):
        return (self.subdivisions, self._v["a_start"] is None, self._v["a_end"] is None,
                self._hidden_layout())

    def _time_unit(self, total):
        """The time unit of the solve: a segment's mean duration, so that the scaled
        velocities, accelerations and jerks are of order one however many waypoints
        there are (the whole duration would make them grow with its powers)."""
        return total / (self.waypoints.shape[0] - 1)

    def _position_unit(self, sc):
        """The waypoints' own half-range: the solve's unit also covers the end
        velocities and accelerations over the time unit (``a T0^2``), which for a slow
        motion with a fixed end acceleration can be 1e11 times the path, and a miss
        of the waypoints by millions would pass for rounding in it (the joins excuse
        float64 rounding themselves: :meth:`Formulation._join_residuals`)."""
        return np.minimum(sc.r, scale_positions(self.waypoints)[1])

    def _objective(self, tr):
        """``kt T`` and ``sum_j wn_j J_j``, those of :meth:`_objective_terms` (the same
        terms :mod:`~jerkocp.ocp.derivatives` differentiates with numpy)."""
        terms = self._objective_terms()
        parts = []
        if "jerk" in terms:
            parts.append(ca.dot(tr.param("wn"), tr.jerk_integrals()))
        if "time" in terms:
            parts.append(tr.param("kt") * tr.duration())
        return sum(parts[1:], parts[0])

    def _base_scaling(self, T0):
        v = self._v
        extra = [v["v_start"] * T0, v["v_end"] * T0]
        extra += [v[k] * T0**2 for k in ("a_start", "a_end") if v[k] is not None]
        return scale_positions(self.waypoints, extra)

    def _guess(self, settings, sc):
        # asked for by feasible_start, initial_refinement and initial_guess alike: one
        # sparse solve for the durations it was last asked with
        h = self._guess_durations()
        key = np.asarray(h).tobytes()
        if self._guess_spline is None or self._guess_spline[0] != key:
            self._guess_spline = (key, self._through(h))
        return self._guess_spline[1]

    def _start_hint(self):
        if self._h0 is not None:
            return "give other `initial_times` (or none: the library's own start)"
        return super()._start_hint()

    def _more_freedom(self):
        return "raise `subdivisions`, or free `a_start` / `a_end`"

    def feasible_start(self, settings):
        """The first guess passes every waypoint; it is a certificate of feasibility when
        it also meets the fixed end accelerations and, on its true peaks, every limit
        (no rows of the user's, which it does not know)."""
        if self._user_g:
            return False
        s = self._guess(settings, None)
        return self._meets_ends(s) and self._meets_limits(s)

    def _meets_limits(self, s):
        """Whether the spline ``s`` meets every limit on its true peaks."""
        from .check import check

        return not check(s, self.kinds, self.m, self._dynamics).violations()

    def _meets_ends(self, s):
        """Whether the spline ``s`` through the waypoints has the fixed end
        accelerations (to 1e-9 of their size; :meth:`_through` frees them when they
        would over-determine the grid)."""
        for name, end in (("a_start", 0), ("a_end", -1)):
            want = self._v[name]
            if want is not None:
                got = s(s.x[end], 2)
                scale = 1.0 + np.abs(want).max(initial=0.0)
                if not np.allclose(got, want, rtol=0, atol=1e-9 * scale):
                    return False
        return True

    def _times(self, tr, x, sc):
        d = tr.unpack(x)[4]
        return self._t0 + sc.T0 * np.r_[0.0, np.cumsum(d)]

    def _end_velocities(self):
        return self._v["v_start"], self._v["v_end"]

    def _init_merged(self, waypoints, robot, initial_times, args):
        """Consecutive equal waypoints are one: the optimal motion passes them at the
        same instant, a segment of no duration. (Any motion through the distinct
        waypoints is one through all, with that segment, and any motion through all
        passes the distinct ones, so the two optima are equal; a loop between equal
        waypoints only costs time and jerk.) Ipopt can only approach a segment of no
        duration, with a KKT matrix going singular: Error_In_Step_Computation on one in
        eight random walks with repeats, or a loop left in as a local optimum (22 %
        above the optimum of k_T T + J on a five-waypoint case). The problem is set up
        through the distinct waypoints, and ``waypoint_times`` repeats their times.
        ``False`` (nothing merged) when there are no repeats, or when the merged path
        would be refused (too few intervals for the end conditions): the caller sets
        up the waypoints as given."""
        given, scalar = as_waypoints(waypoints, robot)
        keep = np.r_[True, np.any(given[1:] != given[:-1], axis=1)]
        if keep.all() or keep.sum() < 2:
            return False
        times = None
        if initial_times is not None:  # validated as given, whatever the merge drops
            times = as_times(initial_times, "initial_times")
            if times.size != keep.size:
                return False  # the set-up as given says so
            times = times[keep]
        try:
            self._init_waypoints(given[keep], *args, times)
        except ValueError:
            return False
        self._scalar = scalar
        self._given_waypoints = given
        self._wp_index = np.cumsum(keep) - 1
        return True

    def _waypoint_times(self, traj):
        times = self._node_times[::self.subdivisions].copy()
        index = getattr(self, "_wp_index", None)
        return times if index is None else times[index]

    def _precheck_context(self):
        v = self._v
        # with equal waypoints merged (_init_merged) the names are the caller's indices
        given = getattr(self, "_given_waypoints", self.waypoints)
        points = [(f"waypoints[{k}]", q) for k, q in enumerate(given)]
        ends = [("v_start", self.waypoints[0], v["v_start"], v["a_start"]),
                ("v_end", self.waypoints[-1], v["v_end"], v["a_end"])]
        return Precheck(points=points, ends=ends)

    def _equality_residuals(self, traj, sc):
        """The end accelerations' misses in the solve's units, beyond float64 rounding:
        at the end the last piece is evaluated over its duration, a difference of two
        rounded breakpoints (near 1.7e9 s, Unix times, 2.4e-7 s off the solver's), so
        the jerk times that rounding is excused as :meth:`_join_residuals` excuses it,
        up to :data:`~jerkocp.ocp.formulation.TIME_ROUNDING_CAP` tolerances."""
        c = traj.c if traj.c.ndim == 3 else traj.c[..., None]
        h = traj.x[-1] - traj.x[-2]
        unit = sc.r / sc.T0**2
        dev = []
        for key, t in (("a_start", traj.x[0]), ("a_end", traj.x[-1])):
            want = self._v[key]
            if want is None:
                continue
            miss = np.abs(np.atleast_1d(traj(t, 2)) - want)
            if key == "a_start":  # evaluated at its own breakpoint: exact
                dev.append(miss / unit)
                continue
            value, timing = end_acceleration_rounding(c[0, -1], c[1, -1], h, t, want)
            dev.append(beyond_rounding(miss, value, timing, unit))
        return np.concatenate(dev) if dev else np.zeros(0)


class TimeJerkProblem(WaypointProblem):
    """Choose the interval durations through fixed waypoints: min ``k_T T + k_J sum J``.

    Parameters
    ----------
    waypoints : array_like, shape (n,) or (n, n_dof)
        The positions to pass, n >= 2, in order.
    v_start, v_end : float or array_like, optional
        End velocities (default 0).
    time_weight : float
        ``k_T`` > 0, the price of one second. The optimum is reached wherever it lies
        (no bound on the duration).
    jerk_weight : float, optional
        ``k_J`` > 0 (default 1), the price of the jerk integral (summed over joints).
    limits : Limits, optional
        Velocity, acceleration, jerk, position and (with ``robot``) torque limits.
    robot : pinocchio.Model, casadi.Function or callable, optional
        Inverse dynamics for torque limits.
    a_start, a_end : float or array_like, optional
        Fixed end accelerations (``None``, the default: free). With ``subdivisions=1``
        only the durations can meet them, a hard nonconvex problem: on 30 random walks
        (1-6 joints, 3-15 waypoints) with both at zero, 14 were over-determined
        (refused), 12 of the other 16 ended in ``SolverError``; with
        ``subdivisions=2`` all 30 were solved.
    subdivisions : int, optional
        Spline intervals between consecutive waypoints (default 1: every node is a
        waypoint); their inner node positions are free.
    equal_intervals : bool, optional
        Whether the ``subdivisions`` intervals between two waypoints share one duration
        (default ``True``, as in :func:`time_optimal`). ``False`` frees each interval's
        duration: a slightly lower optimum for a larger, harder NLP. Through the
        benchmark's 101 six-joint waypoints on 4 intervals: ``k_T T + J`` 0.2 % lower,
        in 28 Ipopt iterations and 0.50 s against 8 and 0.14 s (5 equal intervals
        reach a lower optimum than 4 free ones, in 0.17 s).
    initial_times : array_like, shape (n,), optional
        Strictly increasing waypoint times to start from (and whose first entry is kept);
        by default a guess from the limits and the price of time. Their durations keep
        their shape but are scaled to the best uniform speed (``J ~ 1/lambda^5``) and
        slowed down to the kinematic limits, like the default guess.

    Notes
    -----
    Consecutive equal waypoints are passed at one instant (``waypoint_times`` repeats
    it): a loop between them would only add time and jerk. ``waypoints`` then holds
    the distinct waypoints solved through.

    Examples
    --------
    >>> import jerkocp as jk
    >>> sol = jk.TimeJerkProblem([0.2, 0.8], time_weight=1.0).solve()
    >>> round(sol.duration, 4)  # minimises T + 144 dq^2 / T^5: T = (720 dq^2)^(1/6)
    2.5251
    """

    def __init__(self, waypoints, v_start=0.0, v_end=0.0, *, time_weight, jerk_weight=1.0,
                 limits=None, robot=None, a_start=None, a_end=None, subdivisions=1,
                 initial_times=None, equal_intervals=True, **deprecated):
        self._settings = deprecated_settings(deprecated, type(self).__name__)
        self.equal_intervals = as_flag(equal_intervals, "equal_intervals")
        self.time_weight = as_positive(time_weight, "time_weight")
        self.jerk_weight = as_positive(jerk_weight, "jerk_weight")
        args = (v_start, v_end, a_start, a_end, limits, robot, subdivisions)
        if not self._init_merged(waypoints, robot, initial_times, args):
            self._init_waypoints(waypoints, *args, initial_times)

    def _guess_durations(self):
        """Segment durations of the first guess: the limits' needs, scaled to the
        least of ``k_T T + k_J J`` under a uniform slow-down, balanced, then slowed down
        until the guess meets the kinematic limits. With ``initial_times``, their
        durations, scaled and slowed down the same way (their shape kept): from
        [0, 0.01, 0.02] through [0.2, 0.8, 0.3], 400 times too fast, Ipopt had found
        no way back (SolverError); scaled, it solves."""
        if self._h0 is None:
            return self._balanced_guess()
        if self._start_cache is None:
            self._start_cache = self._stretched(self._best_uniform(self._h0))
        return self._start_cache

    def _best_uniform(self, h):
        """``h`` scaled by the factor ``lambda`` that minimises ``k_T T + k_J J`` under
        a uniform change of speed (``J ~ 1/lambda^5``): ``(5 k_J J / (k_T T))^(1/6)``."""
        J = self.jerk_weight * float(np.sum(self._through(h).jerk_cost))
        T = float(np.sum(h))
        return h * ((5.0 * J / (self.time_weight * T)) ** (1.0 / 6.0) if J > 0 else 1.0)

    def _balanced_guess(self):
        """The library's own first guess (:meth:`_guess_durations` without
        ``initial_times``), cached."""
        if self._guess_cache is None:
            h = self._best_uniform(self._segment_needs())
            h = self._balanced(h, self.time_weight, self.jerk_weight)
            self._guess_cache = self._stretched(h)
        return self._guess_cache

    def _objective_terms(self):
        return ("time", "jerk")

    # with equal intervals the segment's duration is its one variable, and the positions
    # inside it may be left out (the layout time_optimal uses)
    @property
    def _hide_positions(self):
        return self.equal_intervals

    @property
    def _tied(self):
        return self.equal_intervals

    def _structure(self):
        return super()._structure() + (self.equal_intervals,)

    def _more_freedom(self):
        if self.equal_intervals and self.subdivisions > 1:
            # (a helper's fuzz: one problem solved with free intervals only)
            return ("raise `subdivisions`, free each interval's duration "
                    "(`equal_intervals=False`), or free `a_start` / `a_end`")
        return super()._more_freedom()

    def _scaling(self, settings):
        # the units come from the problem, not from where the caller starts: scaled by
        # the J of a start far from the optimum (initial_times [0, 0.001, 0.002] through
        # [0.2, 0.8, 0.3]: J ~ 1e9), the objective's gradient fell below Ipopt's
        # tolerance anywhere, and it stopped at 200 where the optimum is 5.88
        h = self._balanced_guess()
        T0 = self._time_unit(float(np.sum(h)))
        c, r = self._base_scaling(T0)
        s = self._through(h)
        w = np.full(self.m, self.jerk_weight)
        J = float(np.dot(w, np.atleast_1d(s.jerk_cost)))
        F0 = J + self.time_weight * T0
        unit = float(np.sum(w * r**2)) / T0**5
        if not (np.isfinite(F0) and F0 > 1e-12 * unit):
            F0 = unit
        return Scaling(c, r, T0, w * r**2 / (T0**5 * F0), self.time_weight * T0 / F0,
                       1.0 / F0, F0)

    def solve(self, *, warm_start=True, verbose=False, **options):
        """Solve with Ipopt and return a :class:`~jerkocp.Solution` whose ``times`` are the
        optimal node times and ``waypoint_times`` when each waypoint is passed.

        ``**options`` are solve settings (``torque_samples``, ``check_density``,
        ``max_refinements``, ``torque_margin``, ``hull_splits``), then Ipopt options;
        raises ``InfeasibleError`` or ``SolverError`` as :meth:`JerkProblem.solve` does.
        """
        settings, options = split_settings(
            self._settings.replace(warm_start=warm_start, verbose=verbose), dict(options))
        self.precheck()
        # from a first guess that meets every limit little centring is needed: a small
        # first barrier parameter avoids Ipopt's detours into its restoration phase,
        # which on free durations can end in a false "infeasible" (see solve_checked)
        defaults = dict(RETRIES[0]) if self.feasible_start(settings) else {}
        spec = SolverSpec("ipopt", options, verbose, defaults)
        return solve_checked(self, spec, settings)
