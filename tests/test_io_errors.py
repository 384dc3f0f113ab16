"""Bad calls of :mod:`jerkocp.io`: the named exception (``ValueError``/``TypeError`` with
the argument's name in backticks, or ``ProblemError``), a one-line message, no file
created or changed, all within 10 s."""

from __future__ import annotations

import math
import re
import time

import numpy as np
import pytest

import jerkocp as jk
from jerkocp import io
from test_cli_errors import snapshot

TRAJ = jk.minimize_jerk(np.linspace(0.0, 2.0, 21), [0.0, 1.0], [1.0, -1.0])
POINT = {"positions": [0.0, 1.0], "velocities": [0.0, 0.0], "accelerations": [0.0, 0.0],
         "time_from_start": {"sec": 0, "nanosec": 0}}


def msg(**point):
    return {"joint_names": ["a", "b"], "points": [POINT, {**POINT, **point}]}


def problem(text, name="p.yaml"):
    """A call that writes ``text`` to ``d/name`` first (before the snapshot)."""
    return ("file", name, text)


# (id, call(d) or problem(...), exception, message regex)
CASES = [
    ("sample-rate-word", lambda d: io.sample(TRAJ, "fast"), TypeError,
     r"^`rate` must be a number of samples per second, got str\.$"),
    ("sample-rate-bool", lambda d: io.sample(TRAJ, True), TypeError, r"^`rate` must be a number"),
    ("sample-rate-none", lambda d: io.sample(TRAJ, None), TypeError, r"got NoneType\.$"),
    ("sample-rate-zero", lambda d: io.sample(TRAJ, 0.0), ValueError,
     r"^`rate` must be a positive finite number of samples per second, got 0\.0\.$"),
    ("sample-rate-negative", lambda d: io.sample(TRAJ, -1), ValueError, r"got -1\.0\.$"),
    ("sample-rate-inf", lambda d: io.sample(TRAJ, math.inf), ValueError, r"got inf\.$"),
    ("sample-rate-nan", lambda d: io.sample(TRAJ, math.nan), ValueError, r"got nan\.$"),
    ("sample-rate-1e9", lambda d: io.sample(TRAJ, 1e9), ValueError,
     r"^`rate` 1e\+09 Hz over 2 s gives 2000000001 samples of 9 values, which would need "
     r"about 671 GiB; the memory budget is 1 GiB \(set JERKOCP_MAX_MEMORY to change it\)\.$"),
    ("sample-rate-1e308", lambda d: io.sample(TRAJ, 1e308), ValueError,
     r"^`rate` 1e\+308 Hz over 2 s gives inf samples"),
    ("sample-not-a-trajectory", lambda d: io.sample(5, 10), TypeError,
     r"^`traj` must be a trajectory \(a ClampedCubicSpline\) or a Solution, got int\.$"),
    ("check-samples", lambda d: io.check_samples(2.0, 1e9, 9, "csv", "--rate"), ValueError,
     r"^`--rate` 1e\+09 Hz over 2 s gives 2000000001 samples of 9 values as CSV"),
    ("csv-rate-1e9", lambda d: io.to_csv(TRAJ, d / "o.csv", 1e9), ValueError,
     r"^`rate` 1e\+09 Hz .* as CSV, which would need about 805 GiB"),
    ("csv-path-int", lambda d: io.to_csv(TRAJ, 123, 10), TypeError,
     r"^`path` must be a file path or a text file, got int\.$"),
    ("csv-path-empty", lambda d: io.to_csv(TRAJ, "", 10), ValueError,
     r"^`path` must not be empty\.$"),
    ("csv-names-count", lambda d: io.to_csv(TRAJ, d / "o.csv", 10, ["a"]), ValueError,
     r"^`joint_names` has 1 names for 2 joints\.$"),
    ("csv-names-a-string", lambda d: io.to_csv(TRAJ, d / "o.csv", 10, "ab"), TypeError,
     r"^`joint_names` must be a list of strings, got str\.$"),
    ("csv-names-twice", lambda d: io.to_csv(TRAJ, d / "o.csv", 10, ["a", "a"]), ValueError,
     r"^`joint_names` names 'a' twice\.$"),
    ("csv-names-not-strings", lambda d: io.to_csv(TRAJ, d / "o.csv", 10, ["a", 3]), TypeError,
     r"^`joint_names\[1\]` must be a string, got int\.$"),
    ("csv-names-newline", lambda d: io.to_csv(TRAJ, d / "o.csv", 10, ["a", "b\nc"]),
     ValueError, r"^`joint_names\[1\]` must be a non-empty name without control characters"),
    ("csv-names-empty", lambda d: io.to_csv(TRAJ, d / "o.csv", 10, ["a", ""]), ValueError,
     r"^`joint_names\[1\]` must be a non-empty name"),
    ("json-names-count", lambda d: io.to_json(TRAJ, d / "o.json", 10, ["only"]), ValueError,
     r"^`joint_names` has 1 names for 2 joints\.$"),
    ("json-extra-replaces-samples", lambda d: io.to_json(TRAJ, d / "o.json", 10,
                                                         extra={"t": 1}),
     ValueError, r"^`extra` must not replace the samples' field 't'\.$"),
    ("json-extra-not-json", lambda d: io.to_json(TRAJ, d / "o.json", 10,
                                                 extra={"x": object()}),
     TypeError, r"^`extra\['x'\]` must hold JSON values: Object of type object is not JSON "),
    ("json-extra-nan", lambda d: io.to_json(TRAJ, d / "o.json", 10, extra={"x": math.nan}),
     TypeError, r"^`extra\['x'\]` must hold JSON values: Out of range float values"),
    ("json-extra-a-list", lambda d: io.to_json(TRAJ, d / "o.json", 10, extra=[1]), TypeError,
     r"^`extra` must be a mapping, got list\.$"),
    ("json-extra-key", lambda d: io.to_json(TRAJ, d / "o.json", 10, extra={1: 2}), TypeError,
     r"^`extra` must have string keys, got 1\.$"),
    ("json-rate-word", lambda d: io.to_json(TRAJ, d / "o.json", "fast"), TypeError,
     r"^`rate` must be a number"),
    ("message-names-count", lambda d: io.to_joint_trajectory(TRAJ, 10, ["a"]), ValueError,
     r"^`joint_names` has 1 names for 2 joints\.$"),
    ("message-rate-1e9", lambda d: io.to_joint_trajectory(TRAJ, 1e9), ValueError,
     r"^`rate` 1e\+09 Hz over 2 s gives 2000000001 samples of 9 values as a message"),
    ("message-not-a-trajectory", lambda d: io.to_joint_trajectory("x", 10), TypeError,
     r"^`traj` must be a trajectory"),
    ("from-message-empty", lambda d: io.from_joint_trajectory({}), ValueError,
     r"^`msg` has no `joint_names`\.$"),
    ("from-message-a-list", lambda d: io.from_joint_trajectory([]), TypeError,
     r"^`msg` must be a mapping, got list\.$"),
    ("from-message-no-points", lambda d: io.from_joint_trajectory({"joint_names": ["a"]}),
     ValueError, r"^`msg` has no `points`\.$"),
    ("from-message-points-empty",
     lambda d: io.from_joint_trajectory({"joint_names": ["a"], "points": []}), ValueError,
     r"^`msg.points` must be a non-empty list of points\.$"),
    ("from-message-names-a-string",
     lambda d: io.from_joint_trajectory({"joint_names": "ab", "points": [POINT]}), TypeError,
     r"^`msg.joint_names` must be a list of strings, got str\.$"),
    ("from-message-positions-count",
     lambda d: io.from_joint_trajectory(msg(positions=[1.0])), ValueError,
     r"^`msg.points\[1\].positions` has 1 values for 2 joints\.$"),
    ("from-message-positions-words",
     lambda d: io.from_joint_trajectory(msg(positions=["a", "b"])), TypeError,
     r"^`msg.points\[1\].positions` must be a list of numbers\.$"),
    ("from-message-no-velocities",
     lambda d: io.from_joint_trajectory(msg(velocities=None)), TypeError,
     r"^`msg.points\[1\].velocities` must be a list of numbers\.$"),
    ("from-message-no-time",
     lambda d: io.from_joint_trajectory({"joint_names": ["a", "b"],
                                         "points": [{"positions": [0, 0]}]}), ValueError,
     r"^`msg.points\[0\]` has no `time_from_start`\.$"),
    ("from-message-nanosec",
     lambda d: io.from_joint_trajectory(msg(time_from_start={"sec": 0,
                                                             "nanosec": 10**9})),
     ValueError, r"^`msg.points\[1\].time_from_start.nanosec` must be in \[0, 10\^9\), got "),
    ("from-message-sec-float",
     lambda d: io.from_joint_trajectory(msg(time_from_start={"sec": 0.5, "nanosec": 0})),
     TypeError, r"^`msg.points\[1\].time_from_start.sec` must be an integer\.$"),
    ("write-atomic-text", lambda d: io.write_atomic(d / "x.txt", 123), TypeError,
     r"^`text` must be a string, got int\.$"),
    ("write-atomic-path", lambda d: io.write_atomic(None, "x"), TypeError,
     r"^`path` must be a file path or a text file, got NoneType\.$"),
    ("read-csv-not-ours", problem("a,b\n1,2\n", "x.csv"), ValueError,
     r"^`path` .*x.csv is not a jerkocp CSV: it must start with the column `t`"),
    ("read-csv-bad-column", problem("t,q_1,v_1,a_1,jerk_1\n0,0,0,0,0\n", "x.csv"), ValueError,
     r"^`path` .*x.csv: column 5 is 'jerk_1', expected 'j_1'\.$"),
    ("read-csv-no-rows", problem("t,q_1,v_1,a_1,j_1\n", "x.csv"), ValueError,
     r"^`path` .*x.csv has no rows of 5 values\.$"),
    ("read-json-not-json", problem("{", "x.json"), ValueError,
     r"^`path` .*x.json is not valid JSON: Expecting property name"),
    ("read-json-no-positions", problem('{"joint_names": ["a"], "t": [0]}', "x.json"),
     ValueError, r"^`path` .*x.json has no field `positions`\.$"),
    ("read-json-bad-shape", problem('{"joint_names": ["a"], "t": [0, 1], "positions": [[0]],'
                                    ' "velocities": [], "accelerations": [], "jerks": []}',
                                    "x.json"),
     ValueError, r"^`path` .*x.json: field `positions` must be numbers of shape \(2, 1\)\.$"),
    ("problem-duration-inf", problem("duration: .inf\nstep: 0.1\nq_start: 0\nq_end: 1\n"),
     io.ProblemError, r"^field `duration` must be finite, got inf$"),
    ("problem-400-digits", problem(f"duration: {'9' * 400}\nstep: 1\nq_start: 0\nq_end: 1\n"),
     io.ProblemError, r"^field `duration` is too large for a floating-point number \(an "
                      r"integer of about 400 digits\)$"),
    ("problem-nodes", problem("duration: 1e6\nstep: 1e-6\nq_start: 0\nq_end: 1\n"),
     io.ProblemError, r"^fields `duration` 1e\+06 s and `step` 1e-06 s give 1000000000001 "
                      r"nodes of 1 joint"),
    ("problem-yes-is-a-string", problem("times: [0, 1]\nq_start: yes\nq_end: 1\n"),
     io.ProblemError, r"^field `q_start` must be a number or a list of numbers, got a "
                      r"string$"),
    ("problem-duplicate", problem("times: [0, 1]\nq_start: 0\nq_end: 1\nq_start: 2\n"),
     io.ProblemError, r"^the problem file is not valid YAML: found the key `q_start` twice"),
    ("problem-solver-options", problem("times: [0, 1]\nq_start: 0\nq_end: 1\n"
                                       "solver_options: [1]\n"),
     io.ProblemError, r"^field `solver_options` must be a mapping of option names"),
    ("problem-joints", problem("times: [0, 1]\nq_start: [0, 0]\nq_end: 1\njoints: [a]\n"),
     io.ProblemError, r"^field `joints` has 1 names for 2 joints$"),
]


