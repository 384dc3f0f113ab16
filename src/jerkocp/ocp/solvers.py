"""Solver plugins: Ipopt and CasADi's QP plugins, quiet by default, their statuses mapped
to typed errors; one place for Ipopt's options; the bounded cache of built solvers."""

from __future__ import annotations

import contextlib
import os
import re
import sys
import threading
from collections import OrderedDict

import casadi as ca
import numpy as np

from ..exceptions import InfeasibleError, SolverError

__all__ = ["SolverSpec", "raise_for_status", "solver_errors", "casadi_reason", "QP_SOLVERS",
           "ipopt_options", "BuiltCache", "BUILT", "c_output_silenced"]

#: QP plugins of CasADi that solve this library's QPs (see docs/benchmarks.md), with
#: options that keep them quiet and tight
QP_SOLVERS = {
    "qpoases": {"printLevel": "none", "sparse": True},
    "highs": {"highs": {"output_flag": False}},
}
#: plugins CasADi ships that fail on these problems; refused with the reason
REFUSED = {
    "osqp": "it stops at its iteration limit on the limited problems (ADMM: slow "
            "convergence on this ill-conditioned QP)",
    "daqp": "it needs a positive definite Hessian; the jerk integral is singular in the "
            "positions",
    "qrqp": "it does not converge on the limited problems",
    "proxqp": "it reports the limited problems primal infeasible (its augmented "
              "Lagrangian loses the exact spline relations)",
}
#: plugins that print on stdout whatever their options say (qpOASES its copyright notice
#: whenever it makes a problem object, HiGHS the errors of rejected options)
_BANNERS = {"qpoases", "highs"}
_IPOPT_OK = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}
_C_OUTPUT = threading.Lock()


@contextlib.contextmanager
def c_output_silenced(enabled=True):
    """Silence what C code prints on file descriptors 1 and 2, for the solvers that
    print regardless of their options (:data:`_BANNERS`). One thread at a time holds
    the swap (a lock), and the descriptors are always restored: the process's stdout
    and stderr are never left pointing elsewhere. Ipopt and the other plugins are kept
    quiet by their options and never come here."""
    if not enabled:
        yield
        return
    with _C_OUTPUT:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        try:
            saved = [os.dup(1), os.dup(2)]
        except OSError:  # no real file descriptors (embedded interpreters)
            yield
            return
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink), \
                    contextlib.redirect_stderr(sink):  # CasADi's own prints go here
                yield
        finally:
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(Exception):
                    stream.flush()
            for fd, copy in zip((1, 2), saved, strict=True):
                os.dup2(copy, fd)
                os.close(copy)
            os.close(devnull)
_IPOPT_INFEASIBLE = {"Infeasible_Problem_Detected"}
#: the restoration-phase iterations of an attempt that a retry can follow: when a start
#: that meets every limit sends Ipopt into its restoration phase, it seldom comes back,
#: and an uncapped phase takes seconds to give up
RESTO_CAP = 30
#: Ipopt's options for the attempts at a problem known to be feasible (its first guess
#: meets every limit) after one was reported infeasible, or stopped in a capped
#: restoration phase (a local verdict on a nonconvex problem: free durations between
#: waypoints): a small first barrier parameter (the start is feasible, so little
#: centring is needed), Ipopt's default one, Mehrotra's adaptive rule, each with the
#: restoration phase capped, then uncapped; a strategy already tried is skipped. The
#: second rung also keeps the filter from accepting a first step that leaves the
#: relations far more violated than it found them (Ipopt's ``theta_max_fact`` 10 instead
#: of 1e4): on free durations such a step, taken for its lower objective, is where the
#: solve goes astray (``TimeJerkProblem([0.2, 0.8, 0.3], time_weight=1,
#: initial_times=[0, 1.5, 3])`` was a SolverError after every other rung; with it, 9
#: iterations)
RETRIES = ({"mu_init": 1e-3, "resto.max_iter": RESTO_CAP},
           {"mu_init": 1e-3, "theta_max_fact": 10.0, "resto.max_iter": RESTO_CAP},
           {"mu_init": 0.1, "resto.max_iter": RESTO_CAP},
           {"mu_strategy": "adaptive", "resto.max_iter": RESTO_CAP},
           {"mu_init": 0.1}, {"mu_init": 1e-3, "mu_strategy": "adaptive"})
