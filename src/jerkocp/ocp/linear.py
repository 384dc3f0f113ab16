"""``JerkProblem.solve(method="linear")``: the paper's route on the CasADi problem.

CasADi's derivatives of the transcription give every matrix of section 5: the
Jacobians of the spline relations with respect to the interior positions ``q*`` and to
the other variables ``z`` (node velocities and accelerations, interval jerks), so that
``z = A q* + z0`` (eq. 23, with the relations in place of ``K alpha = B``); the jerk
residuals ``sqrt(w_j d_k) u_kj`` are linear in ``z`` (``E = R^T R``, eq. 13). Then
``G = A^T R^T R A`` and ``H = z0^T R^T R A`` (eqs. 26-27), and the optimality condition
``G q* + H^T = 0`` (eqs. 30-31) is solved, with via points, fixed end accelerations and
any linear equality the user added as constraints, through the augmented system of the
equivalent least-squares problem: the same solution, with the square root of the
condition number of ``G`` (which grows like n^6).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .check import check
from .formulation import Numbers, Scaling, Unbuilt
from .solve import Solution
from .transcription import FIXED

__all__ = ["solve_linear", "quadratic_form"]


def _spm(x):
    return sp.csc_matrix(x.sparse() if hasattr(x, "sparse") else x)


def _reduced(prob, sc):
    """``(A, z0, RA, r0, C, d, tr)`` at the problem's data in the units of ``sc``."""
    if prob.has_cost_terms:
        raise ValueError("method='linear' solves the jerk objective alone; added cost terms "
                         "need method='nlp'.")
    # bounds of the fixed values and of the via and user rows, from the shared assembly
    tr, _, inputs = prob.transcription(prob.solve_settings, sc)
    n, m = tr.n, tr.m
    lbx, ubx, lbg = inputs["lbx"], inputs["ubx"], inputs["lbg"]
    # the end positions and velocities are eliminated; fixed accelerations stay conditions
    fixed = np.unique(np.concatenate([tr.index(what, list(nodes)).ravel()
                                      for what, nodes in tr.fixed_vars if what in "qv"]))
    inner_q = np.setdiff1d(tr.index("q", np.arange(1, n - 1)).ravel(), fixed)
    others = np.setdiff1d(np.arange(tr.n_w), np.r_[fixed, inner_q])
    rel = ca.vec(tr.relations())
    rows = tr.g()[rel.numel():] if tr.blocks else ca.MX(0, 1)
    jac = ca.Function("jk_jac", [tr.w, tr.p], [ca.jacobian(rel, tr.w), ca.jacobian(rows, tr.w),
                                                rows]).expand()
    p = inputs["p"]
    Jrel, Jrows, rows0 = jac(np.zeros(tr.n_w), p)
    Jrel, Jrows = _spm(Jrel), _spm(Jrows)
    rows0 = np.asarray(rows0).ravel()
    target = lbg[rel.numel():]
    if not np.array_equal(target, inputs["ubg"][rel.numel():]):
        raise ValueError("method='linear' takes equality constraints only; "
                         "use method='nlp' for inequalities.")
    pinned = np.setdiff1d(np.flatnonzero(lbx == ubx), fixed)  # fixed accelerations
    if pinned.size:
        Jrows = sp.vstack([Jrows, sp.csr_matrix((np.ones(pinned.size),
                                                 (np.arange(pinned.size), pinned)),
                                                shape=(pinned.size, tr.n_w))]).tocsc()
        rows0 = np.r_[rows0, np.zeros(pinned.size)]
        target = np.r_[target, lbx[pinned]]
    xf = lbx[fixed]
    # relations: Jz z + Jq q* + Jf xf = 0  ->  z = A q* + z0 (eq. 23)
    lu = spla.splu(Jrel[:, others].tocsc())
    A = -lu.solve(Jrel[:, inner_q].toarray())
    z0 = -lu.solve(Jrel[:, fixed] @ xf)
    # jerk residuals sqrt(wn_j d_k) u_kj: linear in z
    u_idx = tr.index("u")
    wn = np.broadcast_to(sc.wn, (m,))
    weight = np.sqrt(wn[:, None] * np.asarray(tr.d_ref)[None, :])
    pos = np.full(tr.n_w, -1)
    pos[others] = np.arange(others.size)
    R = sp.csr_matrix((weight.ravel(), (np.arange(u_idx.size), pos[u_idx.ravel()])),
                      shape=(u_idx.size, others.size))
    RA = np.asarray(R @ A)
    r0 = np.asarray(R @ z0).ravel()
    # the other equalities (vias, fixed accelerations, user rows): C q* = d
    if Jrows.shape[0]:
        C = np.asarray(Jrows[:, inner_q].toarray() + Jrows[:, others] @ A)
        d = target - rows0 - Jrows[:, fixed] @ xf - Jrows[:, others] @ z0
    else:
        C, d = np.zeros((0, inner_q.size)), np.zeros(0)
    return dict(A=A, z0=z0, RA=RA, r0=r0, C=C, d=np.asarray(d).ravel(), tr=tr,
                inner=inner_q, fixed=fixed, others=others, xf=xf)


