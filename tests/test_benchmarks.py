"""Smoke test: every benchmark script runs end to end on tiny sizes (no timing asserted)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent


@pytest.mark.slow
def test_run_all_quick(tmp_path):
    out = tmp_path / "benchmarks.md"
    env = dict(os.environ, MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run_all.py"), "--quick",
                        "--out", str(out)], capture_output=True, text=True, env=env,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    text = out.read_text()
    for heading in ("Closed form: scaling", "Per-call planning", "Batch throughput",
                    "The NLP", "QP plugins", "Torque-limited", "Smoothness",
                    "Many problems", "Time-optimal through waypoints",
                    "First use of a robot"):
        assert heading in text
    assert (tmp_path / "figures" / "scaling.png").stat().st_size > 5000


def test_robustness_families_solve_and_pass_their_checks():
    """benchmarks/robustness.py on its first 8 cases per family: each solves and passes
    the script's own checks (waypoints, start, limits on exact and sampled peaks); and
    the checks do fire when the limits are taken 5 % tighter than the solve's."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import robustness
    finally:
        sys.path.pop(0)
    for family in robustness.FAMILIES:
        for seed in range(8):
            solved, err, failed, _ = robustness.run(family, seed)
            assert solved and not failed, (family, seed, err, failed)
    rtol = robustness.RTOL
    try:
        robustness.RTOL = -0.05
        assert "max_velocity" in robustness.run("TimeJerkProblem", 20)[2]
    finally:
        robustness.RTOL = rtol
