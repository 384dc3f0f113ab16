"""Constrained jerk-optimal planning on a time grid: :class:`JerkProblem`.

The spline's node values are CasADi decision variables (the transcription of
:mod:`jerkocp.ocp.transcription`) with the objective ``sum_j w_j J_j`` of eqs. (12) and
(25) and the limits of the registered limit kinds. Without torque limits and with a
fixed duration the problem is a convex QP.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .._closed_form import _as_via, minimize_jerk
from .._spline import ClampedCubicSpline
from .._validation import as_array, as_joint_values, as_positive, as_times
from ..dynamics import inertia_diagonal, robot_joints
from ..exceptions import InfeasibleError, SolverError
from .check import Evaluation
from .constraints import Precheck
from .formulation import Formulation, Scaling, limits_and_dynamics, scale_positions
from .solve import Solution, SolveSettings, deprecated_settings, solve_checked, split_settings
from .solvers import SolverSpec
from .transcription import FIXED, SCALED, locate

__all__ = ["JerkProblem", "Solution", "limits_and_dynamics"]


class JerkProblem(Formulation):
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
        objective is ``k_T T + sum_j w_j J_j``, minimised wherever its optimum lies. Via
        times then scale with the grid.

    Notes
    -----
    How the problem is solved (torque samples, the check's density, refinement rounds,
    the torque margin) is given to :meth:`solve`; passing those to the constructor still
    works but is deprecated.

    Examples
    --------
    >>> import numpy as np
    >>> import jerkocp as jk
    >>> t = np.linspace(0.0, 2.0, 41)
    >>> free = jk.JerkProblem(t, 0.2, 0.8).solve()
    >>> abs(free.jerk_cost / jk.minimize_jerk(t, 0.2, 0.8).jerk_cost - 1) < 1e-8
    True
    >>> sol = jk.JerkProblem(t, 0.2, 0.8, limits=jk.Limits(max_velocity=0.4)).solve()
    >>> bool(sol.check.peaks["velocity"][0] <= 0.4 * (1 + 1e-6))
    True
    """

    #: on a fixed grid a hull is refined only where it holds a peak 1 % or more below
    #: its limit, and while that gains 1 % of J: each refinement builds another NLP,
    #: which on the property tests' small random problems cost more than their solves
    #: (9x their time at 1e-3), for J lower by less than 1e-3 but in a few
    hull_gap = 1e-2

    def __init__(self, times, q_start, q_end, v_start=0.0, v_end=0.0, *, limits=None,
                 robot=None, a_start=None, a_end=None, via=None, weights=None,
                 time_weight=None, **deprecated):
        self._settings = deprecated_settings(deprecated, "JerkProblem")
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
        self.n, self.n_dof = t.size, m
        self.m = m
        self._bound = jd.values
        self._via_times = via_times
        self._via_q = via_q
        self._via_loc = locate(t, via_times) if via_times else (np.zeros(0, int), np.zeros(0))
        self._check_over_determined()
        self._init_common(limits, robot, m)
        self.weights = self._weights(weights)
        if time_weight is not None:
            time_weight = as_positive(time_weight, "time_weight")
        self.time_weight = time_weight
        self.timing = FIXED if time_weight is None else SCALED

    # ------------------------------------------------------------------ set-up helpers
    def _check_over_determined(self):
        """Each fixed end acceleration and each via point takes one of the ``n - 2``
        interior positions' degrees of freedom; via points closer than 1e-9 of the span
        (to each other or to an end) are the same condition twice."""
        b, n = self._bound, self.times.size
        fixed = [k for k in ("a_start", "a_end") if b[k] is not None]
        need = len(fixed) + len(self._via_times)
        if need > n - 2:
            raise ValueError(
                f"`times` has {n} nodes, {n - 2} interior: too few for "
                + " and ".join(filter(None, [
                    f"the fixed {' and '.join(f'`{k}`' for k in fixed)}" if fixed else "",
                    f"{len(self._via_times)} via point(s)" if self._via_times else ""]))
                + f" (one interior node each); give at least {need + 2} nodes.")
        if self._via_times:
            t = self.times
            pts = np.r_[t[0], np.sort(self._via_times), t[-1]]
            gap = np.diff(pts)
            j = int(np.argmin(gap))
            if gap[j] < 1e-9 * (t[-1] - t[0]):
                raise ValueError(
                    f"`via` times {float(pts[j])!r} and {float(pts[j + 1])!r} are "
                    f"{gap[j]:.3g} s apart: "
                    "closer than 1e-9 of the span, they are one condition twice (merge them "
                    "or move them apart).")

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

    # ------------------------------------------------------------------ public hooks
    @property
    def variables(self):
        """The decision vector (CasADi MX), stage by stage ``(q_k, v_k, a_k, u_k)`` in
        scaled units (see :mod:`jerkocp.ocp.transcription`)."""
        return self._base_transcription().w

    @property
    def parameters(self):
        """The parameter vector (CasADi MX): the scaling and the objective's weights."""
        return self._base_transcription().p

    def _hook(self, t, order):
        tr = self._base_transcription()
        idx, frac = locate(self.times, self._instants(t))
        if order == 3:
            return tr.real(tr.U[:, list(idx)], 3).T
        q, v, a = tr.states_at(idx, frac)
        return tr.real((q, v, a)[order], order).T

    def position(self, t):
        """CasADi expression of the positions at grid times ``t``: MX (N, n_dof)."""
        return self._hook(t, 0)

    def velocity(self, t):
        """CasADi expression of the velocities at ``t``: MX (N, n_dof)."""
        return self._hook(t, 1)

    def acceleration(self, t):
        """CasADi expression of the accelerations at ``t``: MX (N, n_dof)."""
        return self._hook(t, 2)

    def jerk(self, t):
        """CasADi expression of the jerk at ``t`` (constant per interval): MX (N, n_dof)."""
        return self._hook(t, 3)

    def jerk_integrals(self):
        """CasADi expression of each joint's jerk integral (eq. 12): MX (1, n_dof)."""
        tr = self._base_transcription()
        r = tr.param("r")
        return (r**2 * tr.jerk_integrals()).T / (tr.param("T0") * tr.s) ** 5

    def torque(self, t):
        """CasADi expression of the joint torques at ``t``: MX (N, n_dof); needs ``robot``."""
        if self._rnea is None:
            raise ValueError("this problem has no `robot`.")
        tr = self._base_transcription()
        idx, frac = locate(self.times, self._instants(t))
        q, v, a = tr.states_at(idx, frac)
        return self._torque_expression(tr, q, v, a).T

    def subject_to(self, expr, lower=-np.inf, upper=np.inf):
        """Add the constraint ``lower <= expr <= upper`` (elementwise) before solving.

        ``expr`` is a CasADi expression in :attr:`variables` (for instance from
        :meth:`position`), in real units; ``lower`` and ``upper`` broadcast to its
        shape. The returned trajectory is checked against it like a built-in limit.
        """
        fn = self._as_user_function(expr)
        shape = fn.size_out(0)
        bounds = []
        for name, b in (("lower", lower), ("upper", upper)):
            arr = as_array(b, name)
            try:
                arr = np.broadcast_to(arr, shape)
            except ValueError:
                raise ValueError(f"`{name}` of shape {arr.shape} does not broadcast to the "
                                 f"expression's shape {shape}.") from None
            if np.any(np.isnan(arr)):
                raise ValueError(f"`{name}` must not be NaN.")
            bounds.append(arr.ravel(order="F").copy())
        lo, up = bounds
        if np.any(lo > up):
            raise ValueError("`lower` must not exceed `upper`.")
        self._user_g.append((fn, lo, up))

    def add_cost(self, expr):
        """Add a scalar CasADi expression (real units) to the objective before solving."""
        fn = self._as_user_function(expr)
        if fn.numel_out(0) != 1:
            raise ValueError("`expr` must be a scalar expression.")
        self._user_f.append(fn)

    def set_boundary(self, q_start=None, q_end=None, v_start=None, v_end=None,
                     a_start=None, a_end=None, via_positions=None):
        """Change boundary values (and via positions) for the next solve, reusing the
        built solver. Which end accelerations are fixed cannot change."""
        given = dict(q_start=q_start, q_end=q_end, v_start=v_start, v_end=v_end,
                     a_start=a_start, a_end=a_end)
        for k in ("a_start", "a_end"):
            if given[k] is not None and self._bound[k] is None:
                raise ValueError(f"`{k}` was free when the problem was built.")
        jd = as_joint_values(self.n_dof, **{k: v for k, v in given.items() if v is not None})
        vq = None
        if via_positions is not None:
            k = len(self._via_times)
            if k == 0:
                raise ValueError("`via_positions` given but the problem has no via points.")
            vq = as_array(via_positions, "via_positions")
            if vq.ndim == 1 and self.n_dof == 1 and vq.size == k:
                vq = vq[:, None]
            if vq.shape not in ((k, self.n_dof),) and not (vq.ndim == 1 and vq.size == k
                                                           and self.n_dof == 1):
                raise ValueError(f"`via_positions` must have shape ({k}, {self.n_dof}) for "
                                 f"{k} via points, got {vq.shape}.")
            if not np.all(np.isfinite(vq)):
                raise ValueError("`via_positions` must contain only finite values.")
        new = dict(self._bound)
        new.update(jd.values)
        self._bound = new
        if vq is not None:
            self._via_q = vq.reshape(len(self._via_times), self.n_dof).astype(float)

    def _instants(self, t):
        tt = np.atleast_1d(as_array(t, "t")).ravel()
        if not np.all(np.isfinite(tt)):
            raise ValueError("`t` must be finite.")
        if np.any(tt < self.times[0]) or np.any(tt > self.times[-1]):
            raise ValueError("`t` must lie within the grid's span.")
        return tt

    # ------------------------------------------------------------------ Formulation hooks
    def span(self):
        """The duration of the grid (s)."""
        return self._span()

    def _span(self):
        return float(self.times[-1] - self.times[0])

    def _d_ref(self):
        return np.diff(self.times) / self._span()

    def _fixed_nodes(self):
        b, n = self._bound, self.n
        out = [("q", (0, n - 1)), ("v", (0, n - 1))]
        if b["a_start"] is not None:
            out.append(("a", (0,)))
        if b["a_end"] is not None:
            out.append(("a", (n - 1,)))
        return out

    def _fixed_values(self):
        b, n = self._bound, self.n
        out = {("q", (0, n - 1)): np.stack([b["q_start"], b["q_end"]]),
               ("v", (0, n - 1)): np.stack([b["v_start"], b["v_end"]])}
        if b["a_start"] is not None:
            out["a", (0,)] = b["a_start"][None]
        if b["a_end"] is not None:
            out["a", (n - 1,)] = b["a_end"][None]
        return out

    def _structure(self):
        b = self._bound
        return (b["a_start"] is None, b["a_end"] is None, self._via_loc[0].tobytes(),
                self._via_loc[1].tobytes(), self.time_weight is None)

    def _extra_blocks(self, tr):
        if self._via_times:
            q, _, _ = tr.states_at(*self._via_loc)
            tr.add_block("via", "positions", q, 0)

    def _extra_bounds(self, block, sc):
        vals = sc.scale(self._via_q, 0).ravel()
        return vals, vals

    def _objective(self, tr):
        J = ca.dot(tr.param("wn"), tr.jerk_integrals())
        if self.timing == SCALED:
            return J / tr.s**5 + tr.param("kt") * tr.duration()
        return J

    def _scaling(self, settings):
        T0 = self._span() if self.timing == FIXED else self._duration_guess()
        return self._scaling_for(T0)

    def _scaling_for(self, T0):
        b = self._bound
        pts = [b["q_start"], b["q_end"]] + ([] if self._via_q is None else list(self._via_q))
        extra = [b["v_start"] * T0, b["v_end"] * T0]
        extra += [b[k] * T0**2 for k in ("a_start", "a_end") if b[k] is not None]
        c, r = scale_positions(pts, extra)
        w = self.weights
        unit = float(np.sum(w * r**2)) / T0**5  # the objective's natural unit
        F0 = self._guess_objective(T0)
        if not (np.isfinite(F0) and F0 > 1e-12 * unit):
            F0 = unit
        wn = w * r**2 / (T0**5 * F0)
        kt = 0.0 if self.time_weight is None else self.time_weight * T0 / F0
        return Scaling(c, r, T0, wn, kt, 1.0 / F0, F0)

    def _closed_form(self, T):
        """The unconstrained optimum on the grid scaled to duration ``T`` (or None)."""
        b = self._bound
        t = self.times[0] + (self.times - self.times[0]) * (T / self._span())
        via = None
        if self._via_times:
            vt = [self.times[0] + (tv - self.times[0]) * (T / self._span())
                  for tv in self._via_times]
            via = list(zip(vt, self._via_q, strict=True))
        try:
            return minimize_jerk(t, b["q_start"], b["q_end"], b["v_start"], b["v_end"],
                                 b["a_start"], b["a_end"], via=via)
        except ValueError:
            return None

    def _guess_objective(self, T0):
        s = self._closed_form(T0)
        J = np.inf if s is None else float(np.dot(self.weights, np.atleast_1d(s.jerk_cost)))
        return J + (0.0 if self.time_weight is None else self.time_weight * T0)

    def _duration_guess(self):
        """A first guess of the optimal duration for ``time_weight``: the minimum of
        ``k_T T + J(T)`` for the unconstrained optimum (golden section on log T), then
        lengthened until the guess meets the kinematic limits."""
        cached = getattr(self, "_tg_cache", None)
        key = (tuple(np.concatenate([v for v in self._bound.values() if v is not None])),
               None if self._via_q is None else self._via_q.tobytes())
        if cached is not None and cached[0] == key:
            return cached[1]
        T = self._span()

        def g(logT):
            return self._guess_objective(math.exp(logT))

        lo, hi = math.log(T) - 12.0, math.log(T) + 12.0
        gr = (math.sqrt(5) - 1) / 2
        a, b = lo, hi
        c, d = b - gr * (b - a), a + gr * (b - a)
        fc, fd = g(c), g(d)
        for _ in range(60):
            if fc < fd:
                b, d, fd = d, c, fc
                c = b - gr * (b - a)
                fc = g(c)
            else:
                a, c, fc = c, d, fd
                d = a + gr * (b - a)
                fd = g(d)
        T = math.exp(0.5 * (a + b))
        T *= self._stretch(T)
        self._tg_cache = (key, T)
        return T

    def _stretch(self, T):
        """Factor by which to lengthen duration ``T`` so that the closed-form optimum
        meets the velocity, acceleration and jerk limits (1 when it already does)."""
        return max(1.0, self._kinematic_ratio(T))

    def _kinematic_ratio(self, T, hulls=False):
        """The factor by which duration ``T`` would bring the closed-form optimum's
        worst velocity, acceleration or jerk peak exactly to its limit (below 1: the
        grid is longer than the kinematic limits need; 1 without a closed form). With
        ``hulls``, the velocity hulls of a first solve count as peaks too."""
        s = self._closed_form(T)
        factor = 0.0
        if s is not None:
            ev = Evaluation(s)
            for kind in self.kinds:
                if kind.order in (1, 2, 3):
                    _, _, ratio = kind.peaks(ev)[kind.name]
                    if hulls and kind.order == 1:
                        ratio = max(ratio or 0.0,
                                    float(np.max(kind.hull_ratio(ev, self.default_hull_splits))))
                    if ratio:
                        factor = max(factor, ratio ** (1.0 / kind.order))
        return factor if factor > 0 else 1.0

    def _guess(self, settings, sc):
        s = self._closed_form(sc.T0)
        if s is not None:
            return s
        t = self.times[0] + (self.times - self.times[0]) * (sc.T0 / self._span())
        b = self._bound
        q = np.linspace(b["q_start"], b["q_end"], t.size)
        return ClampedCubicSpline(t, q, b["v_start"], b["v_end"])

    def _times(self, tr, x, sc):
        if self.timing == FIXED:
            return self.times
        s = float(np.asarray(x)[-1])
        return self.times[0] + (self.times - self.times[0]) * (sc.T0 * s / self._span())

    def _end_velocities(self):
        return self._bound["v_start"], self._bound["v_end"]

    def _precheck_context(self):
        b = self._bound
        points = [("q_start", b["q_start"]), ("q_end", b["q_end"])]
        if self._via_q is not None:
            points += [(f"via[{k}]", q) for k, q in enumerate(self._via_q)]
        ends = [("v_start", b["q_start"], b["v_start"], b["a_start"]),
                ("v_end", b["q_end"], b["v_end"], b["a_end"])]
        timed = None
        if self.timing == FIXED:
            timed = [(self.times[0], "q_start", b["q_start"])]
            timed += sorted((tv, f"via[{k}]", q) for k, (tv, q) in
                            enumerate(zip(self._via_times, self._via_q, strict=True))) \
                if self._via_times else []
            timed.append((self.times[-1], "q_end", b["q_end"]))
        return Precheck(points=points, ends=ends, timed=timed)

    def _equality_residuals(self, traj, sc):
        b = self._bound
        dev = []
        x = traj.x
        # an end acceleration's miss in the result's own time units (the first guess's
        # would excuse any miss of a result far longer than the guess)
        unit = sc.r / (x[-1] - x[0]) ** 2
        for key, t in (("a_start", x[0]), ("a_end", x[-1])):
            if b[key] is not None:
                dev.append(np.abs(np.atleast_1d(traj(t, 2)) - b[key]) / unit)
        if self._via_times:
            tt = x[0] + (np.asarray(self._via_times) - self.times[0]) * (
                (x[-1] - x[0]) / self._span())
            vals = np.atleast_2d(traj(tt).T).T.reshape(len(tt), self.n_dof)
            dev.append(np.abs(sc.scale(vals, 0) - sc.scale(self._via_q, 0)).ravel())
        return np.concatenate([np.ravel(d) for d in dev]) if dev else np.zeros(0)

    # ------------------------------------------------------------------ solving
    def solve(self, method="nlp", solver="ipopt", *, warm_start=True, verbose=False,
              **options):
        """Solve the problem.

        Parameters
        ----------
        method : {"nlp", "linear"}
            ``"nlp"``: the transcription with every limit, solved by ``solver``.
            ``"linear"``: no limits; the quadratic form ``J(q*)`` of eqs. (25)-(28) is
            extracted from the CasADi problem by CasADi's derivatives and eqs.
            (30)-(31) are solved directly, with via points and fixed end accelerations
            as equality constraints of a KKT system.
        solver : str
            ``"ipopt"`` (default) or, when the problem is a QP (no torque limits, fixed
            duration), one of CasADi's QP plugins that solve it: ``"qpoases"`` or
            ``"highs"`` (``"osqp"``, ``"daqp"``, ``"qrqp"`` and ``"proxqp"`` do not solve
            these QPs and are refused with the reason).
        warm_start : bool
            Start from the closed-form optimum (``minimize_jerk``) of the same data.
        verbose : bool
            Let the solver print (Ipopt's ``print_level`` 5).
        **options
            Solve settings (``torque_samples``, ``check_density``, ``max_refinements``,
            ``torque_margin``, ``hull_splits``; see :class:`~jerkocp.ocp.solve.SolveSettings`),
            then options for the solver, e.g. Ipopt's ``max_iter=50``, ``tol=1e-10`` or
            ``max_wall_time=5.0``.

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
        settings, options = split_settings(
            self._settings.replace(warm_start=warm_start, verbose=verbose), dict(options))
        if method == "linear":
            from .linear import solve_linear

            return solve_linear(self, settings, options)
        if method != "nlp":
            raise ValueError(f"`method` must be 'nlp' or 'linear', got {method!r}.")
        spec = SolverSpec(solver, options, verbose)
        has_torque = any(k.needs_robot for k in self.kinds)
        if has_torque and not spec.nlp:
            raise ValueError(f"`solver={solver!r}` solves QPs; torque limits need "
                             "solver='ipopt'.")
        if self.time_weight is not None and not spec.nlp:
            raise ValueError(f"`solver={solver!r}` solves QPs; a free duration needs "
                             "solver='ipopt'.")
        if self.timing != FIXED or not self._duration_matters():
            self.precheck()
            try:
                return solve_checked(self, spec, settings)
            except InfeasibleError as exc:
                if self.timing != FIXED:
                    raise
                return self._on_finer_hulls(spec, settings, exc)
        self.precheck_untimed()
        try:
            self.precheck()  # the checks that depend on the duration (average speeds)
        except InfeasibleError as exc:
            self._raise_if_too_short(spec, settings, exc)
            raise
        # the problem itself first: a minimum-time solve with torque limits costs several
        # solves (its refinement rounds), paid only when the grid turns out too short
        try:
            return solve_checked(self, spec, settings)
        except InfeasibleError as exc:
            if exc.min_duration is not None:
                raise
            fine = self._raise_if_too_short(spec, settings, exc)
            if fine:
                # the grid is long enough with finer hull pieces where the minimum-time
                # solve refined them (finer_hulls): the verdict may be the hulls'
                try:
                    return solve_checked(self, spec, settings, fine=fine)
                except InfeasibleError:
                    pass
            return self._on_finer_hulls(spec, settings, exc)

    def _on_finer_hulls(self, spec, settings, exc):
        """After an "infeasible" on a fixed grid: the same problem with every position
        and velocity hull on :data:`RETRY_HULL_PIECES` pieces per interval (fewer on
        long grids, at most :data:`RETRY_HULL_ROWS` pieces per kind in all), whose
        solution is returned, else ``exc`` is raised. The hulls are conservative on
        long intervals (by up to ``|jerk| h^2 / 8`` per piece) and can empty a feasible
        problem: a via point 7 % of the range below a position limit on 4 intervals
        was "infeasible" on one piece per interval (a helper's test)."""
        # not with torque limits: those decide most verdicts there, and Ipopt's proof of
        # one on many more rows took tens of seconds in the property tests
        if (not any(hasattr(kind, "hull_bound_intervals") for kind in self.kinds)
                or any(kind.needs_robot for kind in self.kinds)):
            raise exc
        used = settings.hull_splits or self.default_hull_splits
        pieces = max(used, min(RETRY_HULL_PIECES, RETRY_HULL_ROWS // (self.n - 1)))
        if pieces <= used:
            raise exc
        # a rescue only: capped (on a 6-interval grid that no duration solves, Ipopt took
        # 528 iterations and 178 s to confirm the verdict on 64 pieces), and a retry that
        # does not converge leaves the verdict as it was
        try:
            return solve_checked(self, spec.with_defaults(max_iter=RETRY_ITERATIONS),
                                 settings.replace(hull_splits=pieces))
        except (InfeasibleError, SolverError):
            raise exc from None

    # ------------------------------------------------------------------ minimum duration
    def _duration_matters(self):
        return any(k.order in (1, 2, 3) or k.needs_robot for k in self.kinds)

    def min_duration(self, **options):
        """The shortest duration of this grid's shape (scaled uniformly, via times with
        it) that meets the limits, by a minimum-time solve; ``**options`` as for
        :meth:`solve`. Raises ``InfeasibleError`` when no duration meets them."""
        settings, options = split_settings(self._settings, dict(options))
        spec = SolverSpec("ipopt", options, settings.verbose)
        if not self._duration_matters():
            raise ValueError("min_duration times the velocity, acceleration, jerk and torque "
                             "limits (not rows of `subject_to`): without one every duration "
                             "meets the limits, and there is no minimum duration.")
        self.precheck_untimed()
        try:
            return MinDuration(self).solve(spec, settings)
        except InfeasibleError as exc:
            raise _no_duration(exc) from None
        except NoMinimumDuration as exc:
            raise ValueError(f"the limits hold on this grid's shape however short it is "
                             f"({exc.args[0]:.3g} s tried): there is no minimum duration.") \
                from None

    def precheck_untimed(self):
        """The prechecks that hold whatever the duration."""
        ctx = self._precheck_context()
        ctx.timed = None
        if self._dynamics is not None:
            ctx.dynamics = self._dynamics.at
        for kind in self.kinds:
            kind.precheck(ctx)
        self._precheck_position_shapes()

    def _precheck_position_shapes(self):
        """Raise ``InfeasibleError`` when no spline of this grid's shape fits the position
        limits through the via points, whatever the duration: at rest at both ends (end
        accelerations zero or free) on at most ``position_lp.MAX_INTERVALS`` intervals,
        by the linear program of :mod:`jerkocp.ocp.position_lp` (its limits sampled: a
        relaxation, so a positive excess is a proof)."""
        from .position_lp import MAX_INTERVALS, SAMPLES, least_position_excess

        pos = next((k for k in self.kinds if k.name == "position"), None)
        b = self._bound
        if (pos is None or self._via_q is None or self.n - 1 > MAX_INTERVALS
                or np.any(b["v_start"]) or np.any(b["v_end"])
                or any(b[k] is not None and np.any(b[k]) for k in ("a_start", "a_end"))):
            return
        for j in range(self.m):
            lo, hi = pos.lo[j], pos.hi[j]
            if not (np.isfinite(lo) or np.isfinite(hi)):
                continue
            c = b["q_start"][j]
            rng = hi - lo if np.isfinite(hi - lo) else max(
                abs(b["q_end"][j] - c), float(np.ptp(self._via_q[:, j])), 1e-300)
            excess = least_position_excess(self.times, c, b["q_end"][j],
                                           b["a_start"] is not None, b["a_end"] is not None,
                                           self._via_times, self._via_q[:, j], lo, hi)
            # (positions far from zero round at their own scale)
            big = max(abs(c), *(abs(x) for x in (lo, hi) if np.isfinite(x)))
            if excess > 1e-6 * rng + 1e3 * np.finfo(float).eps * big:
                raise InfeasibleError(
                    f"every spline of this grid's shape through the via points leaves the "
                    f"position limits of joint index {j} by at least {excess:.4g} rad (a "
                    f"linear program on {SAMPLES} instants per interval): the limits admit "
                    f"no trajectory, whatever the duration")

    def _raise_if_too_short(self, spec, settings, cause=None):
        """Raise ``InfeasibleError`` with ``min_duration`` when the grid is shorter than
        the minimum duration (or without, when no duration will do); return when the
        duration is long enough (the finer hulls of the minimum-time solve's last round,
        :meth:`finer_hulls`), or ``None`` when the minimum could not be certified (the minimum-time
        solve stopped early: the caller goes on with the problem itself)."""
        T = self._span()
        # the question is the problem's, not this solve's sampling: at least the default
        # torque instants and refinements (a solve asked with none still gets an answer)
        default = SolveSettings()
        settings = settings.replace(
            torque_samples=max(settings.torque_samples, default.torque_samples),
            max_refinements=max(settings.max_refinements, default.max_refinements))
        # with torque limits, an answer to a question the caller did not ask is capped:
        # when no duration will do, Ipopt spends tens of seconds in its restoration phase
        # (then the problem's own verdict stands, without min_duration)
        if any(k.needs_robot for k in self.kinds):
            spec = spec.with_defaults(max_iter=MIN_DURATION_ITERATIONS)
        mindur = MinDuration(self)
        try:
            T_min = mindur.solve(spec, settings)
        except InfeasibleError as exc:
            raise _no_duration(exc) from cause
        except (SolverError, NoMinimumDuration):
            return  # (no minimum: the duration is not what the verdict is about)
        if T_min > T * (1.0 + 1e-9):
            why = "" if cause is None or cause.status else f"{str(cause).rstrip('.')}: "
            raise InfeasibleError(
                f"{why}the limits need at least {T_min:.6g} s (the grid spans {T:.6g} s)",
                status=None if cause is None else cause.status,
                min_duration=T_min) from None
        return mindur.fine_hulls_used


class NoMinimumDuration(Exception):
    """The closed form meets every limit however short the grid: the durations that
    meet the limits have no minimum (their infimum is 0). ``args[0]``: the shortest
    duration tried."""


def _no_duration(exc):
    """The ``InfeasibleError`` of a minimum-time solve found infeasible (``exc``)."""
    return InfeasibleError("the limits admit no trajectory through these boundary values "
                           "and via points, whatever the duration", status=exc.status,
                           stats=exc.stats)


#: the hull pieces per interval of the second try after a fixed grid was reported
#: infeasible, and the most pieces per kind in all (JerkProblem._on_finer_hulls)
RETRY_HULL_PIECES = 64
RETRY_HULL_ROWS = 512

#: the iteration cap of that second try (unless the caller set ``max_iter``)
RETRY_ITERATIONS = 150

#: the most steps towards the duration at which the closed form's kinematic peaks reach
#: their limits (MinDuration._feasible_duration)
KINEMATIC_STEPS = 30

#: the first guess of a minimum-time solve is on the durations 2^(k / FIRST_GUESS_LATTICE)
#: (MinDuration._feasible_duration)
FIRST_GUESS_LATTICE = 256

#: the most relative torque excess after the last refinement round that a minimum-time
#: solve repairs by slowing its motion down (MinDuration.rescue)
RESCUE_TORQUE_EXCESS = 1e-2

#: the iteration cap of the minimum-time solve behind an infeasible fixed duration with
#: torque limits
MIN_DURATION_ITERATIONS = 150


class MinDuration(JerkProblem):
    """The minimum-time version of a :class:`JerkProblem`: the same grid shape, boundary
    values, via points and limits, the grid scaled uniformly, the duration minimised."""

    def __init__(self, prob):
        self.__dict__.update(prob.__dict__)
        self.timing = SCALED
        self.time_weight = None
        self._base = None
        self._tg_cache = None

    #: the minimum duration is asked within 1e-4: its hulls are refined wherever they
    #: bind inside an interval, to the end (see solve_checked)
    hull_refine_bound = True

    #: its last round is repaired by a uniform slow-down instead (rescue)
    last_rounds_back_off = False

    def _structure(self):
        return super()._structure() + ("min-duration",)

    def _objective(self, tr):
        return tr.param("kt") * tr.duration()

    def _scaling(self, settings):
        T0 = self._feasible_duration()
        sc = self._scaling_for(T0)
        return Scaling(sc.c, sc.r, T0, np.zeros(self.m), 1.0, 0.0, T0)

    def _feasible_duration(self):
        """A duration at which the unconstrained optimum meets every limit, torque
        included (an upper bound of the minimum and a feasible first guess): the
        shortest such duration on a fixed lattice, found by doubling steps and bisection
        on the true peaks from the kinematic stretch. When even the slowest motion along
        that path breaks a limit (gravity alone does, at rest on it), no duration makes it
        hold: the kinematic stretch is the first guess and the solver finds another
        path."""
        if self._tg_cache is not None:
            return self._tg_cache
        from .check import check

        def holds(T):
            # the true peaks, and the hull rows of the first solve (conservative on long
            # intervals: a start that meets the limits but not its hulls sent Ipopt's
            # minimum time to 7.7e9 s on a 3-interval grid whose minimum is 3.75 s)
            s = self._closed_form(T)
            if s is None or check(s, self.kinds, self.m, self._dynamics).violations():
                return False
            # (the velocity hulls: the closed form's positions, and their hulls, do not
            # change with a uniform scaling of the grid)
            ev = Evaluation(s)
            return all(np.all(kind.hull_ratio(ev, self.default_hull_splits) <= 1 + 1e-9)
                       for kind in self.kinds if kind.order == 1 and hasattr(kind, "hull_ratio"))

        # The start is the shortest duration of the lattice 2^(k / FIRST_GUESS_LATTICE) at
        # which the closed form meets every limit: the same whatever the grid's span (from
        # the grid's own span as a start, Ipopt's minimum of a helper's case had been
        # 0.11 % longer from 1x its minimum than from 0.3x and 3x, and 1e12 s from others).
        # The search starts at the duration where the closed form's kinematic peaks reach
        # their limits (the same for every span), else at the span (torque limits only).
        # At rest at both ends one step finds it (the peaks scale as powers of the
        # duration); with a moving end the closed form's shape changes with the duration,
        # and the step is repeated (from 1000 times a helper's minimum, one step had left
        # Ipopt to end 80 % long, or to fail after a minute)
        start = self._span()
        for _ in range(KINEMATIC_STEPS):
            ratio = self._kinematic_ratio(start, hulls=True)
            start *= ratio
            if abs(ratio - 1.0) < 1e-6:
                break
        L = FIRST_GUESS_LATTICE
        k = math.ceil(math.log2(start) * L)

        def at(k):
            return 2.0 ** (k / L)

        if holds(at(k)):
            good, step = k, 1  # down until it fails, then bisect
            while holds(at(good - step)):
                if step > 20 * L:
                    # it holds 2^-32 times as fast as the kinematic peaks need (their
                    # limits are reached within a small factor of the minimum): the limits
                    # ask for no time (a motion from rest back to where it started; a
                    # start velocity within the velocity limit and no acceleration limit)
                    raise NoMinimumDuration(at(good))
                good -= step
                step *= 2
            bad = good - step
        else:
            bad, step = k, 1  # up until it holds (at most 2^30 times longer)
            while step <= 30 * L and not holds(at(bad + step)):
                bad += step
                step *= 2
            if step > 30 * L:
                # no duration makes the closed form hold: even the slowest motion along
                # its path breaks a limit (gravity alone does, at rest on it); the solver
                # finds another path
                self._tg_cache = start
                return start
            good = bad + step
        while good - bad > 1:
            mid = (good + bad) // 2
            good, bad = (mid, bad) if holds(at(mid)) else (good, mid)
        T = at(good)
        self._tg_cache = T
        return T

    def _precheck_context(self):
        ctx = super()._precheck_context()
        ctx.timed = None
        return ctx

    def rescue(self, traj, chk, bad, settings):
        """The last round's motion slowed down uniformly until it meets the torque
        limits, when only those are exceeded (by at most :data:`RESCUE_TORQUE_EXCESS`) and
        every fixed end velocity and acceleration is zero (a slower copy keeps them).

        A minimum-time motion rides its torque limits, and the peaks between the sampled
        instants move from round to round: a UR5 grid of 7 nodes still exceeded them by
        0.13 % after the fourth (a helper's case), and min_duration failed. Slowed by
        ``k``, the torques are ``g(q) + (tau - g(q)) / k^2`` at the same positions: the
        smallest ``k`` that meets the limits is found by bisection on the certified
        check, and the duration it gives is that of a motion that meets every limit (an
        upper bound of the minimum, within about half the excess of it)."""
        from .check import check

        b = self._bound
        over = chk.ratios.get("torque", np.inf) - 1.0
        fixed = [b[k] for k in ("v_start", "v_end", "a_start", "a_end") if b[k] is not None]
        if (set(bad) != {"torque"} or not 0.0 < over <= RESCUE_TORQUE_EXCESS
                or any(np.any(v != 0) for v in fixed)):
            return None
        c = traj.c if traj.c.ndim == 3 else traj.c[..., None]
        x0 = traj.x[0]

        def slowed(k):
            cs = c / np.array([k**3, k**2, k, 1.0])[:, None, None]
            if traj.c.ndim == 2:
                cs = cs[..., 0]
            s = ClampedCubicSpline.construct_fast(np.ascontiguousarray(cs),
                                                  x0 + (traj.x - x0) * k, False, 0)
            return s, check(s, self.kinds, self.m, self._dynamics, settings.check_density)

        lo, hi = 1.0, 1.0 + over
        for _ in range(8):
            s, got = slowed(hi)
            if not got.violations():
                break
            lo, hi = hi, 1.0 + 2.0 * (hi - 1.0)
        else:
            return None
        while hi - lo > 1e-6 * hi:
            mid = 0.5 * (lo + hi)
            s_mid, got_mid = slowed(mid)
            if got_mid.violations():
                lo = mid
            else:
                hi, s, got = mid, s_mid, got_mid
        return s, got

    def solve(self, spec, settings):
        """The minimum duration (s)."""
        # as for time_optimal: a fixed decrease of the barrier from 0.1 first slows the
        # motion down, then takes it back in many steps
        spec = spec.with_defaults(mu_strategy="adaptive")
        try:
            sol = solve_checked(self, spec, settings)
        except (InfeasibleError, SolverError) as exc:
            # on long intervals the hulls alone can empty the problem, or leave no
            # duration at which the first guess meets them (a via point near a position
            # limit: Ipopt's iterates diverged): again on finer pieces everywhere. Not
            # for an "infeasible" on many intervals, whose hulls are tight: there Ipopt
            # took 270 s to confirm it on 3200 pieces (51 nodes)
            if isinstance(exc, InfeasibleError) and self.n - 1 > RETRY_HULL_ROWS // 32:
                raise
            sol = self._on_finer_hulls(spec, settings, exc)
        return sol.duration


SolveSettings  # noqa: B018 (re-exported for the docs)
