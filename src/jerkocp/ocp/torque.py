"""Torque-limited NLPs with compiled inverse-dynamics kernels.

Each torque sample ``k`` depends on ``z_k = (q, v, a)`` at one instant, an affine
function ``z = W x + W_p p`` of the decision variables. The torque, its Jacobian and
the Hessian of ``lambda^T tau`` with respect to ``z`` (one robot, any number of
samples) are generated as C by CasADi, compiled once per robot with the system C
compiler and cached on disk; Ipopt then gets ``jac_g`` and ``hess_lag`` assembled as
``blockdiag(J_k) W`` and ``W^T blockdiag(H_k) W``. This evaluates the exact second
derivatives of the RNEA about 15 times faster than CasADi's virtual machine. Without a
C compiler the problem falls back to the plain SX transcription (same result, slower).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from .._native.compile import cache_dir, compile_shared, compiler

__all__ = ["kernels", "build_torque_nlp"]

_KERNELS: dict = {}


def kernels(rnea):
    """Compiled ``(tau(z), J(z), H(z, l))`` for a CasADi inverse dynamics ``rnea`` with
    ``z = (q, v, a)``; ``None`` when no C compiler is usable."""
    m = rnea.numel_in(0)
    z = ca.SX.sym("z", 3 * m)
    lam = ca.SX.sym("l", m)
    tau = rnea(z[:m], z[m:2 * m], z[2 * m:])
    if not isinstance(tau, ca.SX):  # an MX-only function cannot be code-generated here
        return None
    key = rnea.serialize() if hasattr(rnea, "serialize") else str(rnea)
    digest = hashlib.sha256(key.encode() if isinstance(key, str) else key).hexdigest()[:16]
    if digest in _KERNELS:
        return _KERNELS[digest]
    if compiler() is None:
        _KERNELS[digest] = None
        return None
    funcs = [
        ca.Function("jk_tau", [z], [tau]),
        ca.Function("jk_jac", [z], [ca.densify(ca.jacobian(tau, z))]),
        ca.Function("jk_hes", [z, lam], [ca.densify(ca.hessian(ca.dot(lam, tau), z)[0])]),
    ]
    lib = cache_dir() / f"rnea_{digest}_v2.so"
    if not lib.exists():
        with tempfile.TemporaryDirectory() as tmp:
            cg = ca.CodeGenerator("kernels.c")
            for f in funcs:
                cg.add(f)
            cg.add(funcs[0].jacobian())  # "jac_jk_tau": CasADi's own derivative lookups
            cg.generate(tmp + os.sep)
            if not compile_shared(Path(tmp) / "kernels.c", lib):
                _KERNELS[digest] = None
                return None
    try:
        ext = tuple(ca.external(f.name(), str(lib)) for f in funcs)
    except RuntimeError:
        _KERNELS[digest] = None
        return None
    _KERNELS[digest] = ext
    return ext


def _blockdiag(mat, rows, cols):
    """Block-diagonal MX from the horizontal concatenation of N blocks (rows x cols)."""
    n = mat.shape[1] // cols
    blocks = ca.horzsplit(mat, list(range(0, n * cols + 1, cols)))
    return ca.diagcat(*blocks)


def build_torque_nlp(prob, spec, instants):
    """An Ipopt solver for ``prob`` with torque samples at ``instants`` and compiled
    derivatives; ``(solver, lbg, ubg)`` or ``None`` when kernels are unavailable."""
    S = prob._sym
    if S.free_time or not spec.nlp:
        return None
    kern = kernels(prob._rnea)
    if kern is None:
        return None
    tau_k, jac_k, hes_k = kern
    m = S.m
    N = len(instants)
    # the linear and user parts, in SX, with their own exact derivatives
    g_rest, lbg_rest, ubg_rest = prob._assemble(None)
    f_sx = prob._objective()
    lf = ca.SX.sym("lam_f")
    lg = ca.SX.sym("lam_g", g_rest.numel())
    F = ca.Function("f", [S.x, S.p], [f_sx])
    G = ca.Function("g", [S.x, S.p], [g_rest])
    JG = ca.Function("jg", [S.x, S.p], [ca.jacobian(g_rest, S.x)])
    HL = ca.Function("hl", [S.x, S.p, lf, lg],
                     [ca.triu(ca.hessian(lf * f_sx + ca.dot(lg, g_rest), S.x)[0])])
    # z = W x + Wp p at every instant, sample-major: (q, v, a) of sample k contiguous
    Zsx = ca.vertcat(*(S.at(instants, nu).T for nu in range(3)))  # (3m, N)
    zvec = ca.vec(Zsx)
    W = ca.Function("W", [S.x, S.p], [ca.jacobian(zvec, S.x), ca.jacobian(zvec, S.p)])
    Wx, Wp = (ca.DM(w) for w in W(np.zeros(S.n_x), np.zeros(S.p.numel())))
    X = ca.MX.sym("x", S.n_x)
    P = ca.MX.sym("p", S.p.numel())
    LF = ca.MX.sym("lam_f")
    LG = ca.MX.sym("lam_g", g_rest.numel() + m * N)
    Z = ca.reshape(ca.mtimes(Wx, X) + ca.mtimes(Wp, P), 3 * m, N)
    tau = ca.vec(tau_k.map(N)(Z))
    g = ca.vertcat(G(X, P), tau)
    J_tau = ca.mtimes(_blockdiag(jac_k.map(N)(Z), m, 3 * m), Wx)
    jac = ca.vertcat(JG(X, P), J_tau)
    lam_tau = ca.reshape(LG[g_rest.numel():], m, N)
    H_blocks = _blockdiag(hes_k.map(N)(Z, lam_tau), 3 * m, 3 * m)
    H = HL(X, P, LF, LG[:g_rest.numel()]) + ca.triu(ca.mtimes([Wx.T, H_blocks, Wx]))
    opts_ipopt = {"print_level": 5 if spec.verbose else 0, "sb": "yes"}
    opts_ipopt.update(spec.options)
    opts = {
        "ipopt": opts_ipopt, "print_time": spec.verbose, "error_on_fail": False,
        "jac_g": ca.Function("jac_g", [X, P], [g, jac], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("hess_lag", [X, P, LF, LG], [H],
                                ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]),
    }
    solver = ca.nlpsol("jerkocp", "ipopt", {"x": X, "p": P, "f": F(X, P), "g": g}, opts)
    bound = np.tile(prob.limits.max_torque * (1.0 - prob.torque_margin), N)
    return solver, np.r_[lbg_rest, -bound], np.r_[ubg_rest, bound]
