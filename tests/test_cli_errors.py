"""Bad invocations of ``jerkocp``: exit status 2, exactly one line on stderr naming the
option or field, no traceback, nothing on stdout, no file created or changed, and all
within 10 s.

Every case runs in-process through ``jerkocp.cli.main`` (fast, one after another: the
command redirects file descriptors and catches warnings, which are process-wide); the
cases marked ``sub`` also run as real subprocesses, in parallel, as a user would run
them (``python -m jerkocp.cli``); ``-m slow`` runs every case as a subprocess.
"""

from __future__ import annotations

import contextlib
import hashlib
import io as _io
import os
import re
import stat
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from jerkocp import cli

SRC = str(Path(__file__).resolve().parent.parent / "src")
ENV = dict(os.environ, MPLBACKEND="Agg",
           PYTHONPATH=os.pathsep.join([SRC] + ([os.environ["PYTHONPATH"]]
                                               if os.environ.get("PYTHONPATH") else [])))
ENV.pop("JERKOCP_MAX_MEMORY", None)

GOOD = """duration: 2.0
step: 0.05
q_start: [0.0, 0.2]
q_end: [1.0, -0.4]
limits: {max_velocity: 1.5, max_acceleration: 4.0}
"""
FREE = "times: [0, 1, 2]\nq_start: 0\nq_end: 1\n"
UR5 = ("times: [0, 1, 2]\nq_start: [0, 0, 0, 0, 0, 0]\nq_end: [1, 1, 1, 1, 1, 1]\n"
       "robot: ur5\n")
UR5_NAMES = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
             "wrist_2_joint", "wrist_3_joint"]
DIR, FIFO = object(), object()


@dataclass(frozen=True)
class Link:
    target: str


@dataclass(frozen=True)
class Case:
    id: str
    argv: tuple
    match: str
    files: dict = field(default_factory=lambda: {"p.yaml": GOOD})
    env: dict = field(default_factory=dict)
    sub: bool = False


def plan(*args, problem="p.yaml", out="o.csv"):
    """``plan {d}/problem --out {d}/out *args`` (None drops a part)."""
    argv = ["plan"]
    if problem is not None:
        argv.append(f"{{d}}/{problem}")
    if out is not None:
        argv += ["--out", out if out.startswith("/") else f"{{d}}/{out}"]
    return tuple(argv) + args


def prob(text, name="p.yaml", **more):
    return {name: text, **more}


def names(seq):
    return "[" + ", ".join(seq) + "]"


