"""Sampled trajectories out and back in: CSV, JSON and ROS-shaped dicts.

Every writer takes a trajectory (``ClampedCubicSpline``) or a ``Solution``; from a
Solution of a robot problem the samples carry the joint torques too (``tau``), and its
``joint_names`` (when it has them) are the default names.

* CSV: a header ``t, q_<joint>..., v_<joint>..., a_<joint>..., j_<joint>...`` (then
  ``tau_<joint>...`` with torques) and one row per sample. ``<joint>`` is the joint's
  name when names are given, else its number from 1 (``q_1``). :func:`read_csv` reads
  it back, names included; numbers are written with Python's shortest round-trip repr.
* JSON: ``joint_names`` (``joint_1``... when none are given), ``rate``, ``t``, and one
  list per sample in ``positions``, ``velocities``, ``accelerations``, ``jerks`` (and
  ``torques``), then ``jerk_cost`` (and the solver's ``status``, ``iterations``,
  ``solve_time`` for a Solution) and any ``extra`` fields. :func:`read_json`.
* :func:`to_joint_trajectory`: a dict shaped like ROS ``trajectory_msgs/JointTrajectory``
  (torques as each point's ``effort``); :func:`from_joint_trajectory`.

Files are written all or nothing (:mod:`jerkocp._atomic`): through a temporary beside
the target, missing folders created, the umask or the replaced file's mode honoured,
a symbolic link kept as a link. The number of samples is checked against the memory
budget before anything is allocated (:mod:`jerkocp._budget`: 1 GiB unless
``JERKOCP_MAX_MEMORY`` says otherwise).

Problem files are read by :mod:`jerkocp.problem_file` (``read_problem``,
``load_problem`` and ``solve_problem`` are also importable from here).
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import numbers
import os
from collections.abc import Iterable, Mapping

import numpy as np

from . import _budget
from ._atomic import OutputSet
from .problem_file import ProblemError, load_problem, read_problem, solve_problem

__all__ = ["ProblemError", "sample", "to_csv", "to_json", "to_joint_trajectory",
           "from_joint_trajectory", "read_csv", "read_json", "load_problem", "read_problem",
           "solve_problem", "write_atomic", "check_samples"]

_CHUNK = 4096  # rows formatted at a time
_QUANTITIES = (("q", "positions", 0), ("v", "velocities", 1), ("a", "accelerations", 2),
               ("j", "jerks", 3))
_JSON_SAMPLE_KEYS = ("joint_names", "rate", "t", "positions", "velocities",
                     "accelerations", "jerks", "torques")


# --- arguments -----------------------------------------------------------------------

def _source(traj):
    """``(spline, torque function or None, default joint names, solution or None)``."""
    sol = traj if hasattr(traj, "trajectory") else None
    spline = sol.trajectory if sol is not None else traj
    if not (hasattr(spline, "x") and hasattr(spline, "c") and callable(spline)):
        raise TypeError("`traj` must be a trajectory (a ClampedCubicSpline) or a Solution, "
                        f"got {type(traj).__name__}.")
    torque = None
    if sol is not None and callable(getattr(sol, "torque", None)):
        try:
            sol.torque(np.asarray(spline.x[:1], dtype=float))
            torque = sol.torque
        except ValueError:  # no robot: no torques
            torque = None
    names = getattr(sol, "joint_names", None) if sol is not None else None
    return spline, torque, names, sol


def _n_dof(spline):
    return int(spline.c.shape[2]) if spline.c.ndim == 3 else 1


def _rate(rate):
    if isinstance(rate, bool) or not isinstance(rate, numbers.Real):
        raise TypeError("`rate` must be a number of samples per second, got "
                        f"{type(rate).__name__}.")
    r = float(rate)
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"`rate` must be a positive finite number of samples per second, "
                         f"got {r!r}.")
    return r


def _joint_names(names, m=None, name="joint_names"):
    """``names`` checked: distinct, non-empty strings without control characters (``m``
    of them unless ``m`` is None)."""
    if names is None:
        return None
    if isinstance(names, (str, bytes)) or not isinstance(names, Iterable):
        raise TypeError(f"`{name}` must be a list of strings, got {type(names).__name__}.")
    names = list(names)
    for k, n in enumerate(names):
        if not isinstance(n, str):
            raise TypeError(f"`{name}[{k}]` must be a string, got {type(n).__name__}.")
        if not n or any(ord(c) < 32 or ord(c) == 127 for c in n):
            raise ValueError(f"`{name}[{k}]` must be a non-empty name without control "
                             f"characters, got {n!r}.")
        if n in names[:k]:
            raise ValueError(f"`{name}` names {n!r} twice.")
    if m is not None and len(names) != m:
        raise ValueError(f"`{name}` has {len(names)} names for {m} joints.")
    return [str(n) for n in names]


def _check_path(path, name="path"):
    if hasattr(path, "write"):
        return
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"`{name}` must be a file path or a text file, got "
                        f"{type(path).__name__}.")
    if not os.fspath(path):
        raise ValueError(f"`{name}` must not be empty.")


@contextlib.contextmanager
def _text_out(path):
    """A text file to write: ``path`` itself when it is one, else a temporary that
    replaces ``path`` when the block succeeds (nothing is left when it fails)."""
    if hasattr(path, "write"):
        yield path
        return
    with OutputSet({"path": path}) as tmp, \
            open(tmp["path"], "w", newline="", encoding="utf-8") as f:
        yield f


# --- sampling ------------------------------------------------------------------------

_KINDS = {"sample": "sample value", "csv": "csv value", "json": "json value",
          "message": "message value"}


def check_samples(duration, rate, n_values, kind="sample", name="rate"):
    """Refuse a sampling that would need more memory than the budget.

    Parameters
    ----------
    duration : float
        Seconds sampled.
    rate : float
        Samples per second.
    n_values : int
        Values per sample (``1 + 4 * n_dof``, plus ``n_dof`` with torques).
    kind : {"sample", "csv", "json", "message"}
        What the samples become (each needs a different number of bytes per value).
    name : str
        The argument named in the message (``"rate"``, ``"--rate"``).

    Raises
    ------
    ValueError
        Naming ``name``, the sample count, the memory it would need and the budget.
    """
    count = float(duration) * float(rate) + 2.0
    what = "" if kind == "sample" else f" as {kind.upper() if kind != 'message' else 'a message'}"
    _budget.check(count, n_values, _KINDS[kind],
                  f"`{name}` {rate:g} Hz over {duration:g} s gives "
                  f"{_budget.format_count(count - 1)} samples of {n_values} values{what}")


def _times(spline, rate, n_values, kind):
    t0, t1 = float(spline.x[0]), float(spline.x[-1])
    check_samples(t1 - t0, rate, n_values, kind)
    k = int(math.floor((t1 - t0) * rate + 1e-9))
    t = t0 + np.arange(k + 1) / rate
    if t1 - t[-1] > 1e-9 / rate:
        t = np.r_[t, t1]
    t[-1] = min(t[-1], t1)
    return t


def _sample(spline, torque, rate, kind):
    m = _n_dof(spline)
    t = _times(spline, rate, 1 + (5 if torque is not None else 4) * m, kind)
    out = {"t": t}
    # the jerk is piecewise constant: at a node take the interval that starts there,
    # and at the end the last interval's (PPoly does both already)
    for key, _, nu in _QUANTITIES:
        vals = spline(t, nu)
        out[key] = vals[:, None] if vals.ndim == 1 else vals
    if torque is not None:
        out["tau"] = np.asarray(torque(t), dtype=float).reshape(t.size, m)
    return out


def sample(traj, rate):
    """Sample a trajectory (or a Solution) at ``rate`` Hz, both ends included.

    Parameters
    ----------
    traj : ClampedCubicSpline or Solution
    rate : float
        Samples per second, positive and finite.

    Returns
    -------
    dict
        ``t`` (N,) and ``q``, ``v``, ``a``, ``j`` of shape (N, n_dof): position,
        velocity, acceleration and jerk; ``tau`` (N, n_dof) too for a Solution of a
        robot problem. Instants are ``t_1 + k / rate``; the last node is appended when
        the duration is not a whole number of periods.

    Raises
    ------
    TypeError, ValueError
        A bad ``traj`` or ``rate``, or more samples than the memory budget allows.
    """
    spline, torque, _, _ = _source(traj)
    return _sample(spline, torque, _rate(rate), "sample")


# --- writers -------------------------------------------------------------------------

def csv_header(n_dof, joint_names=None, torques=False):
    """The CSV header: ``t``, then ``q_``, ``v_``, ``a_``, ``j_`` (and ``tau_``) columns,
    suffixed by the joint names, or by 1..n_dof without names."""
    suffixes = [str(i + 1) for i in range(n_dof)] if joint_names is None else joint_names
    prefixes = ["q", "v", "a", "j"] + (["tau"] if torques else [])
    return ["t"] + [f"{p}_{s}" for p in prefixes for s in suffixes]


def _write_csv(f, s, names):
    cols = [s["t"][:, None]] + [s[k] for k in ("q", "v", "a", "j", "tau") if k in s]
    csv.writer(f, lineterminator="\n").writerow(
        csv_header(s["q"].shape[1], names, "tau" in s))
    for i in range(0, s["t"].size, _CHUNK):
        rows = np.hstack([c[i:i + _CHUNK] for c in cols]).tolist()
        f.write("".join(",".join(map(repr, r)) + "\n" for r in rows))


def _write_rows(f, key, arr, last=False):
    f.write(f" {json.dumps(key)}: [\n")
    for i in range(0, arr.shape[0], _CHUNK):
        rows = arr[i:i + _CHUNK].tolist()
        end = i + _CHUNK >= arr.shape[0]
        if arr.ndim == 1:
            text = ",\n".join(f"  {x!r}" for x in rows)
        else:
            text = ",\n".join("  [" + ", ".join(map(repr, r)) + "]" for r in rows)
        f.write(text + ("\n" if end else ",\n"))
    f.write(" ]\n" if last else " ],\n")


def _json_value(val, name):
    try:
        return json.dumps(val, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"`{name}` must hold JSON values: {exc}.") from None


def _write_json(f, head, s, tail):
    f.write("{\n")
    for key, val in head.items():
        f.write(f" {json.dumps(key)}: {_json_value(val, key)},\n")
    arrays = [("t", s["t"])] + [(k, s[q]) for q, k, _ in _QUANTITIES]
    if "tau" in s:
        arrays.append(("torques", s["tau"]))
    for n, (key, arr) in enumerate(arrays):
        _write_rows(f, key, arr, last=n == len(arrays) - 1 and not tail)
    items = list(tail.items())
    for n, (key, val) in enumerate(items):
        f.write(f" {json.dumps(key)}: {val}" + ("\n" if n == len(items) - 1 else ",\n"))
    f.write("}\n")


def _listify(x):
    return float(x) if np.ndim(x) == 0 else [float(v) for v in np.ravel(x)]


def _json_meta(spline, sol, extra):
    meta = {"jerk_cost": _listify(spline.jerk_cost)}
    if sol is not None:
        for key in ("status", "iterations", "solve_time"):
            val = getattr(sol, key, None)
            meta[key] = val if val is None or isinstance(val, str) else (
                int(val) if key == "iterations" else float(val))
    if extra is not None:
        if not isinstance(extra, Mapping):
            raise TypeError(f"`extra` must be a mapping, got {type(extra).__name__}.")
        for key in extra:
            if not isinstance(key, str):
                raise TypeError(f"`extra` must have string keys, got {key!r}.")
            if key in _JSON_SAMPLE_KEYS:
                raise ValueError(f"`extra` must not replace the samples' field {key!r}.")
        meta.update(extra)
    return {key: _json_value(val, f"extra[{key!r}]") for key, val in meta.items()}


def to_csv(traj, path, rate=100.0, joint_names=None):
    """Write the samples as CSV, one row per sample (see the module's description).

    Parameters
    ----------
    traj : ClampedCubicSpline or Solution
        A Solution of a robot problem adds ``tau_`` columns (the joint torques).
    path : str, path-like or text file
        The file; written all or nothing, its folder created when missing.
    rate : float
        Samples per second.
    joint_names : list of str, optional
        Suffixes of the columns (``q_<name>``); default the Solution's
        ``joint_names``, else the joint numbers 1..n_dof.

    Returns
    -------
    dict
        The samples, as :func:`sample` returns them.
    """
    spline, torque, default, _ = _source(traj)
    rate = _rate(rate)
    _check_path(path)
    names = _joint_names(joint_names if joint_names is not None else default,
                         _n_dof(spline))
    s = _sample(spline, torque, rate, "csv")
    with _text_out(path) as f:
        _write_csv(f, s, names)
    return s


def to_json(traj, path, rate=100.0, joint_names=None, extra=None):
    """Write the samples as JSON (see the module's description).

    Parameters
    ----------
    traj : ClampedCubicSpline or Solution
        A Solution adds its ``status``, ``iterations`` and ``solve_time`` and, for a
        robot problem, the ``torques``.
    path : str, path-like or text file
        The file; written all or nothing, its folder created when missing.
    rate : float
        Samples per second.
    joint_names : list of str, optional
        Default the Solution's ``joint_names``, else ``joint_1``...
    extra : dict, optional
        More fields (JSON values), written last.

    Returns
    -------
    dict
        The document written.
    """
    spline, torque, default, sol = _source(traj)
    rate = _rate(rate)
    _check_path(path)
    m = _n_dof(spline)
    names = _joint_names(joint_names if joint_names is not None else default, m)
    names = names or [f"joint_{i + 1}" for i in range(m)]
    tail = _json_meta(spline, sol, extra)
    s = _sample(spline, torque, rate, "json")
    with _text_out(path) as f:
        _write_json(f, {"joint_names": names, "rate": rate}, s, tail)
    doc = {"joint_names": names, "rate": rate, "t": s["t"].tolist()}
    for q, key, _ in _QUANTITIES:
        doc[key] = s[q].tolist()
    if "tau" in s:
        doc["torques"] = s["tau"].tolist()
    doc.update({k: json.loads(v) for k, v in tail.items()})
    return doc


def to_joint_trajectory(traj, rate, joint_names=None):
    """A dict shaped like ROS ``trajectory_msgs/JointTrajectory`` (no ROS dependency).

    Parameters
    ----------
    traj : ClampedCubicSpline or Solution
        A Solution of a robot problem fills each point's ``effort`` with the joint
        torques (else ``effort`` is empty, as ROS allows).
    rate : float
        Points per second.
    joint_names : list of str, optional
        Default the Solution's ``joint_names``, else ``joint_1``...

    Returns
    -------
    dict
        ``{"header": {"frame_id": ""}, "joint_names": [...], "points": [{"positions",
        "velocities", "accelerations", "effort", "time_from_start": {"sec",
        "nanosec"}}, ...]}``, one point per sample.
    """
    spline, torque, default, _ = _source(traj)
    rate = _rate(rate)
    m = _n_dof(spline)
    names = _joint_names(joint_names if joint_names is not None else default, m)
    names = names or [f"joint_{i + 1}" for i in range(m)]
    s = _sample(spline, torque, rate, "message")
    t0 = float(s["t"][0])
    tau = s["tau"].tolist() if "tau" in s else None
    q, v, a = (s[k].tolist() for k in "qva")
    points = []
    for k, t in enumerate(s["t"].tolist()):
        ns = int(round((t - t0) * 1e9))
        points.append({
            "positions": q[k], "velocities": v[k], "accelerations": a[k],
            "effort": tau[k] if tau is not None else [],
            "time_from_start": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000},
        })
    return {"header": {"frame_id": ""}, "joint_names": names, "points": points}


def write_atomic(path, text: str) -> None:
    """Write ``text`` to ``path`` all or nothing (see the module's description)."""
    _check_path(path)
    if not isinstance(text, str):
        raise TypeError(f"`text` must be a string, got {type(text).__name__}.")
    with _text_out(path) as f:
        f.write(text)


# --- readers -------------------------------------------------------------------------

def _msg_field(obj, key, where):
    if not isinstance(obj, Mapping):
        raise TypeError(f"`{where}` must be a mapping, got {type(obj).__name__}.")
    if key not in obj:
        raise ValueError(f"`{where}` has no `{key}`.")
    return obj[key]


def _msg_array(points, key, m):
    """Field ``key`` of every point as an (N, m) array, naming the first bad point."""
    rows = [_msg_field(p, key, f"msg.points[{k}]") for k, p in enumerate(points)]
    for k, row in enumerate(rows):
        where = f"msg.points[{k}].{key}"
        if not isinstance(row, (list, tuple)) or not all(
                isinstance(x, numbers.Real) and not isinstance(x, bool) for x in row):
            raise TypeError(f"`{where}` must be a list of numbers.")
        if len(row) != m:
            raise ValueError(f"`{where}` has {len(row)} values for {m} joints.")
    return np.array(rows, dtype=float).reshape(len(rows), m)


def _msg_time(p, k):
    tfs = _msg_field(p, "time_from_start", f"msg.points[{k}]")
    sec = _msg_field(tfs, "sec", f"msg.points[{k}].time_from_start")
    ns = _msg_field(tfs, "nanosec", f"msg.points[{k}].time_from_start")
    for name, val in (("sec", sec), ("nanosec", ns)):
        if not isinstance(val, numbers.Integral) or isinstance(val, bool):
            raise TypeError(f"`msg.points[{k}].time_from_start.{name}` must be an integer.")
    if not 0 <= ns < 1_000_000_000:
        raise ValueError(f"`msg.points[{k}].time_from_start.nanosec` must be in "
                         f"[0, 10^9), got {ns}.")
    return int(sec) + int(ns) * 1e-9


def from_joint_trajectory(msg):
    """Arrays ``(t, q, v, a)`` from a JointTrajectory-shaped dict.

    Parameters
    ----------
    msg : dict
        With ``joint_names`` and ``points``, each point with ``positions``,
        ``velocities`` and ``accelerations`` (one number per joint) and
        ``time_from_start`` (``sec``, ``nanosec``).

    Returns
    -------
    t : ndarray (N,)
    q, v, a : ndarray (N, n_dof)

    Raises
    ------
    TypeError, ValueError
        Naming the field that is missing or malformed (``msg.points[3].positions``).
    """
    names = _msg_field(msg, "joint_names", "msg")
    points = _msg_field(msg, "points", "msg")
    if not isinstance(points, (list, tuple)) or not points:
        raise ValueError("`msg.points` must be a non-empty list of points.")
    m = len(_joint_names(names, name="msg.joint_names"))
    if m == 0:
        raise ValueError("`msg.joint_names` must name at least one joint.")
    t = np.array([_msg_time(p, k) for k, p in enumerate(points)])
    q, v, a = (_msg_array(points, key, m) for key in ("positions", "velocities",
                                                       "accelerations"))
    return t, q, v, a


def _read_text(path):
    _check_path(path)
    if hasattr(path, "read"):
        return path.read()
    with open(path, encoding="utf-8", newline="") as f:
        return f.read()


def _split_header(header, path):
    """``(n_dof, joint names or None, has torques)`` from a CSV header."""
    ncol = len(header)
    if ncol < 5 or header[0] != "t":
        raise ValueError(f"`path` {path} is not a jerkocp CSV: it must start with the "
                         "column `t` and have q, v, a and j columns.")
    blocks = 4
    if (ncol - 1) % 5 == 0 and header[1 + 4 * (ncol - 1) // 5].startswith("tau_"):
        blocks = 5
    if (ncol - 1) % blocks:
        raise ValueError(f"`path` {path}: {ncol} columns are not t and {blocks} blocks of "
                         "joints.")
    m = (ncol - 1) // blocks
    prefixes = ["q", "v", "a", "j", "tau"][:blocks]
    names = []
    for b, p in enumerate(prefixes):
        for i in range(m):
            col = header[1 + b * m + i]
            if not col.startswith(p + "_") or (b and col[len(p) + 1:] != names[i]):
                want = f"{p}_{names[i]}" if b else f"{p}_<joint>"
                raise ValueError(f"`path` {path}: column {2 + b * m + i} is {col!r}, "
                                 f"expected {want!r}.")
            if not b:
                names.append(col[2:])
    unnamed = names == [str(i + 1) for i in range(m)]
    return m, None if unnamed else names, blocks == 5


def read_csv(path):
    """Read a CSV written by :func:`to_csv`.

    Parameters
    ----------
    path : str, path-like or text file

    Returns
    -------
    dict
        ``t``, ``q``, ``v``, ``a``, ``j`` (and ``tau``) as :func:`sample` returns them,
        and ``joint_names`` (None when the columns are numbered).

    Raises
    ------
    ValueError
        The file is not such a CSV; the message names the column.
    """
    lines = _read_text(path).splitlines()
    if not lines:
        raise ValueError(f"`path` {path} is empty.")
    m, names, has_tau = _split_header(next(csv.reader(lines[:1])), path)
    width = 1 + (5 if has_tau else 4) * m
    rows = [line for line in lines[1:] if line.strip()]
    try:
        data = np.loadtxt(rows, delimiter=",", ndmin=2, dtype=float) if rows else None
    except ValueError as exc:
        raise ValueError(f"`path` {path}: {exc}.") from None
    if data is None or data.shape[1] != width:
        raise ValueError(f"`path` {path} has no rows of {width} values.")
    out = {"t": data[:, 0]}
    for b, key in enumerate(["q", "v", "a", "j"] + (["tau"] if has_tau else [])):
        out[key] = data[:, 1 + b * m:1 + (b + 1) * m]
    out["joint_names"] = names
    return out


def read_json(path):
    """Read a JSON file written by :func:`to_json`.

    Parameters
    ----------
    path : str, path-like or text file

    Returns
    -------
    dict
        ``t``, ``q``, ``v``, ``a``, ``j`` (and ``tau``) as arrays, as :func:`sample`
        returns them, ``joint_names``, and every other field of the file as it is.

    Raises
    ------
    ValueError
        The file is not such a JSON file; the message names the field.
    """
    try:
        doc = json.loads(_read_text(path))
    except json.JSONDecodeError as exc:
        raise ValueError(f"`path` {path} is not valid JSON: {exc}.") from None
    if not isinstance(doc, dict):
        raise ValueError(f"`path` {path} must hold a JSON object.")
    out = {k: v for k, v in doc.items() if k not in _JSON_SAMPLE_KEYS}
    for key in ("joint_names", "t", "positions"):
        if key not in doc:
            raise ValueError(f"`path` {path} has no field `{key}`.")
    names = _joint_names(doc["joint_names"], name="joint_names")
    out["joint_names"] = names
    out["rate"] = doc.get("rate")
    t = out["t"] = _json_array(doc["t"], "t", path, (None,))
    keys = [(q, k) for q, k, _ in _QUANTITIES] + [("tau", "torques")]
    for q, key in keys:
        if key in doc:
            out[q] = _json_array(doc[key], key, path, (t.size, len(names)))
        elif key != "torques":
            raise ValueError(f"`path` {path} has no field `{key}`.")
    return out


def _json_array(val, key, path, shape):
    try:
        arr = np.asarray(val, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim != len(shape) or any(
            want is not None and got != want for got, want in zip(arr.shape, shape,
                                                                  strict=True)):
        want = "(" + ", ".join("N" if w is None else str(w) for w in shape) + \
            ("," if len(shape) == 1 else "") + ")"
        raise ValueError(f"`path` {path}: field `{key}` must be numbers of shape {want}.")
    return arr
