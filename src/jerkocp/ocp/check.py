"""Checks of a returned trajectory against its limits: analytic extrema and dense samples.

No solution is returned as a success unless it passes these checks: a limit exceeded by
more than ``RTOL`` (relative) makes the solve fail.
"""

from __future__ import annotations

import functools
import time
from typing import NamedTuple

import numpy as np

from ..exceptions import InfeasibleError, SolverError
from .solvers import quiet_fds, raise_for_status, solver_errors

__all__ = ["RTOL", "dense_instants", "peaks", "torque_along", "LimitCheck",
           "torque_excess_instants", "violation_error", "numeric_torque",
           "check_end_velocities", "solve_checked", "Checked"]

#: relative tolerance of every limit check
RTOL = 1e-6


def dense_instants(t, per_interval):
    """``per_interval`` equally spaced instants on every interval, both ends included."""
    h = np.diff(t)
    frac = np.arange(per_interval) / per_interval
    inner = (t[:-1, None] + h[:, None] * frac).ravel()
    return np.r_[inner, t[-1]]


def _interval_extrema_velocity(c, x):
    """Velocity at the interior stationary point of each interval (where the linear
    acceleration crosses zero), NaN where there is none. c: (4, n-1, m)."""
    h = np.diff(x)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = -c[1] / (3.0 * c[0])
    ok = np.isfinite(tau) & (tau > 0) & (tau < h)
    tau = np.where(ok, tau, 0.0)
    v = 3 * c[0] * tau**2 + 2 * c[1] * tau + c[2]
    return np.where(ok, v, np.nan)


def _interval_extrema_position(c, x):
    """Positions at the interior roots of the velocity on each interval (NaN if none)."""
    h = np.diff(x)[:, None]
    A, B, C = 3 * c[0], 2 * c[1], c[2]
    out = []
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = B * B - 4 * A * C
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        quad = np.abs(A) > 1e-300
        for sign in (1.0, -1.0):
            r = np.where(quad, (-B + sign * sq) / (2 * A), -C / B)
            ok = np.isfinite(r) & (r > 0) & (r < h)
            r = np.where(ok, r, 0.0)
            qv = ((c[0] * r + c[1]) * r + c[2]) * r + c[3]
            out.append(np.where(ok, qv, np.nan))
    return np.concatenate(out, axis=0)


def _nanmax_abs(*arrays):
    return np.nanmax(np.abs(np.concatenate([np.atleast_2d(a) for a in arrays], axis=0)), axis=0)


class LimitCheck:
    """Peak values of a trajectory next to its limits.

    Attributes
    ----------
    peaks : dict of str -> ndarray (n_dof,)
        ``max |v|``, ``max |a|``, ``max |j|``, ``max |tau|`` and ``min q`` / ``max q``.
    limits : dict of str -> ndarray (n_dof,)
    ratios : dict of str -> float
        Worst ``peak / limit`` over the joints (position: the worst overshoot relative
        to the range); 1 means exactly at the limit.
    """

    def __init__(self, peaks, limits, ratios):
        self.peaks, self.limits, self.ratios = peaks, limits, ratios

    def violations(self, rtol=RTOL):
        """Names of the limits exceeded by more than ``rtol``."""
        return [k for k, r in self.ratios.items() if r > 1.0 + rtol]

    def __repr__(self):
        body = ", ".join(f"{k}: {v:.6g}" for k, v in self.ratios.items())
        return f"LimitCheck({body})"


def peaks(traj, limits, per_interval=20, torque=None):
    """Check ``traj`` (2-D coefficients) against resolved ``limits``.

    ``torque`` is ``None`` or a callable giving torques (N, m) at instants, evaluated
    on the dense sampling only. Returns a :class:`LimitCheck`.
    """
    c = traj.c if traj.c.ndim == 3 else traj.c[..., None]
    x = traj.x
    dense = dense_instants(x, per_interval)
    vals = traj(dense, 0), traj(dense, 1)
    q_d, v_d = (v if v.ndim == 2 else v[:, None] for v in vals)
    q_n = np.vstack([c[3], q_d[-1:]])
    v_n = np.vstack([c[2], v_d[-1:]])
    a_n = np.vstack([2 * c[1], 6 * c[0][-1:] * (x[-1] - x[-2]) + 2 * c[1][-1:]])
    peak = {
        "velocity": _nanmax_abs(v_n, v_d, _interval_extrema_velocity(c, x)),
        "acceleration": _nanmax_abs(a_n),
        "jerk": _nanmax_abs(6 * c[0]),
    }
    qx = _interval_extrema_position(c, x)
    q_all = np.concatenate([q_n, q_d, qx], axis=0)
    peak["min_position"] = np.nanmin(q_all, axis=0)
    peak["max_position"] = np.nanmax(q_all, axis=0)
    lim, ratio = {}, {}
    for kind, field in (("velocity", "max_velocity"), ("acceleration", "max_acceleration"),
                        ("jerk", "max_jerk")):
        bound = getattr(limits, field)
        if bound is not None:
            lim[kind] = bound
            ratio[kind] = float(np.max(peak[kind] / bound))
    lo, hi = limits.min_position, limits.max_position
    span = None
    if lo is not None and hi is not None:
        span = hi - lo
    if lo is not None:
        lim["min_position"] = lo
        scale = span if span is not None else np.maximum(np.abs(lo), 1.0)
        ratio["min_position"] = float(1.0 + np.max((lo - peak["min_position"]) / scale))
    if hi is not None:
        lim["max_position"] = hi
        scale = span if span is not None else np.maximum(np.abs(hi), 1.0)
        ratio["max_position"] = float(1.0 + np.max((peak["max_position"] - hi) / scale))
    if torque is not None:
        tau = torque(dense)
        peak["torque"] = np.max(np.abs(tau), axis=0)
        if limits.max_torque is not None:
            lim["torque"] = limits.max_torque
            ratio["torque"] = float(np.max(peak["torque"] / limits.max_torque))
    return LimitCheck(peak, lim, ratio)