CASES = [
    # --- the command line ------------------------------------------------------------
    Case("no-command", (), r"^jerkocp: error: missing `COMMAND` \(see `jerkocp --help`\)$",
         sub=True),
    Case("bad-command", ("plna",), r"^jerkocp: error: `COMMAND`: invalid choice: 'plna'"),
    Case("no-out", plan(out=None), r"^jerkocp plan: error: missing `--out`"),
    Case("no-problem", plan(problem=None), r"^jerkocp plan: error: missing `problem`"),
    Case("unknown-option", plan("--fast"),
         r"^jerkocp: error: unrecognized arguments: `--fast` \(see `jerkocp --help`\)$"),
    Case("extra-argument", plan("--rate", "10", "20"), r"unrecognized arguments: `20` \(see"),
    Case("rate-without-value", plan("--rate"), r"`--rate`: expected one argument"),
    Case("rate-word", plan("--rate", "fast"),
         r"`--rate` must be a number of samples per second, got 'fast'$"),
    Case("rate-hex", plan("--rate", "0x10"), r"`--rate` must be a number of samples"),
    Case("rate-inf", plan("--rate", "inf"),
         r"`--rate` must be a positive finite number of samples per second, got 'inf'$",
         sub=True),
    Case("rate-minus-inf", plan("--rate=-inf"), r"`--rate` must be a positive finite .*'-inf'"),
    Case("rate-nan", plan("--rate", "nan"), r"`--rate` must be a positive finite .*'nan'"),
    Case("rate-zero", plan("--rate", "0"), r"`--rate` must be a positive finite .*'0'"),
    Case("rate-negative", plan("--rate", "-5"), r"`--rate` must be a positive finite .*'-5'"),
    Case("rate-underflow", plan("--rate", "1e-400"), r"`--rate` must be a positive finite"),
    Case("rate-1e8-csv", plan("--rate", "1e8"),
         r"`--rate` 1e\+08 Hz over 2 s gives 200000001 samples of 9 values as CSV, which "
         r"would need about 80.5 GiB; the memory budget is 1 GiB \(set JERKOCP_MAX_MEMORY "
         r"to change it\)\.$", sub=True),
    Case("rate-1e8-json", plan("--rate", "1e8", out="o.json"),
         r"`--rate` 1e\+08 Hz over 2 s gives 200000001 samples of 9 values as JSON"),
    Case("rate-huge", plan("--rate", "1e308"), r"`--rate` 1e\+308 Hz over 2 s gives inf "
                                               r"samples .* unbounded amount of memory"),
    Case("out-txt", plan(out="o.txt"), r"`--out` must end in .csv or .json, not '.txt'$"),
    Case("out-no-suffix", plan(out="o"), r"`--out` must end in .csv or .json, not 'nothing'"),
    Case("out-empty", ("plan", "{d}/p.yaml", "--out", ""), r"`--out` must end in .csv or "),
    Case("plot-jpg", plan("--plot", "{d}/p.jpg"),
         r"`--plot` must end in .png, .svg or .pdf, not '.jpg'$"),
    Case("max-time-zero", plan("--max-time", "0"),
         r"`--max-time` must be a positive finite number of seconds, got '0'$"),
    Case("max-time-negative", plan("--max-time", "-1"), r"`--max-time` must be a positive"),
    Case("max-time-inf", plan("--max-time", "inf"), r"`--max-time` must be a positive"),
    Case("max-time-word", plan("--max-time", "soon"),
         r"`--max-time` must be a number of seconds, got 'soon'$"),
    Case("max-time-qp-solver", plan("--max-time", "5"),
         r"`--max-time` needs the solver ipopt; .*p.yaml asks for `solver` 'osqp'$",
         prob(GOOD + "solver: osqp\n")),
    Case("budget-word", plan(), r"`JERKOCP_MAX_MEMORY` must be a size such as 512M or 4G, "
                                r"got 'lots'", env={"JERKOCP_MAX_MEMORY": "lots"}),
    Case("budget-tiny", plan(), r"p.yaml: the problem file has \d+ bytes of YAML, which "
                                r"would need about [\d.]+ KiB; the memory budget is 1 KiB",
         env={"JERKOCP_MAX_MEMORY": "1K"}),
    # --- where the output goes -------------------------------------------------------
    Case("out-under-a-file", plan(out="f/o.csv"),
         r"`--out`: cannot write .*/f/o.csv: Not a directory$", prob(GOOD, f="x"), sub=True),
    Case("out-deep-under-a-file", plan(out="f/a/b/o.csv"),
         r"`--out`: cannot write .*/f/a/b/o.csv: Not a directory$", prob(GOOD, f="x")),
    Case("out-in-proc", plan(out="/proc/jerkocp-test/o.csv"),
         r"`--out`: cannot write /proc/jerkocp-test/o.csv: "),
    Case("out-is-a-folder", plan(), r"`--out`: cannot write .*/o.csv: Is a directory$",
         prob(GOOD, **{"o.csv": DIR})),
    Case("out-symlink-loop", plan(), r"`--out`: cannot write .*/o.csv: Too many levels of "
                                     r"symbolic links$", prob(GOOD, **{"o.csv": Link("o.csv")})),
    Case("out-is-a-fifo", plan(), r"`--out`: cannot write .*/o.csv: not a regular file$",
         prob(GOOD, **{"o.csv": FIFO})),
    Case("plot-under-a-file", plan("--plot", "{d}/f/p.png", out="new/o.csv"),
         r"`--plot`: cannot write .*/f/p.png: Not a directory$", prob(GOOD, f="x"),
         sub=True),
    Case("plot-is-a-folder", plan("--plot", "{d}/p.png"),
         r"`--plot`: cannot write .*/p.png: Is a directory$", prob(GOOD, **{"p.png": DIR})),
    Case("plot-is-the-out-file", plan("--plot", "{d}/p.png"),
         r"`--plot`: cannot write .*/p.png: the same file as --out$",
         prob(GOOD, **{"p.png": Link("o.csv")})),
    Case("plot-too-many-points", plan("--plot", "{d}/p.png"),
         r"`--plot` of 1000001 nodes in 4 panels draws 80000004 points, which would need "
         r"about 4.77 GiB", prob("duration: 1000\nstep: 1e-3\nq_start: 0\nq_end: 1\n")),
    Case("existing-out-kept-when-the-solver-fails", plan(), "Maximum_Iterations_Exceeded",
         prob(GOOD + "solver_options: {max_iter: 1}\n", **{"o.csv": "old\n"})),
    # --- the problem file ------------------------------------------------------------
    Case("missing-file", plan(problem="missing.yaml"),
         r"missing.yaml: cannot read the problem file: No such file or directory$"),
    Case("txt-suffix", plan(problem="p.txt"),
         r"the problem file must end in .json, .yaml or .yml, not '.txt'$", prob(GOOD, "p.txt")),
    Case("problem-is-a-folder", plan(problem="d.yaml"),
         r"cannot read the problem file: Is a directory$", prob(GOOD, **{"d.yaml": DIR})),
    Case("yaml-syntax", plan(),
         r"the problem file is not valid YAML: did not find expected ',' or ']' "
         r"\(line 2, column 1\)$", prob("times: [0, 1\n")),
    Case("json-syntax", plan(problem="p.json"),
         r"the problem file is not valid JSON: Expecting property name", prob("{", "p.json")),
    Case("not-utf8", plan(), r"the problem file is not UTF-8 text \(byte 23\)$",
         prob(b"times: [0, 1]\nq_start: \xff\n"), sub=True),
    Case("top-level-list", plan(), r"the problem file must hold a mapping of fields$",
         prob("[1, 2]\n")),
    Case("empty-file", plan(), r"the problem file must hold a mapping of fields$", prob("")),
    Case("yaml-duplicate-key", plan(),
         r"not valid YAML: found the key `q_end` twice \(line 4, column 1\)$",
         prob(FREE + "q_end: 2\n")),
    Case("json-duplicate-key", plan(problem="p.json"),
         r"not valid JSON: found the key `q_end` twice$",
         prob('{"times": [0, 1], "q_start": 0, "q_end": 1, "q_end": 2}', "p.json")),
    Case("unknown-field", plan(), r"unknown field `q_edn` \(did you mean `q_end`\?\)$",
         prob(FREE + "q_edn: 2\n")),
    Case("non-string-field", plan(), r"field names must be strings, got 1$",
         prob(FREE + "1: 2\n")),
    Case("missing-times", plan(), r"missing field `times` \(or `duration` and `step`\)$",
         prob("q_start: 0\nq_end: 1\n")),
    Case("times-and-duration", plan(), r"give either `times` or `duration` and `step`",
         prob(FREE + "duration: 2\n")),
    Case("duration-without-step", plan(), r"missing field `step` \(with `duration`\)$",
         prob("duration: 2\nq_start: 0\nq_end: 1\n")),
    Case("duration-inf-yaml", plan(), r"p.yaml: field `duration` must be finite, got inf$",
         prob("duration: .inf\nstep: 0.1\nq_start: 0\nq_end: 1\n"), sub=True),
    Case("duration-infinity-json", plan(problem="p.json"),
         r"field `duration` must be finite, got inf$",
         prob('{"duration": Infinity, "step": 0.1, "q_start": 0, "q_end": 1}', "p.json")),
    Case("duration-1e999-json", plan(problem="p.json"), r"field `duration` must be finite",
         prob('{"duration": 1e999, "step": 0.1, "q_start": 0, "q_end": 1}', "p.json")),
    Case("duration-300-digits", plan(),
         r"fields `duration` 1e\+300 s and `step` 1 s give 1e\+300 nodes of 1 joint, which "
         r"would need about 8.53e\+286 PiB", prob(f"duration: {'9' * 300}\nstep: 1\n"
                                                 "q_start: 0\nq_end: 1\n")),
    Case("duration-400-digits", plan(),
         r"field `duration` is too large for a floating-point number \(an integer of "
         r"about 400 digits\)$", prob(f"duration: {'9' * 400}\nstep: 1\nq_start: 0\n"
                                      "q_end: 1\n")),
    Case("q-start-300-digits-json", plan(problem="p.json"),
         r"field `q_start\[1\]` is too large for a floating-point number",
         prob('{"times": [0, 1], "q_start": [0, ' + "1" * 400 + '], "q_end": [1, 1]}',
              "p.json")),
    Case("duration-nan", plan(), r"field `duration` must be a number, not NaN$",
         prob("duration: .nan\nstep: 0.1\nq_start: 0\nq_end: 1\n")),
    Case("step-zero", plan(), r"field `step` must be a positive number, got 0$",
         prob("duration: 2\nstep: 0\nq_start: 0\nq_end: 1\n")),
    Case("step-negative", plan(), r"field `step` must be a positive number, got -0.1$",
         prob("duration: 2\nstep: -1e-1\nq_start: 0\nq_end: 1\n")),
    Case("step-a-string", plan(), r"field `step` must be a positive number, got a string$",
         prob("duration: 2\nstep: fast\nq_start: 0\nq_end: 1\n")),
    Case("step-beyond-duration", plan(), r"field `step` 1e\+09 must not exceed `duration` 1$",
         prob("duration: 1\nstep: 1e9\nq_start: 0\nq_end: 1\n")),
    Case("step-not-a-divisor", plan(), r"field `duration` must be a whole number of `step`s$",
         prob("duration: 2\nstep: 0.3\nq_start: 0\nq_end: 1\n")),
    Case("nodes-beyond-the-budget", plan(),
         r"fields `duration` 1e\+06 s and `step` 1e-06 s give 1000000000001 nodes of 2 "
         r"joints, which would need about 175 TiB; the memory budget is 1 GiB",
         prob("duration: 1e6\nstep: 1e-6\nq_start: [0, 0]\nq_end: [1, 1]\n"), sub=True),
    Case("nodes-infinite", plan(), r"give inf nodes of 1 joint, which would need about an "
                                   r"unbounded amount of memory",
         prob("duration: 1e300\nstep: 1e-300\nq_start: 0\nq_end: 1\n")),
    Case("nodes-beyond-the-budget-for-the-nlp", plan(),
         r"give 100001 nodes of 2 joints for the NLP \(limits, robot, weights, time_weight "
         r"or solver_options\), which would need about 12.2 GiB",
         prob("duration: 100\nstep: 1e-3\nq_start: [0, 0]\nq_end: [1, 1]\n"
              "limits: {max_velocity: 1}\n")),
    Case("times-decreasing", plan(), r"`times` must be strictly increasing",
         prob("times: [0, 2, 1]\nq_start: 0\nq_end: 1\n")),
    Case("times-a-number", plan(), r"field `times` must be a list of numbers, got int$",
         prob("times: 5\nq_start: 0\nq_end: 1\n")),
    Case("times-infinite", plan(), r"field `times\[1\]` must be finite, got inf$",
         prob("times: [0, .inf]\nq_start: 0\nq_end: 1\n")),
    Case("q-start-a-word", plan(), r"field `q_start` must be a number or a list of numbers, "
                                   r"got a string$",
         prob("times: [0, 1]\nq_start: zero\nq_end: 1\n")),
    Case("q-start-yes", plan(), r"field `q_start` must be a number or a list of numbers, "
                                r"got a string$", prob("times: [0, 1]\nq_start: yes\nq_end: 1\n")),
    Case("q-end-a-boolean", plan(), r"field `q_end` must be a number .*got a boolean$",
         prob("times: [0, 1]\nq_start: 0\nq_end: true\n")),
    Case("q-end-empty", plan(), r"field `q_end` must be a number .*got an empty list$",
         prob("times: [0, 1]\nq_start: 0\nq_end: []\n")),
    Case("q-end-joint-count", plan(), r"`q_end` has 3 joints but `q_start` has 2",
         prob("times: [0, 1, 2]\nq_start: [0, 0]\nq_end: [1, 1, 1]\n")),
    Case("v-start-nan", plan(), r"field `v_start\[0\]` must be a number, not NaN$",
         prob(FREE + "v_start: [.nan]\n")),
    Case("via-a-number", plan(), r"field `via` must be a list of \[time, position\] pairs$",
         prob(FREE + "via: 3\n")),
    Case("via-short", plan(), r"field `via\[0\]` must be \[time, position\]$",
         prob(FREE + "via: [[0.5]]\n")),
    Case("via-unknown-key", plan(), r"unknown field `via\[0\].postion` \(did you mean "
                                    r"`position`\?\)$",
         prob(FREE + "via: [{time: 1, postion: 2}]\n")),
    Case("via-position-a-word", plan(), r"field `via\[0\].position` must be a number or a "
                                        r"list of numbers, got a string$",
         prob(FREE + "via: [[1, up]]\n")),
    Case("limits-a-number", plan(), r"field `limits` must be a mapping, got int$",
         prob(FREE + "limits: 3\n")),
    Case("limits-unknown", plan(), r"unknown field `limits.max_vel` \(did you mean "
                                   r"`max_velocity`\?\)$", prob(FREE + "limits: {max_vel: 1}\n")),
    Case("limits-negative", plan(), r"field `limits`: `max_velocity` must be positive",
         prob(FREE + "limits: {max_velocity: -1}\n")),
    Case("limits-a-word", plan(), r"field `limits.max_velocity` must be a number or a list "
                                  r"of numbers, got a string$",
         prob(FREE + "limits: {max_velocity: fast}\n")),
    Case("limits-below-the-average-speed", plan(), r"`max_velocity` 0.1 .*below the average "
                                                   r"speed",
         prob(FREE + "limits: {max_velocity: 0.1}\n")),
    Case("limits-infeasible", plan(),
         r"no plan: the limits need at least 3.618\d* s \(the grid spans 2 s\)",
         prob("times: [0, 0.5, 1, 1.5, 2]\nq_start: 0.2\nq_end: 0.8\n"
              "limits: {max_velocity: 0.31, max_acceleration: 0.2}\n")),
    # --- paths through waypoints ------------------------------------------------------
    Case("waypoints-ragged", plan(), r"field `waypoints`: every waypoint must have the same",
         prob("waypoints: [[0, 0], [1]]\nlimits: {max_velocity: 1}\n")),
    Case("waypoints-with-times", plan(), r"field `times` does not go with `waypoints`",
         prob("waypoints: [0, 1]\ntimes: [0, 1]\nlimits: {max_velocity: 1}\n")),
    Case("waypoints-without-limits", plan(), r"missing field `limits`: a path through",
         prob("waypoints: [0, 1]\n")),
    Case("waypoints-negative-slack", plan(), r"field `slack` must be a number >= 0$",
         prob("waypoints: [0, 1]\nlimits: {max_velocity: 1}\nslack: -1\n")),
    Case("waypoints-slack-and-time-weight", plan(), r"either `slack` .* or `time_weight`",
         prob("waypoints: [0, 1]\nlimits: {max_velocity: 1}\nslack: 0.1\n"
              "time_weight: 1\n")),
    Case("waypoints-zero-subdivisions", plan(), r"field `subdivisions` must be a whole "
                                                r"number from 1 to 64, got 0$",
         prob("waypoints: [0, 1]\nlimits: {max_velocity: 1}\nsubdivisions: 0\n")),
    Case("slack-without-waypoints", plan(), r"field `slack` needs `waypoints`$",
         prob(FREE + "slack: 0.1\n")),
    Case("smooth-subdivisions-not-a-multiple", plan(), r"field `smooth_subdivisions` must "
                                                       r"be a multiple of `subdivisions` "
                                                       r"\(4\), got 6$",
         prob("waypoints: [0, 1]\nlimits: {max_velocity: 1}\nslack: 0.1\n"
              "smooth_subdivisions: 6\n")),
    Case("smooth-subdivisions-with-time-weight", plan(), r"field `smooth_subdivisions` is "
                                                         r"for the smoothing within `slack`",
         prob("waypoints: [0, 1]\ntime_weight: 1\nsmooth_subdivisions: 8\n")),
    Case("waypoints-a-word-entry", plan(), r"field `waypoints\[0\]\[1\]` must be a number, "
                                           r"got a string \('a'\)$",
         prob("waypoints: [[0.0, a], [0.5, 1]]\nlimits: {max_velocity: 1}\n")),
    Case("waypoints-just-one", plan(), r"field `waypoints` must be a list of at least two "
                                       r"waypoints, got a list of 1$",
         prob("waypoints: [[0.0, 0.0]]\nlimits: {max_velocity: 1}\n")),
    Case("equal-intervals-without-time-weight", plan(), r"field `equal_intervals` is for "
                                                        r"`time_weight`",
         prob("waypoints: [0, 1]\nlimits: {max_velocity: 1}\nequal_intervals: false\n")),
    Case("equal-intervals-not-a-bool", plan(), r"field `equal_intervals` must be true or "
                                               r"false, got 'no'$",
         prob("waypoints: [0, 1]\ntime_weight: 1\nequal_intervals: no\n")),
    Case("equal-intervals-without-waypoints", plan(),
         r"field `equal_intervals` needs `waypoints`$", prob(FREE + "equal_intervals: true\n")),
    Case("waypoints-names-and-a-longer-end-vector", plan(),
         r"`v_start` has 3 joints but `waypoints` has 2\.$",
         prob("waypoints: [[0, 0], [0.5, 0.3]]\nlimits: {max_velocity: 1}\n"
              "joints: [hip, knee]\nv_start: [0.1, 0.2, 0.3]\n")),
    Case("smooth-subdivisions-without-slack", plan(), r"field `smooth_subdivisions` is "
                                                      r"for the smoothing within `slack`: "
                                                      r"give `slack` > 0$",
         prob("waypoints: [0, 1]\nlimits: {max_velocity: 1}\nsmooth_subdivisions: 8\n")),
    Case("smooth-subdivisions-without-waypoints", plan(),
         r"field `smooth_subdivisions` needs `waypoints`$",
         prob(FREE + "smooth_subdivisions: 8\n")),
    Case("waypoints-qp-solver", plan(), r"field `solver`: a path through waypoints is timed "
                                        r"by ipopt, got 'highs'$",
         prob("waypoints: [0, 1]\nlimits: {max_velocity: 1}\nsolver: highs\n")),
    Case("waypoints-not-a-list", plan(), r"field `waypoints` must be a list of at least two",
         prob("waypoints: 3\nlimits: {max_velocity: 1}\n")),
    Case("waypoints-robot-joints", plan(), r"`robot` has 6 joints but `waypoints` has 2",
         prob("waypoints: [[0, 0], [0.5, 0.3]]\nrobot: ur5\nlimits: {max_velocity: 1}\n")),
    Case("robot-unknown", plan(), r"field `robot`: unknown robot .*kuka",
         prob(FREE + "robot: kuka\n")),
    Case("robot-a-number", plan(), r"field `robot` must be a robot name or a URDF path$",
         prob(FREE + "robot: 5\n")),
    Case("robot-missing-urdf", plan(), r"field `robot`: no URDF file at .*missing.urdf",
         prob(FREE + "robot: missing.urdf\n")),
    Case("robot-bad-urdf", plan(), r"field `robot`: .*bad.urdf: not a valid URDF",
         prob(FREE + "robot: bad.urdf\n", **{"bad.urdf": "<robot>\n"}), sub=True),
    Case("joints-out-of-order", plan(),
         r"field `joints` must follow the robot's joint order \(shoulder_pan_joint, .*\): "
         r"`joints\[2\]` is 'wrist_1_joint', the model's is 'elbow_joint'$",
         prob(UR5 + "joints: " + names(UR5_NAMES[:2] + UR5_NAMES[3:4] + UR5_NAMES[2:3]
                                       + UR5_NAMES[4:]) + "\n"), sub=True),
    Case("joints-misspelt", plan(), r"field `joints\[2\]` 'elbow_jiont' is not a joint of "
                                    r"the robot \(did you mean 'elbow_joint'\?\)",
         prob(UR5 + "joints: " + names(UR5_NAMES[:2] + ["elbow_jiont"] + UR5_NAMES[3:])
              + "\n")),
    Case("joints-one-missing", plan(), r"field `joints` must list all 6 joints of the robot; "
                                       r"missing: wrist_3_joint$",
         prob(UR5 + "joints: " + names(UR5_NAMES[:5]) + "\n")),
    Case("joints-twice", plan(), r"field `joints` names 'a' twice$",
         prob("times: [0, 1]\nq_start: [0, 0]\nq_end: [1, 1]\njoints: [a, a]\n")),
    Case("joints-a-number", plan(), r"field `joints` must be a list of joint names, got int$",
         prob(FREE + "joints: 3\n")),
    Case("joints-count", plan(), r"field `joints` has 3 names for 2 joints$",
         prob("times: [0, 1]\nq_start: [0, 0]\nq_end: [1, 1]\njoints: [a, b, c]\n")),
    Case("joints-control-character", plan(), r"field `joints\[0\]` must be a non-empty name "
                                             r"without control characters",
         prob(FREE + 'joints: ["a\\tb"]\n')),
    Case("solver-a-number", plan(), r"field `solver` must be a string, got int$",
         prob(GOOD + "solver: 5\n")),
    Case("solver-unknown", plan(), r"`solver` must be 'ipopt' or one of .*got 'nosuch'",
         prob(GOOD + "solver: nosuch\n")),
    Case("solver-options-a-number", plan(),
         r"field `solver_options` must be a mapping of option names to values, got int$",
         prob(GOOD + "solver_options: 3\n")),
    Case("solver-options-solver", plan(), r"field `solver_options.solver` is not an option: "
                                          r"give the solver in the field `solver`$",
         prob(GOOD + "solver_options: {solver: osqp}\n")),
    Case("solver-options-a-list", plan(), r"field `solver_options.max_iter` must be a number, "
                                          r"a string, a boolean or a mapping, got a list$",
         prob(GOOD + "solver_options: {max_iter: [1, 2]}\n")),
    Case("solver-options-nan", plan(), r"field `solver_options.tol` must be a number, not NaN$",
         prob(GOOD + "solver_options: {tol: .nan}\n")),
    Case("solver-options-unknown", plan(),
         r"p.yaml: field `solver_options`: `solver='ipopt'` does not accept the options "
         r"given \(`foo`\)", prob(GOOD + "solver_options: {foo: 1}\n"), sub=True),
    Case("solver-options-bad-value", plan(),
         r"field `solver_options`: solver option `max_wall_time` must be a finite number "
         r"> 0, got -1\.",
         prob(GOOD + "solver_options: {max_wall_time: -1}\n"), sub=True),
    Case("solver-stops", plan(),
         r"p.yaml: no plan: Ipopt did not converge \(solver status: "
         r"Maximum_Iterations_Exceeded\)$", prob(GOOD + "solver_options: {max_iter: 1}\n"),
         sub=True),
    Case("max-time-reached", plan("--max-time", "1e-9"),
         r"p.yaml: no plan within `--max-time` 1e-09 s: Ipopt did not converge \(solver "
         r"status: Maximum_WallTime_Exceeded\)$", sub=True),
    Case("time-weight-a-word", plan(), r"field `time_weight` must be a number$",
         prob(FREE + "time_weight: abc\n")),
    Case("weights-a-word", plan(), r"field `weights` must be a number or a list of numbers",
         prob(FREE + "weights: abc\n")),
    Case("free-duration-rate-beyond-the-budget", plan("--rate", "1e9"),
         r"`--rate` 1e\+09 Hz over [\d.]+ s gives \d+ samples of 5 values as CSV",
         prob(FREE + "time_weight: 0.5\n")),
    # jerkocp compile: every robot is loaded before anything is compiled
    Case("compile-unknown-robot", ("compile", "ur5", "kuka"),
         r"^jerkocp compile: error: unknown robot 'kuka'; known: appendix_a, ur5", sub=True),
    Case("compile-missing-urdf", ("compile", "{d}/missing.urdf"),
         r"^jerkocp compile: error: no URDF file at .*missing.urdf"),
    Case("compile-bad-urdf", ("compile", "{d}/bad.urdf"), r"bad.urdf: not a valid URDF",
         {"bad.urdf": "<robot>\n"}),
    Case("compile-no-robot", ("compile",), r"^jerkocp compile: error: missing `ROBOT`"),
    Case("compile-cache-dir-under-a-file", ("compile", "ur5", "--cache-dir", "{d}/p.yaml/c"),
         r"^jerkocp compile: error: `--cache-dir`: cannot make .*p.yaml/c: Not a directory$"),
]


