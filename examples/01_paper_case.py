"""The paper's case: 0.2 -> 0.8 rad in 2 s at rest, jerk-optimal on h = 0.02 s.

Run: python examples/01_paper_case.py [OUT_DIR]
"""

import sys
from pathlib import Path

import numpy as np

import jerkocp as jk

out = Path(sys.argv[1] if len(sys.argv) > 1 else "example-output")
out.mkdir(parents=True, exist_ok=True)

t = np.linspace(0.0, 2.0, 101)
s = jk.minimize_jerk(t, 0.2, 0.8)
bound = jk.laws.quintic(0.2, 0.8, 0.0, 2.0).jerk_cost  # eq. (42): 120 dq^2 / T^5
print(f"J = {s.jerk_cost:.12f} rad^2/s^5, variational bound {bound:.4f}")
print(f"J / bound - 1 = {s.jerk_cost / bound - 1:.3e}  (1.35 (1 + h^2/4.8): h = 0.02)")

# the paper's own dense route gives the same optimum
dense = jk.minimize_jerk_dense(t, 0.2, 0.8)
print(f"dense route (eqs. 23-31): J = {dense.jerk_cost:.12f}")

# with zero end accelerations it tends to the 720 minimum-jerk law instead
s0 = jk.minimize_jerk(t, 0.2, 0.8, a_start=0.0, a_end=0.0)
print(f"zero end accelerations: J = {s0.jerk_cost:.6f} (720 law: "
      f"{jk.laws.minimum_jerk(0.2, 0.8, 0.0, 2.0).jerk_cost:.4f})")

jk.io.to_csv(s, out / "paper_case.csv", rate=500)
fig = jk.plotting.plot_trajectory(s)
fig.savefig(out / "paper_case.png", dpi=100)
print(f"wrote {out / 'paper_case.csv'} and {out / 'paper_case.png'}")
