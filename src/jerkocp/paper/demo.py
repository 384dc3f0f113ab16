"""``jerkocp demo``: the library's main job, end to end."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["run_demo", "APPENDIX_MOTION"]

#: the six-axis motion of the demo (rad), 3 s on 101 nodes
APPENDIX_MOTION = {
    "q_start": [0.0, -0.3, 0.4, 0.0, 0.3, 0.0],
    "q_end": [1.2, -1.1, 1.2, 1.5, -0.8, 2.0],
    "duration": 3.0,
    "nodes": 101,
    # at rest with zero acceleration at both ends (no torque step at start or stop)
    "a_start": 0.0,
    "a_end": 0.0,
    # tighter than the URDF on joints 1, 2, 3 and 6: below the peak torques of the
    # unconstrained optimum (597, 4995, 679, 10.4 N m), above the gravity load at the ends
    "max_torque": [420.0, 4900.0, 675.0, 400.0, 100.0, 9.5],
}


def _progress(msg: str) -> None:
    print(f"[jerkocp demo] {msg}", file=sys.stderr, flush=True)


def run_demo(out) -> int:
    """Table 1, the paper's figures, the paper's motion, and a torque-limited six-axis
    plan of the Appendix A robot, with a plot and a CSV under ``out``."""
    from .. import JerkProblem, Limits, io, minimize_jerk, paper, plotting, robots
    from ..dynamics import torques
    from . import write_figures

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _progress("computing Table 1 (Nelder-Mead on four grids takes a few seconds)")
    print(paper.format_table1(paper.table1()))
    print()
    _progress("drawing Fig. 2 and Fig. 3")
    figs = write_figures(out)
    c = paper.CASE
    t = paper.grid(0.02)
    t0 = time.perf_counter()
    s = minimize_jerk(t, c["q_start"], c["q_end"], c["v_start"], c["v_end"])
    dt = time.perf_counter() - t0
    exact = 120 * (c["q_end"] - c["q_start"]) ** 2 / (c["t_end"] - c["t_start"]) ** 5
    print("The paper's motion, jerk-optimal on h = 0.02 s (101 nodes):")
    print(f"  J = {s.jerk_cost:.12f} rad^2/s^5 (variational bound {exact:.4f}), "
          f"planned in {dt * 1e3:.3f} ms")
    print()
    _progress("planning the Appendix A robot with URDF and torque limits (compiles the "
              "dynamics kernels on first use)")
    mo = APPENDIX_MOTION
    model = robots.appendix_a()
    grid = np.linspace(0.0, mo["duration"], mo["nodes"])
    ends = {"a_start": mo["a_start"], "a_end": mo["a_end"]}
    free = minimize_jerk(grid, mo["q_start"], mo["q_end"], **ends)
    lim = Limits.from_model(model, max_torque=mo["max_torque"])
    t0 = time.perf_counter()
    prob = JerkProblem(grid, mo["q_start"], mo["q_end"], robot=model, limits=lim, **ends)
    sol = prob.solve()
    build = time.perf_counter() - t0 - sol.solve_time  # transcription and solver set-up
    names = [model.names[i] for i in range(1, model.njoints)]
    print(f"Appendix A robot, six axes, {mo['duration']:g} s on {mo['nodes']} nodes, at rest "
          "with zero acceleration at both ends:")
    print(f"  jerk integral without limits {free.jerk_cost.sum():.6f}, with URDF velocity/"
          f"position and torque limits {sol.jerk_cost.sum():.6f} rad^2/s^5")
    print(f"  solve {sol.solve_time:.3f} s ({sol.iterations} Ipopt iterations, "
          f"{sol.refinements} refinement rounds) after a {build:.3f} s build, "
          f"status {sol.status}")
    dense = np.linspace(0.0, mo["duration"], 20 * mo["nodes"])
    tau = np.abs(sol.torque(dense)).max(axis=0)
    tau_free = np.abs(torques(model, free, dense)).max(axis=0)
    vel = np.abs(sol.trajectory(dense, 1)).max(axis=0)
    print("  joint      peak torque [N m]  limit [N m]  (free optimum)  peak |v| / limit")
    for j, name in enumerate(names):
        print(f"  {name:9s} {tau[j]:14.3f} {lim.max_torque[j]:12.1f} {tau_free[j]:15.3f}"
              f" {vel[j] / lim.max_velocity[j]:12.4f}")
    csv = out / "appendix_a_plan.csv"
    io.to_csv(sol.trajectory, csv, 250.0)
    fig = plotting.plot_trajectory(sol.trajectory, lim, model, joint_names=names)
    png = out / "appendix_a_plan.png"
    fig.savefig(png, dpi=100)
    print()
    print("Wrote " + ", ".join(str(p) for p in figs + [csv, png]))
    return 0
