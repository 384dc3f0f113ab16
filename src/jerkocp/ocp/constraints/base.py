"""The interface every limit kind implements, and the registry of kinds."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...exceptions import InfeasibleError

__all__ = ["Field", "LimitKind", "Precheck", "register", "registered", "RTOL"]

#: relative tolerance of every limit check (a peak may exceed its limit by this much)
RTOL = 1e-6

_REGISTRY: list = []


def register(kind):
    """Add a :class:`LimitKind` subclass to the kinds every problem loops over (in order of
    registration); returns it, so it can decorate the class."""
    if any(k.name == kind.name for k in _REGISTRY):
        raise ValueError(f"a limit kind named {kind.name!r} is already registered.")
    taken = {f.name for k in _REGISTRY for f in k.fields}
    clash = taken & {f.name for f in kind.fields}
    if clash:
        raise ValueError(f"limit field(s) {sorted(clash)} are already registered.")
    _REGISTRY.append(kind)
    return kind


def registered() -> tuple:
    """The registered kinds, ordered by their ``rank`` (position, velocity,
    acceleration, jerk, torque, then extensions)."""
    return tuple(sorted(_REGISTRY, key=lambda k: k.rank))


@dataclass(frozen=True)
class Field:
    """A field of :class:`~jerkocp.Limits`: ``role`` is ``"magnitude"`` (``|x| <= value``,
    positive, ``inf`` for no limit), ``"lower"`` or ``"upper"`` (a bound, ``-inf`` /
    ``inf`` for none)."""

    name: str
    role: str


@dataclass
class Precheck:
    """What a problem knows before solving, for the kinds' provable-infeasibility checks.

    Attributes
    ----------
    points : list of (name, q)
        Positions the trajectory must pass through (``q_start``, ``via[0]``,
        ``waypoints[3]``, ...), each (n_dof,).
    ends : list of (name, q, v, a)
        The two end states; ``a`` is ``None`` where the end acceleration is free.
    timed : list of (t, name, q) or None
        The points with their fixed times (fixed-duration problems only), in time order.
    dynamics : callable or None
        ``(q, v, a) -> tau`` (numeric, one instant) when the problem has a robot.
    """

    points: list
    ends: list
    timed: list | None = None
    dynamics: object = None
    extra: dict = field(default_factory=dict)


class LimitKind:
    """One kind of limit on a trajectory.

    Subclasses set the class attributes and implement the methods below; an instance
    holds the resolved bounds of one problem (per joint, ``inf`` where a joint has none).

    Class attributes
    ----------------
    name : str
        Key of the kind in :attr:`LimitCheck.peaks <jerkocp.ocp.check.LimitCheck>` and
        in messages ("velocity").
    fields : tuple of Field
        The :class:`~jerkocp.Limits` fields the kind reads.
    order : int or None
        The time derivative it bounds (0 position ... 3 jerk), ``None`` for torque.
    symbol, plural, unit : str
        CSV column prefix ("v"), JSON key ("velocities"), unit of revolute joints.
    needs_robot : bool
        True when the kind needs inverse dynamics.
    rank : int
        Where the kind comes in plots, files and checks (lower first).
    """

    name = ""
    fields: tuple = ()
    order: int | None = None
    rank = 100
    symbol = ""
    plural = ""
    unit = ""
    needs_robot = False

    def __init__(self, limits):
        self.values = {f.name: getattr(limits, f.name) for f in self.fields}

    @classmethod
    def from_limits(cls, limits):
        """An instance when ``limits`` (resolved to the problem's joints) sets any of
        this kind's fields, else ``None``."""
        if any(getattr(limits, f.name) is not None for f in cls.fields):
            return cls(limits)
        return None

    # -- before solving ------------------------------------------------------------
    def precheck(self, ctx: Precheck) -> None:
        """Raise :class:`~jerkocp.InfeasibleError` when no trajectory can meet the limit
        (checks that cost microseconds, before any solver runs)."""

    # -- transcription ---------------------------------------------------------------
    def transcribe(self, tr) -> None:
        """Add this kind's variable bounds and constraint rows to the transcription
        ``tr`` (:class:`~jerkocp.ocp.transcription.Transcription`)."""
        raise NotImplementedError

    # -- after solving ---------------------------------------------------------------
    def peaks(self, ev) -> dict:
        """The true peaks of the trajectory for this kind, ``{key: (peak (n_dof,),
        limit (n_dof,), ratio)}``; ``ev`` is a :class:`~jerkocp.ocp.check.Evaluation`.
        ``ratio`` is the worst ``peak / limit`` over the limited joints (1: at the limit)."""
        raise NotImplementedError

    #: the ``LimitCheck`` keys of this kind (a kind may report several, e.g. position)
    @property
    def keys(self):
        return (self.name,)

    def violating_intervals(self, ev, rtol):
        """Intervals on which the limit is exceeded between the nodes, for kinds whose
        rows can be added interval by interval (``None``: not such a kind)."""
        return None

    # -- helpers -----------------------------------------------------------------------
    def bound(self, name):
        return self.values[self.fields[0].name if name is None else name]


def magnitude_ratio(peak, limit):
    """Worst ``peak / limit`` over the joints with a finite limit (0 when none has one)."""
    finite = np.isfinite(limit)
    if not np.any(finite):
        return 0.0
    return float(np.max(peak[finite] / limit[finite]))


def first_over(values, limit, rtol=RTOL):
    """Index of the first joint where ``|values|`` exceeds ``limit`` by more than ``rtol``."""
    j = np.flatnonzero(np.abs(values) > limit * (1 + rtol))
    return int(j[0]) if j.size else None


def infeasible(message):
    return InfeasibleError(message)


class MagnitudeKind(LimitKind):
    """A symmetric bound ``|d^order q / dt^order| <= limit`` on every joint."""

    @property
    def limit(self):
        return self.values[self.fields[0].name]

    def real_bounds(self, tag=None):
        return -self.limit, self.limit

    @classmethod
    def unlimited(cls, m):
        """An instance with no limit on any joint (for peaks of unlimited problems)."""
        obj = cls.__new__(cls)
        obj.values = {cls.fields[0].name: np.full(m, np.inf)}
        return obj


def resolved(values, m, fill):
    """A field's value as a per-joint array (``fill`` where the field is unset)."""
    return np.full(m, fill) if values is None else np.asarray(values, dtype=float)
