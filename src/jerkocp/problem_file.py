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
    joints: [joint_a, joint_b]     # optional: the joint order of every per-joint list
    weights: [1.0, 2.0]            # optional, or "inertia"
    time_weight: 0.5               # optional: free duration
    solver: ipopt                  # optional (or a QP plugin: osqp, qpoases, ...)
    solver_options: {max_wall_time: 5, tol: 1e-9}   # passed to JerkProblem.solve

A path through waypoints has ``waypoints`` (rows: waypoints, columns: joints) in place
of the grid and of ``q_start``/``q_end``/``via``, and ``limits``::

    waypoints: [[0, 0], [0.5, 0.3], [1.2, -0.2]]
    limits: {max_velocity: 1.0, max_acceleration: 5.0, max_jerk: 50.0}
    slack: 0.01                    # optional: 1 % slower than the fastest, smoothest within
    subdivisions: 4                # optional: intervals between two waypoints
    smooth_subdivisions: 12        # optional: intervals of the smoothing within `slack`
    time_weight: 2.0               # optional: min k_T T + J instead of the fastest motion
    equal_intervals: false         # optional, with time_weight: free interval durations

Without ``time_weight`` it is timed by :func:`jerkocp.time_optimal` (the shortest motion
that meets the limits, then the smoothest within ``slack``); with it by
:class:`jerkocp.TimeJerkProblem`. ``v_start``, ``v_end``, ``a_start``, ``a_end``,
``robot``, ``joints`` and ``solver_options`` work as for a grid; an absent ``a_start`` or
``a_end`` takes the API's default (``time_optimal``: 0, zero acceleration at the ends;
``TimeJerkProblem``: free), ``null`` frees it.

YAML is read with the YAML 1.2 core schema: ``1e-2`` and ``1e3`` are numbers (PyYAML's
YAML 1.1 default reads them as strings), ``yes``/``no``/``on``/``off`` are strings,
``010`` is ten. A key given twice is an error in YAML and JSON alike. Numbers must be
finite and not NaN (in ``limits`` an infinity is left to :class:`jerkocp.Limits` to
judge).

``joints`` names the joints in the order of the per-joint lists. With a ``robot`` it
must be the model's joint names in the model's order (it is a check, so that a file
written for one joint order is not planned in another); without a robot it names the
columns of the output. The grid's node count is checked against the memory budget
(:mod:`jerkocp._budget`, 1 GiB unless ``JERKOCP_MAX_MEMORY`` says otherwise) before
anything is allocated, with the NLP's larger need per node when the problem needs it.

Every error is a :class:`ProblemError` (a ``ValueError``) whose message names the field.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import _budget

__all__ = ["ProblemError", "ProblemFile", "read_problem", "load_problem", "solve_problem",
           "build_problem", "waypoint_nodes", "needs_nlp", "PROBLEM_FIELDS"]

PROBLEM_FIELDS = ("times", "duration", "step", "q_start", "q_end", "v_start", "v_end",
                  "a_start", "a_end", "via", "limits", "robot", "joints", "weights",
                  "time_weight", "solver", "solver_options", "waypoints", "slack",
                  "subdivisions", "smooth_subdivisions", "equal_intervals")
#: the fields a path through waypoints does not take (its grid is the solver's)
_GRID_ONLY = ("times", "duration", "step", "q_start", "q_end", "via", "weights")
_LIMIT_FIELDS = ("max_velocity", "max_acceleration", "max_jerk", "max_torque",
                 "min_position", "max_position")
#: keywords of JerkProblem.solve that have their own field (or none)
_SOLVE_KEYWORDS = ("method", "solver")
_SUFFIXES = {".json": "JSON", ".yaml": "YAML", ".yml": "YAML"}


class ProblemError(ValueError):
    """A problem file that cannot be planned; the message names the field."""


