"""The shortest motion through waypoints that meets the limits: :func:`time_optimal`.

Between waypoints the spline has ``subdivisions`` intervals (default 4) whose node
positions are free, the path between waypoints being the planner's to choose, and whose
durations are one free duration per segment, shared by its intervals. Four equal
intervals are enough for the jerk-limited bang-bang profile ``+j, -j, -j, +j`` of a
rest-to-rest move to be a cubic spline, so one segment reaches the jerk limit's minimum
time exactly. Where an acceleration or velocity limit binds, the true minimum has
stretches at that limit which four cubics only approximate: through the benchmark's
random UR5 walks 8 intervals are 1.3-2.2 % faster than 4 (11 and 21 waypoints), but a
single rest-to-rest move 0 -> 1 with jerk 4 and acceleration 0.5 takes 4.0 s on 4,
3.27 s on 8 and 3.02 s on 16 intervals against its true minimum of 2.96 s (with
velocity 0.5 instead: 4.0, 2.73, 2.72 against 2.71 s). Raise ``subdivisions`` for short
paths whose acceleration or velocity limits bind; each interval costs solve time.
Sharing the duration within a segment removes the degeneracy of intervals the optimum
would collapse, which makes Ipopt converge in a few tens of iterations instead of
hundreds (through 51 random waypoints: 33 against 182-320, for a duration 1.4 % longer
than with every interval free). The objective is the duration; with ``slack`` > 0 a
second solve keeps the duration within ``(1 + slack)`` of the minimum and minimises the
jerk integral there (lexicographic: "1 % slower, much smoother"), on
``smooth_subdivisions`` intervals per segment if given: more free nodes lower the jerk
integral further, and the fastest motion, its intervals split evenly, is an exact start
that meets every limit.
"""

from __future__ import annotations

import copy
import dataclasses

import casadi as ca
import numpy as np

from .. import _budget
from .._spline import ClampedCubicSpline
from .._validation import as_array, as_count
from .formulation import Scaling
from .solve import SolveSettings, solve_checked, split_settings
from .solvers import SolverSpec
from .time_problem import WaypointProblem

__all__ = ["TimeOptimalProblem", "time_optimal"]


