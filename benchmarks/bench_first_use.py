"""First use of a robot: the first torque-limited ``solve()`` on a cold kernel cache (the
robot's dynamics kernels are generated and compiled), ``jerkocp compile`` on a cold
cache, and the first solve on a warm one; each in a fresh process with its own cache
folder. Also the compile-time / solve-time trade-off of the Hessian kernel's ``-O``
level (the Panda).

Run ``python benchmarks/bench_first_use.py [--quick] [--robots ur5 panda g1]
[--before SRC]`` (``--before`` adds a column: the same first solve with the package in
the folder SRC, e.g. a worktree of an older commit); ``run_all.py`` collects it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import md_table  # noqa: E402

SRC = Path(__file__).resolve().parent.parent / "src"
#: the robots: a registered name, or a path below example-robot-data's robots folder
ROBOTS = {"ur5": "ur5", "panda": "panda", "g1": "g1_description/urdf/g1_29dof_rev_1_0.urdf"}
LABELS = {"ur5": "UR5", "panda": "Panda (fingers locked)", "g1": "Unitree G1 (29 joints)"}

# One process: load the robot, then time its first torque-limited solve on 21 nodes
# (the NLP's build, the kernels' compile on a cold cache, Ipopt), then more solves.
_CHILD = r"""
import json, statistics, sys, time
import numpy as np
import jerkocp as jk
spec, n, repeat, flags = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
if flags != "-":
    from jerkocp._native import rnea_kernels
    rnea_kernels.KERNEL_FLAGS["jk_hes"] = tuple(flags.split())
if spec not in jk.robots.NAMES:
    spec = str(jk.robots.example_robot_data_dir() / spec)
model = jk.robots.load(spec)
lo, hi = model.lowerPositionLimit, model.upperPositionLimit
mid = np.where(np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 100), 0.5 * (lo + hi), 0.0)
tau = np.where(model.effortLimit > 0, model.effortLimit, 100.0)
def solve(d):
    prob = jk.JerkProblem(np.linspace(0.0, 2.0, n), mid, mid + d,
                          limits=jk.Limits(max_torque=tau), robot=model)
    t0 = time.perf_counter()
    sol = prob.solve()
    return time.perf_counter() - t0, sol
first, sol = solve(0.05)
runs = [solve(d) for d in np.linspace(0.04, 0.06, repeat)]
more = [w for w, _ in runs]
hess_l = [s.stats.get("t_wall_nlp_hess_l", float("nan")) for _, s in runs]
hes = None
if repeat:  # the Hessian kernel alone, per sample, 500 samples per call
    from jerkocp._native.rnea_kernels import kernels
    m, N = model.nv, 500
    H = kernels(jk.inverse_dynamics(model))[2].map(N)
    Z = np.vstack([np.random.default_rng(0).normal(size=(3 * m, N)), np.ones((1, N))])
    K = np.tile(np.r_[np.zeros(m), np.ones(m), 2.0][:, None], N)
    L = np.ones((m, N))
    calls = []
    for _ in range(7):
        t0 = time.perf_counter()
        H(Z, K, L)
        calls.append((time.perf_counter() - t0) / N)
    hes = min(calls)
print(json.dumps({"n_dof": model.nv, "first": first, "success": bool(sol.success),
                  "warm": statistics.median(more) if more else None, "hes": hes,
                  "hess_l": statistics.median(hess_l) if hess_l else None}))
