"""Torque-limited NLPs with compiled inverse-dynamics kernels.

Each torque sample ``k`` depends on its state ``z_k = (q, v, a, s)`` (the time scale
``s`` included), an affine function ``z = W w + z_0`` of the decision variables when the
node times are fixed or uniformly scaled. Ipopt then gets ``jac_g`` and ``hess_lag``
assembled from the compiled kernels (:mod:`jerkocp._native.rnea_kernels`) as
``blockdiag(J_k) W`` and ``W^T blockdiag(H_k) W``, and the rest of the problem from
CasADi's own derivatives. Free interval durations (the waypoint problems) make ``z = z(w)``
nonlinear: then ``jac_g`` is ``blockdiag(J_k) Z'(w)`` and ``hess_lag`` adds the curvature
of the states themselves, ``Z'^T blockdiag(H_k) Z' + d^2 (mu^T z) / dw^2`` with
``mu_k = J_k^T lambda_k``, ``Z'`` and the last term from CasADi (``z`` is a polynomial of
one interval's variables). Through three UR5 waypoints with torque limits this takes a
time-optimal solve from 2.4 s to 0.40 s (the mapped RNEA inside the CasADi graph cost 10 ms
per Hessian).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._native.rnea_kernels import kernels
from .solvers import nlpsol_options
from .transcription import FREE

__all__ = ["compiled_solver"]


def _blockdiag(mat, cols):
    """Block-diagonal MX from the horizontal concatenation of N blocks ``cols`` wide."""
    n = mat.shape[1] // cols
    return ca.diagcat(*ca.horzsplit(mat, list(range(0, n * cols + 1, cols))))


def compiled_solver(tr, f, rest, torque_block, spec, label="the robot"):
    """An Ipopt solver whose constraints are ``[relations; rest blocks; torques]``, the
    torques through compiled kernels; ``None`` when that route does not apply."""
    if not spec.nlp or tr.dynamics is None:
        return None
    kern = kernels(tr.dynamics, label)
    if kern is None:
        return None
    tau_k, jac_k, hes_k = kern
    m = tr.m
    idx, frac = torque_block.meta["samples"]
    N = idx.size
    q, v, a = tr.states_at(idx, frac)
    s = tr.s if isinstance(tr.s, ca.MX) else ca.MX(1.0)
    Z = ca.vertcat(q, v, a, ca.repmat(s, 1, N))  # (3m + 1, N), affine in w
    zvec = ca.vec(Z)
    free = tr.timing == FREE
    if free:  # z(w) nonlinear: its value, Jacobian and curvature as functions of w
        mu = ca.MX.sym("mu", zvec.numel())
        ZF = ca.Function("z", [tr.w], [zvec, ca.jacobian(zvec, tr.w)]).expand()
        ZH = ca.Function("d2z", [tr.w, mu],
                         [ca.triu(ca.hessian(ca.dot(mu, zvec), tr.w)[0])]).expand()
    else:
        lin = ca.Function("W", [tr.w], [ca.jacobian(zvec, tr.w), zvec])
        Wx, z0 = lin(np.zeros(tr.n_w))
        Wx, z0 = ca.DM(Wx), ca.DM(z0)
    kp = ca.vertcat(tr.param("c"), tr.param("r"), tr.param("T0"))
    g_rest = tr.g(rest)
    X = ca.MX.sym("x", tr.n_w)
    P = ca.MX.sym("p", tr.p.numel())
    n_rest = g_rest.numel()
    lf = ca.MX.sym("lam_f")
    lg = ca.MX.sym("lam_g", n_rest)
    F = ca.Function("f", [tr.w, tr.p], [f])
    G = ca.Function("g", [tr.w, tr.p], [g_rest])
    JG = ca.Function("jg", [tr.w, tr.p], [ca.jacobian(g_rest, tr.w)])
    HL = ca.Function("hl", [tr.w, tr.p, lf, lg],
                     [ca.triu(ca.hessian(lf * f + ca.dot(lg, g_rest), tr.w)[0])])
    KP = ca.Function("kp", [tr.p], [kp])(P)
    LF = ca.MX.sym("lam_f")
    LG = ca.MX.sym("lam_g", n_rest + m * N)
    if free:
        zx, Wx = ZF(X)
        Zx = ca.reshape(zx, 3 * m + 1, N)
    else:
        Zx = ca.reshape(ca.mtimes(Wx, X) + z0, 3 * m + 1, N)
    Kx = ca.repmat(KP, 1, N)
    tau = ca.vec(tau_k.map(N)(Zx, Kx))
    g = ca.vertcat(G(X, P), tau)
    J_blocks = _blockdiag(jac_k.map(N)(Zx, Kx), 3 * m + 1)
    J_tau = ca.mtimes(J_blocks, Wx)
    jac = ca.vertcat(JG(X, P), J_tau)
    lam_tau = ca.reshape(LG[n_rest:], m, N)
    H_blocks = _blockdiag(hes_k.map(N)(Zx, Kx, lam_tau), 3 * m + 1)
    H = HL(X, P, LF, LG[:n_rest]) + ca.triu(ca.mtimes([Wx.T, H_blocks, Wx]))
    if free:
        H = H + ZH(X, ca.mtimes(J_blocks.T, ca.vec(lam_tau)))
    opts = nlpsol_options(
        spec, no_nlp_grad=True, calc_lam_p=False,  # no derivative of tau_k needed
        jac_g=ca.Function("jac_g", [X, P], [g, jac], ["x", "p"], ["g", "jac_g_x"]),
        hess_lag=ca.Function("hess_lag", [X, P, LF, LG], [H],
                             ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]))
    return ca.nlpsol("jerkocp", "ipopt", {"x": X, "p": P, "f": F(X, P), "g": g}, opts)