#: Ipopt's options on free durations (``solve_checked`` adds them): no "acceptable"
#: stop. Ipopt stops early when its tolerances have been nearly met for 15 iterations,
#: which from a bad start on free durations happened at points 1e4 to 3e9 times the
#: optimum's objective (4 of 70 random initial_times), returned as
#: Solved_To_Acceptable_Level: a success. Without it such a solve ends in SolverError;
#: the benchmark's paths and the random families reach Solve_Succeeded either way.
#: No forced iterative refinement of each step (Ipopt still refines a step whose
#: residual is too large): one back-solve per step instead of two, 10-20 % of the
#: solve time through 101 waypoints, the same optima in as many iterations or fewer
FREE_DURATION_OPTIONS = {"acceptable_iter": 0, "min_refinement_steps": 0}
#: Ipopt's defaults of the options the retries vary
_BARRIER_DEFAULTS = {"mu_init": 0.1, "mu_strategy": "monotone", "resto.max_iter": None,
                     "theta_max_fact": 1e4}


#: the problems are solved in scaled units (time by the duration, each joint by its
#: range), so MUMPS's own scaling of the KKT system only costs: without it and with
#: AMD ordering Ipopt takes fewer iterations and less time per iteration (time_optimal
#: on 101 UR5 waypoints: 30 iterations in 0.84 s against 45 in 1.82 s; the same optima)
MUMPS_OPTIONS = {"mumps_scaling": 0, "mumps_permuting_scaling": 0, "mumps_pivot_order": 0}


def ipopt_options(spec, qp=False):
    """Ipopt's options for a build: quiet unless ``verbose``, the caller's options last."""
    opts = {"print_level": 5 if spec.verbose else 0, "sb": "yes", **MUMPS_OPTIONS}
    if qp:
        opts.update(hessian_constant="yes", jac_c_constant="yes", jac_d_constant="yes")
    opts.update(spec.options)
    return opts


def nlpsol_options(spec, qp=False, **extra):
    """The options of ``casadi.nlpsol`` for Ipopt."""
    return {"ipopt": ipopt_options(spec, qp), "print_time": spec.verbose,
            "error_on_fail": False, **extra}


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
        if spec.given:
            names = ", ".join(f"`{k}`" for k in sorted(spec.given))
            raise ValueError(f"`solver={spec.name!r}` does not accept the options given "
                             f"({names}): {reason}") from None
        raise SolverError(f"{spec.name} failed: {reason}", status="exception") from None


#: Ipopt's options that take a number > 0, and those that take an integer in a range
#: (checked before Ipopt sees them: Ipopt prints a refused value on stdout, wraps 2^31
#: round, and runs no iteration at max_iter=inf)
_IPOPT_POSITIVE = {"tol", "acceptable_tol", "constr_viol_tol", "dual_inf_tol",
                   "compl_inf_tol", "acceptable_constr_viol_tol", "acceptable_dual_inf_tol",
                   "acceptable_compl_inf_tol", "mu_init", "mu_min", "max_wall_time",
                   "max_cpu_time", "bound_push", "bound_frac", "bound_relax_factor"}
_IPOPT_INTEGER = {"max_iter": (0, 2**31 - 1), "acceptable_iter": (0, 2**31 - 1),
                  "print_level": (0, 12)}


