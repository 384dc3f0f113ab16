"""Velocity, acceleration and jerk limits on the paper's motion (CasADi + Ipopt), and
the same problem solved by a QP plugin.

Run: python examples/02_limits.py [OUT_DIR]
"""

import sys
from pathlib import Path

import numpy as np

import jerkocp as jk

out = Path(sys.argv[1] if len(sys.argv) > 1 else "example-output")
out.mkdir(parents=True, exist_ok=True)

t = np.linspace(0.0, 2.0, 101)
free = jk.minimize_jerk(t, 0.2, 0.8)
print(f"no limits: J = {free.jerk_cost:.6f}, peak |v| = "
      f"{np.abs(free(np.linspace(0, 2, 2001), 1)).max():.4f} rad/s")
for vmax in (0.45, 0.40, 0.35):
    lim = jk.Limits(max_velocity=vmax, max_acceleration=1.5)
    sol = jk.JerkProblem(t, 0.2, 0.8, limits=lim).solve()
    print(f"max_velocity {vmax}: J = {sol.jerk_cost:.6f}, peak |v| = "
          f"{sol.check.peaks['velocity'][0]:.6f}, {sol.iterations} iterations, "
          f"{sol.solve_time * 1e3:.1f} ms")

lim = jk.Limits(max_velocity=0.4, max_jerk=2.0)
prob = jk.JerkProblem(t, 0.2, 0.8, limits=lim)
a = prob.solve()
b = prob.solve(solver="qpoases")
print(f"Ipopt J = {a.jerk_cost:.8f}, qpOASES J = {b.jerk_cost:.8f}")

# infeasible limits are reported, never returned
try:
    jk.JerkProblem(t, 0.2, 0.8, limits=jk.Limits(max_velocity=0.25)).solve()
except jk.InfeasibleError as exc:
    print("infeasible:", exc)

fig = jk.plotting.plot_trajectory(a.trajectory, lim)
fig.savefig(out / "limits.png", dpi=100)
