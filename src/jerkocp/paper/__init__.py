"""The paper's numerical study (section 7): Table 1, and the data of Figs. 2 and 3.

The test motion: ``t_1 = 0``, ``t_n = 2 s``, ``q_1 = 0.2 rad``, ``q_n = 0.8 rad``,
at rest at both ends, uniform steps ``h = 0.2, 0.1, 0.04, 0.02 s``. Every number is
computed; nothing is typed in.

Examples
--------
>>> from jerkocp import paper
>>> tab = paper.table1(steps=(0.2,))
>>> [(r["method"], round(r["values"][0], 4)) for r in tab["rows"]][:2]
[('Trigonometric variation', 1.352), ('Cubic polynomial variation', 1.62)]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize

from .._closed_form import minimize_jerk
from .._spline import ClampedCubicSpline
from .._validation import as_positive
from . import laws
from .dense import jerk_cost_of_nodes

__all__ = ["CASE", "STEPS", "FIG3_STEPS", "grid", "table1", "format_table1", "nelder_mead",
           "methods", "fig2_data", "fig3_data", "write_figures"]

#: The paper's test motion (section 7).
CASE = {"t_start": 0.0, "t_end": 2.0, "q_start": 0.2, "q_end": 0.8, "v_start": 0.0,
        "v_end": 0.0}
#: The sampling steps of Table 1, in seconds.
STEPS = (0.2, 0.1, 0.04, 0.02)
#: the finest grid :func:`grid` makes (Table 1's Nelder-Mead search is O(n^3) per run)
MAX_INTERVALS = 1000


def grid(h: float) -> np.ndarray:
    """The uniform grid of step ``h`` over the test motion's span (``h`` must divide it
    into a whole number of intervals, at most :data:`MAX_INTERVALS`)."""
    h = as_positive(h, "h")
    span = CASE["t_end"] - CASE["t_start"]
    k = span / h
    if abs(k - round(k)) > 1e-9 * k:
        raise ValueError(f"step `h` = {h:g} s must divide the motion's {span:g} s into a "
                         "whole number of intervals.")
    if round(k) > MAX_INTERVALS:
        raise ValueError(f"step `h` = {h:g} s makes {round(k)} intervals; the Nelder-Mead "
                         f"column of Table 1 is limited to {MAX_INTERVALS}.")
    return np.linspace(CASE["t_start"], CASE["t_end"], int(round(k)) + 1)


def _trig():
    return laws.trigonometric(CASE["q_start"], CASE["q_end"], CASE["t_start"], CASE["t_end"])


def not_a_knot_jerk(t, q) -> float:
    """Exact J of the not-a-knot cubic spline (MATLAB's ``spline``) through ``(t, q)``."""
    c = CubicSpline(t, q, bc_type="not-a-knot").c
    return float(36.0 * np.sum(c[0] ** 2 * np.diff(t)))


def nelder_mead(t, q0, v_start=0.0, v_end=0.0):
    """MATLAB's ``fminsearch`` counterpart: scipy's Nelder-Mead, default options,
    over the interior node positions, started from ``q0`` (the trigonometric samples).

    Returns the node positions found and the ``OptimizeResult``.
    """
    q0 = np.asarray(q0, dtype=float)
    q1, qn = q0[0], q0[-1]

    def J(x):
        return float(jerk_cost_of_nodes(t, np.r_[q1, x, qn], v_start, v_end))

    res = minimize(J, q0[1:-1], method="Nelder-Mead")
    return np.r_[q1, res.x, qn], res


def methods(h: float) -> dict:
    """The seven motions of section 7 on the grid of step ``h``: name -> (formula, J, obj).

    ``obj`` is the motion itself (a law, a spline), for Fig. 2.
    """
    t = grid(h)
    trig = _trig()
    q_trig = trig(t)
    cs = CubicSpline(t, q_trig, bc_type="not-a-knot")
    gz = ClampedCubicSpline(t, q_trig)
    opt = minimize_jerk(t, CASE["q_start"], CASE["q_end"])
    q_nm, _ = nelder_mead(t, q_trig)
    nm = ClampedCubicSpline(t, q_nm)
    cub = laws.cubic(CASE["q_start"], CASE["q_end"], CASE["t_start"], CASE["t_end"])
    var = laws.quintic(CASE["q_start"], CASE["q_end"], CASE["t_start"], CASE["t_end"])
    return {
        "Trigonometric variation": ("(44)", trig.jerk_cost, trig),
        "Cubic polynomial variation": ("(46)", cub.jerk_cost, cub),
        "MATLAB spline curve": ("(12)", not_a_knot_jerk(t, q_trig), cs),
        "Gasparetto and Zanotto spline": ("(12)", gz.jerk_cost, gz),
        "Original optimization": ("(12)", opt.jerk_cost, opt),
        "MATLAB optimization": ("(12)", nm.jerk_cost, nm),
        "Variational optimization": ("(42)", var.jerk_cost, var),
    }


def table1(steps=STEPS) -> dict:
    """Table 1 of the paper, every entry computed.

    Returns
    -------
    dict
        ``{"steps": [...], "rows": [{"method", "formula", "values"}, ...]}`` with the
        rows in the paper's order and one value per step (rad^2/s^5).
    """
    if isinstance(steps, (str, bytes)) or not np.iterable(steps) or not len(steps):
        raise ValueError("`steps` must be a non-empty sequence of positive step sizes (s).")
    steps = [as_positive(h, "steps") for h in steps]
    for h in steps:
        grid(h)  # every step checked before the first (slow) column is computed
    per_step = [methods(h) for h in steps]
    rows = []
    for name in per_step[0]:
        rows.append({
            "method": name,
            "formula": per_step[0][name][0],
            "values": [float(m[name][1]) for m in per_step],
        })
    return {"steps": steps, "rows": rows}


def format_table1(table: dict, digits: int = 4) -> str:
    """Table 1 as aligned text, ``digits`` decimals (the paper prints 4)."""
    head = ["Method", "Formula"] + [f"h = {h:g} s" for h in table["steps"]]
    body = [[r["method"], r["formula"]] + [f"{v:.{digits}f}" for v in r["values"]]
            for r in table["rows"]]
    widths = [max(len(row[i]) for row in [head] + body) for i in range(len(head))]
    lines = ["Table 1: global jerk j/J [rad^2/s^5]"]
    fmt = lambda row: "  ".join(  # noqa: E731
        c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths,
                                                                            strict=True)))
    lines.append(fmt(head))
    lines.append("  ".join("-" * w for w in widths))
    lines.extend(fmt(row) for row in body)
    return "\n".join(lines)


