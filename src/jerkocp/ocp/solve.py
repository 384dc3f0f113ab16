"""The solve-check-refine loop every problem class runs, its settings, and the
:class:`Solution` it returns."""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import threading
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .._spline import within_span
from .._validation import as_array, as_count, as_margin
from ..dynamics import torque_along
from ..exceptions import InfeasibleError, SolverError
from .check import RTOL, LimitCheck
from .solvers import FREE_DURATION_OPTIONS, raise_for_status, solver_errors
from .transcription import FREE

__all__ = ["Solution", "SolveSettings", "solve_checked", "SETTINGS"]


@dataclass(frozen=True)
class SolveSettings:
    """How a problem is solved (not what it is): the keyword arguments of ``solve``.

    Attributes
    ----------
    torque_samples : int
        Torque sample instants inside each interval, besides the nodes (default 1).
    check_density : int
        Dense-check instants per interval (>= 20; at least 2000 in all) from which the
        torque peaks are polished.
    max_refinements : int
        Rounds that add the polished torque-peak instants and solve again (default 4).
    torque_margin : float
        Relative back-off of the torque bound at the sample instants (default 1e-4):
        the torque between samples can exceed its value at the samples by a little, and
        the margin usually absorbs that, saving a refinement round. The check always
        uses the true limit.
    hull_splits : int or None
        Pieces per interval of the Bernstein bounds of velocity and position (``None``:
        the problem's default, 1 on a grid, ``ceil(4 / subdivisions)`` through
        waypoints). Where a hull then holds the motion back (at its limit while the
        true peak stays more than 1e-3 below it), that interval's hull is refined
        4-fold and the problem solved again, up to 256 pieces (unless
        ``max_refinements=0``); a fixed grid found infeasible is tried again on 64
        (docs/theory.md, "Guarantees, per limit kind").
    warm_start : bool
        Start from the closed-form optimum (or the problem's first guess).
    verbose : bool
        Let the solver print (Ipopt's ``print_level`` 5).
    """

    torque_samples: int = 1
    check_density: int = 20
    max_refinements: int = 4
    torque_margin: float = 1e-4
    hull_splits: int | None = None
    warm_start: bool = True
    verbose: bool = False

    def __post_init__(self):
        as_count(self.torque_samples, "torque_samples", 0)
        as_count(self.check_density, "check_density", 20)
        as_count(self.max_refinements, "max_refinements", 0)
        as_margin(self.torque_margin, "torque_margin")
        if self.hull_splits is not None:
            as_count(self.hull_splits, "hull_splits", 1)
        for name in ("warm_start", "verbose"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise TypeError(f"`{name}` must be True or False.")

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


#: the names of the solve settings (accepted by ``solve``, deprecated in constructors)
SETTINGS = tuple(f.name for f in dataclasses.fields(SolveSettings))


def split_settings(base, options):
    """``(settings, solver options)`` from ``solve``'s keyword arguments."""
    given = {k: options.pop(k) for k in list(options) if k in SETTINGS}
    return base.replace(**given) if given else base, options


def deprecated_settings(kwargs, cls_name):
    """Solve settings given to a constructor (the old place): a ``SolveSettings`` and a
    ``DeprecationWarning``; other unknown keywords raise ``TypeError``."""
    given = {}
    for k in list(kwargs):
        if k in SETTINGS:
            given[k] = kwargs.pop(k)
    if kwargs:
        raise TypeError(f"{cls_name}() got unexpected keyword argument(s) {sorted(kwargs)}.")
    if given:
        warnings.warn(f"passing {sorted(given)} to {cls_name}() is deprecated; pass them to "
                      "solve() instead.", DeprecationWarning, stacklevel=3)
    return SolveSettings(**given)


@dataclass(frozen=True, repr=False)
class Solution:
    """The result of a solve.

    Attributes
    ----------
    trajectory : ClampedCubicSpline
        The optimal spline (on the solved grid, in real time).
    jerk_cost : float or ndarray (n_dof,)
        The exact jerk integral of each joint (eq. 12), unweighted.
    objective : float
        The value of the objective: weighted jerk integrals, plus ``time_weight * T``
        and any added cost terms (the duration for ``time_optimal``).
    status : str
        The solver's return status (e.g. Ipopt's ``Solve_Succeeded``).
    iterations : int or None
        The solver's iterations, summed over its calls (all refinement rounds and
        retries, as ``solve_time``); ``stats["iter_count"]`` has the last call's.
    solve_time : float
        Wall time of the solver calls in seconds (all refinement rounds).
    build_time : float
        Wall time spent building solvers in this call (0 when every solver came from
        the cache of built solvers: problems of the same structure share one build).
    stats : dict
        The solver's statistics of the last round.
    check : LimitCheck
        True peaks of velocity, acceleration, jerk, position (and torque) against the
        limits.
    refinements : int
        Torque refinement rounds that were needed (0 when the first solve held).
    method, solver : str
    waypoint_times : ndarray (n_waypoints,) or None
        When each waypoint is passed (waypoint problems).
    joint_names : tuple of str or None
        The robot's joint names, when the problem has a ``pinocchio.Model``.
    success : bool
        Always True: a solve that fails, or whose result breaks a limit, raises
        instead of returning a Solution.
    """

    trajectory: object
    jerk_cost: object
    objective: float
    status: str
    iterations: int | None
    solve_time: float
    build_time: float
    stats: dict
    check: LimitCheck
    refinements: int
    method: str
    solver: str
    waypoint_times: np.ndarray | None = None
    joint_names: tuple | None = None
    dynamics: object = field(default=None, compare=False)
    success: bool = True

    @property
    def duration(self) -> float:
        """The motion's duration (s)."""
        return self.trajectory.duration

    @property
    def times(self) -> np.ndarray:
        """The node times of the solution (scaled when the duration is free)."""
        return self.trajectory.x

    def torque(self, t):
        """Joint torques (N, n_dof) along the trajectory at times ``t`` (real time)."""
        if self.dynamics is None:
            raise ValueError("this problem has no `robot`: torques are not defined.")
        t = np.atleast_1d(as_array(t, "t"))
        if t.ndim != 1:
            raise ValueError(f"`t` must be a scalar or one-dimensional, got shape {t.shape}.")
        t = within_span(self.trajectory, t, "t")
        return torque_along(self.dynamics, self.trajectory, t)

    def __repr__(self):
        return (f"Solution(status={self.status!r}, duration={self.duration:.6g}, "
                f"jerk_cost={self.jerk_cost!r}, iterations={self.iterations}, "
                f"solve_time={self.solve_time:.4g})")


@contextlib.contextmanager
def interrupts_propagate():
    """Run a solver so that Ctrl-C propagates as ``KeyboardInterrupt``: CasADi turns the
    interrupt into a solver status (``NonIpopt_Exception_Thrown``, ``User_Requested_Stop``)
    that would look like a failed solve. On the main thread a SIGINT handler notes the
    interrupt and stops the solver; the note is raised when the solver returns."""
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    hit = []
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum, frame):
        hit.append(signum)
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main interpreter
        yield lambda: False
        return
    try:
        yield lambda: bool(hit)
    except BaseException:
        if hit:  # whatever the solver made of the interrupt
            raise KeyboardInterrupt from None
        raise
    finally:
        signal.signal(signal.SIGINT, previous)
    if hit:
        raise KeyboardInterrupt