def numeric_torque(rnea):
    """``tau(q, v, a)`` on (m, N) arrays of N instants from CasADi inverse dynamics."""

    def tau(q, v, a):
        return rnea.map(q.shape[1])(q, v, a)

    return tau


def torque_along(rnea_numeric, traj, instants):
    """Torques (N, m) along ``traj`` at ``instants`` from a numeric inverse dynamics
    ``rnea_numeric(q (m, N), v, a) -> tau (m, N)``."""
    q, v, a = (np.atleast_2d(traj(instants, k).T) for k in range(3))
    if traj.c.ndim == 2:
        q, v, a = q.reshape(1, -1), v.reshape(1, -1), a.reshape(1, -1)
    return np.asarray(rnea_numeric(q, v, a)).T


def torque_excess_instants(along, x, per_interval, max_torque):
    """The dense-check instants (real time) where ``|tau|`` exceeds ``max_torque`` by more
    than ``RTOL``; ``along(instants) -> tau (N, m)``. Refinement rounds enforce the limit
    exactly there."""
    dense = dense_instants(x, per_interval)
    excess = np.max(np.abs(along(dense)) / max_torque - 1.0, axis=1)
    return dense[excess > RTOL]


def violation_error(check, bad, rounds, status, stats):
    """The ``SolverError`` for a result that exceeds the limits named in ``bad``."""
    return SolverError(
        "the solution violates " + ", ".join(
            f"{k} (peak/limit = {check.ratios[k]:.8g})" for k in bad)
        + (f" after {rounds} refinement rounds" if rounds else ""),
        status=status, stats=stats)


def check_end_velocities(limits, v_start, v_end):
    """Raise ``InfeasibleError`` when an end velocity already exceeds ``max_velocity``."""
    if limits.max_velocity is None:
        return
    for name, v in (("v_start", v_start), ("v_end", v_end)):
        j = np.flatnonzero(np.abs(v) > limits.max_velocity * (1 + RTOL))
        if j.size:
            raise InfeasibleError(f"`{name}` exceeds `max_velocity` on joint index {j[0]}.")


class Checked(NamedTuple):
    """What :func:`solve_checked` returns: the verified trajectory and the last solve."""

    trajectory: object
    result: dict
    stats: dict
    status: str
    check: LimitCheck
    rounds: int
    elapsed: float


def solve_checked(spec, samples, x0, *, build, decode, refine, limits, density,
                  torque_fn, max_refinements, verbose):
    """Solve, check the result on its analytic extrema and a dense sampling, and while
    only torque is exceeded (at most ``max_refinements`` times) add the violating
    instants to the torque samples and solve again from the last result.

    ``build(samples) -> (solver, call arguments but x0)``; ``decode(x) -> trajectory``;
    ``refine(samples, instants, trajectory) -> samples`` with the dense-check instants
    (real time) where torque was exceeded. Raises the solver's ``InfeasibleError`` or
    ``SolverError``, or the ``SolverError`` of :func:`violation_error`.
    """
    elapsed, rounds = 0.0, 0
    while True:
        solver, args = build(samples)
        t0 = time.perf_counter()
        with quiet_fds(not verbose), solver_errors(spec):
            res = solver(x0=x0, **args)
        elapsed += time.perf_counter() - t0
        stats = solver.stats()
        status = raise_for_status(spec, stats)
        x = np.asarray(res["x"]).ravel()
        traj = decode(x)
        along = None if torque_fn is None else functools.partial(torque_along, torque_fn, traj)
        check = peaks(traj, limits, density, torque=along)
        bad = check.violations()
        if not bad:
            return Checked(traj, res, stats, status, check, rounds, elapsed)
        if bad != ["torque"] or rounds >= max_refinements:
            raise violation_error(check, bad, rounds, status, stats)
        over = torque_excess_instants(along, traj.x, density, limits.max_torque)
        samples = refine(samples, over, traj)
        x0 = x
        rounds += 1
