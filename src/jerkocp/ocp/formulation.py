"""What every problem class hands the solve loop: the transcription built for its
structure, the numbers of one solve, the decoding of a result and its check.

A :class:`Formulation` subclass (``JerkProblem``, ``TimeJerkProblem``, the minimum-time
problems) says which timing it uses, which node values are fixed, which extra rows it
has (via points), its objective, its scaling and its first guess; everything else (the
limit kinds' transcription and bounds, user constraints, the choice of the compiled
torque route, the cache of built solvers, the check) is here, once.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .._spline import ClampedCubicSpline
from ..dynamics import Dynamics, as_inverse_dynamics
from .check import RTOL, Evaluation, check
from .constraints import LimitKind, Precheck, registered
from .limits import Limits
from .solve import Solution
from .solvers import BUILT, solver_errors
from .transcription import (
    FIXED,
    FREE,
    SCALED,
    Transcription,
    locate,
    scaled_bounds,
)

__all__ = ["Formulation", "Scaling", "Numbers", "Built", "limits_and_dynamics"]

#: relative tolerance of the equalities of a returned trajectory (end accelerations, via
#: points) in the problem's scaled units
EQ_TOL = 1e-6


def limits_and_dynamics(limits, robot, m):
    """``(limits resolved to m joints, inverse dynamics or None)``, checked together:
    torque limits need a robot."""
    if limits is None:
        limits = Limits()
    if not isinstance(limits, Limits):
        raise TypeError("`limits` must be a jerkocp.Limits.")
    limits = limits.resolve(m)
    rnea = as_inverse_dynamics(robot, m)
    for kind in registered():
        if kind.needs_robot and rnea is None and kind.from_limits(limits) is not None:
            raise ValueError(f"`limits.{kind.fields[0].name}` needs a `robot` (inverse "
                             "dynamics).")
    return limits, rnea


@dataclass
class Scaling:
    """The units of one solve: positions ``(q - c) / r`` per joint, time by ``T0``; the
    objective's coefficients ``wn`` (per joint), ``kt`` (time) and ``ku`` (added costs),
    and ``F0``, the objective's real value per unit of the scaled one."""

    c: np.ndarray
    r: np.ndarray
    T0: float
    wn: np.ndarray
    kt: float = 0.0
    ku: float = 0.0
    F0: float = 1.0

    def scale(self, value, order):
        """Real values (K, m) of the ``order``-th derivative in scaled units."""
        if order == 0:
            return (value - self.c) / self.r
        return value * (self.T0**order / self.r)


@dataclass
class Numbers:
    """The numeric inputs of one solver call and the scaling they are in."""

    inputs: dict
    scaling: Scaling


@dataclass(frozen=True)
class Refinement:
    """What the refinement rounds have added: the torque samples ``(intervals,
    fractions)``, per lazily bounded kind the intervals whose hulls are bounded, and
    per position kind of a layout with hidden positions the hidden nodes bounded by
    rows (:meth:`Formulation._hidden_nodes`)."""

    samples: tuple
    hull: dict
    nodes: dict = field(default_factory=dict)
    #: per kind, {pieces: intervals} whose hulls are taken on more pieces than the
    #: default (:meth:`Formulation.finer_hulls`)
    fine: dict = field(default_factory=dict)

    def key(self):
        parts = [self.samples[0].tobytes(), self.samples[1].tobytes()]
        for tag, sets in ((b"hull", self.hull), (b"nodes", self.nodes)):
            parts += [tag + f":{k}:".encode() + np.asarray(v).tobytes()
                      for k, v in sorted(sets.items())]
        parts += [b"fine:" + f"{k}:{s}:".encode() + np.asarray(v, dtype=np.int64).tobytes()
                  for k, groups in sorted(self.fine.items()) for s, v in sorted(groups.items())]
        return hashlib.sha256(b"|".join(parts)).digest()


@dataclass
class Built:
    """A built solver and the transcription it was built from."""

    solver: object
    tr: Transcription
    user_rows: list = field(default_factory=list)
    user_fn: object = None
    keep: object = None  #: what must live as long as the solver (its numpy callbacks)


#: the most that the rounding of breakpoints (times near 1.7e9 s round to 2.4e-7 s) may
#: excuse of a miss, in multiples of EQ_TOL: beyond it the times are too large for
#: float64 to carry the motion at that tolerance (at 1e15 s they round to 0.125 s)
TIME_ROUNDING_CAP = 100.0


def beyond_rounding(miss, value_bound, time_bound, unit):
    """A miss (real units) in ``unit``s, less what float64 rounding explains: 16 times
    the rounding bound of the values, and 16 times that of the breakpoints, this one
    at most :data:`TIME_ROUNDING_CAP` tolerances."""
    excuse = 16.0 * value_bound / unit + np.minimum(16.0 * time_bound / unit,
                                                    TIME_ROUNDING_CAP * EQ_TOL)
    return np.maximum(0.0, miss / unit - excuse)


