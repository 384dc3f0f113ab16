"""Closed form against the paper's dense route, a sparse KKT solve, Ipopt and Nelder-Mead;
per-call planning against Ruckig; batch throughput of ``JerkPlanner.nodes``.

Run ``python benchmarks/bench_closed_form.py [--quick]``; ``run_all.py`` collects it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

import jerkocp as jk
from jerkocp._native import streaming as _streaming
from jerkocp.paper import CASE, nelder_mead

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import fmt_ratio, fmt_time, md_table, peak_memory, timeit, timeit_pair  # noqa: E402,I001


def exact_j(n):
    """J of the paper's motion on n uniform nodes: 1.35 (1 + h^2/4.8 + h^4/576 + ...);
    for the reference we take the projection itself checked against this series."""
    h = (CASE["t_end"] - CASE["t_start"]) / (n - 1)
    return 1.35 * (1.0 + h * h / 4.8 + h**4 / 576.0)


def sparse_kkt(t, q1, qn, v1=0.0, vn=0.0):
    """The equality-constrained QP in (q*, alpha) solved as one sparse KKT system."""
    n = t.size
    h = np.diff(t)
    w = 1.0 / h
    E = sp.diags([np.r_[w, 0] + np.r_[0, w], -w, -w], [0, 1, -1], format="csc")
    K = sp.diags([np.r_[h / 3, 0] + np.r_[0, h / 3], h / 6, h / 6], [0, 1, -1], format="csc")
    # B = B0* + B* q*; B* = -E[:, 1:-1]
    Bs = -E[:, 1:-1]
    b0 = np.zeros(n)
    b0[0] = -q1 * w[0] - v1
    b0[1] += q1 * w[0]
    b0[-2] += qn * w[-1]
    b0[-1] = -qn * w[-1] + vn
    m = n - 2
    A = sp.hstack([-Bs, K], format="csc")  # K alpha - B* q* = B0*
    H = sp.block_diag([sp.csc_matrix((m, m)), 2 * E], format="csc")
    kkt = sp.bmat([[H, A.T], [A, None]], format="csc")
    rhs = np.r_[np.zeros(m + n), b0]
    z = spsolve(kkt, rhs)
    alpha = z[m:m + n]
    return float(alpha @ (E @ alpha))


def _scaling_row(n, dense_max, kkt_max, ipopt_max, nm_max):
    t = np.linspace(CASE["t_start"], CASE["t_end"], n)
    rec = {"n": n, "exact": exact_j(n)}
    args = (t, CASE["q_start"], CASE["q_end"])

    def proj():
        return jk.minimize_jerk(*args)

    def dense():  # timed as printed; its ill-conditioning is the point of the comparison
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", jk.IllConditionedWarning)
            return jk.minimize_jerk_dense(*args, literal=True)

    def kkt():
        return sparse_kkt(*args)

    rec["projection"] = {"time": timeit(proj, budget=1.0), "memory": peak_memory(proj),
                         "J": proj().jerk_cost}
    if n <= dense_max:
        rec["dense"] = {"time": timeit(dense, repeat=3, budget=0.5),
                        "memory": peak_memory(dense), "J": dense().jerk_cost}
    if n <= kkt_max:
        rec["sparse_kkt"] = {"time": timeit(kkt, repeat=3, budget=0.5),
                             "memory": peak_memory(kkt), "J": kkt()}
    if n <= ipopt_max:
        t0 = time.perf_counter()
        prob = jk.JerkProblem(*args)
        build = time.perf_counter() - t0
        sol = prob.solve(warm_start=False)
        rec["ipopt"] = {"time": timeit(lambda: prob.solve(warm_start=False), repeat=3,
                                       warmup=0, number=1),
                        "build": build, "J": sol.jerk_cost, "iterations": sol.iterations}
    if n <= nm_max:
        t0 = time.perf_counter()
        trig = jk.laws.trigonometric(CASE["q_start"], CASE["q_end"], CASE["t_start"],
                                     CASE["t_end"])
        q_nm, res = nelder_mead(t, trig(t))
        rec["nelder_mead"] = {"time": time.perf_counter() - t0,
                              "J": jk.ClampedCubicSpline(t, q_nm).jerk_cost,
                              "nfev": int(res.nfev)}
    print(f"  scaling n={n}: projection {fmt_time(rec['projection']['time'])}",
          file=sys.stderr)
    return rec


def scaling(quick=False):
    ns = [11, 101, 1001] if quick else [11, 31, 101, 301, 1001, 10**4, 10**5, 10**6]
    dense_max = 101 if quick else 2001
    kkt_max = 1001 if quick else 10**6
    ipopt_max = 101 if quick else 10**4
    nm_max = 21 if quick else 10**4
    rows = []
    for k, n in enumerate(ns):
        rec = _scaling_row(n, dense_max, kkt_max, ipopt_max, nm_max)
        rows.append(rec)
        # Nelder-Mead grows about like n^3 here: skip the next size if it would pass a
        # minute
        nxt = ns[k + 1] if k + 1 < len(ns) else n
        if "nelder_mead" in rec and rec["nelder_mead"]["time"] * (nxt / n) ** 3 > 60.0:
            nm_max = min(nm_max, n)
    return rows


def _ruckig_calc(q0, q1):
    from ruckig import InputParameter, Ruckig, Trajectory

    dof = q0.size
    otg = Ruckig(dof)
    inp = InputParameter(dof)
    inp.current_position = list(q0)
    inp.target_position = list(q1)
    inp.max_velocity = [2.0] * dof
    inp.max_acceleration = [5.0] * dof
    inp.max_jerk = [50.0] * dof
    traj = Trajectory(dof)
    return lambda: otg.calculate(inp, traj)


def per_call(quick=False):
    t = np.linspace(0.0, 2.0, 101)
    p = jk.JerkPlanner(t)
    q0 = np.zeros(6)
    q1 = np.array([0.6, -0.4, 0.9, 1.2, -0.8, 0.5])
    budget = 0.3 if quick else 2.0
    rec = {"minimize_jerk": timeit(lambda: jk.minimize_jerk(t, q0, q1), budget=budget)}
    try:
        rec["plan"], rec["ruckig"], rec["ratio"] = timeit_pair(
            lambda: p.plan(q0, q1), _ruckig_calc(q0, q1), budget=budget)
    except ImportError:
        rec["plan"], rec["ruckig"], rec["ratio"] = timeit(lambda: p.plan(q0, q1)), None, None
    return rec


def _touch_new(shape):
    """New memory of ``shape`` with one write per 4 KiB page: what any new array costs."""
    a = np.empty(shape)
    a.reshape(-1)[::512] = 0.0
    return a


def throughput(quick=False):
    batch = 1000 if quick else 10**4
    out = []
    rng = np.random.default_rng(0)
    for n in ([21, 101] if quick else [21, 51, 101]):
        p = jk.JerkPlanner(np.linspace(0.0, 2.0, n))
        q0 = rng.normal(size=(batch, 6))
        q1 = rng.normal(size=(batch, 6))
        buf = p.empty_nodes((batch, 6))

        def gemm(p=p, q0=q0, q1=q1, buf=buf):
            with _streaming.disabled():  # the route without a C compiler
                p.nodes(q0, q1, out=buf)

        # not interleaved: a GEMM leaves the buffer's lines dirty in the cache, which
        # slows the streaming stores of the next call (no caller alternates the two)
        reuse = timeit(lambda p=p, q0=q0, q1=q1, buf=buf: p.nodes(q0, q1, out=buf),
                       budget=1.0, warmup=2)
        gemm_t = timeit(gemm, budget=1.0, warmup=2)
        # a plain loop, ``for ...: q, a = p.nodes(q0, q1)``: each result is held until
        # the next call has returned, and (from 32 MiB) every call gets new memory
        held = [None]
        loop = timeit(lambda p=p, q0=q0, q1=q1, held=held: held.__setitem__(0, p.nodes(q0, q1)),
                      budget=1.0)
        held[0] = None
        # moving starts: every trajectory its own start acceleration (5 basis columns)
        moving = jk.JerkPlanner(p.times, a_start=0.0)
        a0 = rng.normal(size=(batch, 6))
        move = timeit(lambda p=moving, q0=q0, q1=q1, a0=a0, buf=buf:
                      p.nodes(q0, q1, a_start=a0, out=buf), budget=1.0, warmup=2)
        fill = timeit(lambda buf=buf: buf.fill(1.0), budget=0.5)
        touch = timeit(lambda shape=buf.shape: _touch_new(shape), budget=0.5)
        out.append({"n": n, "batch": batch, "bytes": buf.nbytes, "reuse": batch / reuse,
                    "loop": batch / loop, "moving": batch / move, "gemm": batch / gemm_t,
                    "speedup": gemm_t / reuse, "fill": batch / fill, "touch": batch / touch})
    try:
        one = timeit(_ruckig_calc(np.zeros(6), np.ones(6)), budget=0.5)
        ruckig_rate = 1.0 / one
    except ImportError:
        ruckig_rate = None
    return {"rows": out, "ruckig_loop": ruckig_rate}


def run(quick=False):
    print("bench_closed_form: scaling", file=sys.stderr)
    res = {"scaling": scaling(quick)}
    print("bench_closed_form: per-call and throughput", file=sys.stderr)
    res["per_call"] = per_call(quick)
    res["throughput"] = throughput(quick)
    return res


def _relerr(j, ref):
    return f"{abs(j / ref - 1):.1e}"


def markdown(res) -> str:
    out = ["## Closed form: scaling with the number of nodes", "",
           "The paper's motion (0.2 -> 0.8 rad in 2 s, at rest), uniform grids. Times are "
           "medians after a warm-up; memory is the peak traced allocation of one call; "
           "`err` is |J / J_exact - 1| with J_exact = 1.35 (1 + h^2/4.8 + h^4/576). "
           "The dense route is the paper's eqs. (23)-(31) as printed (`literal=True`).", ""]
    header = ["n", "projection (O(n))", "memory", "err", "dense (paper)", "memory", "err",
              "sparse KKT", "err", "Ipopt", "iter", "err", "Nelder-Mead", "err"]
    rows = []
    for r in res["scaling"]:
        def cell(key, field="time", r=r):
            return fmt_time(r[key][field]) if key in r else "-"

        def err(key, r=r):
            return _relerr(r[key]["J"], r["exact"]) if key in r else "-"

        def mem(key, r=r):
            return f"{r[key]['memory'] / 2**20:.1f} MiB" if key in r else "-"

        rows.append([r["n"], cell("projection"), mem("projection"), err("projection"),
                     cell("dense"), mem("dense"), err("dense"), cell("sparse_kkt"),
                     err("sparse_kkt"), cell("ipopt"),
                     r["ipopt"]["iterations"] if "ipopt" in r else "-", err("ipopt"),
                     cell("nelder_mead"), err("nelder_mead")])
    out.append(md_table(header, rows))
    big = [r for r in res["scaling"] if r["n"] == 10**6]
    if big:
        b = big[0]
        out += ["", f"**Goal, 10^6 nodes in at most 0.1 s with J within 1e-10:** "
                f"{fmt_time(b['projection']['time'])}, |J/J_exact - 1| = "
                f"{abs(b['projection']['J'] / b['exact'] - 1):.1e}."]
    for r in res["scaling"]:
        if "sparse_kkt" in r and "projection" in r and r["n"] >= 1000:
            last = r
    if "last" in locals():
        out.append(f"At n = {last['n']} the projection is "
                   f"{fmt_ratio(last['sparse_kkt']['time'] / last['projection']['time'])} "
                   "faster than the sparse KKT solve.")
    pc = res["per_call"]
    out += ["", "## Per-call planning: six joints on 101 nodes", "",
            md_table(["call", "median time", "ratio to Ruckig"],
                     [["JerkPlanner.plan", fmt_time(pc["plan"]),
                       fmt_ratio(pc["ratio"]) if pc["ruckig"] else "n/a"],
                      ["minimize_jerk", fmt_time(pc["minimize_jerk"]),
                       fmt_ratio(pc["minimize_jerk"] / pc["ruckig"]) if pc["ruckig"] else "n/a"],
                      ["Ruckig.calculate (v 2, a 5, j 50)", fmt_time(pc["ruckig"]), "1x"]]),
            "", "`plan` and `calculate` are timed in interleaved samples; the ratio is the "
            "median of the per-sample ratios. Goal: `plan` within 3x of Ruckig's "
            "`calculate`."]
    th = res["throughput"]
    rows = [[r["n"], r["batch"], f"{r['bytes'] / 2**20:.0f} MiB", f"{r['reuse']:.3g}",
             f"{r['loop']:.3g}", f"{r['moving']:.3g}", f"{r['gemm']:.3g}",
             fmt_ratio(r["speedup"]), f"{r['fill']:.3g}", f"{r['touch']:.3g}"]
            for r in th["rows"]]
    out += ["", "## Batch throughput of `JerkPlanner.nodes` (six-joint trajectories per second)",
            "", md_table(["n", "batch", "output per batch", "`out=` buffer",
                          "plain loop (new memory each call)",
                          "`out=`, a start acceleration per trajectory", "numpy GEMM, `out=`",
                          "kernel / GEMM", "ordinary-store fill",
                          "new memory, one write per page"], rows), "",
            "Outputs of 32 MiB and more are written by the compiled streaming kernel "
            "(`_native/nodes_kernel.c`: streaming stores, split across the cores), smaller ones by "
            "numpy's GEMM, which stays in the last-level cache there. The GEMM column is the "
            "route taken without a C compiler, timed right after the `out=` column (below 32 "
            "MiB the two are the same route and their ratio is noise). A GEMM writes with "
            "ordinary stores, which read every cache line first: once the output outgrows the"
            " cache it cannot beat the ordinary-store fill of an array of the same size. "
            "The moving-start column passes `a_start` per trajectory to a planner built "
            "with `a_start=0.0`: one more basis column (5 instead of 4). "
            "The plain loop, `for ...: q, a = planner.nodes(q0, q1)`, holds each batch until "
            "the next has been computed, so every call gets new memory from the system, one "
            "page fault per 4 KiB (except below 32 MiB, where glibc may hand back a batch freed "
            "earlier): the last column is that cost alone. "
            + (f"Ruckig's `calculate` called in a loop: {th['ruckig_loop']:.3g} "
               "trajectories per second." if th["ruckig_loop"] else "")]
    goal = [r for r in th["rows"] if r["n"] == 101 and r["batch"] == 10**4]
    if goal:
        g = goal[0]
        out += ["", "**Goal, at least 10^6 six-joint trajectories per second in batches of "
                f"10^4 (n = 101):** {g['reuse']:.3g}/s with a reused buffer, "
                f"{g['loop']:.3g}/s in a plain loop, which gets new memory every call (new "
                f"memory alone allows {g['touch']:.3g}/s)."]
    return "\n".join(out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    r = run(a.quick)
    print(json.dumps(r, indent=1, default=float) if a.json else markdown(r))
