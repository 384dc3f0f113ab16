"""UR5 through waypoints: the fastest motion the URDF's velocity limits and the given
acceleration and jerk limits allow, then 5 % slower and smoother, then the trade-off
of time against jerk; with torque limits through three waypoints. Each is written as a
ROS-shaped JointTrajectory.

Run: python examples/05_waypoints.py [OUT_DIR]
"""

import json
import sys
from pathlib import Path

import numpy as np

import jerkocp as jk

out = Path(sys.argv[1] if len(sys.argv) > 1 else "example-output")
out.mkdir(parents=True, exist_ok=True)

ur5 = jk.robots.load("ur5")
names = [ur5.names[i] for i in range(1, ur5.njoints)]
waypoints = np.array([[0.0, -1.2, 1.0, -0.5, 0.3, 0.0],
                      [0.6, -0.9, 0.7, -0.9, 0.0, 0.4],
                      [1.1, -0.5, 0.4, -1.2, -0.5, 0.8],
                      [1.5, -0.4, 0.2, -1.5, -0.8, 1.0]])
# the URDF's velocity and position limits (its effort limits need the robot: below)
lim = jk.Limits.from_model(ur5, max_acceleration=5.0, max_jerk=50.0, max_torque=None)


def report(label, sol):
    peaks = sol.check.ratios
    print(f"{label}: {sol.duration:.4f} s, waypoints at {np.round(sol.waypoint_times, 4)}, "
          f"J {sol.jerk_cost.sum():.4g}, peak/limit v {peaks['velocity']:.4f} "
          f"a {peaks['acceleration']:.4f} j {peaks['jerk']:.4f}")
    msg = jk.io.to_joint_trajectory(sol.trajectory, rate=100, joint_names=names)
    path = out / f"ur5_{label.replace(' ', '_')}.json"
    path.write_text(json.dumps(msg))


fastest = jk.time_optimal(waypoints, limits=lim)
report("fastest", fastest)
smoother = jk.time_optimal(waypoints, limits=lim, slack=0.05)
report("slack 5 %", smoother)
print(f"  5 % slower, jerk integral x{smoother.jerk_cost.sum() / fastest.jerk_cost.sum():.3f}")
traded = jk.TimeJerkProblem(waypoints, time_weight=1e3, limits=lim, subdivisions=4,
                            a_start=0.0, a_end=0.0).solve()
report("time weight 1000", traded)

# torque limits (shoulder 60 N m, elbow 40 N m) through three of the waypoints
strong = jk.Limits.from_model(ur5, max_acceleration=5.0, max_jerk=50.0,
                              max_torque=[150.0, 60.0, 40.0, 28.0, 28.0, 28.0])
torque = jk.time_optimal(waypoints[[0, 2, 3]], limits=strong, robot=ur5)
report("torque limited", torque)
print(f"  peak torque / limit {torque.check.ratios['torque']:.4f}")
print(f"trajectories written to {out}")
