"""The spline as CasADi expressions: one transcription for every problem class.

A C2 cubic spline is a triple integrator driven by a piecewise-constant jerk
(docs/theory.md, "the optimum as a projection"). The decision variables are, node by
node, the state ``x_k = (q_k, v_k, a_k)`` and, interval by interval, the jerk ``u_k``
(and the duration ``d_k`` when durations are free); the spline relations are the exact
integration of each interval,

    q_{k+1} = q_k + d v_k + d^2 a_k / 2 + d^3 u_k / 6
    v_{k+1} = v_k + d a_k + d^2 u_k / 2,      a_{k+1} = a_k + d u_k,

equivalent to eqs. (1)-(10) (``K alpha = B`` follows by eliminating ``v`` and ``u``),
and the jerk integral of eq. (12) is ``sum_k u_k^2 d_k``. Everything is built from a
few small SX functions of one interval, mapped over all intervals (``Function.map``),
so that building costs little next to solving.

Three ways of feeding it, the same equations:

- fixed node times: ``d_k`` numeric (``JerkProblem``);
- uniformly scaled times: ``d_k`` numeric and one time scale ``s`` a variable (a free
  duration, the minimum duration of a grid);
- free interval durations: every ``d_k`` a variable (``TimeJerkProblem``,
  ``time_optimal``).

Through waypoints (free timing, ``inner=K`` intervals per segment; ``time_optimal``
with 2 to 4 of them) the positions of the ``K - 1`` nodes inside each segment are not
variables but the spline's own, integrated from the segment's first node, and their
relations are dropped (they hold by construction); with ``tied`` the segment's
intervals share one duration variable instead of tie rows. Through 101 six-joint
waypoints on four intervals each that is 7288 variables and 5400 rows instead of 9388
and 7500 (after Ipopt removes the fixed ones), the same optimum in the same iterations,
a quarter less of Ipopt's time. Those positions have no variable bounds: a position
limit bounds them by exact rows on their nodes (``hidden_rows[kind]``), which the
refinement adds where the check finds one exceeded, like the hulls.

Units are scaled so that the solver's tolerances mean the same at every scale: time by
``T0`` (the grid's span, or the first guess of the duration), joint ``j``'s positions
as ``(q - c_j) / r_j``. The clock of the variables is ``tau = t / (T0 s)``: a derivative
of order ``nu`` in real units is ``r / (T0 s)^nu`` times its value here. ``c``, ``r``,
``T0`` and the objective's coefficients are parameters, so one built solver serves
every problem of the same structure (grid, limit kinds, samples), whatever its numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse as sp

__all__ = ["Transcription", "Block", "locate", "FIXED", "SCALED", "FREE", "PARAMS"]

FIXED, SCALED, FREE = "fixed", "scaled", "free"
#: the named parameter slots (m long, a multiple of m, or scalar), in order; ``fix``: the
#: fixed end velocities and accelerations of a scaled grid, up to four node columns
PARAMS = (("c", "m"), ("r", "m"), ("T0", 1), ("wn", "m"), ("kt", 1), ("ku", 1),
          ("fix", "4m"))


def _interval_functions(m):
    """SX functions of one interval: the next state, and the state at a fraction."""
    x = ca.SX.sym("x", 3 * m)
    u = ca.SX.sym("u", m)
    d = ca.SX.sym("d")
    f = ca.SX.sym("f")
    q, v, a = x[:m], x[m:2 * m], x[2 * m:]

    def state(tau):
        return ca.vertcat(q + tau * (v + tau * (a / 2 + tau * u / 6)),
                          v + tau * (a + tau * u / 2), a + tau * u)

    step = ca.Function("jk_step", [x, u, d], [state(d)])
    at = ca.Function("jk_at", [x, u, d, f], [state(f * d)])
    return step, at


def locate(t, instants):
    """(interval index, fraction in [0, 1]) of each instant on the grid ``t``; an
    instant on a node belongs to the interval on its right, the last node to the last
    interval."""
    instants = np.atleast_1d(np.asarray(instants, dtype=float))
    i = np.clip(np.searchsorted(t, instants, side="right") - 1, 0, t.size - 2)
    frac = (instants - t[i]) / (t[i + 1] - t[i])
    return i, np.clip(frac, 0.0, 1.0)


@dataclass
class Block:
    """A group of constraint rows: ``expr`` is (m, K) (``vec`` gives the rows, joint
    fastest); ``kind`` and ``tag`` say who fills in its bounds at solve time; ``order``
    the time derivative its bounds scale with (``None``: no scaling)."""

    kind: str
    tag: str
    expr: object
    order: int | None
    meta: dict = field(default_factory=dict)

    @property
    def size(self):
        return int(self.expr.numel())


class Transcription:
    """The decision variables, parameters and spline expressions of one problem structure.

    Parameters
    ----------
    n, m : int
        Nodes and joints.
    timing : {"fixed", "scaled", "free"}
    d_ref : ndarray (n-1,), optional
        The interval durations in units of ``T0`` (fixed and scaled timing).
    hull_splits : int
        Pieces per interval for the Bernstein (convex-hull) bounds of position and
        velocity: the bound is conservative by at most ``|jerk| h^2 / (8 k^2)`` in velocity.
    inner : int
        Free timing: runs of ``inner`` intervals (dividing ``n - 1``) whose inner nodes'
        positions are not variables (1: every position a variable).
    tied : bool
        With ``inner`` > 1: the intervals of a run share one duration variable.

    Attributes
    ----------
    w : MX column       all decision variables, stage by stage: ``x_0, u_0, [d_0], x_1, ...``
                        (a hidden node without its ``q``, a tied interval without its ``d``)
    hidden : bool (n,)  the nodes whose positions are not variables (``index("q")``: -1)
    p : MX column       parameters (:data:`PARAMS`)
    X : MX (3m, n)      node states; ``q``, ``v``, ``a`` are its (m, n) row blocks
    U : MX (m, n-1)     interval jerks
    D : MX or DM (1, n-1)  interval durations (clock units)
    s : MX or float     the time scale (1 unless timing is "scaled")
    """

    def __init__(self, n, m, timing=FIXED, d_ref=None, hull_splits=1, inner=1, tied=False):
        if timing not in (FIXED, SCALED, FREE):
            raise ValueError(f"unknown timing {timing!r}")
        self.n, self.m, self.timing = n, m, timing
        self.hull_splits = int(hull_splits)
        ni = n - 1
        # with ``inner`` = K > 1 (free timing, K dividing n - 1) the positions of the K - 1
        # nodes inside each run of K intervals are not variables: they are the spline's
        # own, integrated from the run's first node (see :meth:`_positions`)
        self.inner = int(inner) if timing == FREE else 1
        if self.inner > 1 and ni % self.inner:
            raise ValueError("`inner` must divide the interval count")
        self.hidden = np.zeros(n, dtype=bool)
        if self.inner > 1:
            self.hidden[np.arange(n) % self.inner != 0] = True
        # tied: the K intervals of a run share one duration variable, the first's
        self.tied = bool(tied) and self.inner > 1
        per = 4 * m + (1 if timing == FREE else 0)
        # each stage: [q_k (unless hidden), v_k, a_k, u_k, d_k (unless tied to the
        # run's first)]; the last node: [q, v, a]
        sizes = np.full(n, per)
        sizes[self.hidden] -= m
        if self.tied:
            sizes[self.hidden] -= 1
        sizes[-1] = 3 * m
        start = np.r_[0, np.cumsum(sizes)[:-1]]
        self.n_w = int(sizes.sum()) + (1 if timing == SCALED else 0)
        jm = np.arange(m)[:, None]
        qoff = np.where(self.hidden, -1, 0)
        self._idx = {"q": np.where(self.hidden[None, :], -1, start[None, :] + jm),
                     "v": start[None, :] + (m + qoff * m)[None, :] + jm,
                     "a": start[None, :] + (2 * m + qoff * m)[None, :] + jm,
                     "u": (start[:-1] + 3 * m + qoff[:-1] * m)[None, :] + jm,
                     "d": start[:-1] + 4 * m + qoff[:-1] * m}
        if self.tied:
            runs = np.arange(ni) - np.arange(ni) % self.inner
            self._idx["d"] = self._idx["d"][runs]
        self.w = ca.MX.sym("w", self.n_w)
        if self.inner == 1:
            body = ca.reshape(self.w[:per * ni], per, ni)
            last = self.w[per * ni:per * ni + 3 * m]
            self.X = ca.horzcat(body[:3 * m, :], last)
            self.U = body[3 * m:4 * m, :]
            if timing == FREE:
                self.D = body[4 * m, :]
        else:
            def pick(what):
                idx = self._idx[what]
                rows, cols = (idx.shape[0], idx.shape[1]) if idx.ndim == 2 else (1, idx.size)
                return ca.reshape(ca.mtimes(_selection(idx.T.ravel(), self.n_w), self.w),
                                  rows, cols)

            v, a = pick("v"), pick("a")
            self.U = pick("u")
            self.D = pick("d")
            self.X = ca.vertcat(self._positions(v, a), v, a)
        if timing != FREE:
            self.d_ref = np.asarray(d_ref, dtype=float)
            self.D = ca.DM(self.d_ref.reshape(1, -1))
        self.s = self.w[-1] if timing == SCALED else 1.0
        self.q, self.v, self.a = self.X[:m, :], self.X[m:2 * m, :], self.X[2 * m:, :]
        sizes = [m if k == "m" else 4 * m if k == "4m" else k for _, k in PARAMS]
        self.p = ca.MX.sym("p", int(sum(sizes)))
        self._slots, off = {}, 0
        for (name, _), size in zip(PARAMS, sizes, strict=True):
            self._slots[name] = (off, size)
            off += size
        self._step, self._at = _interval_functions(m)
        self.blocks: list[Block] = []
        self.hull_intervals: dict = {}
        #: per kind, {pieces: intervals} bounded on more pieces than hull_splits
        self.fine_hulls: dict = {}
        self.hidden_rows: dict = {}  # kind -> hidden nodes whose positions it bounds
        self.var_bounds: list = []  # (kind, tag, index array (m, K), order)

    def _positions(self, v, a):
        """The node positions (m, n) with ``inner`` > 1: the variables at every K-th node,
        and inside each run the spline's integral from its first node,
        ``q_{k+1} = q_k + d v_k + d^2 a_k / 2 + d^3 u_k / 6``."""
        K, m = self.inner, self.m
        kept = np.flatnonzero(~self.hidden)
        Qk = ca.reshape(ca.mtimes(_selection(self._idx["q"][:, kept].T.ravel(), self.n_w),
                                  self.w), m, kept.size)
        first = kept[:-1]  # each run's first node
        cols = [Qk[:, :-1]]
        Q = Qk[:, :-1]
        for i in range(1, K):
            k = list(first + i - 1)
            d = ca.repmat(self.D[:, k], m, 1)
            Q = Q + d * (v[:, k] + d * (a[:, k] / 2 + d * self.U[:, k] / 6))
            cols.append(Q)
        # columns in node order: run r's offset i is node r K + i
        order = np.argsort(np.r_[np.concatenate([first + i for i in range(K)]), self.n - 1],
                           kind="stable")
        allq = ca.horzcat(*cols, Qk[:, -1])
        return ca.mtimes(allq, _selection(order, self.n).T)

    # -- layout --------------------------------------------------------------------
    def param(self, name):
        off, size = self._slots[name]
        return self.p[off:off + size]

    def pack_params(self, **values):
        out = np.zeros(self.p.numel())
        for name, (off, size) in self._slots.items():
            out[off:off + size] = np.broadcast_to(values.get(name, 0.0), (size,))
        return out

    def index(self, what, nodes=None):
        """Indices into ``w`` of ``"q"``, ``"v"``, ``"a"`` at nodes (m, K), of ``"u"``
        or ``"d"`` of intervals, or of ``"s"``; -1 for a hidden node's position."""
        if what == "s":
            return np.array([self.n_w - 1])
        idx = self._idx[what]
        if nodes is None:
            return idx
        nodes = np.atleast_1d(np.asarray(nodes))
        return idx[nodes] if what == "d" else idx[:, nodes]

    def pack(self, q, v, a, u, d=None, s=1.0):
        """The decision vector from node values (n, m), jerks (n-1, m) and, for free
        timing, durations (n-1,), all in clock units (hidden positions are dropped)."""
        out = np.zeros(self.n_w)
        kept = ~self.hidden
        out[self.index("q")[:, kept]] = q.T[:, kept]
        out[self.index("v")] = v.T
        out[self.index("a")] = a.T
        out[self.index("u")] = u.T
        if self.timing == FREE:
            out[self.index("d")] = d
        if self.timing == SCALED:
            out[-1] = s
        return out

    def unpack(self, w):
        """``(q, v, a, u, d, s)`` in clock units from a decision vector (hidden
        positions integrated from their run's first node)."""
        w = np.asarray(w, dtype=float).ravel()
        v, a = (w[self.index(k)].T for k in "va")
        u = w[self.index("u")].T
        d = w[self.index("d")] if self.timing == FREE else self.d_ref
        s = float(w[-1]) if self.timing == SCALED else 1.0
        q = np.zeros((self.n, self.m))
        kept = ~self.hidden
        q[kept] = w[self.index("q")[:, kept]].T
        for k in np.flatnonzero(self.hidden):
            h = d[k - 1]
            q[k] = q[k - 1] + h * (v[k - 1] + h * (a[k - 1] / 2 + h * u[k - 1] / 6))
        return q, v, a, u, d, s

    def relation_rows(self):
        """Which rows of ``vec(relations())`` are constraints: all but the position rows
        of the intervals that end at a hidden node (those hold by construction)."""
        m, ni = self.m, self.n - 1
        keep = np.ones((ni, 3, m), dtype=bool)
        keep[self.hidden[1:], 0, :] = False
        return np.flatnonzero(keep.ravel())

    @property
    def n_relations(self):
        return int(self.relation_rows().size)

    # -- expressions -------------------------------------------------------------------
    def relations(self):
        """The spline relations, (3m, n-1): zero on a valid spline."""
        ni = self.n - 1
        nxt = self._step.map(ni)(self.X[:, :-1], self.U, self.D)
        return self.X[:, 1:] - nxt

    def states_at(self, intervals, fractions):
        """``(q, v, a)`` (each (m, K), clock units) at fractions of intervals."""
        k = np.asarray(intervals, dtype=int)
        f = ca.DM(np.asarray(fractions, dtype=float).reshape(1, -1))
        D = self.D[:, list(k)] if self.timing == FREE else ca.DM(self.d_ref[k].reshape(1, -1))
        z = self._at.map(k.size)(self.X[:, list(k)], self.U[:, list(k)], D, f)
        m = self.m
        return z[:m, :], z[m:2 * m, :], z[2 * m:, :]

    def hull_points(self, order, intervals=None, splits=None):
        """Bernstein coefficients bounding position (``order=0``) or velocity (1) on
        ``splits`` (default ``hull_splits``) pieces of each of ``intervals`` (default:
        all), beyond the node values: bounding these and the nodes bounds the curve for
        all t (convex-hull property). An (m, K) expression."""
        k = int(splits or self.hull_splits)
        ivs = np.arange(self.n - 1) if intervals is None else np.asarray(intervals, dtype=int)
        ni = ivs.size
        if ni == 0:
            return ca.MX(self.m, 0)
        rows = []
        cuts = np.arange(k + 1) / k
        q, v, a = self.states_at(np.repeat(ivs, k + 1), np.tile(cuts, ni))
        D = self.D[:, list(ivs)] if self.timing == FREE else ca.DM(self.d_ref[ivs].reshape(1, -1))
        width = ca.repmat(D / k, self.m, 1)
        for piece in range(k):
            sel_a = list(np.arange(ni) * (k + 1) + piece)
            sel_b = list(np.arange(ni) * (k + 1) + piece + 1)
            if order == 1:
                rows.append(v[:, sel_a] + width * a[:, sel_a] / 2)
                if piece + 1 < k:
                    rows.append(v[:, sel_b])
            else:
                rows.append(q[:, sel_a] + width * v[:, sel_a] / 3)
                rows.append(q[:, sel_b] - width * v[:, sel_b] / 3)
                if piece + 1 < k:
                    rows.append(q[:, sel_b])
        return ca.horzcat(*rows)

    def jerk_integrals(self):
        """``sum_k u_k^2 d_k`` per joint (m, 1): eq. (12) in clock units (times
        ``r^2 / (T0 s)^5`` in real units)."""
        return ca.sum2(self.U**2 * ca.repmat(self.D, self.m, 1))

    def duration(self):
        """The duration in units of ``T0``."""
        return ca.sum2(self.D) * self.s

    def real(self, expr, order):
        """``expr`` (m, K), a derivative of ``order`` in clock units, in real units
        (an MX of the variables and parameters)."""
        c, r = self.param("c"), self.param("r")
        K = expr.shape[1]
        if order == 0:
            return ca.repmat(c, 1, K) + ca.repmat(r, 1, K) * expr
        return ca.repmat(r, 1, K) * expr / (self.param("T0") * self.s) ** order

    # -- constraints -------------------------------------------------------------------
    def add_block(self, kind, tag, expr, order, **meta):
        self.blocks.append(Block(kind, tag, expr, order, meta))

    def bound_nodes(self, kind, what, order):
        """Bound ``q``, ``v`` or ``a`` at every node by the kind's limits: as variable
        bounds when the clock is real time, as rows ``x / s^order`` otherwise."""
        if self.timing == SCALED and order:
            X = {"q": self.q, "v": self.v, "a": self.a}[what]
            self.add_block(kind, "nodes", X / self.s**order, order)
        elif what == "q" and self.inner > 1:
            # the positions that are variables by their bounds; the hidden ones by exact
            # rows, on the nodes of ``hidden_rows[kind]`` (every hidden node when
            # absent), added lazily like the hulls
            self.var_bounds.append((kind, "nodes", self.index(what)[:, ~self.hidden], order))
            nodes = self.hidden_rows.get(kind)
            nodes = (np.flatnonzero(self.hidden) if nodes is None
                     else np.asarray(nodes, dtype=int))
            if nodes.size:
                self.add_block(kind, "hidden", self.q[:, list(nodes)], order, nodes=nodes)
        else:
            self.var_bounds.append((kind, "nodes", self.index(what), order))

    def bound_jerk(self, kind):
        if self.timing == SCALED:
            self.add_block(kind, "intervals", self.U / self.s**3, 3)
        else:
            self.var_bounds.append((kind, "intervals", self.index("u"), 3))

    def bound_hull(self, kind, order):
        """Bound the kind's hull points (on the intervals of ``hull_intervals[kind]``,
        every interval when absent), on ``hull_splits`` pieces each, or on more where
        ``fine_hulls[kind]`` (pieces: intervals) says so."""
        intervals = self.hull_intervals.get(kind)
        if intervals is not None and len(intervals) == 0:
            return
        fine = sorted(self.fine_hulls.get(kind, {}).items())
        ivs = np.arange(self.n - 1) if intervals is None else np.asarray(intervals, dtype=int)
        if fine:
            ivs = np.setdiff1d(ivs, np.concatenate([np.asarray(v, dtype=int) for _, v in fine]))
        for splits, group in [(self.hull_splits, ivs)] + fine:
            group = np.asarray(group, dtype=int)
            if not group.size:
                continue
            expr = self.hull_points(order, None if intervals is None and not fine else group,
                                    splits)
            if self.timing == SCALED and order:
                expr = expr / self.s**order
            self.add_block(kind, "hull", expr, order, intervals=group, hull_order=order,
                           splits=int(splits))

    def tie_durations(self, k):
        """Make the ``k`` intervals of every segment (``k`` consecutive intervals) equally
        long: rows ``d_i - d_{i+1} = 0`` (free timing)."""
        if self.timing != FREE or k < 2 or self.tied:
            return
        ni = self.n - 1
        first = np.arange(ni).reshape(-1, k)[:, :-1].ravel()
        self.add_block("tie", "durations", self.D[:, list(first)] - self.D[:, list(first + 1)],
                       None, first=first)

    # -- assembly ----------------------------------------------------------------------
    def g(self, blocks=None):
        """All constraint rows: the relations, then every block's ``vec``."""
        rel = ca.vec(self.relations())
        if self.inner > 1:
            rel = ca.mtimes(_selection(self.relation_rows(), rel.numel()), rel)
        parts = [rel]
        parts += [ca.vec(b.expr) for b in (self.blocks if blocks is None else blocks)]
        return ca.vertcat(*parts)


def _selection(idx, n):
    """The sparse 0/1 matrix whose product with a column of length ``n`` picks its
    entries ``idx`` (faster to build than indexing an MX with a long list)."""
    idx = np.asarray(idx, dtype=np.int64)
    pattern = ca.Sparsity.triplet(idx.size, n, list(range(idx.size)), idx.tolist())
    return ca.DM(pattern, 1.0)


def scaled_bounds(order, lo, hi, c, r, T0):
    """Real per-joint bounds (m,) as bounds in the transcription's units."""
    if order is None:
        return lo, hi
    if order == 0:
        return (lo - c) / r, (hi - c) / r
    f = T0**order / r
    return lo * f, hi * f


def sparse_dm(mat):
    """A CasADi DM that keeps a scipy matrix's sparsity (a dense DM would make every
    product dense)."""
    return ca.DM(sp.csc_matrix(mat))
