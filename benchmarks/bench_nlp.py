"""The NLP: build time, solve time and iterations against n for each limit kind, the
QP plugins side by side, the six-axis torque-limited cases, and the closed form's
speed-up over the NLP on the same problem.

Run ``python benchmarks/bench_nlp.py [--quick]``; ``run_all.py`` collects it.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

import jerkocp as jk
from jerkocp.ocp.solvers import BUILT
from jerkocp.paper.demo import APPENDIX_MOTION

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import fmt_ratio, fmt_time, md_table, timeit  # noqa: E402

KINDS = {
    "none": {},
    "velocity": {"max_velocity": 0.4},
    "acceleration": {"max_acceleration": 0.7},
    "jerk": {"max_jerk": 1.0},
    "velocity+acceleration+jerk": {"max_velocity": 0.4, "max_acceleration": 1.0,
                                   "max_jerk": 2.0},
}


def _solve_stats(prob, repeat=5, **kw):
    sol = prob.solve(**kw)  # builds and caches the solver
    times = []
    for _ in range(repeat):
        s = prob.solve(**kw)
        times.append(s.solve_time)
    return sol, statistics.median(times)


def by_kind(quick=False):
    ns = [11, 51, 101] if quick else [11, 51, 101, 201, 401, 1001]
    rows = []
    for kind, lim in KINDS.items():
        for n in ns:
            t = np.linspace(0.0, 2.0, n)
            BUILT.clear()  # from scratch: not the solver an earlier benchmark built
            t0 = time.perf_counter()
            prob = jk.JerkProblem(t, 0.2, 0.8, limits=jk.Limits(**lim))
            sol = prob.solve()
            build = time.perf_counter() - t0 - sol.solve_time
            cold, solve = _solve_stats(prob, 3 if quick else 5, warm_start=False)
            closed = timeit(lambda t=t: jk.minimize_jerk(t, 0.2, 0.8), budget=0.2)
            planner = jk.JerkPlanner(t)
            plan = timeit(lambda p=planner: p.plan(0.2, 0.8), budget=0.2)
            rows.append({"kind": kind, "n": n, "build": build, "solve": solve,
                         "iterations": cold.iterations, "J": sol.jerk_cost,
                         "closed": closed, "plan": plan})
        print(f"  bench_nlp: {kind}", file=sys.stderr)
    return rows


def plugins(quick=False):
    t = np.linspace(0.0, 2.0, 101)
    lim = jk.Limits(max_velocity=0.4, max_acceleration=1.0)
    out = []
    for name in ["ipopt", "qpoases", "osqp", "highs", "daqp", "proxqp", "qrqp"]:
        prob = jk.JerkProblem(t, 0.2, 0.8, limits=lim)
        try:
            sol, med = _solve_stats(prob, 2 if quick else 5, solver=name)
            out.append({"solver": name, "solve": med, "J": sol.jerk_cost,
                        "status": sol.status, "iterations": sol.iterations})
        except (jk.JerkOCPError, ValueError) as exc:
            out.append({"solver": name, "error": f"{type(exc).__name__}: {exc}"})
    return out


def torque_cases(quick=False):
    out = []
    mo = APPENDIX_MOTION
    app = jk.robots.appendix_a()
    n = 31 if quick else mo["nodes"]
    cases = [("Appendix A, six axes, 3 s", app, np.linspace(0, 3.0, n), mo["q_start"],
              mo["q_end"], jk.Limits.from_model(app, max_torque=mo["max_torque"]))]
    if not quick:
        ur5 = jk.robots.load("ur5")
        cases.append(("UR5, six axes, 2 s", ur5, np.linspace(0, 2.0, 51),
                      [0.0, -1.2, 1.0, -0.5, 0.3, 0.0], [1.5, -0.4, 0.2, -1.5, -0.8, 1.0],
                      jk.Limits.from_model(ur5, max_torque=[5.5, 150, 150, 0.49, 0.57, 28])))
    for name, model, t, q0, q1, lim in cases:
        BUILT.clear()
        t0 = time.perf_counter()
        prob = jk.JerkProblem(t, q0, q1, robot=model, limits=lim, a_start=0.0, a_end=0.0)
        sol = prob.solve()
        build = time.perf_counter() - t0 - sol.solve_time
        _, solve = _solve_stats(prob, 2 if quick else 5)
        free = timeit(lambda t=t, q0=q0, q1=q1: jk.minimize_jerk(t, q0, q1, 0.0, 0.0, 0.0,
                                                                  0.0), budget=0.2)
        ratio = sol.check.peaks["torque"] / lim.max_torque
        out.append({"case": name, "n": t.size, "build": build, "solve": solve,
                    "iterations": sol.iterations, "refinements": sol.refinements,
                    "active": int(np.sum(ratio > 0.999)), "J": float(np.sum(sol.jerk_cost)),
                    "closed": free})
    return out


def run(quick=False):
    print("bench_nlp: limit kinds", file=sys.stderr)
    return {"kinds": by_kind(quick), "plugins": plugins(quick),
            "torque": torque_cases(quick)}


def markdown(res) -> str:
    out = ["## The NLP: build, solve, iterations", "",
           "The paper's motion (0.2 -> 0.8 rad, 2 s). Build = the transcription and the "
           "solver set-up (first call); solve = median wall time of the solver call over "
           "repeated solves of the built problem, started cold (not from the closed form, "
           "which would make the unconstrained case 0 iterations); the closed form is "
           "timed in the same run from scratch (`minimize_jerk`) and, like the NLP, "
           "built once per grid (`JerkPlanner.plan`). J is the solution's (the "
           "unconstrained one equals the closed form's to 1e-12).", ""]
    rows = [[r["kind"], r["n"], fmt_time(r["build"]), fmt_time(r["solve"]),
             r["iterations"], f"{r['J']:.6g}", fmt_time(r["closed"]), fmt_time(r["plan"]),
             fmt_ratio((r["build"] + r["solve"]) / r["closed"]),
             fmt_ratio(r["solve"] / r["plan"])]
            for r in res["kinds"]]
    out.append(md_table(["limits", "n", "build", "solve (Ipopt, cold)", "iterations", "J",
                         "minimize_jerk", "JerkPlanner.plan",
                         "from scratch: NLP build+solve / minimize_jerk",
                         "built once: NLP solve / plan"], rows))
    v101 = [r for r in res["kinds"] if r["kind"] == "velocity" and r["n"] == 101]
    none101 = [r for r in res["kinds"] if r["kind"] == "none" and r["n"] == 101]
    if v101 and none101:
        a, b = none101[0], v101[0]
        out += ["", f"**Goals at n = 101:** velocity-limited solve {fmt_time(b['solve'])} "
                "(goal < 50 ms). On the same unconstrained problem the closed form is "
                f"{fmt_ratio((a['build'] + a['solve']) / a['closed'])} faster than the NLP "
                "from scratch (`minimize_jerk` against building and solving the NLP) and "
                f"{fmt_ratio(a['solve'] / a['plan'])} faster when both are built once "
                "(`JerkPlanner.plan` against a solve of the built NLP); goal: at least 100x. "
                "Set against the NLP's solve alone, `minimize_jerk`, which redoes the grid's "
                f"work every call, is {fmt_ratio(a['solve'] / a['closed'])} faster."]
    out += ["", "### QP plugins on the velocity- and acceleration-limited problem (n = 101)",
            ""]
    rows = []
    for r in res["plugins"]:
        if "error" in r:
            rows.append([r["solver"], "-", "-", "-", r["error"]])
        else:
            rows.append([r["solver"], fmt_time(r["solve"]), f"{r['J']:.9g}",
                         r["iterations"], r["status"]])
    out.append(md_table(["solver", "solve", "J", "iterations", "status"], rows))
    out += ["", "A plugin that stops early raises `SolverError`; every result that is "
            "returned passed the dense limit check.", "",
            "### Torque-limited six-axis plans (zero end accelerations)", ""]
    rows = [[r["case"], r["n"], fmt_time(r["build"]), fmt_time(r["solve"]), r["iterations"],
             r["refinements"], r["active"], f"{r['J']:.6g}", fmt_time(r["closed"])]
            for r in res["torque"]]
    out.append(md_table(["case", "n", "build", "solve", "iterations", "refinement rounds",
                         "active torque limits", "J", "closed form (no limits)"], rows))
    out += ["", "Goal: the Appendix A solve at most 1 s after the problem is built. The "
            "build includes compiling the RNEA kernels once per robot and cache folder "
            "(about 7 s with gcc -O1, then cached on disk: see \"First use of a robot\")."]
    return "\n".join(out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    print(markdown(run(a.quick)))
