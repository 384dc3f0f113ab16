"""One class per limit kind, behind one interface (:class:`LimitKind`).

Each kind owns everything about itself: the :class:`~jerkocp.Limits` fields it reads,
its transcription on the spline's intervals, its provable-infeasibility precheck, the
true peak of the returned trajectory, and its label for plots and files. The problem
classes loop over :data:`KINDS`; adding a kind (say, tool speed) is one new module that
subclasses :class:`LimitKind` and calls :func:`register`.
"""

from __future__ import annotations

from . import acceleration, jerk, position, torque, velocity  # noqa: F401 (they register)
from .base import Field, LimitKind, Precheck, register, registered

__all__ = ["Field", "LimitKind", "Precheck", "register", "registered", "KINDS", "FIELDS"]


def __getattr__(name):
    if name == "KINDS":
        return registered()
    if name == "FIELDS":
        return tuple(f.name for kind in registered() for f in kind.fields)
    raise AttributeError(name)
