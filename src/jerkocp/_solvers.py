"""Solver plugins behind :meth:`JerkProblem.solve`: Ipopt and CasADi's QP plugins,
quiet by default, with their statuses mapped to typed errors."""

from __future__ import annotations

import contextlib
import os
import sys

import casadi as ca

from .exceptions import InfeasibleError, SolverError

__all__ = ["SolverSpec", "raise_for_status", "quiet_fds", "QP_SOLVERS"]

#: QP plugins of CasADi, with options that keep them quiet and tight
QP_SOLVERS = {
    "qpoases": {"printLevel": "none", "sparse": True},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10,
                      "max_iter": 100000, "polish": True}},
    "highs": {"highs": {"output_flag": False}},
    "daqp": {},
    "proxqp": {"proxqp": {"eps_abs": 1e-10, "max_iter": 100000}},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
}
_IPOPT_OK = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}
_IPOPT_INFEASIBLE = {"Infeasible_Problem_Detected"}


@contextlib.contextmanager
def quiet_fds(enabled=True):
    """Silence the C-level standard output (qpOASES prints a banner) while solving."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no real file descriptor (embedded interpreters)
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _merge(base, extra):
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


class SolverSpec:
    """Which solver, with which options; builds the CasADi function for a problem."""

    def __init__(self, name, options, verbose=False):
        if not isinstance(name, str):
            raise TypeError("`solver` must be a string.")
        name = name.lower()
        if name != "ipopt" and name not in QP_SOLVERS:
            raise ValueError(f"`solver` must be 'ipopt' or one of {sorted(QP_SOLVERS)}, "
                             f"got {name!r}.")
        available = ca.has_nlpsol(name) if name == "ipopt" else ca.has_conic(name)
        if not available:
            raise ValueError(f"`solver={name!r}` is not available in this CasADi build.")
        self.name = name
        self.options = dict(options)
        self.verbose = bool(verbose)
        self.nlp = name == "ipopt"
        self.key = (name, repr(sorted(self.options.items())), self.verbose)

    def build(self, problem, is_qp):
        if self.nlp:
            ipopt = {"print_level": 5 if self.verbose else 0, "sb": "yes"}
            if is_qp:
                ipopt.update(hessian_constant="yes", jac_c_constant="yes",
                             jac_d_constant="yes")
            ipopt.update(self.options)
            opts = {"ipopt": ipopt, "print_time": self.verbose, "error_on_fail": False}
            return ca.nlpsol("jerkocp", "ipopt", problem, opts)
        if not is_qp:
            raise ValueError(f"`solver={self.name!r}` needs a QP: the objective must be "
                             "quadratic and every constraint linear.")
        opts = _merge(QP_SOLVERS[self.name], self.options)
        opts["error_on_fail"] = False
        with quiet_fds(not self.verbose):
            return ca.qpsol("jerkocp", self.name, problem, opts)


def raise_for_status(spec, stats):
    """The solver's status as a string; raise ``InfeasibleError`` / ``SolverError`` when
    it did not converge."""
    status = stats.get("return_status", "unknown")
    status_s = str(status)
    if spec.nlp:
        if status_s in _IPOPT_OK:
            return status_s
        if status_s in _IPOPT_INFEASIBLE:
            raise InfeasibleError("the limits admit no trajectory on this grid",
                                  status=status_s, stats=stats)
        raise SolverError("Ipopt did not converge", status=status_s, stats=stats)
    if stats.get("success", False):
        return status_s
    if "infeasib" in status_s.lower() or (spec.name == "daqp" and status_s == "-1"):
        raise InfeasibleError("the limits admit no trajectory on this grid",
                              status=status_s, stats=stats)
    raise SolverError(f"{spec.name} did not converge", status=status_s, stats=stats)