class TimeOptimalProblem(WaypointProblem):
    """The shortest motion through every waypoint that meets the limits in continuous
    time, starting and ending in the given state (see :func:`time_optimal`).
    ``waypoints`` holds the waypoints solved through: consecutive equal ones once."""

    default_subdivisions = 4
    _hide_positions = True
    _tied = True

    def __init__(self, waypoints, *, limits, robot=None, v_start=0.0, v_end=0.0,
                 a_start=0.0, a_end=0.0, slack=0.0, subdivisions=None, initial_times=None,
                 smooth_subdivisions=None):
        self._settings = SolveSettings()
        self._smooth_subdivisions = None
        self.slack = slack
        if limits is None:
            raise TypeError("`limits` is required: the shortest motion needs limits.")
        args = (v_start, v_end, a_start, a_end, limits, robot, subdivisions)
        if not self._init_merged(waypoints, robot, initial_times, args):
            self._init_waypoints(waypoints, *args, initial_times)
        self._ends = args[:-1]  # as given: the smoothing problem's set-up repeats it
        self.smooth_subdivisions = smooth_subdivisions
        if not any((k.order in (1, 2, 3) or k.needs_robot)
                   and np.any(np.isfinite(getattr(k, "limit", np.inf)))
                   for k in self.kinds):
            raise ValueError("`limits` must bound velocity, acceleration, jerk or torque: "
                             "with positions alone the shortest motion takes no time.")
        self._phase = "time"
        self._cap = None
        self._start = None
        self._F0 = None

    @property
    def slack(self):
        """The fraction by which the duration may exceed the minimum (0: the fastest
        motion); setting it validates it as the constructor does."""
        return self._slack

    @slack.setter
    def slack(self, value):
        sl = as_array(value, "slack")
        if sl.ndim or not np.isfinite(sl) or sl < 0:
            raise ValueError(f"`slack` must be a finite number >= 0, got {value!r}.")
        ks = self._smooth_subdivisions
        if sl == 0 and ks is not None and ks != self.subdivisions:
            raise ValueError("`slack` 0 leaves no smoothing for `smooth_subdivisions` "
                             f"({self._smooth_subdivisions}): set that to None first.")
        self._slack = float(sl)

    @property
    def smooth_subdivisions(self):
        """Intervals per segment of the smoothing solve (``slack`` > 0); setting it
        validates it as the constructor does."""
        return self._smooth_subdivisions

    @smooth_subdivisions.setter
    def smooth_subdivisions(self, value):
        self._smooth_subdivisions = self._smooth_count(value)

    def _smooth_count(self, smooth_subdivisions):
        """The validated intervals per segment of the smoothing solve: a multiple of
        ``subdivisions``, so that the fastest motion, each interval split evenly, is a
        spline of its grid (an exact start that meets every limit)."""
        k = self.subdivisions
        if smooth_subdivisions is None:
            return k
        ks = as_count(smooth_subdivisions, "smooth_subdivisions", 1)
        if ks % k:
            raise ValueError(f"`smooth_subdivisions` must be a multiple of `subdivisions` "
                             f"({k}), got {ks}: the fastest motion, each interval split "
                             "evenly, is where the smoothing solve starts.")
        if self.slack == 0:
            raise ValueError("`smooth_subdivisions` is for the smoothing within `slack`: "
                             "give `slack` > 0 (without it the fastest motion comes back on "
                             "`subdivisions` intervals per segment).")
        n = (self.waypoints.shape[0] - 1) * ks + 1
        _budget.check(n, self.m, "nlp node",
                      f"{self.waypoints.shape[0]} waypoints with `smooth_subdivisions="
                      f"{ks}` make {_budget.format_count(n)} nodes of {self.m} joint(s) "
                      "for the NLP")
        return ks

    def _finer_for(self, ks, prob):
        """The fastest solve's finer hull pieces (``{kind: {pieces: intervals}}``) on
        ``ks`` intervals per segment: each interval cut in ``ks / subdivisions``, its
        pieces shared among them (at least the smoothing problem's default)."""
        split = ks // self.subdivisions
        out = {}
        for kind, groups in getattr(self, "fine_hulls_used", {}).items():
            per = {}
            for pieces, ivs in groups.items():
                p = max(-(-int(pieces) // split), prob.default_hull_splits)
                if p == prob.default_hull_splits:
                    continue
                sub = (np.asarray(ivs, dtype=int)[:, None] * split + np.arange(split)).ravel()
                per.setdefault(p, []).append(sub)
            if per:
                out[kind] = {p: np.concatenate(v) for p, v in per.items()}
        return out

    def _smoothing_problem(self, fastest):
        """The problem of the smoothing solve: this one, or with ``smooth_subdivisions``
        intervals per segment through the same (distinct) waypoints, timed from the
        fastest motion's waypoint times, with its start (:meth:`_smoothing_start`), cap
        and objective unit (:meth:`_jerk_unit`, computed once)."""
        ks, k = self.smooth_subdivisions, self.subdivisions
        traj = fastest.trajectory
        if ks == k:
            prob = self
        else:
            prob = copy.copy(self)
            scalar = self._scalar  # the caller's shape, not the 2-D waypoints' below
            prob._init_waypoints(self.waypoints, *self._ends, ks, traj.x[::k])
            prob._scalar = scalar
        t = traj.x
        split = ks // k
        # the same cubic pieces, each cut in ``split``: a C2 spline of the finer grid
        grid = np.r_[(t[:-1, None] + np.diff(t)[:, None] * (np.arange(split) / split))
                     .ravel(), t[-1]]
        lam = 1.0 + self.slack
        prob._phase, prob._cap = "jerk", fastest.duration * lam
        prob._start = prob._smoothing_start(traj, grid, lam, k)
        prob._F0 = prob._jerk_unit(prob._time_unit(prob._cap))
        return prob

    def _smoothing_start(self, traj, grid, lam, k):
        """Where the smoothing solve starts, from the fastest motion ``traj`` (``k``
        intervals per segment) on this problem's ``grid``.

        At rest, the fastest motion slowed down by ``lam``: it meets every kinematic
        limit with room and the cap exactly, with 1/lam^5 of its jerk integral (a start
        at the fastest duration has the whole slack still to travel). Torques do not
        scale with it (gravity stays): with a robot it is the start only if it meets
        the torque limits too. A moving end would not stay put under a slow-down: there
        the jerk-optimal spline through the waypoints on the fastest durations
        stretched to the cap, if it meets the ends and every limit. Else the fastest
        motion itself."""
        v = self._v
        at_rest = not (np.any(v["v_start"]) or np.any(v["v_end"]) or any(
            v[e] is not None and np.any(v[e]) for e in ("a_start", "a_end")))
        if at_rest:
            t0 = traj.x[0]
            slowed = ClampedCubicSpline.from_nodes(t0 + lam * (grid - t0), traj(grid),
                                                   traj(grid, 2) / lam**2)
            if not any(kind.needs_robot for kind in self.kinds) or self._meets_limits(slowed):
                return slowed
        else:
            through = self._through(np.diff(traj.x[::k]) * lam)
            if (through is not None and self._meets_ends(through)
                    and self._meets_limits(through)):
                return through
        return ClampedCubicSpline.from_nodes(grid, traj(grid), traj(grid, 2))

    def _jerk_unit(self, T0):
        """The smoothing solve's objective unit: the jerk integral of the jerk-optimal
        spline through the waypoints on the start's durations stretched to the cap (the
        limits aside: the optimum's order of magnitude), else the start's."""
        unit = float(np.sum(self._base_scaling(T0)[1] ** 2)) / T0**5
        h = np.diff(self._start.x[::self.subdivisions]) * (self._cap / self._start.duration)
        s = self._through(h)
        for J in (np.nan if s is None else float(np.sum(s.jerk_cost)),
                  float(np.sum(np.atleast_1d(self._start.jerk_cost)))):
            if np.isfinite(J) and J > 1e-12 * unit:
                return J
        return unit

    # ------------------------------------------------------------------ the first guess
    def _guess_durations(self):
        """The limits' needs per segment, retimed a few rounds (each segment slowed
        down or sped up towards its own worst limit), then slowed down uniformly until
        the guess meets every kinematic limit."""
        if self._h0 is not None:
            return self._h0
        if self._guess_cache is not None:
            return self._guess_cache
        h = self._stretched(self._segment_needs())
        best, best_T = h, np.inf
        for _ in range(7):
            lam = self._segment_ratios(self._through(h))
            if not lam.size or np.all(lam == 0):
                break
            # the duration of these durations once slowed down uniformly to the limits:
            # the rounds are kept by it, since retiming one segment moves its
            # neighbours' peaks too (the spline is global) and can run away
            T = float(np.sum(h)) * max(1.0, float(lam.max()))
            if T < best_T:
                best, best_T = h, T
            h = h * np.clip(lam, 0.5, 2.0) ** 0.7
        self._guess_cache = self._stretched(best)
        return self._guess_cache

    def _guess(self, settings, sc):
        if self._start is not None:
            return self._start
        return super()._guess(settings, sc)

    # ------------------------------------------------------------------ Formulation hooks
    def _structure(self):
        return super()._structure() + (self._phase,)

    def _objective_terms(self):
        return ("time",) if self._phase == "time" else ("jerk",)

    def _extra_blocks(self, tr):
        super()._extra_blocks(tr)
        if self._phase == "jerk":
            tr.add_block("duration", "cap", ca.reshape(tr.duration(), 1, 1), None)

    def _extra_bounds(self, block, sc):
        return np.array([-np.inf]), np.array([self._cap / sc.T0])

    def _scaling(self, settings):
        # the time unit of the smoothing solve is the cap's: its optimum lies there
        total = (self._cap if self._phase == "jerk"
                 else float(np.sum(self._guess_durations())))
        T0 = self._time_unit(total)
        c, r = self._base_scaling(T0)
        nseg = self.waypoints.shape[0] - 1
        if self._phase == "time":  # the duration in units of the first guess's
            return Scaling(c, r, T0, np.zeros(self.m), 1.0 / nseg, 0.0, T0 * nseg)
        F0 = self._F0  # set with the start, in this time unit (_smoothing_problem)
        return Scaling(c, r, T0, r**2 / (T0**5 * F0), 0.0, 1.0 / F0, F0)

    # ------------------------------------------------------------------ solving
    def solve(self, *, warm_start=True, verbose=False, **options):
        """The shortest motion (and, with ``slack``, the smoothest within it); see
        :func:`time_optimal`."""
        settings, options = split_settings(
            self._settings.replace(warm_start=warm_start, verbose=verbose), dict(options))
        # a monotone barrier from 1e-3: from Ipopt's 0.1 it first slows the whole motion
        # down, then takes it back in many steps; Mehrotra's adaptive rule avoids that
        # too, but its probing solves cost more than they save (through the benchmark's
        # 101 UR5 waypoints 29 iterations against 32, in two thirds of the time)
        spec = SolverSpec("ipopt", options, verbose, {"mu_init": 1e-3})
        self.precheck()
        self._phase, self._start, self._cap = "time", None, None
        self._full_layout = False  # each solve starts on the smaller NLP where it applies
        fastest = solve_checked(self, spec, settings)
        if self.slack == 0.0:
            return fastest
        prob = self._smoothing_problem(fastest)
        try:
            # the smoothing starts on the fastest motion's finer hull pieces
            # (finer_hulls): on the coarse ones its cap could be out of reach
            smooth = solve_checked(prob, spec, settings.replace(warm_start=True),
                                   fine=self._finer_for(prob.subdivisions, prob))
        finally:
            self._phase, self._start, self._cap = "time", None, None
        # the work of both solves (the statistics stay the last solve's)
        its = [x.iterations for x in (fastest, smooth)]
        return dataclasses.replace(
            smooth, solve_time=fastest.solve_time + smooth.solve_time,
            build_time=fastest.build_time + smooth.build_time,
            iterations=None if None in its else sum(its))


def time_optimal(waypoints, *, limits, robot=None, v_start=0.0, v_end=0.0, a_start=0.0,
                 a_end=0.0, slack=0.0, subdivisions=None, smooth_subdivisions=None,
                 **options):
    """The shortest motion through every waypoint that meets the limits in continuous time.

    Parameters
    ----------
    waypoints : array_like, shape (n,) or (n, n_dof)
        The positions to pass, in order (rows: waypoints, columns: joints), n >= 2.
        Consecutive equal waypoints are passed once (their ``waypoint_times`` are
        equal), unless too few spline intervals would remain for the end conditions.
    limits : Limits
        Velocity, acceleration, jerk and position limits, and torque limits with
        ``robot``; at least one of velocity, acceleration, jerk or torque.
    robot : pinocchio.Model, casadi.Function or callable, optional
        Inverse dynamics for torque limits.
    v_start, v_end : float or array_like, optional
        End velocities (default 0: at rest).
    a_start, a_end : float or array_like or None, optional
        End accelerations (default 0: no torque step at start or stop); ``None`` frees
        one.
    slack : float, optional
        ``slack`` > 0: the duration may exceed the minimum by that fraction, and within
        it the jerk integral is minimised (a second solve).
    subdivisions : int, optional
        Spline intervals between consecutive waypoints (default 4), whose node positions
        are free and which share one free duration per segment. With 1 (every node a
        waypoint) fixed end accelerations leave only the durations to meet them, a
        hard nonconvex problem: 1 of 21 random walks solved with the default zero end
        accelerations (free them with ``None``, or use 2 or more).
    smooth_subdivisions : int, optional
        Spline intervals between consecutive waypoints in the smoothing solve
        (``slack`` > 0; refused without it), a multiple of ``subdivisions`` (default:
        ``subdivisions``). The fastest motion, each interval split evenly, is its
        start. More intervals give a smoother motion for the same duration at more
        solve time (through 11-101 UR5 waypoints, 12 instead of 4: a jerk integral
        4-9 % lower in about twice the time; docs/benchmarks.md). The returned spline
        has this many intervals per segment.
    **options
        Solve settings (``torque_samples``, ``check_density``, ``max_refinements``,
        ``torque_margin``, ``hull_splits``), then Ipopt options.

    Returns
    -------
    Solution
        ``waypoint_times`` says when each waypoint is passed; ``objective`` is the
        duration of the fastest motion (the jerk integral with ``slack``). With
        ``slack``, ``solve_time``, ``build_time`` and ``iterations`` add up both solves;
        ``stats`` and ``status`` are the smoothing solve's.

    Examples
    --------
    >>> import jerkocp as jk
    >>> sol = jk.time_optimal([0.0, 1.0], limits=jk.Limits(max_jerk=4.0))
    >>> round(sol.duration, 6)  # the bang-bang jerk profile: T = (32 dq / max_jerk)^(1/3)
    2.0
    """
    prob = TimeOptimalProblem(waypoints, limits=limits, robot=robot, v_start=v_start,
                              v_end=v_end, a_start=a_start, a_end=a_end, slack=slack,
                              subdivisions=subdivisions,
                              smooth_subdivisions=smooth_subdivisions)
    return prob.solve(**options)