"""


def _env(src, cache):
    env = dict(os.environ, JERKOCP_CACHE=str(cache), PYTHONPATH=str(src))
    env.pop("JERKOCP_MAX_MEMORY", None)
    return env


def _load():
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def _child(spec, cache, src=SRC, n=21, repeat=0, flags="-"):
    r = subprocess.run([sys.executable, "-c", _CHILD, spec, str(n), str(repeat), flags],
                       capture_output=True, text=True, env=_env(src, cache), timeout=3600)
    if r.returncode:
        raise RuntimeError(f"{spec}: {r.stderr[-2000:]}")
    return json.loads(r.stdout.splitlines()[-1])


def _compile_command(spec, cache):
    """Wall time of ``jerkocp compile`` in a new process (interpreter start included)."""
    if "/" in spec:
        import jerkocp as jk

        spec = str(jk.robots.example_robot_data_dir() / spec)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "jerkocp.cli", "compile", spec,
                        "--cache-dir", str(cache)], capture_output=True, text=True,
                       env=_env(SRC, cache), timeout=3600)
    if r.returncode:
        raise RuntimeError(r.stderr)
    return time.perf_counter() - t0


def run(quick=False, robots=None, before=None, repeat=1):
    """Each cold time is the least of ``repeat`` runs, "before" and now interleaved (the
    least is the one the machine's other users disturbed least)."""
    robots = (["ur5"] if quick else list(ROBOTS)) if robots is None else robots
    res = {"rows": [], "tradeoff": [], "load": [_load()], "repeat": repeat}
    with tempfile.TemporaryDirectory(prefix="jerkocp-first-use-") as tmp:
        for name in robots:
            spec = ROBOTS[name]
            runs = []
            for k in range(repeat):
                one = {}
                if before is not None:
                    one["before"] = _child(spec, Path(tmp) / f"{name}-before{k}",
                                           src=before)["first"]
                cold = _child(spec, Path(tmp) / f"{name}-solve{k}")
                res["load"].append(_load())
                one.update(n_dof=cold["n_dof"], cold=cold["first"], success=cold["success"])
                one["compile"] = _compile_command(spec, Path(tmp) / f"{name}-cli{k}")
                res["load"].append(_load())
                runs.append(one)
            row = {"robot": name, **{key: min(r[key] for r in runs) for key in runs[0]}}
            row["warm"] = _child(spec, Path(tmp) / f"{name}-cli0")["first"]
            res["rows"].append(row)
            print(row, flush=True)
        if not quick:  # the Hessian kernel at -O1 (the default) and at -O0
            for flags in ("-O1", "-O0"):
                cache = Path(tmp) / f"tradeoff{flags}"
                cold = _child("panda", cache, flags=flags)
                warm = [_child("panda", cache, n=n, repeat=7, flags=flags) for n in (21, 101)]
                res["tradeoff"].append({"flags": flags, "cold": cold["first"],
                                        "warm": [w["warm"] for w in warm],
                                        "hess_l": [w["hess_l"] for w in warm],
                                        "hes": min(w["hes"] for w in warm)})
                res["load"].append(_load())
                print(res["tradeoff"][-1], flush=True)
    return res


def _s(x):
    return "n/a" if x is None else f"{x:.2f} s" if x >= 1 else f"{x * 1e3:.0f} ms"


def markdown(res) -> str:
    has_before = any("before" in r for r in res["rows"])
    header = ["robot", "joints"] + (["first solve, cold: before"] if has_before else []) \
        + ["first solve, cold", "`jerkocp compile`, cold", "first solve, warm"]
    rows = [[LABELS[r["robot"]], r["n_dof"]] + ([_s(r.get("before"))] if has_before else [])
            + [_s(r["cold"]), _s(r["compile"]), _s(r["warm"])] for r in res["rows"]]
    load = [x for x in res["load"] if x == x]
    parts = [
        "## First use of a robot", "",
        "Torque limits compile the robot's dynamics kernels (torque, Jacobian and Hessian, C "
        "generated by CasADi, compiled by the system compiler, one process per core) on "
        "first use and cache them (`$JERKOCP_CACHE`, else `~/.cache/jerkocp`); "
        "`jerkocp compile ROBOT...` does it ahead of time. Each number is one fresh process "
        "with its own cache folder: the first `solve()` with torque limits on 21 nodes "
        "(the NLP's build included), the wall time of `jerkocp compile` (the interpreter's "
        "start included), and the first solve once the cache is warm"
        + (f"; cold times are the least of {res['repeat']} runs" if res["repeat"] > 1 else "")
        + ".", "",
        md_table(header, rows), "",
        (f"One-minute load average during the run: {min(load):.1f} to {max(load):.1f} on "
         f"{os.cpu_count()} cores; the machine is shared, so cold times vary by tens of "
         "percent from run to run." if load else ""),
    ]
    if not rows:
        parts = parts[:1]
    if has_before:
        parts += ["", "\"Before\" is the same first solve, interleaved in the same run, with "
                      "the package as it was before the kernels were reworked: the kernel "
                      "file with the torque carried a second Jacobian that only CasADi's "
                      "`nlp_grad` used (a third of the C code of a small robot), and "
                      "every compiler process was started at once."]
    if res["tradeoff"]:
        t = {r["flags"]: r for r in res["tradeoff"]}
        rows = [[f"`{f}`", _s(r["cold"]), f"{r['hes'] * 1e6:.1f} us",
                 " / ".join(_s(x) for x in r["warm"]), " / ".join(_s(x) for x in r["hess_l"])]
                for f, r in t.items()]
        parts += ["", "### The Hessian kernel's optimisation level (Panda)", "",
                  "Most of a cold start is gcc's register allocation on the Hessian kernel, "
                  "one straight-line function of some 30 000 operations for the Panda; it "
                  "bounds the wall time however many cores compile the other kernels. At "
                  "`-O0` it compiles several times faster, but it evaluates two to three "
                  "times slower, and every solve pays for that:", "",
                  md_table(["Hessian kernel", "first solve, cold", "Hessian, per sample",
                            "warm solve, 21 / 101 nodes",
                            "of which Ipopt's Hessian callback"], rows), "",
                  "Warm solves and their Hessian callbacks (`t_wall_nlp_hess_l`) are medians "
                  "of 7 in one process; the per-sample time is the least of 7 calls on 500 "
                  "samples. Whole solves vary from run to run by more than the callbacks "
                  "differ; the callbacks' difference is what `-O0` costs every solve.", "",
                  "The default stays `-O1` (`KERNEL_FLAGS` in "
                  "`jerkocp/_native/rnea_kernels.py`): solves are not made slower to "
                  "shorten a once-per-robot compile that `jerkocp compile` can move out of "
                  "the way."]
    return "\n".join(parts)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--robots", nargs="*", choices=list(ROBOTS),
                    help="the robots of the first table (none: only the -O trade-off)")
    ap.add_argument("--before", default=None, help="src folder of an older jerkocp")
    ap.add_argument("--repeat", type=int, default=1, help="cold runs per robot (least kept)")
    a = ap.parse_args(argv)
    print(markdown(run(a.quick, a.robots, a.before, a.repeat)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
