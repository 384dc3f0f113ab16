"""Solver plugins behind :meth:`JerkProblem.solve`: Ipopt and CasADi's QP plugins,
quiet by default, with their statuses mapped to typed errors."""

from __future__ import annotations

import contextlib
import os
import re
import sys

import casadi as ca

from ..exceptions import InfeasibleError, SolverError

__all__ = ["SolverSpec", "raise_for_status", "quiet_fds", "solver_errors", "casadi_reason",
           "QP_SOLVERS"]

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
    """Silence standard output and error while solving, at the C level (qpOASES prints
    a banner) and in Python's streams (CasADi writes there, e.g. the dump of a failing
    call's inputs, which a notebook or pytest would otherwise show)."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink), \
            contextlib.redirect_stderr(sink):
        try:
            saved = [os.dup(1), os.dup(2)]
        except OSError:  # no real file descriptors (embedded interpreters)
            yield
            return
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            yield
        finally:
            for fd, copy in zip((1, 2), saved, strict=True):
                os.dup2(copy, fd)
                os.close(copy)
            os.close(devnull)


_LOCATION = re.compile(r"^\.\.\./casadi/\S+?:\d+:\s*")


def casadi_reason(exc) -> str:
    """The one line of a CasADi error that says what went wrong, without the call
    chain, source locations and failed assertions around it; CasADi's option
    suggestions become "(did you mean a, b?)"."""
    text = str(exc)
    head, _, suggestions = text.partition("Did you mean one of the following?")
    keep = []
    for line in head.splitlines():
        line = _LOCATION.sub("", line.strip())
        if (not line or line.startswith("Error in Function::") or "Error calling" in line
                or (line.startswith("Assertion") and line.endswith("failed:"))):
            continue
        keep.append(line)
    reason = " ".join(keep[-2:]) if keep else text.strip().splitlines()[-1]
    names = re.findall(r'>\s*"([^"]+)"', suggestions)
    if names:
        reason += f" (did you mean {', '.join(names[:5])}?)"
    return reason


@contextlib.contextmanager
def solver_errors(spec):
    """Turn CasADi's exceptions while building or calling a solver into ours: a
    ``ValueError`` naming the options when the caller gave any (the problem itself is
    ours, so they are the suspects), else a ``SolverError`` with CasADi's reason."""
    try:
        yield
    except RuntimeError as exc:
        reason = casadi_reason(exc)
        if spec.options:
            names = ", ".join(f"`{k}`" for k in sorted(spec.options))
            raise ValueError(f"`solver={spec.name!r}` does not accept the options given "
                             f"({names}): {reason}") from None
        raise SolverError(f"{spec.name} failed: {reason}", status="exception") from None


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