def _build(d: Path, files: dict) -> None:
    for name, content in files.items():
        path = d / name
        if content is DIR:
            path.mkdir()
        elif content is FIFO:
            os.mkfifo(path)
        elif isinstance(content, Link):
            path.symlink_to(content.target)
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)


def snapshot(d: Path) -> dict:
    """Every entry under ``d``: type, mode, size, mtime, and content or link target."""
    out = {}
    for root, dirs, files in os.walk(d):
        for name in dirs + files:
            p = os.path.join(root, name)
            st = os.lstat(p)
            entry = (stat.S_IFMT(st.st_mode), stat.S_IMODE(st.st_mode), st.st_size,
                     st.st_mtime_ns)
            if stat.S_ISLNK(st.st_mode):
                entry += (os.readlink(p),)
            elif stat.S_ISREG(st.st_mode):
                entry += (hashlib.sha256(Path(p).read_bytes()).hexdigest(),)
            out[os.path.relpath(p, d)] = entry
    return out


def _argv(case: Case, d: Path) -> list:
    return [a.replace("{d}", str(d)) for a in case.argv]


@contextlib.contextmanager
def _environ(extra):
    saved = {k: os.environ.get(k) for k in list(extra) + ["JERKOCP_MAX_MEMORY"]}
    os.environ.pop("JERKOCP_MAX_MEMORY", None)
    os.environ.update(extra)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_in_process(case: Case, d: Path):
    out, err = _io.StringIO(), _io.StringIO()
    t0 = time.perf_counter()
    with _environ(case.env), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(_argv(case, d))
    return code, out.getvalue(), err.getvalue(), time.perf_counter() - t0


