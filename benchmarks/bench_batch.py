"""Many problems at once (``jk.solve_many``): 32 torque-limited UR5 problems (31 nodes,
1.5 s, varied boundary data) solved by a serial loop, by two local processes and by a
two-worker ``dask.distributed.LocalCluster``, in one run; the per-problem executor
overhead (pickling and dispatch) as a fraction of a solve; and throughput extrapolated
to N machines from the measured costs.

Run ``python benchmarks/bench_batch.py [--quick]``; ``run_all.py`` collects it.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pickle
import statistics
import sys
import time

import numpy as np

import jerkocp as jk
from jerkocp import batch

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import fmt_ratio, fmt_time, md_table  # noqa: E402

#: torque limits as a fraction of the UR5's URDF efforts (150 N m, 28 N m)
TORQUE_FRACTION = 0.6


def problems(count=32, seed=14):
    """UR5, 31 nodes over 1.5 s, at rest at both ends with zero end accelerations,
    start and goal drawn per problem; the URDF's velocity and position limits and
    torque limits at TORQUE_FRACTION of its efforts."""
    model = jk.robots.load("ur5")
    lim = jk.Limits.from_model(model)
    lim = lim.replace(max_torque=TORQUE_FRACTION * np.asarray(lim.max_torque, dtype=float))
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.5, 31)
    return [jk.JerkProblem(t, rng.uniform(-0.3, 0.3, 6), rng.uniform(-1.0, 1.0, 6),
                           robot=model, limits=lim, a_start=0.0, a_end=0.0)
            for _ in range(count)]


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def _same(a, b):
    return all(x.trajectory.c.tobytes() == y.trajectory.c.tobytes()
               and x.objective == y.objective for x, y in zip(a, b, strict=True))


def _overhead(submit, shipped, records_arg, n):
    """Per problem, one at a time: round-trip time seen by the caller, the worker's
    own time (unpickling, solve, pickling the result is after it), their difference."""
    rows = []
    for data, key in shipped[:n]:
        t0 = time.perf_counter()
        ok, sol, worker_s, _ = submit(data, records_arg(key)).result()
        rows.append((time.perf_counter() - t0, worker_s))
    rt = statistics.median(r[0] for r in rows)
    w = statistics.median(r[1] for r in rows)
    return {"round_trip": rt, "worker": w, "overhead": rt - w, "fraction": (rt - w) / w}


def run(quick=False):
    import concurrent.futures as cf

    count = 8 if quick else 32
    probs = problems(count)
    load0 = os.getloadavg()
    res = {"count": count, "load_before": load0}
    # serial: the caller's own loop (one warm-up solve first: the build is not timed,
    # as the workers below are warmed up too)
    problems(1)[0].solve()
    ref, res["serial"] = _timed(lambda: [p.solve() for p in probs])
    res["solve"] = statistics.median(s.solve_time for s in ref)
    peaks = np.array([s.check.ratios["torque"] for s in ref])
    res["torque_peak"] = (float(peaks.min()), float(peaks.max()))
    # two local processes: cold (executor=2: a new pool per call) and warm (a kept pool)
    cold, res["proc_cold"] = _timed(lambda: batch.solve_many(probs, executor=2))
    pool = batch.process_pool(2)
    try:
        batch.solve_many(probs[:4], executor=pool)  # workers started, solvers built
        warm, res["proc_warm"] = _timed(lambda: batch.solve_many(probs, executor=pool))
        shipper = batch._Shipper()
        shipped = [shipper.payload(p, "p") for p in probs]
        caller = batch.versions()
        single = cf.ProcessPoolExecutor(1, mp_context=batch._context())
        try:
            def submit(data, robot):
                return single.submit(batch.run_task, data, robot, {}, caller)

            submit(shipped[0][0], shipper.records[shipped[0][1]]).result()  # started, built
            res["ovh_proc"] = _overhead(submit, shipped, lambda k: shipper.records[k],
                                        4 if quick else 12)
        finally:
            single.shutdown()
    finally:
        pool.shutdown()
    res["same_proc"] = _same(ref, cold) and _same(ref, warm)
    # what travels
    t0 = time.perf_counter()
    shipper = batch._Shipper()
    shipped = [shipper.payload(p, "p") for p in probs]
    res["ship"] = (time.perf_counter() - t0) / count
    res["payload"] = statistics.median(len(d) for d, _ in shipped)
    res["robot"] = sum(len(r.rnea) + len(r.model or b"") for r in shipper.records.values())
    res["result"] = len(pickle.dumps(dataclasses.replace(ref[0], dynamics=None)))
    # a two-worker Dask LocalCluster
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        res["dask"] = None
    else:
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=40) as cluster, \
                Client(cluster) as client:
            batch.solve_many(probs[:4], executor=client)  # imports, robots, builds
            got, res["dask"] = _timed(lambda: batch.solve_many(probs, executor=client))
            res["same_dask"] = _same(ref, got)
            robots = client.scatter({f"r-{k}": r for k, r in shipper.records.items()},
                                    broadcast=True)

            def dsubmit(data, robot):
                return client.submit(batch.run_task, data, robot, {}, batch.versions(),
                                     pure=False)

            res["ovh_dask"] = _overhead(dsubmit, shipped, lambda k: robots[f"r-{k}"],
                                        4 if quick else 12)
            # as solve_many sends them: several problems per task (batch.DASK_CHUNK at
            # most, a few tasks per worker), Dask's latency shared among them
            k = max(1, min(batch.DASK_CHUNK, count // 8))
            rows = []
            for j in range(0, min(len(shipped), (2 if quick else 4) * k), k):
                tasks = [(d, robots[f"r-{key}"] if key else None, {}, batch.versions())
                         for d, key in shipped[j:j + k]]
                t0 = time.perf_counter()
                outs = client.submit(batch.run_tasks, tasks, pure=False).result()
                rows.append((time.perf_counter() - t0, sum(o[2] for o in outs)))
            rt = statistics.median(r[0] for r in rows) / k
            w = statistics.median(r[1] for r in rows) / k
            res["ovh_dask_chunk"] = {"round_trip": rt, "worker": w, "overhead": rt - w,
                                     "fraction": (rt - w) / w, "k": k}
            noop = 50 if quick else 400
            t0 = time.perf_counter()
            client.gather(client.map(abs, range(-noop, 0), pure=False))
            res["dask_task"] = (time.perf_counter() - t0) / noop
            # Dask's own round trip for a task as long as a solve that is not ours
            # (a sleep): what any work of that length pays, one task at a time
            dur = res["ovh_dask"]["worker"]
            rows = []
            for _ in range(4 if quick else 12):
                t0 = time.perf_counter()
                client.submit(time.sleep, dur, pure=False).result()
                rows.append(time.perf_counter() - t0 - dur)
            res["dask_sleep"] = statistics.median(rows)
    res["load_after"] = os.getloadavg()
    return res


def _throughput(res, machines, workers=2):
    """Problems per second on ``machines`` with ``workers`` each: every worker spends a
    solve and the measured dispatch overhead per problem; the caller pickles each
    problem and the scheduler handles one task at a time, which caps the total."""
    ovh = res["ovh_dask_chunk"] if res.get("dask") else res["ovh_proc"]
    per_worker = 1.0 / (ovh["worker"] + ovh["overhead"])
    caller = 1.0 / (res["ship"] + res.get("dask_task", 0.0))
    return min(machines * workers * per_worker, caller), machines * workers * per_worker, caller


def markdown(res) -> str:
    n = res["count"]
    serial = res["serial"]
    rows = [["serial loop in the caller", fmt_time(serial), fmt_time(serial / n), "1x", ""],
            ["2 local processes, new pool per call (`executor=2`)", fmt_time(res["proc_cold"]),
             fmt_time(res["proc_cold"] / n), fmt_ratio(serial / res["proc_cold"]),
             "yes" if res["same_proc"] else "NO"],
            ["2 local processes, kept pool (`executor=batch.process_pool(2)`)",
             fmt_time(res["proc_warm"]), fmt_time(res["proc_warm"] / n),
             fmt_ratio(serial / res["proc_warm"]), "yes" if res["same_proc"] else "NO"]]
    if res.get("dask"):
        rows.append(["Dask LocalCluster, 2 worker processes", fmt_time(res["dask"]),
                     fmt_time(res["dask"] / n), fmt_ratio(serial / res["dask"]),
                     "yes" if res["same_dask"] else "NO"])
    out = ["## Many problems: `solve_many`", "",
           f"{n} UR5 problems (31 nodes, 1.5 s, at rest with zero end accelerations, start "
           "and goal drawn per problem), the URDF's velocity and position limits and torque "
           f"limits at {TORQUE_FRACTION:.0%} of its efforts (peak torque "
           f"{res['torque_peak'][0]:.2f}-{res['torque_peak'][1]:.2f} of the limit: the torque "
           "rows are in every NLP). Median Ipopt time per problem "
           f"{fmt_time(res['solve'])}. Machine load (1-minute load average) "
           f"{res['load_before'][0]:.2f} before and {res['load_after'][0]:.2f} after, on "
           f"{os.cpu_count()} cores: the ratios are as good as the load lets them be.", "",
           md_table(["route", "wall time", "per problem", "speed-up", "bitwise = serial"],
                    rows), ""]
    ovr = [["local process (1 worker)", res["ovh_proc"]]]
    if res.get("dask"):
        ovr.append(["Dask worker", res["ovh_dask"]])
        ch = res["ovh_dask_chunk"]
        ovr.append([f"Dask worker, {ch['k']} problems per task (as `solve_many` sends "
                    "them), per problem", ch])
    out += ["Per-problem overhead, one problem at a time: the caller's round trip minus the "
            "worker's own time (unpickling the problem, solving, checking):", "",
            md_table(["executor", "round trip", "worker", "overhead", "overhead / solve"],
                     [[name, fmt_time(o["round_trip"]), fmt_time(o["worker"]),
                       fmt_time(o["overhead"]), f"{o['fraction']:.1%}"] for name, o in ovr]),
            "",
            f"What travels: {res['payload'] / 1e3:.1f} kB per problem (pickled data, "
            f"{fmt_time(res['ship'])} to make in the caller), the robot once per worker "
            f"({res['robot'] / 1e3:.0f} kB: CasADi's serialization of its inverse dynamics "
            f"and the pickled model), {res['result'] / 1e3:.1f} kB per result."
            + (f" A no-op Dask task costs {fmt_time(res['dask_task'])} on this cluster, "
               f"and a task that sleeps as long as a solve "
               f"{fmt_time(res['dask_sleep'])} more than its sleep, one at a time: Dask's "
               "own latency, which the Dask overhead above includes (in a batch, tasks "
               "overlap it)." if res.get("dask_task") else ""), ""]
    rows = []
    for machines in (1, 2, 4, 16, 64, 256):
        got, workers_cap, caller_cap = _throughput(res, machines)
        rows.append([machines, 2 * machines, f"{got:.3g}/s",
                     "workers" if workers_cap <= caller_cap else "caller / scheduler"])
    out += ["Extrapolated throughput on N machines of two workers each (each worker: one "
            "solve plus the measured overhead per problem; the caller pickles each problem "
            "and the scheduler dispatches one task at a time, which caps the total):", "",
            md_table(["machines", "workers", "problems/s", "bound by"], rows)]
    return "\n".join(out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    print(markdown(run(a.quick)))