def quadratic_form(prob):
    """``(G, H, f0)`` of eqs. (26)-(28) at the current boundary data (dense arrays), in
    real units: ``sum_j w_j J_j(q*) = q*^T G q* + 2 H q* + f0`` with ``q* =
    vec(interior nodes)`` (joint by joint, node fastest)."""
    T = prob.span()
    sc = Scaling(np.zeros(prob.m), np.ones(prob.m), T, prob.weights / T**5)
    red = _reduced(prob, sc)
    RA, r0 = red["RA"], red["r0"]
    # the reduction orders q* node-major (joint fastest): reorder to joint-major
    n, m = prob.n, prob.m
    order = np.arange((n - 2) * m).reshape(n - 2, m).T.ravel()
    RA = RA[:, order]
    return RA.T @ RA, r0 @ RA, float(r0 @ r0)


def solve_linear(prob, settings, options):
    if options:
        raise ValueError(f"method='linear' takes no solver options, got {sorted(options)}.")
    if not prob.limits.is_empty():
        raise ValueError("method='linear' solves the problem without limits; "
                         "use method='nlp' with `limits`.")
    if prob.timing != FIXED:
        raise ValueError("method='linear' needs a fixed duration (no `time_weight`).")
    t0 = time.perf_counter()
    sc = prob.scaling(settings)
    red = _reduced(prob, sc)
    RA, r0, C, d = red["RA"], red["r0"], red["C"], red["d"]
    nr, k = RA.shape
    nc = C.shape[0]
    # min |RA z + r0|^2 s.t. C z = d, as the augmented system in (e, z, lambda)
    kkt = np.zeros((nr + k + nc, nr + k + nc))
    kkt[:nr, :nr] = np.eye(nr)
    kkt[:nr, nr:nr + k] = -RA
    kkt[nr:nr + k, :nr] = RA.T
    kkt[nr:nr + k, nr + k:] = C.T
    kkt[nr + k:, nr:nr + k] = C
    rhs = np.r_[r0, np.zeros(k), d]
    try:
        sol = sla.solve(kkt, rhs, check_finite=False)
    except (np.linalg.LinAlgError, sla.LinAlgWarning):
        sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
    resid = np.abs(kkt @ sol - rhs).max(initial=0.0)
    if not np.isfinite(resid) or resid > 1e-8 * (1.0 + np.abs(rhs).max(initial=0.0)):
        raise ValueError("the via points and fixed accelerations over-determine the "
                         "spline on this grid: add nodes to `times`.")
    qstar = sol[nr:nr + k]
    tr = red["tr"]
    w = np.zeros(tr.n_w)
    w[red["fixed"]] = red["xf"]
    w[red["inner"]] = qstar
    w[red["others"]] = red["A"] @ qstar + red["z0"]
    elapsed = time.perf_counter() - t0

    traj = prob.decode(Unbuilt(tr, []), Numbers({}, sc), w)
    e = RA @ qstar + r0
    chk = check(traj, prob.kinds, prob.m, None, settings.check_density)
    return Solution(trajectory=traj, jerk_cost=traj.jerk_cost, objective=float(e @ e) * sc.F0,
                    status="solved", iterations=None, solve_time=elapsed, build_time=0.0,
                    stats={"kkt_size": kkt.shape[0], "residual": float(resid)}, check=chk,
                    refinements=0, method="linear", solver="kkt")