def run_subprocess(case: Case, d: Path):
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "jerkocp.cli", *_argv(case, d)],
                       capture_output=True, text=True, env={**ENV, **case.env}, timeout=60)
    return r.returncode, r.stdout, r.stderr, time.perf_counter() - t0


def problems(case: Case, d: Path, result, before) -> list:
    """What is wrong with a run of a bad invocation (empty when all is as promised)."""
    code, out, err, elapsed = result
    lines = err.splitlines()
    bad = []
    if code != 2:
        bad.append(f"exit status {code}, not 2")
    if len(lines) != 1:
        bad.append(f"{len(lines)} lines on stderr, not 1")
    if "Traceback" in err:
        bad.append("a traceback")
    if lines and not re.search(case.match, lines[0]):
        bad.append(f"the line does not match {case.match!r}")
    if out:
        bad.append(f"stdout is not empty: {out[:200]!r}")
    if snapshot(d) != before:
        bad.append("the folder changed")
    if elapsed >= 10:
        bad.append(f"took {elapsed:.1f} s")
    return [f"{case.id}: {b}\n  stderr: {err.strip()[:500]}" for b in bad]


def _prepare(case: Case, root: Path) -> tuple:
    d = root / case.id
    d.mkdir()
    _build(d, case.files)
    return d, snapshot(d)


