"""Ipopt's derivatives of the waypoint problems from numpy, not from the MX graph.

With free durations the spline relations are mapped MX functions (see
:mod:`~jerkocp.ocp.transcription`), whose Jacobian and Hessian CasADi builds when the
solver is made and evaluates through the graph at every iteration: through 101
waypoints 73 ms to build and 0.2 s of the 0.7 s Ipopt takes. The same rows are sums of
polynomial terms (:mod:`~jerkocp.ocp.polyrows`), whose derivatives are a few numpy
operations. :func:`numpy_derivatives` wraps them as CasADi callbacks and hands them to
``nlpsol`` as its ``jac_g`` and ``hess_lag`` (the objective's gradient too): the same
Ipopt, the same iterates, none of the derivative graphs built.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .polyrows import PolyRows, WaypointObjective

__all__ = ["numpy_derivatives"]


def _pattern(rows, cols, shape):
    """``(Sparsity, slot)``: the CSC pattern of the entries ``(rows, cols)`` (duplicates
    merged) and, per entry, its position in the pattern's nonzeros."""
    nr, nc = shape
    keys = cols.astype(np.int64) * nr + rows
    uniq, slot = np.unique(keys, return_inverse=True)
    c, r = np.divmod(uniq, nr)
    colind = np.searchsorted(c, np.arange(nc + 1))
    return ca.Sparsity(nr, nc, colind.tolist(), r.tolist()), slot, uniq.size


class _NumpyFunction(ca.Callback):
    """A CasADi function evaluated by ``evaluate(x, p, *rest) -> list of arrays`` (each
    the nonzeros of its output's sparsity, in order), on CasADi's buffers."""

    def __init__(self, name, sp_in, names_in, sp_out, names_out, evaluate):
        ca.Callback.__init__(self)
        self._sp_in, self._names_in = sp_in, names_in
        self._sp_out, self._names_out = sp_out, names_out
        self._evaluate = evaluate
        self.construct(name, {})

    def get_n_in(self):
        return len(self._sp_in)

    def get_n_out(self):
        return len(self._sp_out)

    def get_name_in(self, i):
        return self._names_in[i]

    def get_name_out(self, i):
        return self._names_out[i]

    def get_sparsity_in(self, i):
        return self._sp_in[i]

    def get_sparsity_out(self, i):
        return self._sp_out[i]

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        """Evaluate on CasADi's own buffers (no conversion to and from DM, which costs
        milliseconds per call at these sizes)."""
        args = [np.zeros(sp.nnz()) if a is None else np.frombuffer(a, dtype=float)
                for a, sp in zip(arg, self._sp_in, strict=True)]
        for r, v in zip(res, self._evaluate(*args), strict=True):
            if r is not None:
                np.frombuffer(r, dtype=float)[:] = v
        return 0


def numpy_derivatives(tr, terms=("time", "jerk")):
    """``{"grad_f", "jac_g", "hess_lag"}``: CasADi functions (callbacks) of the
    transcription's rows ``tr.g()`` and of the objective ``kt T + sum wn J`` with the
    given ``terms`` (:class:`~jerkocp.ocp.polyrows.WaypointObjective`), for ``nlpsol``'s
    options; ``None`` when a block of ``tr`` is not a polynomial row."""
    rows = PolyRows.from_transcription(tr)
    if rows is None:
        return None
    obj = WaypointObjective(tr, terms)
    n_w, n_g, n_p = tr.n_w, rows.n_rows, int(tr.p.numel())
    col = ca.Sparsity.dense
    x_sp, p_sp = col(n_w, 1), col(n_p, 1)
    jac_sp, jslot, jn = _pattern(rows.jac_rows, rows.jac_cols, (n_g, n_w))
    # the Hessian's upper triangle: each pair (i, j) as (min, max)
    hr = np.concatenate([rows.hess_rows, obj.hess_rows])
    hc = np.concatenate([rows.hess_cols, obj.hess_cols])
    hess_sp, hslot, hn = _pattern(np.minimum(hr, hc), np.maximum(hr, hc), (n_w, n_w))
    n_row_terms = rows.hess_rows.size

    def grad_f(x, p):
        return [np.array([obj.value(x, p)]), obj.gradient(x, p)]

    def jac_g(x, p):
        return [rows.values(x), np.bincount(jslot, rows.jacobian_values(x), minlength=jn)]

    def hess_lag(x, p, lam_f, lam_g):
        vals = np.empty(hslot.size)
        vals[:n_row_terms] = rows.hessian_values(x, lam_g)
        vals[n_row_terms:] = obj.hessian_values(x, p, float(lam_f[0]))
        return [np.bincount(hslot, vals, minlength=hn)]

    funcs = {
        "grad_f": _NumpyFunction("jk_grad_f", [x_sp, p_sp], ["x", "p"],
                                 [col(1, 1), col(n_w, 1)], ["f", "grad_f_x"], grad_f),
        "jac_g": _NumpyFunction("jk_jac_g", [x_sp, p_sp], ["x", "p"],
                                [col(n_g, 1), jac_sp], ["g", "jac_g_x"], jac_g),
        "hess_lag": _NumpyFunction("jk_hess_lag", [x_sp, p_sp, col(1, 1), col(n_g, 1)],
                                   ["x", "p", "lam_f", "lam_g"], [hess_sp],
                                   ["triu_hess_gamma_x_x"], hess_lag),
    }
    return funcs
