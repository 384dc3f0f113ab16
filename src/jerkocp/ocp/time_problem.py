"""Time-jerk optimal planning through given waypoints (Gasparetto and Zanotto's setting).

Every node is a given waypoint; the interval durations ``h_i`` are the decision
variables, with the node accelerations. The objective is
``time_weight * T + jerk_weight * sum_j J_j`` with ``T = sum h_i`` and ``J_j`` the exact
jerk integral of eq. (12); the spline relations ``K(h) alpha = B(h, q)`` of eqs. (7)-(10)
are nonlinear equalities, so the problem is an NLP (Ipopt). Limits hold in continuous
time as in :class:`JerkProblem` (Bernstein bounds, node accelerations, interval jerks);
torques are enforced at the nodes and at sample instants, then checked densely.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._spline import ClampedCubicSpline
from .._validation import as_array, as_count, as_joint_values, as_margin, as_positive
from ..dynamics import robot_joints
from . import check as _verify
from .problem import limits_and_dynamics
from .solve import Solution
from .solvers import SolverSpec, solver_errors

__all__ = ["TimeJerkProblem"]


class TimeJerkProblem:
    """Choose the interval durations through fixed waypoints: min ``k_T T + k_J sum J``.

    Parameters
    ----------
    waypoints : array_like, shape (n,) or (n, n_dof)
        The node positions, n >= 2, passed in order.
    v_start, v_end : float or array_like, optional
        End velocities (default 0).
    time_weight : float
        ``k_T`` > 0, the price of one second.
    jerk_weight : float, optional
        ``k_J`` > 0 (default 1), the price of the jerk integral (summed over joints).
    limits : Limits, optional
        Velocity, acceleration, jerk, position and (with ``robot``) torque limits.
    robot : pinocchio.Model, casadi.Function or callable, optional
        Inverse dynamics for torque limits.
    initial_times : array_like, shape (n,), optional
        Strictly increasing node times to start from (and whose first entry is kept);
        by default one second per interval, or the time the velocity limit needs.
    torque_samples : int, optional
        Torque sample instants inside each interval, besides the nodes (default 1).
    hull_splits : int, optional
        Pieces per interval for the Bernstein bounds of velocity and position (default
        8). Waypoint intervals are long, and one piece bounds the curve loosely (by
        ``|jerk| h^2 / 8`` for velocity); k pieces tighten that k^2-fold.
    torque_margin, max_refinements : optional
        As for :class:`JerkProblem`: the relative back-off of the torque bound at the
        samples (1e-4), and the rounds that add the dense-check instants where a torque
        limit is exceeded (4).

    Examples
    --------
    >>> import jerkocp as jk
    >>> sol = jk.TimeJerkProblem([0.2, 0.8], time_weight=1.0).solve()
    >>> round(sol.duration, 4)  # minimises T + 144 dq^2 / T^5: T = (720 dq^2)^(1/6)
    2.5251
    """

    def __init__(self, waypoints, v_start=0.0, v_end=0.0, *, time_weight, jerk_weight=1.0,
                 limits=None, robot=None, initial_times=None, torque_samples=1,
                 hull_splits=8, torque_margin=1e-4, max_refinements=4):
        q = as_array(waypoints, "waypoints")
        if q.ndim not in (1, 2) or q.shape[0] < 2 or (q.ndim == 2 and q.shape[1] == 0):
            raise ValueError(f"`waypoints` must have shape (n,) or (n, n_dof) with n >= 2, "
                             f"got {q.shape}.")
        if not np.all(np.isfinite(q)):
            raise ValueError("`waypoints` must contain only finite values.")
        self._scalar = q.ndim == 1
        q2 = q[:, None] if q.ndim == 1 else q
        n, m = q2.shape
        rm = robot_joints(robot)
        if rm is not None and rm != m:
            raise ValueError(f"`robot` has {rm} joints but `waypoints` has {m}.")
        jd = as_joint_values(m, "`waypoints`", v_start=v_start, v_end=v_end)
        self.waypoints = q2
        self.n_dof = m
        self._v = jd.values
        self.time_weight = as_positive(time_weight, "time_weight")
        self.jerk_weight = as_positive(jerk_weight, "jerk_weight")
        self.limits, self._rnea = limits_and_dynamics(limits, robot, m)
        self.torque_samples = as_count(torque_samples, "torque_samples", 0)
        self.hull_splits = as_count(hull_splits, "hull_splits", 1)
        self.max_refinements = as_count(max_refinements, "max_refinements", 0)
        self.torque_margin = as_margin(torque_margin, "torque_margin")
        self._t0, self._h0 = self._initial(initial_times, n)
        self._solver_cache = {}

    def _initial(self, initial_times, n):
        if initial_times is not None:
            from .._validation import as_times

            t = as_times(initial_times, "initial_times")
            if t.size != n:
                raise ValueError(f"`initial_times` has {t.size} entries for {n} waypoints.")
            return float(t[0]), np.diff(t)
        dq = np.abs(np.diff(self.waypoints, axis=0)).max(axis=1)
        vmax = self.limits.max_velocity
        need = dq / (vmax.min() if vmax is not None else 1.0)
        return 0.0, np.maximum(1.0, 1.5 * need)

    def _build(self, spec, samples):
        key = (spec.key, tuple(samples))
        if key in self._solver_cache:
            return self._solver_cache[key]
        q = ca.DM(self.waypoints)
        n, m = self.waypoints.shape
        h = ca.SX.sym("h", n - 1)
        alpha = ca.SX.sym("alpha", n, m)
        x = ca.vertcat(h, ca.vec(alpha))
        hh = ca.repmat(h, 1, m)  # (n-1, m)
        dq = q[1:, :] - q[:-1, :]
        a0, a1 = alpha[:-1, :], alpha[1:, :]
        slope = dq / hh
        v_s = slope - hh * (2 * a0 + a1) / 6  # velocity at interval starts, eq. (2)
        v_e = slope + hh * (a0 + 2 * a1) / 6  # ... and at interval ends
        v1 = ca.DM(self._v["v_start"]).T
        vn = ca.DM(self._v["v_end"]).T
        # velocity continuity and the end velocities: eqs. (5)-(6)
        g = [v_s[0, :] - v1, v_e[n - 2, :] - vn]
        if n > 2:
            g.append(v_e[:-1, :] - v_s[1:, :])
        blocks = [(ca.vertcat(*g), 0.0, 0.0)]
        lim = self.limits
        if lim.max_velocity is not None:
            b = lim.max_velocity
            blocks.append((self._hull_points(q, h, alpha, "v"), -b, b))
        if lim.max_jerk is not None:
            b = lim.max_jerk
            d = a1 - a0
            jb = hh * ca.repmat(ca.DM(b).T, n - 1, 1)
            blocks.append((d - jb, -np.inf, 0.0))
            blocks.append((d + jb, 0.0, np.inf))
        if lim.min_position is not None or lim.max_position is not None:
            lo = np.full(m, -np.inf) if lim.min_position is None else lim.min_position
            hi = np.full(m, np.inf) if lim.max_position is None else lim.max_position
            blocks.append((self._hull_points(q, h, alpha, "q"), lo, hi))
        if lim.max_torque is not None:
            blocks.append(self._torque_block(q, h, alpha, samples))
        J = ca.sum1(ca.sum2((a1 - a0) ** 2 / hh))
        f = self.time_weight * ca.sum1(h) + self.jerk_weight * J
        gs, lbg, ubg = [], [], []
        for expr, lo, hi in blocks:
            gs.append(ca.vec(expr))
            lbg.append(np.broadcast_to(lo, expr.shape).ravel(order="F"))
            ubg.append(np.broadcast_to(hi, expr.shape).ravel(order="F"))
        opts_ipopt = {"print_level": 5 if spec.verbose else 0, "sb": "yes"}
        opts_ipopt.update(spec.options)
        with solver_errors(spec):
            solver = ca.nlpsol("jerkocp_time", "ipopt",
                               {"x": x, "f": f, "g": ca.vertcat(*gs)},
                               {"ipopt": opts_ipopt, "print_time": spec.verbose,
                                "error_on_fail": False})
        lbx = np.full(x.numel(), -np.inf)
        ubx = np.full(x.numel(), np.inf)
        lbx[: n - 1] = 1e-3 * float(np.min(self._h0))  # durations stay positive
        if len(self._solver_cache) >= 8:
            self._solver_cache.pop(next(iter(self._solver_cache)))
        if lim.max_acceleration is not None:
            idx = (n - 1) + np.arange(n * m).reshape((n, m), order="F")
            lbx[idx], ubx[idx] = -lim.max_acceleration, lim.max_acceleration
        built = (solver, np.concatenate(lbg), np.concatenate(ubg), lbx, ubx)
        self._solver_cache[key] = built
        return built

    @staticmethod
    def _state(q, h, alpha, i, f):
        """Position, velocity, acceleration (1, m) at fraction ``f`` of interval ``i``
        (eqs. 1-3, velocity as corrected)."""
        hi = h[i]
        b, a = f * hi, (1 - f) * hi
        ai, aj = alpha[i, :], alpha[i + 1, :]
        pos = (ai * a**3 / (6 * hi) + aj * b**3 / (6 * hi)
               + (q[i + 1, :] / hi - hi * aj / 6) * b + (q[i, :] / hi - hi * ai / 6) * a)
        vel = (-ai * a**2 / (2 * hi) + aj * b**2 / (2 * hi)
               + (q[i + 1, :] - q[i, :]) / hi - hi * (aj - ai) / 6)
        return pos, vel, ai * a / hi + aj * b / hi

    def _hull_points(self, q, h, alpha, kind):
        """Bernstein coefficients of velocity (``kind="v"``) or position (``"q"``) on
        ``hull_splits`` equal pieces of every interval: bounding them bounds the curve,
        with the conservativeness shrinking as the square of the number of pieces."""
        n = self.waypoints.shape[0]
        k = self.hull_splits
        rows = []
        for i in range(n - 1):
            for s in range(k):
                fa, fb = s / k, (s + 1) / k
                d = (fb - fa) * h[i]
                qa, va, aa = self._state(q, h, alpha, i, fa)
                qb, vb, _ = self._state(q, h, alpha, i, fb)
                if kind == "v":
                    rows += [va, va + d * aa / 2, vb]
                else:
                    rows += [qa + d * va / 3, qb - d * vb / 3]
        return ca.vertcat(*rows)

    def _torque_block(self, q, h, alpha, samples):
        n, m = self.waypoints.shape
        qs, vs, as_ = [], [], []
        for i, f in samples:
            pos, vel, acc = self._state(q, h, alpha, i, f)
            qs.append(pos)
            vs.append(vel)
            as_.append(acc)
        qs.append(q[n - 1, :])
        vs.append(ca.DM(self._v["v_end"]).T)
        as_.append(alpha[n - 1, :])
        N = len(qs)
        tau = self._rnea.map(N)(ca.vertcat(*qs).T, ca.vertcat(*vs).T, ca.vertcat(*as_).T).T
        b = self.limits.max_torque * (1.0 - self.torque_margin)
        return (tau, -b, b)

    def solve(self, *, verbose=False, **options):
        """Solve with Ipopt (``**options`` are Ipopt options) and return a :class:`Solution`
        whose ``times`` are the optimal node times; raises ``InfeasibleError`` or
        ``SolverError`` as :meth:`JerkProblem.solve` does."""
        spec = SolverSpec("ipopt", options, verbose)
        n, m = self.waypoints.shape
        qq = self.waypoints[:, 0] if self._scalar else self.waypoints
        v1 = self._v["v_start"][0] if self._scalar else self._v["v_start"]
        vn = self._v["v_end"][0] if self._scalar else self._v["v_end"]
        torque_fn = None if self._rnea is None else _verify.numeric_torque(self._rnea)
        t_init = self._t0 + np.r_[0.0, np.cumsum(self._h0)]
        start = ClampedCubicSpline(t_init, self.waypoints, self._v["v_start"], self._v["v_end"])
        x0 = np.r_[self._h0, start.accelerations.ravel(order="F")]
        _verify.check_end_velocities(self.limits, self._v["v_start"], self._v["v_end"])
        k = self.torque_samples
        samples = [(i, f) for i in range(n - 1) for f in np.arange(k + 1) / (k + 1)]

        def build(samples):
            solver, lbg, ubg, lbx, ubx = self._build(spec, samples)
            return solver, {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}

        def decode(x):
            return ClampedCubicSpline(self._t0 + np.r_[0.0, np.cumsum(x[: n - 1])], qq, v1, vn)

        def refine(samples, over, traj):
            times = traj.x  # (interval, fraction) of each instant, where the samples live
            idx = np.clip(np.searchsorted(times, over, side="right") - 1, 0, n - 2)
            frac = (over - times[idx]) / np.diff(times)[idx]
            return sorted(set(samples) | set(zip(idx.tolist(), frac.tolist(), strict=True)))

        out = _verify.solve_checked(
            spec, samples, x0, build=build, decode=decode, refine=refine, limits=self.limits,
            # waypoint intervals are long: check at least 2000 instants in all
            density=max(20, -(-2000 // (n - 1))), torque_fn=torque_fn,
            max_refinements=self.max_refinements, verbose=verbose)
        traj = out.trajectory
        return Solution(trajectory=traj, jerk_cost=traj.jerk_cost,
                        objective=float(out.result["f"]), success=True, status=out.status,
                        iterations=out.stats.get("iter_count"), solve_time=out.elapsed,
                        stats=out.stats, duration=traj.duration, times=traj.x,
                        check=out.check, refinements=out.rounds, method="nlp",
                        solver="ipopt", torque_fn=torque_fn)
