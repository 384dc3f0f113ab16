"""Exceptions raised by jerkocp."""

from __future__ import annotations

__all__ = ["JerkOCPError", "InfeasibleError", "SolverError"]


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


class InfeasibleError(JerkOCPError):
    """The limits (or via points) admit no trajectory on the given grid."""


class SolverError(JerkOCPError):
    """The solver stopped without converging (iteration limit, restoration failure, ...)."""