def _check_ipopt_option(key, value):
    flag = isinstance(value, (bool, np.bool_))
    real = isinstance(value, (int, float, np.integer, np.floating)) and not flag
    if not (real or flag):
        return  # (strings and the like: CasADi names the type mismatch)
    base = key.rsplit(".", 1)[-1]  # ("resto.max_iter": the restoration phase's)
    if base in _IPOPT_INTEGER:
        lo, hi = _IPOPT_INTEGER[base]
        if not (isinstance(value, (int, np.integer)) and not flag and lo <= value <= hi):
            raise ValueError(f"solver option `{key}` must be an integer in [{lo}, {hi}], "
                             f"got {value!r}.")
    elif base in _IPOPT_POSITIVE and not (real and np.isfinite(value) and value > 0):
        raise ValueError(f"solver option `{key}` must be a finite number > 0, got {value!r}.")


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

    def __init__(self, name, options, verbose=False, defaults=None):
        if not isinstance(name, str):
            raise TypeError("`solver` must be a string.")
        name = name.lower()
        if name in REFUSED:
            raise ValueError(f"`solver={name!r}` is not supported: {REFUSED[name]}; "
                             f"use 'ipopt' or one of {sorted(QP_SOLVERS)}.")
        if name != "ipopt" and name not in QP_SOLVERS:
            raise ValueError(f"`solver` must be 'ipopt' or one of {sorted(QP_SOLVERS)}, "
                             f"got {name!r}.")
        available = ca.has_nlpsol(name) if name == "ipopt" else ca.has_conic(name)
        if not available:
            raise ValueError(f"`solver={name!r}` is not available in this CasADi build.")
        # an option set to None is not set (as the library's own arguments)
        options = {k: v for k, v in options.items() if v is not None}
        for key, value in options.items():
            if isinstance(value, float) and value != value:
                raise ValueError(f"solver option `{key}` is NaN.")
            if name == "ipopt":
                _check_ipopt_option(str(key), value)
        self.name = name
        self.given = dict(options)  # the caller's: the suspects when CasADi refuses one
        self.options = {**(defaults or {}), **self.given}
        self.verbose = bool(verbose)
        self.nlp = name == "ipopt"
        self.key = (name, repr(sorted(self.options.items())), self.verbose)

    def with_defaults(self, **defaults):
        """The same spec, with option values the library chooses unless the caller did."""
        return SolverSpec(self.name, self.given, self.verbose,
                          {**defaults, **{k: v for k, v in self.options.items()
                                          if k not in self.given}})

    def barrier(self):
        """The barrier strategy these options give Ipopt (the options :data:`RETRIES`
        vary, with Ipopt's defaults where unset)."""
        return tuple(self.options.get(k, v) for k, v in _BARRIER_DEFAULTS.items())

    def retry(self, tried):
        """The spec of the next attempt after Ipopt reported a problem infeasible that
        is known to be feasible: the first rung of :data:`RETRIES` whose strategy is
        not in ``tried`` (options the caller set are kept), or ``None``."""
        if not self.nlp:
            return None
        base = {k: v for k, v in self.options.items() if k not in _BARRIER_DEFAULTS}
        for rung in RETRIES:
            spec = SolverSpec(self.name, self.given, self.verbose, {**base, **rung})
            if spec.barrier() not in tried:
                return spec
        return None

    @property
    def capped_restoration(self):
        """Whether the library capped Ipopt's restoration phase (a retry may follow)."""
        return "resto.max_iter" in self.options and "resto.max_iter" not in self.given

    def build(self, problem, is_qp, **extra):
        """An ``nlpsol`` (Ipopt) or ``qpsol`` (a QP plugin) for the problem dict;
        ``extra``: more ``nlpsol`` options (derivative functions)."""
        if self.nlp:
            return ca.nlpsol("jerkocp", "ipopt", problem, nlpsol_options(self, is_qp, **extra))
        if not is_qp:
            raise ValueError(f"`solver={self.name!r}` needs a QP: the objective must be "
                             "quadratic and every constraint linear.")
        opts = _merge(QP_SOLVERS[self.name], self.options)
        opts["error_on_fail"] = False
        with self.quiet():
            return ca.qpsol("jerkocp", self.name, problem, opts)

    def quiet(self):
        """A context silencing this plugin's C output, if it needs one (see
        :func:`c_output_silenced`)."""
        return c_output_silenced(self.name in _BANNERS and not self.verbose)


def raise_for_status(spec, stats):
    """The solver's status as a string; raise ``InfeasibleError`` / ``SolverError`` when
    it did not converge. With Ipopt's acceptable stop off (``acceptable_iter`` 0, as
    :data:`FREE_DURATION_OPTIONS` sets it) Solved_To_Acceptable_Level only comes from a
    failure past an "acceptable" point, which on free durations can be far from any
    optimum: not a success either."""
    status = stats.get("return_status", "unknown")
    status_s = str(status)
    if spec.nlp:
        fallback = (status_s == "Solved_To_Acceptable_Level"
                    and spec.options.get("acceptable_iter") == 0)
        if status_s in _IPOPT_OK and not fallback:
            return status_s
        if status_s in _IPOPT_INFEASIBLE:
            raise InfeasibleError("the limits admit no trajectory on this grid",
                                  status=status_s, stats=stats)
        raise SolverError("Ipopt did not converge", status=status_s, stats=stats)
    if stats.get("success", False):
        return status_s
    if "infeasib" in status_s.lower():
        raise InfeasibleError("the limits admit no trajectory on this grid",
                              status=status_s, stats=stats)
    raise SolverError(f"{spec.name} did not converge", status=status_s, stats=stats)


class BuiltCache:
    """A bounded, thread-safe cache of built solvers, keyed by problem structure, shared
    by every problem of the process: problems with the same structure (grid, limit
    kinds, samples, robot, solver and options) share one build, whatever their numbers.
    Each entry carries a lock: one CasADi solver is called by one thread at a time."""

    def __init__(self, size=32):
        self.size = size
        self._items = OrderedDict()
        self._lock = threading.Lock()
        self.builds = 0  # how many entries were built (for tests and benchmarks)

    def get(self, key, build):
        """The entry for ``key``, built by ``build()`` on a miss; ``(entry, lock, built)``
        with ``built`` True when this call built it."""
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:
                self._items.move_to_end(key)
                return hit[0], hit[1], False
        entry = build()
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:  # another thread built it meanwhile
                return hit[0], hit[1], False
            self._items[key] = (entry, threading.Lock())
            self.builds += 1
            while len(self._items) > self.size:
                self._items.popitem(last=False)
            return entry, self._items[key][1], True

    def clear(self):
        with self._lock:
            self._items.clear()


#: the process's cache of built solvers
BUILT = BuiltCache()