@dataclass(frozen=True)
class ProblemFile:
    """A problem file, read and checked.

    Attributes
    ----------
    path : Path
    kwargs : dict
        Keyword arguments of :class:`jerkocp.JerkProblem` (``robot`` loaded).
    solver : str
        The field ``solver`` (``"ipopt"`` when absent).
    solver_options : dict
        The field ``solver_options``: keyword arguments of ``JerkProblem.solve``.
    joint_names : list of str or None
        The field ``joints``, else the robot model's joint names, else None.
    n_dof : int
        The number of joints.
    """

    path: Path
    kwargs: dict  # of JerkProblem, or (with "waypoints") of time_optimal / TimeJerkProblem
    solver: str = "ipopt"
    solver_options: dict = field(default_factory=dict)
    joint_names: list | None = None
    n_dof: int = 1

    @property
    def needs_nlp(self) -> bool:
        """True when the problem is solved by ``JerkProblem.solve`` (see
        :func:`needs_nlp`), False when the closed form plans it."""
        return needs_nlp(self.kwargs, self.solver_options)


# --- reading: YAML 1.2 numbers, no duplicate keys ------------------------------------

_YAML12 = [  # (tag, pattern, first characters): the YAML 1.2 core schema
    ("tag:yaml.org,2002:null", r"^(?:~|null|Null|NULL|)$", list("~nN") + [""]),
    ("tag:yaml.org,2002:bool", r"^(?:true|True|TRUE|false|False|FALSE)$", list("tTfF")),
    ("tag:yaml.org,2002:int", r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$",
     list("-+0123456789")),
    ("tag:yaml.org,2002:float",
     r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
     r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$", list("-+.0123456789")),
    ("tag:yaml.org,2002:merge", r"^(?:<<)$", ["<"]),
]


def _yaml_int(loader, node):
    text = loader.construct_scalar(node).replace("_", "")
    sign = -1 if text.startswith("-") else 1
    body = text.lstrip("+-")
    base = {"0o": 8, "0x": 16}.get(body[:2].lower(), 10)
    return sign * int(body[2:] if base != 10 else body, base)


def _yaml_float(loader, node):
    text = loader.construct_scalar(node).replace("_", "").lower()
    if text.lstrip("+-") == ".inf":
        return -math.inf if text.startswith("-") else math.inf
    if text == ".nan":
        return math.nan
    return float(text)


def _yaml_map(loader, node):
    import yaml

    seen = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            dup = key in seen
        except TypeError:  # unhashable: construct_mapping says so
            continue
        if dup:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping", node.start_mark,
                f"found the key `{key}` twice", key_node.start_mark)
        seen.add(key)
    data = {}
    yield data
    data.update(loader.construct_mapping(node))


def yaml_loader():
    """A PyYAML loader class (the C one when available) with the YAML 1.2 core schema's
    numbers, booleans and nulls, and refusing duplicate keys."""
    import yaml

    base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    loader = type("Yaml12Loader", (base,), {"yaml_implicit_resolvers": {}})
    for tag, pattern, first in _YAML12:
        loader.add_implicit_resolver(tag, re.compile(pattern), first)
    loader.add_constructor("tag:yaml.org,2002:int", _yaml_int)
    loader.add_constructor("tag:yaml.org,2002:float", _yaml_float)
    loader.add_constructor("tag:yaml.org,2002:map", _yaml_map)
    return loader


def _json_object(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"found the key `{key}` twice")
        out[key] = value
    return out