def violation_error(check, bad, rounds, status, stats):
    """The ``SolverError`` for a result that exceeds the limits named in ``bad``."""
    return SolverError(
        "the solution violates " + ", ".join(
            f"{k} (peak/limit = {check.ratios[k]:.8g})" for k in bad)
        + (f" after {rounds} refinement rounds" if rounds else ""),
        status=status, stats=stats)


#: Ipopt's stops that on free durations (a nonconvex problem) the start can cause
NONCONVEX_STOPS = {"Maximum_Iterations_Exceeded", "Restoration_Failed",
                   "Error_In_Step_Computation", "Search_Direction_Becomes_Too_Small",
                   "Diverging_Iterates", "Solved_To_Acceptable_Level"}


def with_hint(problem, spec, exc):
    """``exc``, or for a stop of :data:`NONCONVEX_STOPS` on free durations (not at an
    iteration limit the caller set), the same ``SolverError`` saying what may help."""
    if (problem.timing != FREE or exc.status not in NONCONVEX_STOPS
            or (exc.status == "Maximum_Iterations_Exceeded" and "max_iter" in spec.given)):
        return exc  # (the caller's own iteration limit stopped it: nothing to suggest)
    return SolverError("Ipopt did not converge on these free durations (a nonconvex "
                       f"problem, solved from a guess): {problem._start_hint()}, "
                       f"{problem._more_freedom()}", status=exc.status, stats=exc.stats)


