"""Problem files (JSON or YAML) in the names of the Python API.

Problem files use the names of the Python API::

    times: [0.0, 0.02, ...]        # or  duration: 2.0  and  step: 0.02
    q_start: [0.0, 0.0]            # scalars or per-joint lists
    q_end: [1.0, -0.5]
    v_start: 0.0                   # optional, default 0 (likewise v_end)
    a_start: null                  # optional end accelerations (null: free)
    via: [[1.0, [0.5, 0.0]]]       # optional (time, position) pairs
    limits: {max_velocity: 1.0, max_torque: [100, 100]}
    robot: appendix_a              # or ur5, ur10, panda, or a path to a URDF
    weights: [1.0, 2.0]            # optional, or "inertia"
    time_weight: 0.5               # optional: free duration

Every error is a :class:`ProblemError` (a ``ValueError``) whose message names the field.
"""

from __future__ import annotations

import difflib
import json
from pathlib import Path

import numpy as np

__all__ = ["ProblemError", "load_problem", "solve_problem", "PROBLEM_FIELDS"]

PROBLEM_FIELDS = ("times", "duration", "step", "q_start", "q_end", "v_start", "v_end",
                  "a_start", "a_end", "via", "limits", "robot", "weights", "time_weight",
                  "solver")
_LIMIT_FIELDS = ("max_velocity", "max_acceleration", "max_jerk", "max_torque",
                 "min_position", "max_position")


class ProblemError(ValueError):
    """A problem file that cannot be planned; the message names the field."""


def _read(path):
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ProblemError(f"cannot read the problem file: {exc.strerror}") from None
    suffix = path.suffix.lower()
    try:
        if suffix == ".json":
            doc = json.loads(text)
        elif suffix in (".yaml", ".yml"):
            import yaml

            doc = yaml.safe_load(text)
        else:
            raise ProblemError(f"the problem file must end in .json, .yaml or .yml, "
                               f"not {suffix or 'nothing'!r}")
    except ProblemError:
        raise
    except Exception as exc:  # noqa: BLE001 - json/yaml raise many kinds; report the line
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ProblemError(f"the problem file is not valid {suffix[1:].upper()}: {first}") \
            from None
    if not isinstance(doc, dict):
        raise ProblemError("the problem file must hold a mapping of fields")
    return doc


def _unknown(name, known, where):
    hint = difflib.get_close_matches(name, known, n=1)
    extra = f" (did you mean `{hint[0]}`?)" if hint else ""
    return ProblemError(f"unknown field `{where}{name}`{extra}")


def _number_or_list(doc, name, required=False, allow_null=True):
    if name not in doc or (doc[name] is None and allow_null):
        if required:
            raise ProblemError(f"missing field `{name}`")
        return None
    val = doc[name]
    ok = _is_number(val) or (isinstance(val, list) and val and all(_is_number(x) for x in val))
    if not ok:
        raise ProblemError(f"field `{name}` must be a number or a list of numbers, "
                           f"got {_kind(val)}")
    return np.asarray(val, dtype=float) if isinstance(val, list) else float(val)


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _kind(val):
    return {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean",
            type(None): "null"}.get(type(val), type(val).__name__)