def fig2_data(h: float = 0.02, oversample: int = 10) -> dict:
    """Fig. 2's curves: every motion of section 7 on the grid of step ``h``, sampled
    every ``h / oversample`` (the paper: 0.1 h), as ``{"h", "dt", "methods": {name:
    {"t", "q", "v", "a", "j"}}}``."""
    dt = h / oversample
    span = CASE["t_end"] - CASE["t_start"]
    t = np.linspace(CASE["t_start"], CASE["t_end"], int(round(span / dt)) + 1)
    out = {}
    for name, (_, _, obj) in methods(h).items():
        out[name] = {"t": t}
        for k, nu in zip("qvaj", range(4), strict=True):
            out[name][k] = np.asarray(obj(t, nu), dtype=float)
    return {"h": h, "dt": dt, "methods": out}


#: steps of Fig. 3 (s)
FIG3_STEPS = (0.4, 0.25, 0.2, 0.1, 0.05, 0.04, 0.02)


def fig3_data(steps=FIG3_STEPS) -> dict:
    """Fig. 3's curves: the jerk integral of every method against the step."""
    tab = table1(steps)
    return {"steps": tab["steps"], "values": {r["method"]: r["values"] for r in tab["rows"]}}


def write_figures(out) -> list:
    """Write Fig. 2 and Fig. 3 of the paper as PNG and SVG under ``out``."""
    from .. import plotting

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = plotting.save(plotting.plot_fig2(fig2_data()), out / "fig2")
    paths += plotting.save(plotting.plot_fig3(fig3_data()), out / "fig3")
    return paths
