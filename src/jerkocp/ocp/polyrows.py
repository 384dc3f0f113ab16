"""The rows of a free-timing transcription as polynomials, evaluated with numpy.

Every row of the spline relations, the Bernstein hull bounds, the ties of durations and
the duration cap (:mod:`~jerkocp.ocp.transcription`) is a sum of terms ``c d^p y``: a
coefficient, a power ``p <= 4`` of one interval's duration ``d`` and one decision
variable ``y`` (or the constant 1). A position that is not a variable (inside a
segment, ``Transcription(inner=K)``) is the sum of its segment's first position and the
steps ``d_l v_l + d_l^2 a_l / 2 + d_l^3 u_l / 6`` up to it: terms of the same form,
since positions enter every row without a duration factor. The rows, their Jacobian
and the Hessian of ``lambda^T g`` are then a few vectorised numpy operations over the
list of terms, with no symbolic build (:mod:`~jerkocp.ocp.derivatives` hands them to
Ipopt). The objective of those problems, ``kt sum_k d_k + sum_jk wn_j u_jk^2 d_k``
(the duration and the weighted jerk integrals, eq. (12)), is :class:`WaypointObjective`.

:meth:`PolyRows.from_transcription` returns ``None`` for a block it does not know (a
user's rows, torque samples): such problems keep the CasADi route.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PolyRows", "WaypointObjective"]


def _state_terms(which, f):
    """``(variable, coefficient, power of d)`` of the state at fraction ``f`` of an
    interval: ``q + f d v + (f d)^2 a / 2 + (f d)^3 u / 6`` and its derivatives."""
    if which == "q":
        return [("q", 1.0, 0), ("v", f, 1), ("a", f * f / 2, 2), ("u", f**3 / 6, 3)]
    if which == "v":
        return [("v", 1.0, 0), ("a", f, 1), ("u", f * f / 2, 2)]
    return [("a", 1.0, 0), ("u", f, 1)]


class _Terms:
    """A growing list of terms ``coef d^p y`` on rows (arrays appended, joined once)."""

    def __init__(self):
        self.parts = []

    def add(self, row, coef, dvar, power, y):
        row = np.asarray(row, dtype=np.int64).ravel()
        size = row.size

        def flat(x, dtype):
            return np.broadcast_to(np.asarray(x, dtype).ravel(), (size,))

        self.parts.append((row, flat(coef, float), flat(dvar, np.int64),
                           np.full(size, power, dtype=np.int64), flat(y, np.int64)))

    def join(self):
        return [np.concatenate([p[i] for p in self.parts]) for i in range(5)]


class PolyRows:
    """Rows ``g(w)`` as sums of terms ``coef * w[dvar]**power * w[y]`` (``y = -1``: 1;
    ``power = 0``: no duration factor).

    Parameters
    ----------
    n_w, n_rows : int
        Decision variables and rows.
    row, coef, dvar, power, y : ndarray
        One entry per term.
    """

    def __init__(self, n_w, n_rows, row, coef, dvar, power, y):
        self.n_w, self.n_rows = int(n_w), int(n_rows)
        self.row, self.coef = row, coef
        self.dvar, self.power, self.y = dvar, power, y
        has_d, has_y = power > 0, y >= 0
        hy, two = has_d & has_y, power >= 2
        # the Jacobian's entries: d/dy of the terms with a variable, d/dd of the terms
        # with a duration factor
        self.jac_rows = np.concatenate([row[has_y], row[has_d]])
        self.jac_cols = np.concatenate([y[has_y], dvar[has_d]])
        # the Hessian's entries (each unordered pair once): (d, y) and (d, d)
        self.hess_rows = np.concatenate([dvar[hy], dvar[two]])
        self.hess_cols = np.concatenate([y[hy], dvar[two]])
        # powers of the durations by lookup in a flat table of d^0..d^4 of the durations
        # in use (an integer power per term is slow; a column past them holds ones, for
        # the terms without a duration), and a variable's value by lookup in w with a
        # one appended (for the terms without a variable): per term its slot in each,
        # split by what each derivative needs, the powers' factors folded into the
        # coefficients
        self._dvars = np.unique(dvar[dvar >= 0])
        nd = self._dvars.size + 1
        at = np.where(dvar >= 0, np.searchsorted(self._dvars, dvar), nd - 1)
        yy = np.where(has_y, y, self.n_w)

        def slot(q):
            return np.maximum(power - q, 0) * nd + at

        self._val = (slot(0), yy, coef)
        self._jac_y = (slot(0)[has_y], coef[has_y])
        self._jac_d = (slot(1)[has_d], yy[has_d], (coef * power)[has_d])
        self._hess_y = (slot(1)[hy], row[hy], (coef * power)[hy])
        self._hess_d = (slot(2)[two], yy[two], row[two], (coef * power * (power - 1))[two])

    # -- construction from a transcription ---------------------------------------------
    @classmethod
    def from_transcription(cls, tr):
        """The rows of ``tr.g()`` (a free-timing :class:`Transcription`), in its order;
        ``None`` when a block is not one of the relations, hulls, ties or the cap."""
        if tr.timing != "free":
            return None
        m, ni = tr.m, tr.n - 1
        idx = {k: tr.index(k) for k in "qvau"}
        dix = tr.index("d")
        terms = _Terms()
        add = _StateAdder(tr, terms, idx, dix)
        j, k = np.meshgrid(np.arange(m), np.arange(ni), indexing="ij")  # (m, ni)
        # the relations x_{k+1} - step(x_k, u_k, d_k), rows q, v, a of interval k, as
        # numbered among the rows kept (-1: a position row that holds by construction)
        number = np.full(3 * m * ni, -1, dtype=np.int64)
        kept = tr.relation_rows()
        number[kept] = np.arange(kept.size)
        base = 3 * m * k + j
        for r, which in enumerate("qva"):
            row = number[base + r * m]
            live = row >= 0
            if not live.any():
                continue
            jj, kk, rr = j[live], k[live], row[live]
            terms.add(rr, 1.0, -1, 0, idx[which][jj, kk + 1])
            for var, c, p in _state_terms(which, 1.0):
                add(rr, -c, var, jj, kk, dix[kk], p)
        off = kept.size
        for block in tr.blocks:
            if block.kind == "tie":
                first = np.asarray(block.meta["first"])
                rows = off + np.arange(first.size)
                terms.add(rows, 1.0, dix[first], 1, -1)
                terms.add(rows, -1.0, dix[first + 1], 1, -1)
            elif block.kind == "duration" and block.tag == "cap":
                terms.add(np.full(ni, off), 1.0, dix, 1, -1)
            elif block.tag == "hull" and "intervals" in block.meta:
                cls._hull_terms(add, tr, block, off, dix)
            elif block.tag == "hidden":  # hidden nodes' positions, joint fastest
                nodes = np.asarray(block.meta["nodes"], dtype=int)
                jj, kk = np.meshgrid(np.arange(m), nodes, indexing="ij")
                add(off + np.arange(block.size).reshape(nodes.size, m).T, 1.0, "q", jj, kk,
                    -1, 0)
            else:
                return None
            off += block.size
        row, coef, dvar, power, y = terms.join()
        return cls(tr.n_w, off, row, coef, dvar, power, y)

    @staticmethod
    def _hull_terms(add, tr, block, off, dix):
        """The Bernstein rows of :meth:`Transcription.hull_points`, in its order."""
        m, K = tr.m, int(block.meta.get("splits", tr.hull_splits))
        ivs = np.asarray(block.meta["intervals"], dtype=int)
        nh = ivs.size
        cuts = np.arange(K + 1) / K
        # each row block: (state, fraction, factor, powers of the piece's width d / K)
        blocks = []
        for piece in range(K):
            fa, fb = cuts[piece], cuts[piece + 1]
            if block.meta["hull_order"] == 1:
                blocks.append([("v", fa, 1.0, 0), ("a", fa, 0.5, 1)])
                if piece + 1 < K:
                    blocks.append([("v", fb, 1.0, 0)])
            else:
                blocks.append([("q", fa, 1.0, 0), ("v", fa, 1.0 / 3, 1)])
                blocks.append([("q", fb, 1.0, 0), ("v", fb, -1.0 / 3, 1)])
                if piece + 1 < K:
                    blocks.append([("q", fb, 1.0, 0)])
        j, i = np.meshgrid(np.arange(m), np.arange(nh), indexing="ij")
        k = ivs[i]
        for b, parts in enumerate(blocks):
            row = off + (b * nh + i) * m + j
            for which, f, factor, wpow in parts:
                for var, c, p in _state_terms(which, f):
                    add(row, c * factor / K**wpow, var, j, k, dix[k], p + wpow)


    # -- evaluation -------------------------------------------------------------------
    def _tables(self, w):
        """The flat table of the durations' powers and ``w`` with a one appended."""
        d = np.append(w[self._dvars], 1.0)
        d2 = d * d
        return np.concatenate([np.ones_like(d), d, d2, d2 * d, d2 * d2]), np.append(w, 1.0)

    def values(self, w):
        """``g(w)`` (n_rows,)."""
        table, wy = self._tables(w)
        at, yy, coef = self._val
        return np.bincount(self.row, coef * table.take(at) * wy.take(yy),
                           minlength=self.n_rows)

    def jacobian_values(self, w):
        """The values at ``(jac_rows, jac_cols)`` (duplicates are summed)."""
        table, wy = self._tables(w)
        at, coef = self._jac_y
        at_d, yy, coef_d = self._jac_d
        return np.concatenate([coef * table.take(at), coef_d * table.take(at_d) * wy.take(yy)])

    def hessian_values(self, w, lam):
        """The values of ``sum_r lam_r grad^2 g_r`` at ``(hess_rows, hess_cols)``
        (each off-diagonal pair once; duplicates are summed)."""
        table, wy = self._tables(w)
        at, row, coef = self._hess_y
        at_d, yy, row_d, coef_d = self._hess_d
        return np.concatenate([lam.take(row) * coef * table.take(at),
                               lam.take(row_d) * coef_d * table.take(at_d) * wy.take(yy)])