def load_problem(path):
    """Read and validate a problem file. Returns ``(kwargs, solver)`` where ``kwargs``
    are keyword arguments of :class:`jerkocp.JerkProblem` (``robot`` loaded)."""
    from . import robots
    from .ocp.limits import Limits

    doc = _read(path)
    for name in doc:
        if name not in PROBLEM_FIELDS:
            raise _unknown(name, PROBLEM_FIELDS, "")
    kw = {}
    if "times" in doc:
        if "duration" in doc or "step" in doc:
            raise ProblemError("give either `times` or `duration` and `step`, not both")
        times = doc["times"]
        if not (isinstance(times, list) and all(_is_number(x) for x in times)):
            raise ProblemError(f"field `times` must be a list of numbers, got {_kind(times)}")
        kw["times"] = np.asarray(times, dtype=float)
    elif "duration" in doc or "step" in doc:
        for name in ("duration", "step"):
            if name not in doc:
                raise ProblemError(f"missing field `{name}` (with `"
                                   f"{'step' if name == 'duration' else 'duration'}`)")
            if not _is_number(doc[name]) or not doc[name] > 0:
                raise ProblemError(f"field `{name}` must be a positive number")
        n = doc["duration"] / doc["step"]
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            raise ProblemError("field `duration` must be a whole number of `step`s")
        kw["times"] = np.linspace(0.0, float(doc["duration"]), int(round(n)) + 1)
    else:
        raise ProblemError("missing field `times` (or `duration` and `step`)")
    kw["q_start"] = _number_or_list(doc, "q_start", required=True, allow_null=False)
    kw["q_end"] = _number_or_list(doc, "q_end", required=True, allow_null=False)
    for name in ("v_start", "v_end"):
        val = _number_or_list(doc, name)
        kw[name] = 0.0 if val is None else val
    for name in ("a_start", "a_end"):
        kw[name] = _number_or_list(doc, name)
    if doc.get("via") is not None:
        via = doc["via"]
        if not isinstance(via, list):
            raise ProblemError("field `via` must be a list of [time, position] pairs")
        pairs = []
        for k, item in enumerate(via):
            if isinstance(item, dict):
                extra = set(item) - {"time", "position"}
                if extra:
                    raise _unknown(sorted(extra)[0], ("time", "position"), f"via[{k}].")
                item = [item.get("time"), item.get("position")]
            if not (isinstance(item, list) and len(item) == 2 and _is_number(item[0])):
                raise ProblemError(f"field `via[{k}]` must be [time, position]")
            pos = item[1]
            if not (_is_number(pos) or (isinstance(pos, list) and all(map(_is_number, pos)))):
                raise ProblemError(f"field `via[{k}]` position must be a number or a list")
            pairs.append((float(item[0]), np.asarray(pos, dtype=float)))
        kw["via"] = pairs
    if doc.get("limits") is not None:
        lim = doc["limits"]
        if not isinstance(lim, dict):
            raise ProblemError(f"field `limits` must be a mapping, got {_kind(lim)}")
        for name in lim:
            if name not in _LIMIT_FIELDS:
                raise _unknown(name, _LIMIT_FIELDS, "limits.")
        vals = {}
        for name in _LIMIT_FIELDS:
            try:
                vals[name] = _number_or_list(lim, name)
            except ProblemError as exc:
                raise ProblemError(str(exc).replace(f"`{name}`", f"`limits.{name}`")) from None
        try:
            kw["limits"] = Limits(**vals)
        except (ValueError, TypeError) as exc:
            raise ProblemError(f"field `limits`: {exc}") from None
    if doc.get("robot") is not None:
        name = doc["robot"]
        if not isinstance(name, str):
            raise ProblemError("field `robot` must be a robot name or a URDF path")
        ref = name
        if name not in robots.NAMES and not Path(name).is_absolute():
            ref = str(Path(path).parent / name)
        try:
            kw["robot"] = robots.load(ref)
        except (ValueError, FileNotFoundError, TypeError) as exc:
            raise ProblemError(f"field `robot`: {exc}") from None
    if doc.get("weights") is not None:
        w = doc["weights"]
        kw["weights"] = w if w == "inertia" else _number_or_list(doc, "weights")
    if doc.get("time_weight") is not None:
        if not _is_number(doc["time_weight"]):
            raise ProblemError("field `time_weight` must be a number")
        kw["time_weight"] = float(doc["time_weight"])
    solver = doc.get("solver") or "ipopt"
    if not isinstance(solver, str):
        raise ProblemError("field `solver` must be a string")
    return kw, solver


def solve_problem(kwargs, solver="ipopt"):
    """Plan a loaded problem: the closed form when nothing needs the NLP, else
    :class:`jerkocp.JerkProblem`. Returns ``(trajectory, solution or None)``."""
    from ._closed_form import minimize_jerk
    from .ocp.problem import JerkProblem

    kw = dict(kwargs)
    needs_nlp = any(kw.get(k) is not None for k in ("limits", "robot", "time_weight",
                                                    "weights"))
    if not needs_nlp:
        traj = minimize_jerk(kw.pop("times"), kw.pop("q_start"), kw.pop("q_end"),
                             kw.pop("v_start"), kw.pop("v_end"), kw.pop("a_start"),
                             kw.pop("a_end"), via=kw.pop("via", None))
        return traj, None
    times, q0, q1 = kw.pop("times"), kw.pop("q_start"), kw.pop("q_end")
    v0, v1 = kw.pop("v_start"), kw.pop("v_end")
    sol = JerkProblem(times, q0, q1, v0, v1, **kw).solve(solver=solver)
    return sol.trajectory, sol
