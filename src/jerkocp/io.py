"""Sampled trajectories out: CSV, JSON and ROS-shaped dicts.

Problem files are read by :mod:`jerkocp.problem_file` (``load_problem`` and
``solve_problem`` are also importable from here).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from .problem_file import ProblemError, load_problem, solve_problem

__all__ = ["ProblemError", "sample", "to_csv", "to_json", "to_joint_trajectory",
           "from_joint_trajectory", "load_problem", "solve_problem", "write_atomic"]


def sample(traj, rate):
    """Sample a trajectory at ``rate`` Hz, both ends included.

    Returns a dict with ``t`` (N,) and ``q``, ``v``, ``a``, ``j`` of shape (N, n_dof):
    position, velocity, acceleration and jerk. Instants are ``t_1 + k / rate``; the
    last node is appended when the duration is not a whole number of periods.
    """
    rate = float(rate)
    if not math.isfinite(rate) or rate <= 0:
        raise ValueError(f"`rate` must be a positive number of samples per second, got {rate}.")
    t0, t1 = float(traj.x[0]), float(traj.x[-1])
    k = int(math.floor((t1 - t0) * rate + 1e-9))
    t = t0 + np.arange(k + 1) / rate
    if t1 - t[-1] > 1e-9 / rate:
        t = np.r_[t, t1]
    t[-1] = min(t[-1], t1)
    out = {"t": t}
    for key, nu in (("q", 0), ("v", 1), ("a", 2), ("j", 3)):
        vals = traj(t, nu)
        out[key] = vals[:, None] if vals.ndim == 1 else vals
    # the jerk is piecewise constant: at a node take the interval that starts there,
    # and at the end the last interval's (PPoly does both already)
    return out


def write_atomic(path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder, so that a
    failure never leaves a partial file."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=folder)
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def to_csv(traj, path, rate=100.0):
    """Write ``t, q_1..q_m, v_1..v_m, a_1..a_m, j_1..j_m``, one row per sample."""
    s = sample(traj, rate)
    m = s["q"].shape[1]
    header = ["t"] + [f"{k}_{i + 1}" for k in "qvaj" for i in range(m)]
    data = np.column_stack([s["t"], s["q"], s["v"], s["a"], s["j"]])
    lines = [",".join(header)]
    lines += [",".join(repr(float(x)) for x in row) for row in data]
    write_atomic(path, "\n".join(lines) + "\n")
    return s


def _json_samples(traj, rate, joint_names=None):
    s = sample(traj, rate)
    m = s["q"].shape[1]
    return {
        "joint_names": list(joint_names) if joint_names else [f"joint_{i + 1}" for i in range(m)],
        "rate": float(rate),
        "t": s["t"].tolist(),
        "positions": s["q"].tolist(),
        "velocities": s["v"].tolist(),
        "accelerations": s["a"].tolist(),
        "jerks": s["j"].tolist(),
    }


def to_json(traj, path, rate=100.0, joint_names=None, extra=None):
    """Write the samples as JSON: ``t`` and per-sample ``positions``, ``velocities``,
    ``accelerations``, ``jerks`` (lists of n_dof values), plus ``extra`` fields."""
    doc = _json_samples(traj, rate, joint_names)
    if extra:
        doc.update(extra)
    write_atomic(path, json.dumps(doc, indent=1) + "\n")
    return doc


def to_joint_trajectory(traj, rate, joint_names=None):
    """A dict shaped like ROS ``trajectory_msgs/JointTrajectory`` (no ROS dependency).

    ``{"joint_names": [...], "points": [{"positions", "velocities", "accelerations",
    "time_from_start": {"sec", "nanosec"}}, ...]}``, one point per sample at ``rate``.
    """
    s = sample(traj, rate)
    m = s["q"].shape[1]
    names = list(joint_names) if joint_names is not None else [f"joint_{i + 1}"
                                                              for i in range(m)]
    if len(names) != m:
        raise ValueError(f"`joint_names` has {len(names)} names for {m} joints.")
    t0 = float(s["t"][0])
    points = []
    for k, t in enumerate(s["t"]):
        ns = int(round((float(t) - t0) * 1e9))
        points.append({
            "positions": s["q"][k].tolist(),
            "velocities": s["v"][k].tolist(),
            "accelerations": s["a"][k].tolist(),
            "effort": [],
            "time_from_start": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000},
        })
    return {"header": {"frame_id": ""}, "joint_names": names, "points": points}


def from_joint_trajectory(msg):
    """Arrays ``(t, q, v, a)`` from a JointTrajectory-shaped dict."""
    pts = msg["points"]
    t = np.array([p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9
                  for p in pts])
    q = np.array([p["positions"] for p in pts], dtype=float)
    v = np.array([p["velocities"] for p in pts], dtype=float)
    a = np.array([p["accelerations"] for p in pts], dtype=float)
    return t, q, v, a