class _StateAdder:
    """Adds ``coef d^p y`` for a state variable ``y`` of interval ``k`` (joint ``j``) to
    the terms; a hidden node's position (:class:`Transcription` with ``inner`` > 1) as
    the sum of its run's first position and the steps up to it, each term ``d_l^p``
    times one variable, the powers of the step's own duration added to ``p``."""

    def __init__(self, tr, terms, idx, dix):
        self.tr, self.terms, self.idx, self.dix = tr, terms, idx, dix

    def __call__(self, row, coef, var, j, k, dvar, p):
        row, j, k = (np.asarray(x) for x in (row, j, k))
        coef = np.broadcast_to(np.asarray(coef, dtype=float), row.shape)
        dvar = np.broadcast_to(np.asarray(dvar), row.shape)
        tr = self.tr
        if var != "q" or tr.inner == 1:
            self.terms.add(row, coef, dvar, p, self.idx[var][j, k])
            return
        if p:  # every row here has its positions without a duration factor
            raise RuntimeError("a hidden position times a duration is not a polynomial row")
        K = tr.inner
        off = k % K
        first = k - off
        self.terms.add(row, coef, dvar, 0, self.idx["q"][j, first])
        # the steps of intervals first .. k-1 (those before node k in its run)
        for step in range(1, K):
            live = off >= step
            if not live.any():
                continue
            rr, jj, cc = row[live], j[live], coef[live]
            ll = (first + step - 1)[live]
            dl = self.dix[ll]
            for sv, sc, sp in (("v", 1.0, 1), ("a", 0.5, 2), ("u", 1.0 / 6, 3)):
                self.terms.add(rr, cc * sc, dl, sp, self.idx[sv][jj, ll])


