"""The memory budget that bounds what a problem file or a sampling rate may ask for.

A user can ask for any count with a few characters (``--rate 1e9``, ``step: 1e-9``);
the allocation that follows can take the whole machine. Every count that sizes an
allocation is therefore checked here first, against an estimate of the bytes it
needs: samples written as CSV or JSON, nodes of a grid, points of a plot, the text of
a problem file. The budget is 1 GiB unless the environment variable
``JERKOCP_MAX_MEMORY`` says otherwise (bytes, or a number with K, M, G or T).
"""

from __future__ import annotations

import math
import os
import re

__all__ = ["DEFAULT_BUDGET", "ENV_VAR", "BYTES_PER", "budget", "check", "format_bytes",
           "format_count"]

#: the default budget in bytes (1 GiB: a tenth of a small laptop's memory)
DEFAULT_BUDGET = 2**30
ENV_VAR = "JERKOCP_MAX_MEMORY"

#: estimated peak bytes per unit (measured with ``ru_maxrss``, torques included,
#: and rounded up)
BYTES_PER = {
    "sample value": 40,       # io.sample: the arrays, the spline's and torques' temporaries
    "csv value": 48,          # the samples plus one chunk of text
    "json value": 96,         # the samples plus the returned document's Python floats
    "message value": 128,     # to_joint_trajectory: one dict and list per point
    "node": 96,               # the closed form, per node and joint
    "nlp node": 65536,        # the NLP (CasADi + Ipopt), per node and joint
    "plot point": 64,         # matplotlib, per plotted point and panel
    "yaml byte": 48,          # PyYAML's nodes, per byte of the file
    "json byte": 16,          # the json module's objects, per byte of the file
}

_SIZE = re.compile(r"^\s*(\d+(?:\.\d*)?|\.\d+)\s*([kmgt]?)i?b?\s*$", re.IGNORECASE)


def budget() -> int:
    """The memory budget in bytes: ``$JERKOCP_MAX_MEMORY`` or :data:`DEFAULT_BUDGET`.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        The environment variable is set but is not a size such as ``4G``.
    """
    raw = os.environ.get(ENV_VAR)
    if raw is None or not raw.strip():
        return DEFAULT_BUDGET
    m = _SIZE.match(raw)
    if not m:
        raise ValueError(f"`{ENV_VAR}` must be a size such as 512M or 4G, got {raw!r}.")
    scale = 1024 ** " kmgt".index(m.group(2).lower() or " ")
    return int(float(m.group(1)) * scale)


def format_bytes(n: float) -> str:
    """``n`` bytes in the largest binary unit that keeps it at least 1 (``1.5 GiB``)."""
    if not math.isfinite(n):
        return "an unbounded amount of memory"
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError("unreachable")  # pragma: no cover


def format_count(n: float) -> str:
    """A count as digits when it fits in a few, else in scientific notation."""
    if math.isfinite(n) and n < 1e15:
        return str(int(n))
    return f"{n:.3g}"


def check(count: float, units: float, kind: str, what: str) -> None:
    """Refuse ``count`` items of ``units`` values each when they need more than the budget.

    Parameters
    ----------
    count : float
        How many items (samples, nodes, points); may be ``inf``.
    units : float
        Values per item (for example ``1 + 4 * n_dof`` per sample).
    kind : str
        A key of :data:`BYTES_PER`.
    what : str
        What is asked, naming the argument or field in backticks and the count, for
        example ``"`rate` 1e+08 Hz over 2 s gives 200000001 samples"``.

    Raises
    ------
    ValueError
        Naming the count, the memory it would need and the budget.
    """
    need = float(count) * float(units) * BYTES_PER[kind]
    limit = budget()
    if math.isfinite(need) and need <= limit:
        return
    raise ValueError(
        f"{what}, which would need about {format_bytes(need)}; the memory budget is "
        f"{format_bytes(limit)} (set {ENV_VAR} to change it).")
