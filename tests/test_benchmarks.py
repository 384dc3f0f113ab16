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