class WaypointObjective:
    """``kt sum_k d_k + sum_{j,k} wn_j u_jk^2 d_k`` of a free-timing transcription (the
    duration and the weighted jerk integrals; ``terms`` says which of ``"time"`` and
    ``"jerk"`` the objective has), with ``kt`` and ``wn`` read from the parameters."""

    def __init__(self, tr, terms=("time", "jerk")):
        if not set(terms) <= {"time", "jerk"} or not terms:
            raise ValueError(f"unknown objective terms {terms!r}")
        self.time, self.jerk = "time" in terms, "jerk" in terms
        self.d = tr.index("d")
        self.u = tr.index("u")  # (m, ni)
        self._kt = tr._slots["kt"]
        self._wn = tr._slots["wn"]
        m, ni = self.u.shape
        if self.jerk:
            self.hess_rows = np.concatenate([self.u.ravel(),
                                             np.broadcast_to(self.d, (m, ni)).ravel()])
            self.hess_cols = np.concatenate([self.u.ravel(), self.u.ravel()])
        else:
            self.hess_rows = self.hess_cols = np.zeros(0, dtype=np.int64)

    def _weights(self, p):
        o, _ = self._kt
        kt = float(p[o]) if self.time else 0.0
        o, s = self._wn
        wn = np.asarray(p[o:o + s], dtype=float) if self.jerk else np.zeros(s)
        return kt, wn

    def value(self, w, p):
        kt, wn = self._weights(p)
        u, d = w[self.u], w[self.d]
        return kt * float(np.sum(d)) + float(np.sum(wn[:, None] * u**2 * d[None, :]))

    def gradient(self, w, p):
        kt, wn = self._weights(p)
        u, d = w[self.u], w[self.d]
        g = np.zeros(w.size)
        np.add.at(g, self.d, kt + np.sum(wn[:, None] * u**2, axis=0))
        g[self.u] = 2.0 * wn[:, None] * u * d[None, :]
        return g

    def hessian_values(self, w, p, sigma=1.0):
        """The values at ``(hess_rows, hess_cols)``: ``u u`` and ``d u`` entries."""
        if not self.jerk:
            return np.zeros(0)
        _, wn = self._weights(p)
        u, d = w[self.u], w[self.d]
        uu = 2.0 * wn[:, None] * np.broadcast_to(d[None, :], u.shape)
        du = 2.0 * wn[:, None] * u
        return sigma * np.concatenate([uu.ravel(), du.ravel()])
