"""``JerkProblem.solve(method="linear")``: the paper's route on the CasADi problem.

CasADi's derivatives of the problem's own expressions give every matrix of section 5:
the Jacobians of ``K alpha - B`` with respect to ``alpha`` (``K``, eq. 8) and to the
interior positions ``q*`` (``-B*``, eq. 22), so that ``alpha = A q* + a0`` with
``A = K^{-1} B*`` (eq. 23); the Jacobian ``R`` of the weighted jerk residuals
``sqrt(w_j / h_i) (alpha_{i+1} - alpha_i)`` (``E = R^T R``, eq. 13). Then
``G = A^T R^T R A`` and ``H = a0^T R^T R A`` (eqs. 26-27), and the optimality condition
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

from .._spline import ClampedCubicSpline

__all__ = ["solve_linear", "quadratic_form"]


def _functions(prob):
    """A CasADi function of the parameters giving the Jacobians of section 5."""
    cached = prob._cache.get("linear")
    if cached is not None:
        return cached
    if prob._user_f:
        raise ValueError("method='linear' solves the jerk objective alone; added cost terms "
                         "need method='nlp'.")
    S = prob._sym
    z = ca.vec(S.q_inner)
    a = ca.vec(S.alpha)
    d = S.alpha[1:, :] - S.alpha[:-1, :]
    scale = np.sqrt(prob.weights[None, :] / S.h[:, None])
    resid = ca.vec(d * ca.DM(scale))
    rel = ca.vec(S.spline_relations())
    eqs = [ca.vec(e) for e in prob._equalities[1:]]
    for expr, lo, hi in prob._user_g:
        if not np.array_equal(lo, hi):
            raise ValueError("method='linear' takes equality constraints only; "
                             "use method='nlp' for inequalities.")
        eqs.append(ca.vec(expr) - ca.DM(np.asarray(lo).ravel(order="F")))
    eq = ca.vertcat(*eqs) if eqs else ca.SX(0, 1)
    both = ca.vertcat(z, a)
    for name, e in (("constraints", eq), ("spline relations", rel)):
        if e.numel() and not ca.is_linear(e, both):
            raise ValueError(f"method='linear' needs linear {name}.")
    zero_z, zero_a = ca.DM.zeros(z.shape), ca.DM.zeros(a.shape)

    def at0(e):
        return ca.substitute(ca.substitute(e, z, zero_z), a, zero_a)

    outs = [ca.jacobian(resid, a), ca.jacobian(rel, a), ca.jacobian(rel, z), at0(rel),
            ca.jacobian(eq, z), ca.jacobian(eq, a), at0(eq)]
    fn = ca.Function("jerk_section5", [S.p], outs, ["p"],
                     ["R", "K", "Bz", "rel0", "Cz", "Ca", "eq0"])
    prob._cache["linear"] = fn
    return fn


def _matrices(prob):
    """Numeric (A, a0, R, C, d) at the current boundary data."""
    out = _functions(prob)(p=prob._param_values())

    def spm(x):
        return sp.csc_matrix(x.sparse() if hasattr(x, "sparse") else x)

    R, K, Bz, Cz, Ca = (spm(out[k]) for k in ("R", "K", "Bz", "Cz", "Ca"))
    rel0 = np.asarray(out["rel0"]).ravel()
    eq0 = np.asarray(out["eq0"]).ravel()
    lu = spla.splu(K.tocsc())
    A = -lu.solve(Bz.toarray())  # alpha = A q* + a0: eq. (23)
    a0 = -lu.solve(rel0)
    C = (Cz + Ca @ A) if Cz.shape[0] else np.zeros((0, A.shape[1]))
    C = np.asarray(C.toarray() if sp.issparse(C) else C)
    dvec = -(eq0 + Ca @ a0) if Cz.shape[0] else np.zeros(0)
    return A, a0, R, C, np.asarray(dvec).ravel()


def quadratic_form(prob):
    """``(G, H, f0)`` of eqs. (26)-(28) at the current boundary data (dense arrays):
    ``sum_j w_j J_j(q*) = q*^T G q* + 2 H q* + f0`` with ``q* = vec(interior nodes)``."""
    A, a0, R, _, _ = _matrices(prob)
    RA = R @ A
    r0 = R @ a0
    return RA.T @ RA, r0 @ RA, float(r0 @ r0)


def solve_linear(prob, options):
    from . import check as _verify
    from .solve import Solution

    if options:
        raise ValueError(f"method='linear' takes no solver options, got {sorted(options)}.")
    if not prob.limits.is_empty():
        raise ValueError("method='linear' solves the problem without limits; "
                         "use method='nlp' with `limits`.")
    if prob.time_weight is not None:
        raise ValueError("method='linear' needs a fixed duration (no `time_weight`).")
    t0 = time.perf_counter()
    A, a0, R, C, d = _matrices(prob)
    RA = np.asarray(R @ A)
    r0 = np.asarray(R @ a0).ravel()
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
    z = sol[nr:nr + k]
    elapsed = time.perf_counter() - t0
    S, b = prob._sym, prob._bound
    q = np.vstack([b["q_start"][None], z.reshape((S.n - 2, S.m), order="F"),
                   b["q_end"][None]])
    if prob._scalar:
        traj = ClampedCubicSpline(prob.times, q[:, 0], b["v_start"][0], b["v_end"][0])
    else:
        traj = ClampedCubicSpline(prob.times, q, b["v_start"], b["v_end"])
    e = RA @ z + r0
    check = _verify.peaks(traj, prob.limits, prob.check_density)
    return Solution(trajectory=traj, jerk_cost=traj.jerk_cost, objective=float(e @ e),
                    success=True, status="solved", iterations=None, solve_time=elapsed,
                    stats={"kkt_size": kkt.shape[0], "residual": float(resid)},
                    duration=traj.duration, times=traj.x, check=check, refinements=0,
                    method="linear", solver="kkt", torque_fn=None)
