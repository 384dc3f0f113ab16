"""Further ``jerkocp`` sub-commands (plan, figures), registered by :mod:`jerkocp.cli`."""

from __future__ import annotations

__all__ = ["add_commands"]


def add_commands(sub) -> None:
    """Register the sub-commands that live outside ``cli.py``."""