def _parse_error(exc, fmt):
    mark = getattr(exc, "problem_mark", None)
    if getattr(exc, "problem", None) and mark is not None:
        return f"{exc.problem} (line {mark.line + 1}, column {mark.column + 1})"
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _read(path):
    """The mapping of fields in a problem file."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _SUFFIXES:
        raise ProblemError(f"the problem file must end in .json, .yaml or .yml, "
                           f"not {suffix or 'nothing'!r}")
    fmt = _SUFFIXES[suffix]
    try:
        size = path.stat().st_size
        if path.is_file():
            _budget.check(size, 1, f"{fmt.lower()} byte",
                          f"the problem file has {size} bytes of {fmt}")
        raw = path.read_bytes()
    except OSError as exc:
        raise ProblemError(f"cannot read the problem file: {exc.strerror}") from None
    except ValueError as exc:
        raise ProblemError(str(exc)) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ProblemError(f"the problem file is not UTF-8 text (byte {exc.start})") from None
    try:
        if fmt == "JSON":
            doc = json.loads(text, object_pairs_hook=_json_object)
        else:
            import yaml

            doc = yaml.load(text, Loader=yaml_loader())  # noqa: S506 - a safe loader
    except Exception as exc:  # noqa: BLE001 - json/yaml raise many kinds; report the line
        raise ProblemError(f"the problem file is not valid {fmt}: {_parse_error(exc, fmt)}") \
            from None
    if not isinstance(doc, dict):
        raise ProblemError("the problem file must hold a mapping of fields")
    return doc


# --- field checks --------------------------------------------------------------------

def _unknown(name, known, where):
    hint = difflib.get_close_matches(name, known, n=1)
    extra = f" (did you mean `{hint[0]}`?)" if hint else ""
    return ProblemError(f"unknown field `{where}{name}`{extra}")


def _check_names(mapping, known, where):
    for name in mapping:
        if not isinstance(name, str):
            inside = f" in `{where.rstrip('.')}`" if where else ""
            raise ProblemError(f"field names{inside} must be strings, got {_short(name)}")
        if name not in known:
            raise _unknown(name, known, where)


def _short(val):
    text = repr(val) if not isinstance(val, int) or val.bit_length() < 64 else "a huge integer"
    return text if len(text) <= 40 else text[:37] + "..."


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _kind(val):
    return {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean",
            type(None): "null"}.get(type(val), type(val).__name__)


def _float(x, name, allow_inf=False):
    """``x`` (an int or float) as a float, refusing NaN, overflow and (unless allowed)
    infinities."""
    try:
        v = float(x)
    except OverflowError:
        try:
            digits = len(str(abs(x)))
        except ValueError:  # beyond Python's int-to-text limit
            digits = int(x.bit_length() * math.log10(2)) + 1
        raise ProblemError(f"field `{name}` is too large for a floating-point number "
                           f"(an integer of about {digits} digits)") from None
    if math.isnan(v):
        raise ProblemError(f"field `{name}` must be a number, not NaN")
    if math.isinf(v) and not allow_inf:
        raise ProblemError(f"field `{name}` must be finite, got {v}")
    return v


def _number_or_list(doc, name, required=False, allow_null=True, allow_inf=False,
                    where=""):
    if name not in doc or (doc[name] is None and allow_null):
        if required:
            raise ProblemError(f"missing field `{where}{name}`")
        return None
    val = doc[name]
    full = where + name
    if _is_number(val):
        return _float(val, full, allow_inf)
    if isinstance(val, list) and val and all(_is_number(x) for x in val):
        return np.array([_float(x, f"{full}[{k}]", allow_inf) for k, x in enumerate(val)])
    if isinstance(val, list) and val:  # name the entry that is not a number
        k = next(k for k, x in enumerate(val) if not _is_number(x))
        raise ProblemError(f"field `{full}[{k}]` must be a number, got {_kind(val[k])} "
                           f"({_short(val[k])})")
    raise ProblemError(f"field `{full}` must be a number or a list of numbers, "
                       f"got {_kind(val) if val != [] else 'an empty list'}")


def _positive(doc, name):
    val = doc[name]
    if not _is_number(val):
        raise ProblemError(f"field `{name}` must be a positive number, got {_kind(val)}")
    v = _float(val, name)
    if not v > 0:
        raise ProblemError(f"field `{name}` must be a positive number, got {v:g}")
    return v


def _grid(doc):
    """``("times", array)`` or ``("uniform", duration, step, intervals)``: the grid,
    not yet allocated when uniform."""
    if "times" in doc:
        if "duration" in doc or "step" in doc:
            raise ProblemError("give either `times` or `duration` and `step`, not both")
        times = doc["times"]
        if not (isinstance(times, list) and all(_is_number(x) for x in times)):
            raise ProblemError(f"field `times` must be a list of numbers, got {_kind(times)}")
        return ("times", np.array([_float(x, f"times[{k}]") for k, x in enumerate(times)]))
    if "duration" not in doc and "step" not in doc:
        raise ProblemError("missing field `times` (or `duration` and `step`)")
    for name, other in (("duration", "step"), ("step", "duration")):
        if name not in doc:
            raise ProblemError(f"missing field `{name}` (with `{other}`)")
    duration, step = _positive(doc, "duration"), _positive(doc, "step")
    n = duration / step
    if not n >= 1.0 - 1e-9:
        raise ProblemError(f"field `step` {step:g} must not exceed `duration` {duration:g}")
    if math.isfinite(n) and abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise ProblemError("field `duration` must be a whole number of `step`s")
    return ("uniform", duration, step, n)


def _check_grid_memory(grid, n_dof, nlp):
    if grid[0] == "times":
        nodes, what = grid[1].size, f"field `times` has {grid[1].size} nodes"
    elif grid[0] == "waypoints":
        nodes, what = grid[1], f"field `waypoints` with its subdivisions makes {grid[1]} nodes"
    else:
        nodes = grid[3] + 1
        what = (f"fields `duration` {grid[1]:g} s and `step` {grid[2]:g} s give "
                f"{_budget.format_count(nodes)} nodes")
    what += f" of {n_dof} joint{'s' if n_dof > 1 else ''}"
    try:
        _budget.check(nodes, n_dof, "node", what)
        if nlp:
            _budget.check(nodes, n_dof, "nlp node",
                          f"{what} for the NLP (limits, robot, weights, time_weight or "
                          "solver_options)")
    except ValueError as exc:
        raise ProblemError(str(exc).rstrip(".")) from None


def _via(doc):
    via = doc["via"]
    if not isinstance(via, list):
        raise ProblemError("field `via` must be a list of [time, position] pairs")
    pairs = []
    for k, item in enumerate(via):
        if isinstance(item, dict):
            _check_names(item, ("time", "position"), f"via[{k}].")
            item = [item.get("time"), item.get("position")]
        if not (isinstance(item, list) and len(item) == 2 and _is_number(item[0])):
            raise ProblemError(f"field `via[{k}]` must be [time, position]")
        pos = _number_or_list({"position": item[1]}, "position", required=True,
                              allow_null=False, where=f"via[{k}].")
        pairs.append((_float(item[0], f"via[{k}].time"), np.asarray(pos, dtype=float)))
    return pairs


def _limits(doc):
    from .ocp.limits import Limits

    lim = doc["limits"]
    if not isinstance(lim, dict):
        raise ProblemError(f"field `limits` must be a mapping, got {_kind(lim)}")
    _check_names(lim, _LIMIT_FIELDS, "limits.")
    vals = {name: _number_or_list(lim, name, allow_inf=True, where="limits.")
            for name in _LIMIT_FIELDS}
    try:
        return Limits(**vals)
    except (ValueError, TypeError) as exc:
        raise ProblemError(f"field `limits`: {exc}") from None


def _robot(doc, path):
    from . import robots

    name = doc["robot"]
    if not isinstance(name, str) or not name:
        raise ProblemError("field `robot` must be a robot name or a URDF path")
    ref = name
    if name not in robots.NAMES and not Path(name).is_absolute():
        ref = str(Path(path).parent / name)
    try:
        return robots.load(ref)
    except (ValueError, OSError, TypeError, RuntimeError) as exc:
        raise ProblemError(f"field `robot`: {exc}") from None


def _joints(doc, robot, n_dof):
    names = doc["joints"]
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        raise ProblemError(f"field `joints` must be a list of joint names, got {_kind(names)}")
    for k, n in enumerate(names):
        if not n or any(ord(c) < 32 or ord(c) == 127 for c in n):
            raise ProblemError(f"field `joints[{k}]` must be a non-empty name without "
                               f"control characters, got {_short(n)}")
        if n in names[:k]:
            raise ProblemError(f"field `joints` names {n!r} twice")
    if robot is None:
        if len(names) != n_dof:
            raise ProblemError(f"field `joints` has {len(names)} names for {n_dof} joints")
        return names
    model = model_joint_names(robot)
    for k, n in enumerate(names):
        if n not in model:
            hint = difflib.get_close_matches(n, model, n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ProblemError(f"field `joints[{k}]` {n!r} is not a joint of the robot"
                               f"{extra}; its joints are {', '.join(model)}")
    missing = [n for n in model if n not in names]
    if missing:
        raise ProblemError(f"field `joints` must list all {len(model)} joints of the robot; "
                           f"missing: {', '.join(missing)}")
    if names != model:
        k = next(i for i, (a, b) in enumerate(zip(names, model, strict=True)) if a != b)
        raise ProblemError(f"field `joints` must follow the robot's joint order "
                           f"({', '.join(model)}): `joints[{k}]` is {names[k]!r}, the "
                           f"model's is {model[k]!r}")
    return names


def model_joint_names(model):
    """The joint names of a ``pinocchio.Model`` in the order of its coordinates."""
    return [str(model.names[i]) for i in range(1, model.njoints)]


def _option_value(val, name, depth):
    if isinstance(val, dict):
        if depth >= 2:
            raise ProblemError(f"field `{name}` nests mappings too deeply")
        return _options(val, name, depth + 1)
    if isinstance(val, (str, bool)):
        return val
    if _is_number(val):
        if isinstance(val, int) and not -2**63 <= val < 2**63:
            raise ProblemError(f"field `{name}` is too large an integer")
        if isinstance(val, float) and math.isnan(val):
            raise ProblemError(f"field `{name}` must be a number, not NaN")
        return val
    raise ProblemError(f"field `{name}` must be a number, a string, a boolean or a "
                       f"mapping, got {_kind(val)}")


def _options(opts, name="solver_options", depth=0):
    if not isinstance(opts, dict):
        raise ProblemError(f"field `{name}` must be a mapping of option names to values, "
                           f"got {_kind(opts)}")
    out = {}
    for key, val in opts.items():
        if not isinstance(key, str) or not key:
            raise ProblemError(f"field `{name}` must have option names as keys, "
                               f"got {_short(key)}")
        if depth == 0 and key in _SOLVE_KEYWORDS:
            raise ProblemError(f"field `{name}.{key}` is not an option: "
                               + ("give the solver in the field `solver`" if key == "solver"
                                  else "a problem file is solved by the NLP"))
        out[key] = _option_value(val, f"{name}.{key}", depth)
    return out


def _n_dof(kw, robot):
    if robot is not None:
        return int(robot.nq)
    if kw.get("waypoints") is not None:  # rows: waypoints, columns: joints (an end
        wp = np.asarray(kw["waypoints"])  # vector of another size is the API's to name)
        return wp.shape[1] if wp.ndim == 2 else 1
    sizes = [np.size(kw[k]) for k in ("q_start", "q_end", "v_start", "v_end", "a_start",
                                      "a_end") if kw.get(k) is not None and np.ndim(kw[k])]
    return max(sizes, default=1)


def needs_nlp(kwargs, solver_options=None) -> bool:
    """True when a loaded problem needs :class:`jerkocp.JerkProblem` (limits, a robot,
    weights, a free duration, or solver options to honour); else the closed form
    :func:`jerkocp.minimize_jerk` plans it exactly."""
    return "waypoints" in kwargs or bool(solver_options) or any(
        kwargs.get(k) is not None for k in ("limits", "robot", "time_weight", "weights"))


def _waypoints(doc):
    """``(waypoints (n, m) or (n,), kwargs)`` of a path through waypoints."""
    given = [k for k in _GRID_ONLY if k in doc]
    if given:
        raise ProblemError(f"field `{given[0]}` does not go with `waypoints` (the grid and "
                           "the ends of a path through waypoints are its waypoints)")
    wp = doc["waypoints"]
    if not isinstance(wp, list) or len(wp) < 2:
        got = f"a list of {len(wp)}" if isinstance(wp, list) else _kind(wp)
        raise ProblemError(f"field `waypoints` must be a list of at least two waypoints, "
                           f"got {got}")
    rows = []
    for k, row in enumerate(wp):
        if _is_number(row):
            rows.append([_float(row, f"waypoints[{k}]")])
        elif isinstance(row, list) and row and all(_is_number(x) for x in row):
            rows.append([_float(x, f"waypoints[{k}][{j}]") for j, x in enumerate(row)])
        elif isinstance(row, list) and row:
            j = next(j for j, x in enumerate(row) if not _is_number(x))
            raise ProblemError(f"field `waypoints[{k}][{j}]` must be a number, got "
                               f"{_kind(row[j])} ({_short(row[j])})")
        else:
            raise ProblemError(f"field `waypoints[{k}]` must be a number or a list of "
                               f"numbers, got {_kind(row) if row != [] else 'an empty list'}")
    if len({len(r) for r in rows}) != 1:
        raise ProblemError("field `waypoints`: every waypoint must have the same number "
                           "of joints")
    arr = np.array(rows)
    kw = {"waypoints": arr if arr.shape[1] > 1 else arr[:, 0]}
    if doc.get("slack") is not None:
        if doc.get("time_weight") is not None:
            raise ProblemError("give either `slack` (the fastest motion, then the "
                               "smoothest within it) or `time_weight`, not both")
        if not _is_number(doc["slack"]) or not _float(doc["slack"], "slack") >= 0:
            raise ProblemError("field `slack` must be a number >= 0")
        kw["slack"] = _float(doc["slack"], "slack")
    for name in ("subdivisions", "smooth_subdivisions"):
        if doc.get(name) is not None:
            sub = doc[name]
            if isinstance(sub, bool) or not isinstance(sub, int) or not 1 <= sub <= 64:
                raise ProblemError(f"field `{name}` must be a whole number from 1 to 64, "
                                   f"got {_short(sub)}")
            kw[name] = sub
    if "equal_intervals" in doc:
        if doc.get("time_weight") is None:
            raise ProblemError("field `equal_intervals` is for `time_weight` (time_optimal's "
                               "intervals between two waypoints are always equal)")
        if not isinstance(doc["equal_intervals"], bool):
            raise ProblemError("field `equal_intervals` must be true or false, got "
                               f"{_short(doc['equal_intervals'])}")
        kw["equal_intervals"] = doc["equal_intervals"]
    if "smooth_subdivisions" in kw:
        if doc.get("time_weight") is not None:
            raise ProblemError("field `smooth_subdivisions` is for the smoothing within "
                               "`slack`, not for `time_weight`")
        if not kw.get("slack"):
            raise ProblemError("field `smooth_subdivisions` is for the smoothing within "
                               "`slack`: give `slack` > 0")
        from .ocp.time_optimal import TimeOptimalProblem

        k = kw.get("subdivisions", TimeOptimalProblem.default_subdivisions)
        if kw["smooth_subdivisions"] % k:
            raise ProblemError(f"field `smooth_subdivisions` must be a multiple of "
                               f"`subdivisions` ({k}), got {kw['smooth_subdivisions']}")
    return kw


def read_problem(path) -> ProblemFile:
    """Read and check a problem file.

    Parameters
    ----------
    path : str or path-like
        A ``.json``, ``.yaml`` or ``.yml`` file.

    Returns
    -------
    ProblemFile

    Raises
    ------
    ProblemError
        The file cannot be read or planned; the message names the field.
    """
    doc = _read(path)
    _check_names(doc, PROBLEM_FIELDS, "")
    path_mode = "waypoints" in doc
    if path_mode:
        kw = _waypoints(doc)
        if doc.get("limits") is None and doc.get("time_weight") is None:
            raise ProblemError("missing field `limits`: a path through waypoints is timed "
                               "as fast as the limits allow (or give `time_weight`)")
    else:
        for name in ("slack", "subdivisions", "smooth_subdivisions", "equal_intervals"):
            if name in doc:
                raise ProblemError(f"field `{name}` needs `waypoints`")
        grid = _grid(doc)
        kw = {"q_start": _number_or_list(doc, "q_start", required=True, allow_null=False),
              "q_end": _number_or_list(doc, "q_end", required=True, allow_null=False)}
    for name in ("v_start", "v_end"):
        val = _number_or_list(doc, name)
        kw[name] = 0.0 if val is None else val
    for name in ("a_start", "a_end"):
        if not path_mode or name in doc:  # a path keeps the API's defaults when absent
            kw[name] = _number_or_list(doc, name)
    if doc.get("via") is not None:
        kw["via"] = _via(doc)
    if doc.get("limits") is not None:
        kw["limits"] = _limits(doc)
    if doc.get("weights") is not None:
        w = doc["weights"]
        kw["weights"] = w if w == "inertia" else _number_or_list(doc, "weights")
    if doc.get("time_weight") is not None:
        if not _is_number(doc["time_weight"]):
            raise ProblemError("field `time_weight` must be a number")
        kw["time_weight"] = _float(doc["time_weight"], "time_weight")
    solver = doc.get("solver")
    solver = "ipopt" if solver is None else solver
    if not isinstance(solver, str):
        raise ProblemError(f"field `solver` must be a string, got {_kind(solver)}")
    options = _options(doc["solver_options"]) if doc.get("solver_options") is not None else {}
    robot = _robot(doc, path) if doc.get("robot") is not None else None
    if robot is not None:
        kw["robot"] = robot
    n_dof = _n_dof(kw, robot)
    names = _joints(doc, robot, n_dof) if doc.get("joints") is not None else (
        model_joint_names(robot) if robot is not None else None)
    if path_mode:
        if solver.lower() != "ipopt":
            raise ProblemError(f"field `solver`: a path through waypoints is timed by "
                               f"ipopt, got {solver!r}")
        _check_grid_memory(("waypoints", waypoint_nodes(kw)), n_dof, True)
        return ProblemFile(Path(path), kw, solver, options, names, n_dof)
    _check_grid_memory(grid, n_dof, needs_nlp(kw, options))
    times = grid[1] if grid[0] == "times" else np.linspace(0.0, grid[1],
                                                           int(round(grid[3])) + 1)
    kw = {"times": times, **kw}
    return ProblemFile(Path(path), kw, solver, options, names, n_dof)


def load_problem(path):
    """Read and validate a problem file. Returns ``(kwargs, solver)`` where ``kwargs``
    are keyword arguments of :class:`jerkocp.JerkProblem` (``robot`` loaded).

    :func:`read_problem` returns the rest too (``solver_options``, joint names).
    """
    pf = read_problem(path)
    return pf.kwargs, pf.solver


def solve_problem(kwargs, solver="ipopt", solver_options=None):
    """Plan a loaded problem: the closed form when nothing needs the NLP (see
    :func:`needs_nlp`), else :class:`jerkocp.JerkProblem` solved by ``solver`` with
    ``solver_options``. Returns ``(trajectory, solution or None)``."""
    from ._closed_form import minimize_jerk

    kw = dict(kwargs)
    if not needs_nlp(kw, solver_options):
        traj = minimize_jerk(kw.pop("times"), kw.pop("q_start"), kw.pop("q_end"),
                             kw.pop("v_start", 0.0), kw.pop("v_end", 0.0),
                             kw.pop("a_start", None), kw.pop("a_end", None),
                             via=kw.pop("via", None))
        return traj, None
    prob = build_problem(kw)
    options = dict(solver_options or {})
    sol = prob.solve(**options) if "waypoints" in kw else prob.solve(solver=solver, **options)
    return sol.trajectory, sol


def waypoint_nodes(kwargs):
    """The node count of a loaded path through waypoints: its ``subdivisions``, else
    the default of the class that will solve it."""
    from .ocp.time_optimal import TimeOptimalProblem
    from .ocp.time_problem import TimeJerkProblem

    cls = TimeJerkProblem if kwargs.get("time_weight") is not None else TimeOptimalProblem
    k = kwargs.get("subdivisions", cls.default_subdivisions)
    k = max(k, kwargs.get("smooth_subdivisions") or k)  # the larger of the two solves
    return (len(kwargs["waypoints"]) - 1) * k + 1


def build_problem(kwargs):
    """The problem object of loaded ``kwargs`` that need a solver: a
    :class:`jerkocp.JerkProblem`, or for a path through waypoints a
    :class:`jerkocp.TimeOptimalProblem` (``time_weight`` absent) or
    :class:`jerkocp.TimeJerkProblem`."""
    from .ocp.problem import JerkProblem
    from .ocp.time_optimal import TimeOptimalProblem
    from .ocp.time_problem import TimeJerkProblem

    kw = dict(kwargs)
    if "waypoints" in kw:
        wp = kw.pop("waypoints")
        ends = {k: kw.pop(k) for k in ("v_start", "v_end", "a_start", "a_end") if k in kw}
        if kw.get("time_weight") is not None:
            return TimeJerkProblem(wp, time_weight=kw.pop("time_weight"), **ends, **kw)
        kw.pop("time_weight", None)
        return TimeOptimalProblem(wp, **ends, **kw)
    times, q0, q1 = kw.pop("times"), kw.pop("q_start"), kw.pop("q_end")
    v0, v1 = kw.pop("v_start", 0.0), kw.pop("v_end", 0.0)
    return JerkProblem(times, q0, q1, v0, v1, **kw)
