"""UR5 from example-robot-data: URDF velocity/effort/position limits plus tighter
torque limits, inertia-weighted jerk, export as a ROS-shaped JointTrajectory.

Run: python examples/04_ur5.py [OUT_DIR]
"""

import json
import sys
from pathlib import Path

import numpy as np

import jerkocp as jk

out = Path(sys.argv[1] if len(sys.argv) > 1 else "example-output")
out.mkdir(parents=True, exist_ok=True)

ur5 = jk.robots.load("ur5")
t = np.linspace(0.0, 2.0, 51)
q0 = np.array([0.0, -1.2, 1.0, -0.5, 0.3, 0.0])
q1 = np.array([1.5, -0.4, 0.2, -1.5, -0.8, 1.0])
lim = jk.Limits.from_model(ur5, max_torque=[5.5, 150.0, 150.0, 0.49, 0.57, 28.0])
sol = jk.JerkProblem(t, q0, q1, robot=ur5, limits=lim, weights="inertia").solve()
print(f"status {sol.status}, J per joint {np.round(sol.jerk_cost, 4)}")
print(f"peak torque / limit: {np.round(sol.check.peaks['torque'] / lim.max_torque, 4)}")
names = [ur5.names[i] for i in range(1, ur5.njoints)]
msg = jk.io.to_joint_trajectory(sol.trajectory, rate=100, joint_names=names)
(out / "ur5_joint_trajectory.json").write_text(json.dumps(msg))
print(f"{len(msg['points'])} points written to {out / 'ur5_joint_trajectory.json'}")