def test_the_table_is_large_and_its_ids_unique():
    assert len(CASES) >= 60
    assert len({c.id for c in CASES}) == len(CASES)
    assert sum(c.sub for c in CASES) >= 12


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_invocation_in_process(tmp_path, case):
    d, before = _prepare(case, tmp_path)
    assert problems(case, d, run_in_process(case, d), before) == []


def _run_all_as_subprocesses(cases, root):
    prepared = [(case, *_prepare(case, root)) for case in cases]
    with ThreadPoolExecutor(max_workers=2 * (os.cpu_count() or 2)) as pool:
        results = list(pool.map(lambda p: run_subprocess(p[0], p[1]), prepared))
    found = []
    for (case, d, before), result in zip(prepared, results, strict=True):
        found += problems(case, d, result, before)
    return found


def test_bad_invocations_as_subprocesses(tmp_path):
    found = _run_all_as_subprocesses([c for c in CASES if c.sub], tmp_path)
    assert found == [], "\n".join(found)


@pytest.mark.slow
def test_every_bad_invocation_as_a_subprocess(tmp_path):
    found = _run_all_as_subprocesses(CASES, tmp_path)
    assert found == [], "\n".join(found)


def test_the_checks_can_fail(tmp_path):
    """The harness itself: a good invocation breaks every promise it checks."""
    case = Case("good", plan(), r"^nothing$", prob(FREE))
    d, before = _prepare(case, tmp_path)
    found = problems(case, d, run_in_process(case, d), before)
    assert [f.split("\n")[0] for f in found] == [
        "good: exit status 0, not 2", "good: the line does not match '^nothing$'",
        "good: the folder changed"]
