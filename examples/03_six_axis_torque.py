"""The Appendix A robot: a six-axis plan with URDF limits and torque limits on four
joints, torques from the CasADi RNEA of the Pinocchio model.

Run: python examples/03_six_axis_torque.py [OUT_DIR]
"""

import sys
from pathlib import Path

import numpy as np

import jerkocp as jk
from jerkocp.paper.demo import APPENDIX_MOTION as M

out = Path(sys.argv[1] if len(sys.argv) > 1 else "example-output")
out.mkdir(parents=True, exist_ok=True)

model = jk.robots.appendix_a()
t = np.linspace(0.0, M["duration"], M["nodes"])
lim = jk.Limits.from_model(model, max_torque=M["max_torque"])
prob = jk.JerkProblem(t, M["q_start"], M["q_end"], robot=model, limits=lim,
                      a_start=0.0, a_end=0.0)
sol = prob.solve()
dense = np.linspace(0.0, M["duration"], 2001)
tau = np.abs(sol.torque(dense)).max(axis=0)
print(f"J = {sol.jerk_cost.sum():.4f} (free optimum "
      f"{jk.minimize_jerk(t, M['q_start'], M['q_end'], 0.0, 0.0, 0.0, 0.0).jerk_cost.sum():.4f})"
      f", solve {sol.solve_time:.3f} s, {sol.iterations} iterations")
for j in range(6):
    print(f"  joint {j + 1}: peak torque {tau[j]:9.3f} N m, limit {lim.max_torque[j]:8.1f}")
jk.io.to_csv(sol.trajectory, out / "six_axis.csv", rate=250)
fig = jk.plotting.plot_trajectory(sol.trajectory, lim, model)
fig.savefig(out / "six_axis.png", dpi=80)
