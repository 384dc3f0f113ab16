"""``jerkocp demo``: the library's main job, end to end."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["run_demo"]


def _progress(msg: str) -> None:
    print(f"[jerkocp demo] {msg}", file=sys.stderr, flush=True)


def run_demo(out) -> int:
    """Print Table 1, plan the paper's motion, and write the results under ``out``."""
    from . import minimize_jerk, paper

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _progress("computing Table 1 (Nelder-Mead on four grids takes a few seconds)")
    tab = paper.table1()
    print(paper.format_table1(tab))
    print()
    c = paper.CASE
    t = paper.grid(0.02)
    t0 = time.perf_counter()
    s = minimize_jerk(t, c["q_start"], c["q_end"], c["v_start"], c["v_end"])
    dt = time.perf_counter() - t0
    exact = 120 * (c["q_end"] - c["q_start"]) ** 2 / (c["t_end"] - c["t_start"]) ** 5
    print("The paper's motion, jerk-optimal on h = 0.02 s (101 nodes):")
    print(f"  J = {s.jerk_cost:.12f} rad^2/s^5 (variational bound {exact:.4f}), "
          f"planned in {dt * 1e3:.3f} ms")
    ts = np.linspace(t[0], t[-1], 11)
    print("  t [s]   q [rad]    v [rad/s]   a [rad/s^2]")
    for ti in ts:
        print(f"  {ti:4.1f}  {float(s(ti)):9.6f}  {float(s(ti, 1)):10.6f}  {float(s(ti, 2)):11.6f}")
    return 0