#: the most relative back-off of the sampled torque bound in the last two refinement
#: rounds (solve_checked)
LAST_ROUND_TORQUE_MARGIN = 1e-3

#: the most solves on finer hull pieces after one that met every limit (each refines
#: where a hull still holds the motion back: Formulation.finer_hulls)
MAX_FINER_ROUNDS = 6


def solve_checked(problem, spec, settings, *, method="nlp", fine=None):
    """Solve ``problem`` (a :class:`~jerkocp.ocp.formulation.Formulation`), check the
    result's true peaks, and while only torque is exceeded (at most
    ``settings.max_refinements`` times) add the polished peak instants to the torque
    samples and solve again from the last result. Returns a :class:`Solution`; raises
    the solver's ``InfeasibleError`` / ``SolverError``, or a ``SolverError`` naming the
    exceeded limits. ``fine``: finer hull pieces to start from (``{kind: {pieces:
    intervals}}``, see ``Formulation.finer_hulls``)."""
    if problem.timing == FREE:
        spec = spec.with_defaults(**FREE_DURATION_OPTIONS)
    full_spec, spec = spec, problem.layout_options(spec)
    ref = problem.initial_refinement(settings)
    if fine:
        ref = dataclasses.replace(ref, fine=dict(fine))
    x0 = None
    elapsed = built_time = 0.0
    rounds = finer_rounds = 0
    last_f = None  # the objective before the last solve on finer hull pieces
    kept = None  # the last solution that met every limit, before finer hull pieces
    tried = set()  # the barrier strategies of the attempts so far
    iterations = None  # of every solver call: rounds and retries

    def kept_solution():
        # a solve on finer hull pieces is an improvement only: when it fails, the
        # solution before it stands (it met every limit)
        return dataclasses.replace(kept, iterations=iterations, solve_time=elapsed)

    while True:
        t_build = time.perf_counter()
        built, lock, fresh = problem.built(spec, settings, ref)
        if fresh:
            built_time += time.perf_counter() - t_build
        numbers = problem.numbers(built, settings)
        if x0 is None:
            x0 = problem.initial_guess(built, numbers, settings)
        t0 = time.perf_counter()
        with lock, interrupts_propagate() as interrupted, solver_errors(spec), spec.quiet():
            res = built.solver(x0=x0, **numbers.inputs)
            stats = built.solver.stats()
        elapsed += time.perf_counter() - t0
        if stats.get("iter_count") is not None:
            iterations = (iterations or 0) + int(stats["iter_count"])
        if interrupted():
            raise KeyboardInterrupt
        try:
            status = raise_for_status(spec, stats)
        except (InfeasibleError, SolverError) as exc:
            if kept is not None:
                return kept_solution()
            if problem.leave_hidden_layout():
                # the smaller NLP (positions inside segments integrated) failed or ran
                # past its iteration budget: the same attempt, then the others, with
                # every node's state a variable, from the first guess (the layouts'
                # Newton steps differ, and on hard starts the full layout's lifted
                # variables recover where the small one may not)
                x0, spec = None, full_spec
                continue
            if isinstance(exc, SolverError) and not spec.capped_restoration:
                raise with_hint(problem, spec, exc) from None
            certain = problem.feasible_start(settings)
            if not (certain or problem.timing == FREE):
                raise
            # a local verdict: the first guess meets every limit (the problem has a
            # solution), or the durations are free (a nonconvex problem, on which
            # Ipopt's "infeasible" proves nothing): try other barrier strategies
            tried.add(spec.barrier())
            spec2 = spec.retry(tried)
            if spec2 is None:
                why = ("although its first guess meets every limit" if certain else
                       "which on free durations is a local verdict, not a proof that none "
                       "exists")
                raise SolverError(
                    f"Ipopt found no solution from any start tried, {why}: "
                    f"{problem._start_hint()}, raise `subdivisions`, free an end "
                    "acceleration or try other solver options", status=exc.status,
                    stats=exc.stats) from None
            spec = spec2
            continue
        x = np.asarray(res["x"]).ravel()
        traj = problem.decode(built, numbers, x)
        chk = problem.check(built, numbers, x, traj, settings)
        bad = chk.violations(RTOL)
        f = float(res["f"])
        # (the minimum-time solve behind min_duration refines its plateaus to the end: a
        # round can gain nothing and the next one much, 1.2006 -> 1.2006 -> 1.18686 s)
        gained = (last_f is None or problem.hull_refine_bound
                  or last_f - f > problem.hull_gap * max(abs(last_f), 1e-300))
        finer = (None if bad or not gained or finer_rounds >= MAX_FINER_ROUNDS
                 else problem.finer_hulls(ref, traj, settings))
        if finer is not None:
            # every limit met, but a hull holds the motion back: again with finer
            # pieces there, from this result, while that gains (and in at most three
            # times the iterations so far: a hard problem can wander on its new rows)
            kept = problem.solution(traj, chk, res, stats, status, rounds, elapsed,
                                    built_time, spec, method, numbers)
            problem.fine_hulls_used = ref.fine
            ref, last_f = finer, f
            if spec.nlp:
                spec = spec.with_defaults(max_iter=max(100, 3 * (iterations or 0)))
            x0 = problem.restart(built, numbers, x, chk)
            finer_rounds += 1
            continue
        if not bad:
            problem.fine_hulls_used = ref.fine
            sol = problem.solution(traj, chk, res, stats, status, rounds, elapsed,
                                   built_time, spec, method, numbers)
            return dataclasses.replace(sol, iterations=iterations)
        new = None if rounds >= settings.max_refinements else problem.refine(
            ref, chk, traj, bad, settings, last=rounds + 1 == settings.max_refinements)
        if new is None:
            if kept is not None:
                return kept_solution()
            rescued = problem.rescue(traj, chk, bad, settings)
            if rescued is not None:
                traj, chk = rescued
                sol = problem.solution(traj, chk, res, stats, status, rounds, elapsed,
                                       built_time, spec, method, numbers)
                return dataclasses.replace(sol, iterations=iterations)
            raise violation_error(chk, bad, rounds, status, stats)
        ref = new
        over = chk.ratios.get("torque", 1.0) - 1.0
        if ("torque" in bad and rounds + 2 >= settings.max_refinements and over > 0
                and problem.last_rounds_back_off):
            # the last two rounds: their peak instants may again not catch the torque
            # between them (on a UR5 grid at 1.01 times its minimum duration the peaks
            # still exceeded the limit by 2e-5 after the fourth round, a helper's case):
            # the sampled bound is backed off by twice what the peaks exceed it by now
            # (not in a minimum-time solve, which repairs its last round instead: there
            # the back-off lengthened a UR5 minimum by 2.8e-4, MinDuration.rescue)
            settings = settings.replace(torque_margin=min(
                LAST_ROUND_TORQUE_MARGIN, max(settings.torque_margin, 2.0 * over)))
        x0 = problem.restart(built, numbers, x, chk)
        rounds += 1
