"""Constrained jerk-optimal planning: the spline's node values as CasADi decision
variables, the objective ``sum_j w_j J_j(alpha)`` of eqs. (12) and (25), and limits.

The transcription is sparse: interior node positions and node accelerations are the
variables, ``K alpha = B`` (eqs. 7-10) are linear equalities, constant bounds are passed
as bounds. Velocity and position limits hold in continuous time through the Bernstein
(convex-hull) bound of each interval's polynomial, acceleration limits at the nodes are
exact (it is linear per interval), jerk is constant per interval. Torques (via a
callable or CasADi function for inverse dynamics) are enforced at sample instants and
checked densely afterwards, with refinement rounds.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._closed_form import _as_via, minimize_jerk
from .._spline import ClampedCubicSpline
from .._validation import as_array, as_count, as_joint_values, as_margin, as_positive, as_times
from ..dynamics import as_inverse_dynamics, inertia_diagonal, robot_joints
from ..exceptions import InfeasibleError
from . import check as _verify
from .limits import Limits
from .solve import Solution
from .solvers import SolverSpec, solver_errors
from .transcription import SplineSymbols

__all__ = ["JerkProblem", "Solution"]


def limits_and_dynamics(limits, robot, m):
    """``(limits resolved to m joints, inverse dynamics or None)``, checked together:
    torque limits need a robot."""
    if limits is None:
        limits = Limits()
    if not isinstance(limits, Limits):
        raise TypeError("`limits` must be a jerkocp.Limits.")
    limits = limits.resolve(m)
    rnea = as_inverse_dynamics(robot, m)
    if limits.max_torque is not None and rnea is None:
        raise ValueError("`limits.max_torque` needs a `robot` (inverse dynamics).")
    return limits, rnea


class JerkProblem:
    """Jerk-optimal planning on a time grid with limits, as a CasADi NLP (or QP).

    Parameters
    ----------
    times : array_like, shape (n,)
        Strictly increasing node times (s). n >= 3.
    q_start, q_end, v_start, v_end : float or array_like, shape (n_dof,)
        Boundary positions and velocities.
    limits : Limits, optional
        Velocity, acceleration, jerk, position and torque limits.
    robot : pinocchio.Model, casadi.Function or callable, optional
        Inverse dynamics ``(q, v, a) -> tau`` for torque limits and inertia weights.
    a_start, a_end : float or array_like, optional
        Fixed end accelerations (``None``: free).
    via : sequence of (time, position), optional
        Positions to pass through at times inside the span (not only at nodes).
    weights : array_like (n_dof,), float or ``"inertia"``, optional
        Weights ``w_j`` of the joints' jerk integrals; ``"inertia"`` uses the diagonal
        of the joint-space inertia matrix ``M(q)`` at the mid configuration
        ``(q_start + q_end) / 2`` (needs ``robot``).
    time_weight : float, optional
        ``k_T``: the duration becomes free (the grid is scaled uniformly) and the
        objective is ``k_T T + sum_j w_j J_j``. Via times then scale with the grid.
    torque_samples : int, optional
        Torque sample instants inside each interval, besides the nodes (default 1).
    check_density : int, optional
        Instants per interval of the dense check of the result (default 20, >= 20).
    max_refinements : int, optional
        Torque refinement rounds at most (default 4).
    torque_margin : float, optional
        Relative back-off of the torque bound at the sample instants (default 1e-4):
        the torque between samples can exceed its value at the samples by a little,
        and the margin usually absorbs that, saving a refinement round. The dense
        check always uses the true limit.

    Examples
    --------
    >>> import numpy as np
    >>> import jerkocp as jk
    >>> t = np.linspace(0.0, 2.0, 41)
    >>> free = jk.JerkProblem(t, 0.2, 0.8).solve()
    >>> abs(free.jerk_cost / jk.minimize_jerk(t, 0.2, 0.8).jerk_cost - 1) < 1e-8
    True
    >>> sol = jk.JerkProblem(t, 0.2, 0.8, limits=jk.Limits(max_velocity=0.4)).solve()
    >>> sol.success, bool(sol.check.peaks["velocity"][0] <= 0.4 * (1 + 1e-6))
    (True, True)
    """

    def __init__(self, times, q_start, q_end, v_start=0.0, v_end=0.0, *, limits=None,
                 robot=None, a_start=None, a_end=None, via=None, weights=None,
                 time_weight=None, torque_samples=1, check_density=20, max_refinements=4,
                 torque_margin=1e-4):
        t = as_times(times)
        if t.size < 3:
            raise ValueError("`times` must have at least three nodes for the NLP "
                             "(use `minimize_jerk` on two).")
        robot_m = robot_joints(robot)
        jd = as_joint_values(robot_m, "`robot`", q_start=q_start, q_end=q_end,
                             v_start=v_start, v_end=v_end, a_start=a_start, a_end=a_end)
        m = jd.n_dof
        via_times, via_q = _as_via(via, t, None if jd.scalar and robot_m is None else m)
        if via_q is not None and via_q.shape[1] != m:
            if jd.scalar:
                m = via_q.shape[1]
                jd = as_joint_values(m, **jd.values)
            else:
                raise ValueError(f"`via` positions have {via_q.shape[1]} joints but the "
                                 f"boundary data has {m}.")
        self._scalar = jd.scalar and via_q is None and robot_m is None
        self.times = t
        self.n_dof = m
        self._bound = jd.values
        self._via_times = via_times
        self._via_q = via_q
        self.limits, self._rnea = limits_and_dynamics(limits, robot, m)
        self.weights = self._weights(weights)
        if time_weight is not None:
            time_weight = as_positive(time_weight, "time_weight")
        self.time_weight = time_weight
        self.torque_samples = as_count(torque_samples, "torque_samples", 0)
        self.check_density = as_count(check_density, "check_density", 20)
        self.max_refinements = as_count(max_refinements, "max_refinements", 0)
        self.torque_margin = as_margin(torque_margin, "torque_margin")
        # SX throughout; torque samples get compiled kernels instead (see _torque.py)
        self._sym = SplineSymbols(t, m, len(via_times), free_time=time_weight is not None)
        self._user_g = []
        self._user_f = []
        self._cache = {}
        self._build_kinematics()

    # ------------------------------------------------------------------ set-up helpers
    def _weights(self, weights):
        m = self.n_dof
        if weights is None:
            return np.ones(m)
        if isinstance(weights, str):
            if weights != "inertia":
                raise ValueError(f"`weights` must be per-joint numbers or 'inertia', "
                                 f"got {weights!r}.")
            if self._rnea is None:
                raise ValueError("`weights='inertia'` needs a `robot`.")
            q_mid = 0.5 * (self._bound["q_start"] + self._bound["q_end"])
            return inertia_diagonal(self._rnea, q_mid)
        w = as_array(weights, "weights")
        if w.ndim > 1 or (w.ndim == 1 and w.size != m):
            raise ValueError(f"`weights` must be a scalar or have {m} entries, got {w.shape}.")
        if not np.all(np.isfinite(w) & (w > 0)):
            raise ValueError("`weights` must be positive and finite.")
        return np.broadcast_to(w, (m,)).astype(float)

    def _build_kinematics(self):
        """Equalities and kinematic limits: blocks of (expr (N, m), lower, upper)."""
        S, lim = self._sym, self.limits
        s = S.scale
        free = S.free_time
        n, m = S.n, S.m
        eq = [S.spline_relations()]
        if self._bound["a_start"] is not None:
            eq.append(S.alpha[0, :] - S.a_start * s**2)
        if self._bound["a_end"] is not None:
            eq.append(S.alpha[n - 1, :] - S.a_end * s**2)
        for k, tau in enumerate(self._via_times):
            eq.append(S.at([tau], 0) - S.via_q[k])
        self._equalities = eq
        blocks = [(e, 0.0, 0.0) for e in eq]
        lbx = np.full(S.n_x, -np.inf)
        ubx = np.full(S.n_x, np.inf)
        if free:
            lbx[-1], ubx[-1] = 0.05, 20.0  # the grid may shrink or grow 20-fold

        def sym_bound(expr, bound, power):
            if not free:
                return [(expr, -bound, bound)]
            b = ca.DM(bound.reshape(1, -1))
            scaled = ca.repmat(b, expr.shape[0], 1) * s**power
            return [(expr - scaled, -np.inf, 0.0), (expr + scaled, 0.0, np.inf)]

        if lim.max_velocity is not None:
            blocks += sym_bound(S.velocity_control_points(), lim.max_velocity, 1)
        if lim.max_acceleration is not None:
            if free:
                blocks += sym_bound(S.alpha, lim.max_acceleration, 2)
            else:
                idx = S.alpha_index().reshape((n, m), order="F")
                lbx[idx] = -lim.max_acceleration
                ubx[idx] = lim.max_acceleration
        if lim.max_jerk is not None:
            blocks += sym_bound(S.jerks(), lim.max_jerk, 3)
        lo, hi = lim.min_position, lim.max_position
        if lo is not None or hi is not None:
            lo_ = np.full(m, -np.inf) if lo is None else lo
            hi_ = np.full(m, np.inf) if hi is None else hi
            idx = S.q_inner_index().reshape((n - 2, m), order="F")
            lbx[idx], ubx[idx] = lo_, hi_
            blocks.append((S.position_control_points(), lo_, hi_))
        self._blocks = blocks
        self._lbx, self._ubx = lbx, ubx

    def _torque_instants(self):
        t = self.times
        k = self.torque_samples
        frac = np.arange(k + 1) / (k + 1)
        h = np.diff(t)
        return np.r_[(t[:-1, None] + h[:, None] * frac).ravel(), t[-1]]

    def _torque_block(self, instants):
        S = self._sym
        q, v, a = (S.at(instants, nu) for nu in range(3))
        fmap = self._rnea.map(len(instants), "serial")
        tau = fmap(q.T, v.T, a.T).T  # (N, m)
        b = self.limits.max_torque * (1.0 - self.torque_margin)
        return (tau, -b, b)

    # ------------------------------------------------------------------ public hooks
    @property
    def variables(self):
        """The decision vector (CasADi SX): ``vec(q_inner), vec(alpha)`` [, scale]."""
        return self._sym.x

    @property
    def parameters(self):
        """The parameter vector (CasADi SX): boundary data and via positions."""
        return self._sym.p

    def position(self, t):
        """CasADi expression of the positions at grid times ``t``: SX (N, n_dof)."""
        return self._sym.at(self._instants(t), 0)

    def velocity(self, t):
        """CasADi expression of the velocities at ``t``: SX (N, n_dof)."""
        return self._sym.at(self._instants(t), 1)

    def acceleration(self, t):
        """CasADi expression of the accelerations at ``t``: SX (N, n_dof)."""
        return self._sym.at(self._instants(t), 2)

    def jerk(self, t):
        """CasADi expression of the jerk at ``t`` (constant per interval): SX (N, n_dof)."""
        return self._sym.at(self._instants(t), 3)

    def jerk_integrals(self):
        """CasADi expression of each joint's jerk integral (eq. 12): SX (1, n_dof)."""
        return self._sym.jerk_integrals()

    def torque(self, t):
        """CasADi expression of the joint torques at ``t``: SX (N, n_dof); needs ``robot``."""
        if self._rnea is None:
            raise ValueError("this problem has no `robot`.")
        return self._torque_block(self._instants(t))[0]

    def subject_to(self, expr, lower=-np.inf, upper=np.inf):
        """Add the constraint ``lower <= expr <= upper`` (elementwise) before solving.

        ``expr`` is a CasADi expression in :attr:`variables` (for instance from
        :meth:`position`); ``lower`` and ``upper`` broadcast to its shape.
        """
        expr = self._as_expr(expr)
        bounds = []
        for name, b in (("lower", lower), ("upper", upper)):
            arr = as_array(b, name)
            try:
                bounds.append(np.broadcast_to(arr, expr.shape))
            except ValueError:
                raise ValueError(f"`{name}` of shape {arr.shape} does not broadcast to the "
                                 f"expression's shape {expr.shape}.") from None
            if np.any(np.isnan(arr)):
                raise ValueError(f"`{name}` must not be NaN.")
        lo, up = bounds
        if np.any(lo > up):
            raise ValueError("`lower` must not exceed `upper`.")
        self._user_g.append((expr, lo, up))
        self._cache.clear()

    def add_cost(self, expr):
        """Add a scalar CasADi expression to the objective before solving."""
        expr = self._as_expr(expr)
        if expr.numel() != 1:
            raise ValueError("`expr` must be a scalar expression.")
        self._user_f.append(expr)
        self._cache.clear()

    def _as_expr(self, expr):
        kind = self._sym.kind
        if not isinstance(expr, (ca.SX, ca.MX)):
            try:
                return kind(np.asarray(expr, dtype=float))
            except (TypeError, ValueError, NotImplementedError):
                raise TypeError("`expr` must be a CasADi expression of this problem's "
                                "variables (from position(), velocity(), ...).") from None
        if not isinstance(expr, kind):
            raise TypeError(f"`expr` must be a casadi.{kind.__name__} expression of this "
                            "problem's variables.")
        known = {v.name() for v in ca.symvar(ca.vertcat(self._sym.x, self._sym.p))}
        foreign = sorted({v.name() for v in ca.symvar(expr)} - known)
        if foreign:
            raise ValueError(f"`expr` uses CasADi symbols that are not this problem's "
                             f"variables or parameters: {foreign[:5]}.")
        return expr

    def set_boundary(self, q_start=None, q_end=None, v_start=None, v_end=None,
                     a_start=None, a_end=None, via_positions=None):
        """Change boundary values (and via positions) for the next solve, reusing the
        built solver. Which end accelerations are fixed cannot change."""
        new = dict(self._bound)
        given = dict(q_start=q_start, q_end=q_end, v_start=v_start, v_end=v_end,
                     a_start=a_start, a_end=a_end)
        for k in ("a_start", "a_end"):
            if given[k] is not None and self._bound[k] is None:
                raise ValueError(f"`{k}` was free when the problem was built.")
        jd = as_joint_values(self.n_dof, **{k: v for k, v in given.items() if v is not None})
        new.update(jd.values)
        self._bound = new
        if via_positions is not None:
            vq = as_array(via_positions, "via_positions")
            vq = np.broadcast_to(vq.reshape(len(self._via_times), -1),
                                 (len(self._via_times), self.n_dof))
            if not np.all(np.isfinite(vq)):
                raise ValueError("`via_positions` must be finite.")
            self._via_q = vq.astype(float)

    def _instants(self, t):
        tt = np.atleast_1d(as_array(t, "t")).ravel()
        if not np.all(np.isfinite(tt)):
            raise ValueError("`t` must be finite.")
        if np.any(tt < self.times[0]) or np.any(tt > self.times[-1]):
            raise ValueError("`t` must lie within the grid's span.")
        return tt

    # ------------------------------------------------------------------ assembly
    def _objective(self):
        S = self._sym
        f = ca.dot(ca.DM(self.weights), S.jerk_integrals().T)
        if self.time_weight is not None:
            f = f + self.time_weight * (self.times[-1] - self.times[0]) * S.scale
        for e in self._user_f:
            f = f + e
        return f

    def _assemble(self, torque_instants):
        blocks = list(self._blocks)
        if torque_instants is not None:
            blocks.append(self._torque_block(torque_instants))
        g, lbg, ubg = [], [], []
        for expr, lo, hi in blocks:
            shape = expr.shape
            g.append(ca.vec(expr))
            lbg.append(np.broadcast_to(lo, shape).ravel(order="F"))
            ubg.append(np.broadcast_to(hi, shape).ravel(order="F"))
        for expr, lo, hi in self._user_g:
            g.append(ca.vec(expr))
            lbg.append(np.asarray(lo).ravel(order="F"))
            ubg.append(np.asarray(hi).ravel(order="F"))
        return ca.vertcat(*g), np.concatenate(lbg), np.concatenate(ubg)

    def _param_values(self):
        b = self._bound
        zero = np.zeros(self.n_dof)
        parts = [b["q_start"], b["q_end"], b["v_start"], b["v_end"],
                 zero if b["a_start"] is None else b["a_start"],
                 zero if b["a_end"] is None else b["a_end"]]
        if self._via_q is not None:
            parts += list(self._via_q)
        return np.concatenate(parts)

    def _warm_start(self):
        b = self._bound
        via = None
        if self._via_times:
            via = list(zip(self._via_times, self._via_q, strict=True))
        try:
            s = minimize_jerk(self.times, b["q_start"], b["q_end"], b["v_start"], b["v_end"],
                              b["a_start"], b["a_end"], via=via)
            q, a = s.positions, s.accelerations
        except ValueError:
            q = np.linspace(b["q_start"], b["q_end"], self.times.size)
            a = np.zeros_like(q)
        return self._sym.pack(q, a, 1.0)

    def _precheck(self):
        """Limits that no trajectory can meet, named before any solver runs."""
        lim, b = self.limits, self._bound
        T = self.times[-1] - self.times[0]
        _verify.check_end_velocities(lim, b["v_start"], b["v_end"])
        if lim.max_velocity is not None:
            if self.time_weight is None:
                need = np.abs(b["q_end"] - b["q_start"]) / T
                j = np.flatnonzero(need > lim.max_velocity)
                if j.size:
                    raise InfeasibleError(
                        f"`max_velocity` {lim.max_velocity[j[0]]:g} on joint index {j[0]} is below "
                        f"the average speed {need[j[0]]:g} the motion needs in {T:g} s.")
        if lim.max_acceleration is not None:
            for k in ("a_start", "a_end"):
                if b[k] is not None:
                    j = np.flatnonzero(np.abs(b[k]) > lim.max_acceleration * (1 + _verify.RTOL))
                    if j.size:
                        raise InfeasibleError(f"`{k}` exceeds `max_acceleration` on joint "
                                              f"{j[0]}.")
        lo, hi = lim.min_position, lim.max_position
        points = [("q_start", b["q_start"]), ("q_end", b["q_end"])]
        if self._via_q is not None:
            points += [(f"via[{k}]", q) for k, q in enumerate(self._via_q)]
        for name, q in points:
            if (lo is not None and np.any(q < lo)) or (hi is not None and np.any(q > hi)):
                raise InfeasibleError(f"`{name}` lies outside the position limits.")
        if lim.max_torque is not None:
            for end, q, v, a in (("start", b["q_start"], b["v_start"], b["a_start"]),
                                 ("end", b["q_end"], b["v_end"], b["a_end"])):
                if a is None:
                    continue  # the end acceleration is free: no torque is known there
                tau = np.asarray(self._rnea(q, v, a)).ravel()
                j = np.flatnonzero(np.abs(tau) > lim.max_torque * (1 + _verify.RTOL))
                if j.size:
                    raise InfeasibleError(
                        f"`max_torque` {lim.max_torque[j[0]]:g} on joint index {j[0]} is below "
                        f"the torque {abs(tau[j[0]]):g} needed at the {end} "
                        f"(gravity load and the fixed end acceleration).")

    # ------------------------------------------------------------------ solving
    def _solver(self, spec, torque_instants):
        key = (spec.key, None if torque_instants is None else torque_instants.tobytes())
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        built = None
        if torque_instants is not None:
            from .torque import build_torque_nlp

            with solver_errors(spec):
                built = build_torque_nlp(self, spec, torque_instants)
        if built is not None:
            self._cache[key] = built
            return built
        g, lbg, ubg = self._assemble(torque_instants)
        f = self._objective()
        S = self._sym
        qp = (torque_instants is None and self.time_weight is None
              and ca.is_quadratic(f, S.x) and ca.is_linear(g, S.x))
        with solver_errors(spec):
            fn = spec.build({"x": S.x, "p": S.p, "f": f, "g": g}, qp)
        if len(self._cache) >= 8:  # refinement rounds and option sets: keep a few
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = (fn, lbg, ubg)
        return fn, lbg, ubg

    def solve(self, method="nlp", solver="ipopt", *, warm_start=True, verbose=False,
              **options):
        """Solve the problem.

        Parameters
        ----------
        method : {"nlp", "linear"}
            ``"nlp"``: the sparse transcription with every limit, solved by ``solver``.
            ``"linear"``: no limits; the quadratic form ``J(q*)`` of eqs. (25)-(28) is
            extracted from the CasADi objective by CasADi's derivatives and eqs.
            (30)-(31) are solved directly, with via points and fixed end accelerations
            as equality constraints of a KKT system.
        solver : str
            ``"ipopt"`` (default) or, when the problem is a QP (no torque limits, fixed
            duration), any QP plugin CasADi ships: ``"qpoases"``, ``"osqp"``,
            ``"highs"``, ``"daqp"``, ``"proxqp"``, ``"qrqp"``.
        warm_start : bool
            Start from the closed-form optimum (``minimize_jerk``) of the same data.
        verbose : bool
            Let the solver print (Ipopt's ``print_level`` 5).
        **options
            Options for the solver, e.g. Ipopt's ``max_iter=50`` or ``tol=1e-10``.

        Returns
        -------
        Solution

        Raises
        ------
        InfeasibleError
            The limits admit no trajectory (detected beforehand or by the solver).
        SolverError
            The solver stopped without converging, or its result violates a limit.
        """
        if method == "linear":
            from .linear import solve_linear

            return solve_linear(self, options)
        if method != "nlp":
            raise ValueError(f"`method` must be 'nlp' or 'linear', got {method!r}.")
        spec = SolverSpec(solver, options, verbose)
        self._precheck()
        has_torque = self.limits.max_torque is not None
        instants = self._torque_instants() if has_torque else None
        if has_torque and not spec.nlp:
            raise ValueError(f"`solver={solver!r}` solves QPs; torque limits need "
                             "solver='ipopt'.")
        if self.time_weight is not None and not spec.nlp:
            raise ValueError(f"`solver={solver!r}` solves QPs; a free duration needs "
                             "solver='ipopt'.")
        x0 = self._warm_start() if warm_start else np.zeros(self._sym.n_x)
        if not warm_start and self._sym.free_time:
            x0[-1] = 1.0
        p = self._param_values()

        def build(inst):
            fn, lbg, ubg = self._solver(spec, inst)
            return fn, {"p": p, "lbx": self._lbx, "ubx": self._ubx, "lbg": lbg, "ubg": ubg}

        def refine(inst, over, traj):
            # back to the reference grid, where the samples live
            t = self.times
            ref = t[0] + (over - t[0]) * ((t[-1] - t[0]) / (traj.x[-1] - traj.x[0]))
            return np.unique(np.r_[inst, np.clip(ref, t[0], t[-1])])

        torque_fn = None if self._rnea is None else _verify.numeric_torque(self._rnea)
        out = _verify.solve_checked(
            spec, instants, x0, build=build, decode=self._trajectory, refine=refine,
            limits=self.limits, density=self.check_density, torque_fn=torque_fn,
            max_refinements=self.max_refinements, verbose=verbose)
        traj = out.trajectory
        return Solution(
            trajectory=traj, jerk_cost=traj.jerk_cost, objective=float(out.result["f"]),
            success=True, status=out.status, iterations=out.stats.get("iter_count"),
            solve_time=out.elapsed, stats=out.stats, duration=traj.duration, times=traj.x,
            check=out.check, refinements=out.rounds, method="nlp", solver=spec.name,
            torque_fn=torque_fn)

    def _trajectory(self, x):
        S = self._sym
        q_inner, _, scale = S.unpack(x)
        b = self._bound
        q = np.vstack([b["q_start"][None], q_inner, b["q_end"][None]])
        t = self.times[0] + scale * (self.times - self.times[0])
        # the solver's node accelerations solve K alpha = B only to its tolerance:
        # rebuild them from the nodes so the trajectory is an exact spline
        return ClampedCubicSpline(t, q[:, 0] if self._scalar else q,
                                  b["v_start"][0] if self._scalar else b["v_start"],
                                  b["v_end"][0] if self._scalar else b["v_end"])