def _call(case, d):
    _, call, _, _ = case
    if isinstance(call, tuple):
        path = d / call[1]
        return (lambda: io.read_problem(path)) if call[1].startswith("p.") else (
            lambda: (io.read_csv if path.suffix == ".csv" else io.read_json)(path))
    return lambda: call(d)


def _setup(case, d):
    if isinstance(case[1], tuple):
        (d / case[1][1]).write_text(case[1][2])


def test_the_table_is_large_and_its_ids_unique():
    assert len(CASES) >= 30
    assert len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_library_call(tmp_path, case, monkeypatch):
    monkeypatch.delenv("JERKOCP_MAX_MEMORY", raising=False)
    _setup(case, tmp_path)
    before = snapshot(tmp_path)
    t0 = time.perf_counter()
    with pytest.raises(case[2]) as info:
        _call(case, tmp_path)()
    elapsed = time.perf_counter() - t0
    text = str(info.value)
    assert "\n" not in text
    assert re.search(case[3], text), text
    assert re.search(r"`[^`]+`", text), "the message names no argument or field"
    assert snapshot(tmp_path) == before
    assert elapsed < 10


def test_a_bad_memory_budget_is_named(tmp_path, monkeypatch):
    monkeypatch.setenv("JERKOCP_MAX_MEMORY", "plenty")
    with pytest.raises(ValueError, match=r"^`JERKOCP_MAX_MEMORY` must be a size such as "
                                         r"512M or 4G, got 'plenty'\.$"):
        io.sample(TRAJ, 10.0)
    monkeypatch.setenv("JERKOCP_MAX_MEMORY", "1K")
    with pytest.raises(ValueError, match=r"which would need about 9.28 KiB; the memory "
                                         r"budget is 1 KiB"):
        io.to_csv(TRAJ, tmp_path / "o.csv", 10.0)
    assert list(tmp_path.iterdir()) == []
