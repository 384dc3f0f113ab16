"""Exceptions raised by jerkocp."""

from __future__ import annotations

__all__ = ["JerkOCPError", "InfeasibleError", "SolverError", "IllConditionedWarning"]


class JerkOCPError(RuntimeError):
    """Base class of the errors a solve can raise.

    Attributes
    ----------
    status : str or None
        The solver's return status (Ipopt's ``return_status``), when there is one.
    stats : dict
        The solver's statistics, when there are any.
    """

    def __init__(self, message: str, status: str | None = None, stats: dict | None = None):
        super().__init__(message if status is None else f"{message} (solver status: {status})")
        self.status = status
        self.stats = dict(stats or {})

    def __reduce__(self):  # keep the fields through pickling (process pools, Dask)
        return (_rebuild, (type(self), self.args, self.__dict__))


def _rebuild(cls, args, state):
    obj = cls.__new__(cls)
    RuntimeError.__init__(obj, *args)
    obj.__dict__.update(state)
    return obj


class InfeasibleError(JerkOCPError):
    """The limits (or via points) admit no trajectory on the given grid.

    Attributes
    ----------
    min_duration : float or None
        When the duration is what makes a fixed-duration problem infeasible: the
        shortest duration of the same grid shape (scaled uniformly) that meets the
        limits. ``None`` when no duration would do, or it was not computed.
    """

    def __init__(self, message: str, status: str | None = None, stats: dict | None = None,
                 min_duration: float | None = None):
        super().__init__(message, status, stats)
        self.min_duration = min_duration


class SolverError(JerkOCPError):
    """The solver stopped without converging (iteration limit, restoration failure, ...)."""


class IllConditionedWarning(UserWarning):
    """A dense linear system was too ill-conditioned for its result to be trusted (the
    paper's dense route on strongly graded grids); the message gives the estimated
    relative error and the route that avoids it."""