def end_acceleration_rounding(c0, c1, h, t_end, target):
    """The float64 rounding bounds ``(values, breakpoints)`` of a cubic piece's
    acceleration ``2 c1 + 6 c0 h`` at its end ``t_end``, compared with ``target``."""
    eps = np.finfo(float).eps
    return (eps * (2 * np.abs(c1) + 6 * np.abs(h * c0) + np.abs(target)),
            eps * np.abs(t_end) * 6 * np.abs(c0))


#: below this half-range positions are taken as not moving (a unit's square and fifth
#: powers would underflow)
MIN_SCALE = 1e-100


def scale_positions(points, extra=()):
    """``(c, r)``: the centre and half-range of the given positions (K, m), widened by
    the magnitudes in ``extra`` (each (m,)), floored so that no joint gets r = 0."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c = 0.5 * (lo + hi)
    r = 0.5 * (hi - lo)
    for e in extra:
        r = np.maximum(r, np.abs(np.asarray(e, dtype=float)))
    top = float(np.max(r)) if r.size else 0.0
    # below 1e-100 a unit's square and fifth powers of it would underflow: such motions
    # are nothing, and any unit will do (as when nothing moves at all)
    floor = 1.0 if top < MIN_SCALE else top * 1e-6
    return c, np.maximum(r, floor)


#: the factor by which the hull pieces are refined each time, the most pieces per
#: interval, and the most per kind in all (an example's 101-node minimum-time solve,
#: refined on every interval of its plateau, had taken 5x its time)
HULL_SPLIT_FACTOR = 4
MAX_HULL_SPLITS = 256
MAX_HULL_PIECES = 2048


class Formulation:
    """Shared machinery of the problem classes (see the module docstring)."""

    timing = FIXED
    method = "nlp"
    default_hull_splits = 1
    #: how far below its limit a true position or velocity peak may stay where its hull
    #: is at the limit (relative: of the limit, or of the range for positions), and the
    #: relative gain of the objective below which a solve on finer hull pieces is the
    #: last one (:meth:`finer_hulls`)
    hull_gap = 1e-3
    #: refine every interval whose inner hull coefficients reach a limit, not only those
    #: whose true peak stays below it (the minimum-time solve behind min_duration: on a
    #: plateau at the velocity limit the other test sees no gap, and the minimum of 5
    #: equal intervals came out 1.9 % long; elsewhere it would cost a solve wherever a
    #: velocity limit binds, 2-4x the time on the tests' binding cases for < 0.1 %)
    hull_refine_bound = False
    #: bound the position and velocity hulls only on the intervals where a round finds
    #: them exceeded (long waypoint intervals: most hull rows would never be active)
    lazy_hull = False

    # -- set by subclasses ---------------------------------------------------------
    n: int
    m: int
    limits: Limits
    _rnea: object = None
    _scalar: bool = False

    def _init_common(self, limits, robot, m):
        self.limits, self._rnea = limits_and_dynamics(limits, robot, m)
        self._model = robot if hasattr(robot, "njoints") else None
        self.kinds = [k for k in (cls.from_limits(self.limits) for cls in registered())
                      if k is not None]
        self._dynamics = None if self._rnea is None else Dynamics(self._rnea)
        self._user_g = []  # (Function(w, p) -> expr (real units), lower, upper)
        self._user_f = []  # Function(w, p) -> scalar (real units)
        self._base = None
        self._digest = None

    # -- the interface of the routes that consume a formulation (linear.py) ----------
    @property
    def solve_settings(self):
        """The :class:`~jerkocp.ocp.solve.SolveSettings` given to the constructor."""
        return self._settings

    @property
    def has_cost_terms(self):
        """Whether cost terms were added (:meth:`add_cost`)."""
        return bool(self._user_f)

    def transcription(self, settings, sc=None):
        """``(tr, user_rows, inputs)``: the transcription with the initial refinement
        of ``settings``, the rows of the user's constraints, and the solver's inputs
        (bounds, parameters) in the units of ``sc`` (default: :meth:`scaling`)."""
        sc = self.scaling(settings) if sc is None else sc
        tr, _, user_rows, _ = self._transcribe(1, self.initial_refinement(settings))
        inputs = self.numbers(Unbuilt(tr, user_rows), settings, sc).inputs
        return tr, user_rows, inputs

    # -- the robot, for what moves problems between processes (batch.py) ----------
    @property
    def inverse_dynamics(self):
        """The CasADi inverse dynamics ``(q, v, a) -> tau`` of the problem's robot, or
        ``None``."""
        return self._rnea

    @property
    def robot_model(self):
        """The ``pinocchio.Model`` the problem was given, or ``None``."""
        return self._model

    @property
    def dynamics(self):
        """The numeric dynamics (:class:`~jerkocp.dynamics.Dynamics`), or ``None``."""
        return self._dynamics

    def dynamics_digest(self):
        """The digest of the robot's inverse dynamics that the cache of built solvers
        keys on (computed once, kept through pickling)."""
        return self._dynamics_digest()

    def without_robot(self):
        """A shallow copy without its robot (to pickle the problem's data alone; the
        robot travels once per worker and comes back with :meth:`attach_robot`)."""
        clone = object.__new__(type(self))
        clone.__dict__ = {**self.__dict__, "_rnea": None, "_dynamics": None, "_model": None}
        return clone

    def attach_robot(self, rnea, dynamics, model):
        """Give the problem its robot back (a problem pickled without it)."""
        self._rnea, self._dynamics, self._model = rnea, dynamics, model

    def feasible_start(self, settings):
        """Whether the first guess is known to meet every limit and condition (then the
        problem is feasible whatever a solver reports); False when not known."""
        return False

    def scaling(self, settings):
        """The :class:`Scaling` (units) a solve with ``settings`` uses."""
        return self._scaling(settings)


    # -- hooks for the subclasses ------------------------------------------------------
    def _d_ref(self):
        """Interval durations in units of T0 (fixed and scaled timing)."""
        raise NotImplementedError

    def _fixed_nodes(self):
        """``[(what, nodes), ...]``: the node values (``"q"``, ``"v"``, ``"a"``) the
        problem fixes (its structure)."""
        raise NotImplementedError

    def _fixed_values(self):
        """``{(what, nodes): real values (K, m)}`` for :meth:`_fixed_nodes`."""
        raise NotImplementedError

    def _extra_blocks(self, tr):
        """Add the problem's own rows (via points, a duration cap) to ``tr``."""

    def _extra_bounds(self, block, sc):
        raise NotImplementedError

    def _objective(self, tr):
        raise NotImplementedError

    def _scaling(self, settings):
        raise NotImplementedError


    def _guess(self, settings, sc):
        """A real-time spline to start from (``ClampedCubicSpline`` or PPoly whose node
        times are the guess's)."""
        raise NotImplementedError

    def _times(self, tr, x, sc):
        """Real node times of a result."""
        raise NotImplementedError

    def _end_velocities(self):
        raise NotImplementedError

    def _precheck_context(self):
        raise NotImplementedError

    def _equality_residuals(self, traj, sc):
        """Scaled deviations of the returned trajectory from its equalities."""
        return np.zeros(0)

    def _structure(self):
        """What besides the common parts makes two builds differ."""
        return ()

    def _position_unit(self, sc):
        """Per joint, the position that the joins of the returned spline are measured
        in (default: the solve's unit)."""
        return sc.r

    def _waypoint_times(self, traj):
        return None

    # -- the base transcription, for the user hooks -----------------------------------
    def _base_transcription(self):
        if self._base is None:
            # the plain layout, every node's state a variable: the one user rows are
            # written on (and solved with)
            self._base = Formulation._new_transcription(self, 1)
        return self._base

    def _new_transcription(self, hull_splits):
        d = None if self.timing == FREE else self._d_ref()
        return Transcription(self.n, self.m, self.timing, d, hull_splits)

    def _as_user_function(self, expr):
        tr = self._base_transcription()
        if isinstance(expr, ca.SX):
            raise TypeError("`expr` must be a casadi.MX expression of this problem's "
                            "variables (from position(), velocity(), ...), not SX.")
        if not isinstance(expr, ca.MX):
            try:
                expr = ca.MX(ca.DM(np.asarray(expr, dtype=float)))
            except (TypeError, ValueError, NotImplementedError, RuntimeError):
                raise TypeError("`expr` must be a CasADi expression of this problem's "
                                "variables (from position(), velocity(), ...).") from None
        known = {v.name() for v in ca.symvar(ca.vertcat(tr.w, tr.p))}
        used = ca.symvar(expr)
        foreign = sorted({v.name() for v in used} - known)
        if foreign or any(not (ca.is_equal(v, tr.w) or ca.is_equal(v, tr.p)) for v in used):
            raise ValueError(f"`expr` uses CasADi symbols that are not this problem's "
                             f"variables or parameters: {foreign[:5] or '(other symbols)'}.")
        return ca.Function("jk_user", [tr.w, tr.p], [expr])

    # -- building ------------------------------------------------------------------------
    def initial_refinement(self, settings):
        """What the first solve bounds at sample instants and on hull intervals: torque
        at the nodes and ``torque_samples`` instants inside each interval; the position
        and velocity hulls of every interval (or, for :attr:`lazy_hull` problems, of
        none yet: the rounds add the intervals where the check finds them exceeded)."""
        if any(k.needs_robot for k in self.kinds):
            k = settings.torque_samples
            frac = np.arange(k + 1) / (k + 1)
            ni = self.n - 1
            samples = (np.r_[np.repeat(np.arange(ni), k + 1), ni - 1],
                       np.r_[np.tile(frac, ni), 1.0])
        else:
            samples = (np.zeros(0, dtype=int), np.zeros(0))
        hull = {}
        if self.lazy_hull:
            hull = {k.name: np.zeros(0, dtype=int) for k in self.kinds
                    if type(k).violating_intervals is not LimitKind.violating_intervals}
        return Refinement(samples, hull)

    def refine(self, ref, chk, traj, bad, settings, spread=0.05, last=False):
        """The next round's :class:`Refinement` for the limits named in ``bad``, or
        ``None`` when nothing more can be added: the polished torque-peak instants and
        their neighbours at ``spread`` of the interval on either side (the peak moves a
        little when the solve bounds it), and the intervals whose hulls were exceeded.
        ``last`` (no round after this one): the hulls of every interval, for the kinds
        exceeded. Bounding only the exceeded intervals can chase the peak round after
        round, as free durations move it to an interval not yet bounded (see
        :meth:`WaypointProblem.initial_refinement`)."""
        idx, fr = ref.samples
        hull, nodes = dict(ref.hull), dict(ref.nodes)
        added = False
        for kind in self.kinds:
            if not set(kind.keys) & set(bad):
                continue
            if kind.needs_robot:
                if chk.torque_instants.size == 0:
                    return None
                i, f = locate(traj.x, chk.torque_instants)
                f = np.concatenate([f, np.clip(f - spread, 0, 1), np.clip(f + spread, 0, 1)])
                both = np.unique(np.r_[np.c_[idx, fr], np.c_[np.tile(i, 3), f]], axis=0)
                idx, fr = both[:, 0].astype(int), both[:, 1]
                added = True
            elif hull.get(kind.name) is not None:
                ev = Evaluation(traj)
                grew = False
                new = kind.violating_intervals(ev, RTOL)
                if new is not None and not np.all(np.isin(new, hull[kind.name])):
                    if last:
                        new = np.arange(self.n - 1)
                    hull[kind.name] = np.union1d(hull[kind.name], new)
                    grew = True
                if kind.name in nodes:  # positions that are not variables: by rows
                    hidden = self._hidden_nodes()
                    new = np.intersect1d(kind.violating_nodes(ev, RTOL), hidden)
                    if new.size and not np.all(np.isin(new, nodes[kind.name])):
                        nodes[kind.name] = (hidden if last
                                            else np.union1d(nodes[kind.name], new))
                        grew = True
                if not grew:
                    return None
                added = True
            else:
                return None
        return Refinement((idx, fr), hull, nodes, ref.fine) if added else None

    def finer_hulls(self, ref, traj, settings):
        """After a solve that meets every limit: the :class:`Refinement` with the
        position and velocity hulls taken on :data:`HULL_SPLIT_FACTOR` times as many
        pieces on the intervals where a hull holds the motion back (on long intervals
        the hull is conservative by up to ``|jerk| h^2 / 8`` per piece, and each factor
        4 cuts that 16-fold), at most :data:`MAX_HULL_SPLITS` pieces; else ``None``.
        Held back: the hull is at its limit while the true peak there stays more than
        :attr:`hull_gap` below it; with :attr:`hull_refine_bound`, wherever a hull
        coefficient inside an interval is at its limit (also where the curve touches
        the limit: a plateau at the limit is what the hull allows, not always what the
        limit needs). Only those intervals: refining every one would multiply the rows
        where none binds. The caller stops once a round gains less than
        :attr:`hull_gap` of the objective."""
        if settings.max_refinements == 0 or any(k.needs_robot for k in self.kinds):
            return None  # (with torque limits each solve costs several: not refined)
        base = settings.hull_splits or self.default_hull_splits
        fine, ev, changed = dict(ref.fine), None, False
        for kind in self.kinds:
            if not hasattr(kind, "hull_bound_intervals"):
                continue
            hulled = ref.hull.get(kind.name) if self.lazy_hull else np.arange(self.n - 1)
            if hulled is None or not len(hulled):
                continue
            ev = ev or Evaluation(traj)
            per = np.full(self.n - 1, base)
            for pieces, ivs in fine.get(kind.name, {}).items():
                per[np.asarray(ivs, dtype=int)] = pieces
            grow = []
            for pieces in np.unique(per[hulled]):
                if pieces >= MAX_HULL_SPLITS:
                    continue
                at = np.asarray(hulled)[per[hulled] == pieces]
                held = (kind.hull_bound_intervals(ev, int(pieces)) if self.hull_refine_bound
                        else kind.conservative_intervals(ev, int(pieces), self.hull_gap))
                grow.append(np.intersect1d(held, at))
            grow = np.concatenate(grow) if grow else np.zeros(0, dtype=int)
            if not grow.size:
                continue
            new = per.copy()
            new[grow] = np.minimum(per[grow] * HULL_SPLIT_FACTOR, MAX_HULL_SPLITS)
            if new[np.asarray(hulled)].sum() > MAX_HULL_PIECES:
                continue  # (a long grid: its intervals are short, its hulls close)
            per = new
            fine[kind.name] = {int(p): np.flatnonzero(per == p)
                               for p in np.unique(per) if p != base}
            changed = True
        if not changed:
            return None
        return dataclasses.replace(ref, fine=fine)

    def layout_options(self, spec):
        """The solver spec of the first attempts on this problem's layout (see
        :meth:`leave_hidden_layout`): ``spec`` itself here."""
        return spec

    def leave_hidden_layout(self):
        """After a failed solve: whether the problem switched to a layout with every
        node's state a variable (see :meth:`_hidden_nodes`); never here."""
        return False

    def _hidden_nodes(self):
        """The nodes whose positions are not variables of the NLP (see
        :class:`~jerkocp.ocp.transcription.Transcription`, ``inner``): none here."""
        return np.zeros(0, dtype=int)

    def _refuse_overdetermined(self, tr, user_rows):
        """``ValueError`` before any solver is built when the equality conditions
        outnumber the free variables (the solver would call the problem infeasible)."""
        inputs = self.numbers(Unbuilt(tr, user_rows), self._settings).inputs
        free = int(np.sum(inputs["lbx"] < inputs["ubx"]))
        equal = int(np.sum(inputs["lbg"] == inputs["ubg"]))
        if equal > free:
            raise ValueError(f"the boundary values, fixed accelerations and via points or "
                             f"waypoints over-determine the problem: {equal} conditions "
                             f"for {free} free variables; {self._more_freedom()}.")

    def _start_hint(self):
        """What a failed solve on free durations says of its start."""
        return "give `initial_times`"

    def _more_freedom(self):
        return "add nodes to `times`, or free `a_start` / `a_end`"

    def _dynamics_digest(self):
        if self._digest is None:
            self._digest = "" if self._rnea is None else hashlib.sha256(
                self._rnea.serialize().encode()).hexdigest()
        return self._digest

    def _key(self, spec, settings, ref, hull):
        d = b"" if self.timing == FREE else np.asarray(self._d_ref()).tobytes()
        user = "|".join(f.serialize() for f, _, _ in self._user_g)
        user += "#" + "|".join(f.serialize() for f in self._user_f)
        return (type(self).__name__, self.n, self.m, self.timing, hashlib.sha256(d).digest(),
                hull, tuple(k.name for k in self.kinds), ref.key(), self._structure(),
                hashlib.sha256(user.encode()).digest(),
                self._dynamics_digest(), spec.key)

    def built(self, spec, settings, ref):
        """The solver for this structure from the process's cache (built on a miss):
        ``(Built, lock, built_now)``."""
        hull = settings.hull_splits or self.default_hull_splits
        key = self._key(spec, settings, ref, hull)
        return BUILT.get(key, lambda: self._build(spec, hull, ref))

    def _build(self, spec, hull, ref):
        tr, f, user_rows, torque_kind = self._transcribe(hull, ref, spec.nlp)
        self._refuse_overdetermined(tr, user_rows)
        rest = list(tr.blocks)
        built = None
        if torque_kind is not None:
            torque_kind.transcribe(tr)
            from .torque import compiled_solver

            with solver_errors(spec):
                solver = compiled_solver(tr, f, rest, tr.blocks[-1], spec, self._label())
            if solver is not None:
                built = Built(solver, tr, user_rows)
        if built is None:
            w, p, g = tr.w, tr.p, tr.g()
            if self.timing != FREE:
                # expanded to SX: evaluations become negligible and a QP shows itself; free
                # durations keep the mapped MX graph, whose derivatives build in O(1)
                fg = ca.Function("jk_fg", [w, p], [f, g]).expand()
                w, p = fg.sx_in()
                f, g = fg(w, p)
            qp = (torque_kind is None and self.timing == FIXED
                  and bool(ca.is_linear(g, w)) and bool(ca.is_linear(ca.gradient(f, w), w)))
            derivatives = self._numpy_derivatives(tr, spec, torque_kind)
            with solver_errors(spec):
                solver = spec.build({"x": w, "p": p, "f": f, "g": g}, qp, **derivatives)
            built = Built(solver, tr, user_rows, keep=derivatives)
        if self._user_g:
            built.user_fn = ca.Function("jk_user_rows", [tr.w, tr.p], [ca.vertcat(
                *[ca.vec(b.expr) for b in tr.blocks if b.kind == "user"])])
        return built

    def _objective_terms(self):
        """Which of ``"time"`` (``kt T``) and ``"jerk"`` (``sum_j wn_j J_j``) make the
        objective of :meth:`_objective`, for the problems whose objective is only
        those (the waypoint problems); ``None`` for the others."""
        return None

    def _numpy_derivatives(self, tr, spec, torque_kind):
        """``nlpsol`` options with numpy derivative functions for the free-duration
        problems made only of polynomial rows (:mod:`~jerkocp.ocp.derivatives`); ``{}``
        for the others, whose derivatives CasADi builds."""
        terms = self._objective_terms()
        if not (spec.nlp and self.timing == FREE and terms and torque_kind is None
                and not self._user_g and not self._user_f):
            return {}
        from .derivatives import numpy_derivatives

        return numpy_derivatives(tr, terms) or {}

    def _label(self):
        return getattr(self._model, "name", None) or "the robot"

    def _transcribe(self, hull, ref, nlp=True):
        """The transcription with every block but torque, the objective, the user rows'
        bounds, and the torque kind (transcribed last by the caller)."""
        tr = self._new_transcription(hull)
        tr.dynamics = self._rnea
        tr.torque_samples = ref.samples
        tr.hull_intervals = dict(ref.hull)
        tr.fine_hulls = {k: dict(v) for k, v in ref.fine.items()}
        tr.hidden_rows = dict(ref.nodes)
        tr.torque_expression = lambda q, v, a: self._torque_expression(tr, q, v, a)
        torque_kind = None
        for kind in self.kinds:
            if kind.needs_robot:
                torque_kind = kind
                continue
            kind.transcribe(tr)
        tr.fixed_vars = []
        col = 0  # the next node column of the "fix" parameter
        for what, nodes in self._fixed_nodes():
            order = "qva".index(what)
            X = {"q": tr.q, "v": tr.v, "a": tr.a}[what]
            # fixed values are equal bounds, except where they scale with a variable time
            # scale, and for the QP plugins (ProxQP treats equal bounds as two
            # inequalities and loses them; rows are exact equalities for every plugin)
            if self.timing == SCALED and order:
                # X = s^order x (the value in the first guess's units), not X / s^order =
                # value: that row holds within Ipopt's tolerance for any X once s is large,
                # and the minimum-time solve of a problem that no duration solves with its
                # end accelerations fixed had "converged" at 1e9 s with them free
                K = len(nodes)
                F = ca.reshape(tr.param("fix")[col * tr.m:(col + K) * tr.m], tr.m, K)
                tr.add_block("fixed", what, X[:, list(nodes)] - tr.s**order * F, order,
                             fix=(what, tuple(nodes)), column=col)
                col += K
            elif not nlp:
                tr.add_block("fixed", what, X[:, list(nodes)], order, fix=(what, tuple(nodes)))
            else:
                tr.fixed_vars.append((what, tuple(nodes)))
        self._extra_blocks(tr)
        user_rows = []
        for fn, lo, hi in self._user_g:
            expr = fn(tr.w, tr.p)
            tr.add_block("user", "rows", ca.reshape(expr, 1, -1), None)
            user_rows.append((lo, hi))
        f = self._objective(tr)
        for fn in self._user_f:
            f = f + tr.param("ku") * fn(tr.w, tr.p)
        return tr, f, user_rows, torque_kind

    def _torque_expression(self, tr, q, v, a):
        """Real joint torques (m, K) at states (clock units) through the mapped RNEA."""
        N = q.shape[1]
        tau = self._rnea.map(N)(tr.real(q, 0), tr.real(v, 1), tr.real(a, 2))
        return tau

    # -- the numbers of one solve ----------------------------------------------------------
    def numbers(self, built, settings, scaling=None):
        """The numeric inputs of one solver call (:class:`Numbers`), in the units of
        ``scaling`` (by default the problem's own)."""
        sc = self._scaling(settings) if scaling is None else scaling
        tr = built.tr
        kinds = {k.name: k for k in self.kinds}
        for k in self.kinds:
            if k.needs_robot:
                k.margin = settings.torque_margin
        lbx = np.full(tr.n_w, -np.inf)
        ubx = np.full(tr.n_w, np.inf)
        for kind, tag, idx, order in tr.var_bounds:
            lo, hi = scaled_bounds(order, *kinds[kind].real_bounds(tag), sc.c, sc.r, sc.T0)
            lbx[idx] = np.maximum(lbx[idx], lo[:, None])
            ubx[idx] = np.minimum(ubx[idx], hi[:, None])
        if self.timing == FREE:
            lbx[tr.index("d")] = 1e-6 / (self.n - 1)
        if self.timing == SCALED:
            lbx[tr.index("s")] = 1e-6
        fixed = self._fixed_values()
        for what, nodes in tr.fixed_vars:
            idx = tr.index(what, list(nodes))
            lbx[idx] = ubx[idx] = sc.scale(np.atleast_2d(fixed[what, nodes]), "qva".index(what)).T
        fix = np.zeros(4 * self.m)
        lbg = [np.zeros(tr.n_relations)]
        ubg = [np.zeros(tr.n_relations)]
        users = iter(built.user_rows)
        for block in tr.blocks:
            K = block.expr.shape[1]
            if block.kind == "user":
                lo, hi = next(users)
            elif block.kind == "tie":
                lo = hi = np.zeros(block.size)
            elif block.kind == "fixed":
                value = sc.scale(np.atleast_2d(fixed[block.meta["fix"]]), block.order).ravel()
                if "column" in block.meta:  # X - s^order F = 0, F in the parameters
                    col = block.meta["column"]
                    fix[col * self.m:col * self.m + value.size] = value
                    value = np.zeros_like(value)
                lo = hi = value
            elif block.kind in kinds:
                lo, hi = scaled_bounds(block.order, *kinds[block.kind].real_bounds(block.tag),
                                       sc.c, sc.r, sc.T0)
                lo, hi = np.tile(lo, K), np.tile(hi, K)
            else:
                lo, hi = self._extra_bounds(block, sc)
            lbg.append(np.broadcast_to(lo, (block.size,)).ravel())
            ubg.append(np.broadcast_to(hi, (block.size,)).ravel())
        p = tr.pack_params(c=sc.c, r=sc.r, T0=sc.T0, wn=sc.wn, kt=sc.kt, ku=sc.ku, fix=fix)
        inputs = {"p": p, "lbx": lbx, "ubx": ubx, "lbg": np.concatenate(lbg),
                  "ubg": np.concatenate(ubg)}
        return Numbers(inputs, sc)

    def initial_guess(self, built, numbers, settings):
        tr, sc = built.tr, numbers.scaling
        lbx, ubx = numbers.inputs["lbx"], numbers.inputs["ubx"]
        if settings.warm_start:
            guess = self._guess(settings, sc)
            t = guess.x
            vals = [np.atleast_2d(guess(t, nu).T).T for nu in range(3)]
            c = guess.c if guess.c.ndim == 3 else guess.c[..., None]
            q, v, a = (sc.scale(vals[nu].reshape(self.n, self.m), nu) for nu in range(3))
            u = sc.scale(6.0 * c[0].reshape(self.n - 1, self.m), 3)
            d = np.diff(t) / sc.T0
            x0 = tr.pack(q, v, a, u, d, 1.0)
        else:
            x0 = np.zeros(tr.n_w)
            if self.timing == FREE:
                x0[tr.index("d")] = np.diff(self._guess(settings, sc).x) / sc.T0
            if self.timing == SCALED:
                x0[-1] = 1.0
        # start within the bounds (a guess on the boundary of a fixed value is exact)
        return np.clip(x0, lbx, ubx)

    # -- after a solve ---------------------------------------------------------------------
    def decode(self, built, numbers, x):
        """The trajectory of a result, in real units: on each interval the cubic of the
        solver's own state at its start and its jerk, ``c = [u/6, a/2, v, q]``.

        The spline relations hold to the solver's tolerance, so the pieces join in
        position, velocity and acceleration to that tolerance (checked: ``equalities``
        in the check); the limits are checked on exactly this piecewise cubic.
        Rebuilding the spline from its node positions instead would divide the solver's
        rounding by the cube of the shortest interval."""
        tr, sc = built.tr, numbers.scaling
        q, v, a, u, d, s = tr.unpack(x)
        t = self._times(tr, x, sc)
        self._node_times = t
        f = sc.T0 * s
        c = np.stack([sc.r * u[:, :] / f**3 / 6.0, sc.r * a[:-1] / f**2 / 2.0,
                      sc.r * v[:-1] / f, sc.c + sc.r * q[:-1]])
        last = (sc.c + sc.r * q[-1], sc.r * v[-1] / f, sc.r * a[-1] / f**2)
        self._joins = self._join_residuals(c, t, last, self._position_unit(sc), sc.r, f)
        if self._scalar:
            c = c[..., 0]
        return ClampedCubicSpline.construct_fast(np.ascontiguousarray(c), t, False, 0)

    @staticmethod
    def _join_residuals(c, t, last, r_pos, r, f):
        """How far each piece's end misses the next piece's start (the last piece's,
        the solver's final state), in position, velocity and acceleration, beyond what
        float64 rounding of the spline's own numbers explains: evaluated on the
        real-unit cubics that are returned, less 16 times the rounding bound of that
        evaluation (the terms' magnitudes, and the rounding of the breakpoints times
        the next derivative, this part at most :data:`TIME_ROUNDING_CAP` tolerances),
        divided by ``r_pos`` (positions) and the solve's units ``r / f``, ``r / f^2``.

        So they measure the spline the user gets, not only the solver's variables: a
        result that wandered far off in a flat direction (positions of 1e12 on an
        interval of 6e7 s, where the jerk costs nothing) holds its relations in the
        solver's units, but its cubics miss the waypoints by millions. And they excuse
        what no float64 spline can avoid: positions near 1e4 rad moved by 1e-6 round
        to 2e-12, and breakpoints near 1.7e9 s (Unix times) to 4e-7 s."""
        eps = np.finfo(float).eps
        h = np.diff(t)[:, None]
        c0, c1, c2, c3 = c
        qe = c3 + h * (c2 + h * (c1 + h * c0))
        ve = c2 + h * (2.0 * c1 + 3.0 * h * c0)
        ae = 2.0 * c1 + 6.0 * h * c0
        q1 = np.vstack([c3[1:], last[0][None]])
        v1 = np.vstack([c2[1:], last[1][None]])
        a1 = np.vstack([2.0 * c1[1:], last[2][None]])
        dt = eps * np.abs(t[1:])[:, None]  # the rounding of each piece's end time
        ah, bh, ch = np.abs(h * c2), np.abs(h * h * c1), np.abs(h**3 * c0)
        value_q = eps * (np.abs(c3) + ah + bh + ch + np.abs(q1))
        value_v = eps * (np.abs(c2) + 2 * np.abs(h * c1) + 3 * np.abs(h * h * c0) + np.abs(v1))
        value_a, timing_a = end_acceleration_rounding(c0, c1, h, t[1:, None], a1)
        units = (r_pos, r / f, r / f**2)
        misses = (np.abs(qe - q1), np.abs(ve - v1), np.abs(ae - a1))
        values = (value_q, value_v, value_a)
        timing = (dt * np.abs(ve), dt * np.abs(ae), timing_a)
        return np.concatenate([beyond_rounding(miss, value, time_, unit).ravel()
                               for miss, value, time_, unit
                               in zip(misses, values, timing, units, strict=True)])

    def check(self, built, numbers, x, traj, settings):
        chk = check(traj, self.kinds, self.m, self._dynamics, settings.check_density)
        if built.user_fn is not None:
            vals = np.asarray(built.user_fn(x, numbers.inputs["p"])).ravel()
            lo = np.concatenate([np.ravel(b[0]) for b in built.user_rows])
            hi = np.concatenate([np.ravel(b[1]) for b in built.user_rows])
            over = np.maximum(lo - vals, vals - hi)
            scale = np.maximum(1.0, np.maximum(np.where(np.isfinite(lo), np.abs(lo), 0),
                                               np.where(np.isfinite(hi), np.abs(hi), 0)))
            chk.ratios["constraints"] = float(1.0 + max(0.0, np.max(over / scale)))
        dev = np.concatenate([self._equality_residuals(traj, numbers.scaling),
                              getattr(self, "_joins", np.zeros(0))])
        if dev.size:
            chk.ratios["equalities"] = float(1.0 + np.max(dev) / EQ_TOL * 1e-6)
        return chk

    def solution(self, traj, chk, res, stats, status, rounds, elapsed, built_time, spec,
                 method, numbers):
        names = None
        if self._model is not None:
            names = tuple(self._model.names[i] for i in range(1, self._model.njoints))
        return Solution(
            trajectory=traj, jerk_cost=traj.jerk_cost,
            objective=float(res["f"]) * numbers.scaling.F0, status=status,
            iterations=stats.get("iter_count"), solve_time=elapsed, build_time=built_time,
            stats=stats, check=chk, refinements=rounds, method=method, solver=spec.name,
            waypoint_times=self._waypoint_times(traj), joint_names=names,
            dynamics=self._dynamics)

    #: whether the last two torque refinement rounds back the sampled bound off by
    #: twice the excess still found (solve_checked)
    last_rounds_back_off = True

    def rescue(self, traj, chk, bad, settings):
        """After the last refinement round, whose result ``traj`` still exceeds the
        limits named in ``bad``: a ``(trajectory, check)`` that meets them all, or
        ``None`` (the default: the solve fails)."""
        return None

    def restart(self, built, numbers, x, chk):
        """Where the next refinement round starts: the last result (the rows it adds
        may not hold there; problems with a free duration do better, see
        :meth:`WaypointProblem.restart`)."""
        return x

    def precheck(self):
        ctx = self._precheck_context()
        if self._dynamics is not None:
            ctx.dynamics = self._dynamics.at
        for kind in self.kinds:
            kind.precheck(ctx)

    # -- pickling: the problem's data travels, never built CasADi objects ----------------
    def __getstate__(self):
        state = self.__dict__.copy()
        state["_base"] = None
        state["_user_g"] = [(f.serialize(), lo, hi) for f, lo, hi in self._user_g]
        state["_user_f"] = [f.serialize() for f in self._user_f]
        state["_rnea"] = None if self._rnea is None else self._rnea.serialize()
        return state

    def __setstate__(self, state):
        state = dict(state)
        state["_user_g"] = [(ca.Function.deserialize(f), lo, hi) for f, lo, hi in
                            state["_user_g"]]
        state["_user_f"] = [ca.Function.deserialize(f) for f in state["_user_f"]]
        if state["_rnea"] is not None:
            state["_rnea"] = ca.Function.deserialize(state["_rnea"])
        self.__dict__.update(state)


def precheck_points(named):
    """Precheck points from ``{name: (n_dof,) array}``."""
    return [(k, np.asarray(v, dtype=float)) for k, v in named.items() if v is not None]


__all__ += ["precheck_points", "Precheck", "scale_positions"]


class Unbuilt:
    """A transcription without a solver, where the assembly of the inputs wants a
    built problem."""

    def __init__(self, tr, user_rows):
        self.tr, self.user_rows = tr, user_rows
