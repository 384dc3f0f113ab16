"""Smoothness at equal duration and limits: jerkocp against Ruckig (jerk-limited,
time-synchronised to the same duration) and TOPP-RA (time-optimal along the straight
joint path, its limits scaled down until its duration equals ours).

Run ``python benchmarks/bench_smoothness.py [--quick]``; ``run_all.py`` collects it.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pinocchio as pin

import jerkocp as jk
from jerkocp.paper.demo import APPENDIX_MOTION

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import fmt_ratio, md_table, save_figure  # noqa: E402

DT = 1e-3  # sampling step of every metric (s)


def metrics(t, q, v, a, model=None):
    """J = integral of jerk^2 (jerk by finite differences of the acceleration at DT),
    peak |jerk|, peak |torque| and peak |d tau / dt| (per joint, max over joints)."""
    j = np.gradient(a, t, axis=0)
    out = {"J": float(np.sum(np.trapezoid(j**2, t, axis=0))), "duration": float(t[-1]),
           "peak_jerk": float(np.abs(j).max()),
           "peak_acc": np.abs(a).max(axis=0), "peak_vel": np.abs(v).max(axis=0)}
    if model is not None:
        data = model.createData()
        tau = np.array([pin.rnea(model, data, q[k], v[k], a[k]) for k in range(t.size)])
        out["tau"] = tau
        out["peak_torque"] = np.abs(tau).max(axis=0)
        out["torque_rate"] = float(np.abs(np.gradient(tau, t, axis=0)).max())
    out["jerk"] = j
    return out


def jerkocp_plan(case):
    t = np.linspace(0.0, case["T"], case["nodes"])
    lim = jk.Limits(max_velocity=case["vmax"], max_acceleration=case["amax"],
                    max_torque=case.get("tmax"))
    prob = jk.JerkProblem(t, case["q0"], case["q1"], robot=case.get("model"), limits=lim,
                          a_start=0.0, a_end=0.0)
    sol = prob.solve()
    ts = np.linspace(0.0, case["T"], int(round(case["T"] / DT)) + 1)
    s = sol.trajectory
    return ts, np.atleast_2d(s(ts).T).T, *(np.atleast_2d(s(ts, k).T).T for k in (1, 2))


def ruckig_plan(case, jmax):
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    dof = case["q0"].size
    otg = Ruckig(dof)
    inp = InputParameter(dof)
    inp.current_position = list(case["q0"])
    inp.target_position = list(case["q1"])
    inp.max_velocity = list(np.broadcast_to(case["vmax"], dof))
    inp.max_acceleration = list(np.broadcast_to(case["amax"], dof))
    inp.max_jerk = list(np.broadcast_to(jmax, dof))
    inp.minimum_duration = case["T"]
    traj = Trajectory(dof)
    res = otg.calculate(inp, traj)
    if res not in (Result.Working, Result.Finished):
        raise RuntimeError(f"Ruckig: {res}")
    ts = np.linspace(0.0, traj.duration, int(round(traj.duration / DT)) + 1)
    pva = [traj.at_time(float(x)) for x in ts]
    q, v, a = (np.array([p[k] for p in pva]) for k in range(3))
    return ts, q, v, a


def toppra_plan(case, scale):
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    ta.setup_logging("WARNING")
    dof = case["q0"].size
    ss = np.linspace(0.0, 1.0, 5)
    path = ta.SplineInterpolator(ss, np.linspace(case["q0"], case["q1"], 5), bc_type="natural")
    v = np.broadcast_to(case["vmax"], dof) * scale
    a = np.broadcast_to(case["amax"], dof) * scale**2
    cons = [constraint.JointVelocityConstraint(np.c_[-v, v]),
            constraint.JointAccelerationConstraint(np.c_[-a, a])]
    if case.get("tmax") is not None:
        model = case["model"]
        data = model.createData()

        def inv_dyn(q, qd, qdd):
            return pin.rnea(model, data, q, qd, qdd)

        tl = np.asarray(case["tmax"], float)
        cons.append(constraint.JointTorqueConstraint(inv_dyn, np.c_[-tl, tl], np.zeros(dof)))
    inst = algo.TOPPRA(cons, path, parametrizer="ParametrizeConstAccel", gridpoints=
                       np.linspace(0, 1, 201))
    traj = inst.compute_trajectory()
    if traj is None:
        raise RuntimeError("TOPP-RA: no parametrization")
    ts = np.linspace(0.0, traj.duration, int(round(traj.duration / DT)) + 1)
    return ts, traj(ts), traj(ts, 1), traj(ts, 2)


def toppra_equal_duration(case):
    """Bisection on the limit scale until TOPP-RA's duration equals ours."""
    ts = toppra_plan(case, 1.0)[0]
    if ts[-1] >= case["T"]:
        return toppra_plan(case, 1.0), 1.0
    lo, hi = 1e-3, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        dur = toppra_plan(case, mid)[0][-1]
        lo, hi = (mid, hi) if dur > case["T"] else (lo, mid)
        if abs(dur - case["T"]) < 2 * DT:
            break
    return toppra_plan(case, hi), hi


def cases(quick=False):
    out = []
    out.append({"name": "paper motion (1 joint, 0.2 -> 0.8 rad, 2 s)", "key": "paper",
                "q0": np.array([0.2]), "q1": np.array([0.8]), "T": 2.0,
                "nodes": 41 if quick else 101, "vmax": 0.5, "amax": 1.0,
                "jerks": [1.5, 5.0] if quick else [1.5, 3.0, 10.0, 100.0]})
    if quick:
        return out
    mo = APPENDIX_MOTION
    app = jk.robots.appendix_a()
    out.append({"name": "Appendix A robot, six axes, 3 s, torque limits", "key": "appendix_a",
                "q0": np.array(mo["q_start"]), "q1": np.array(mo["q_end"]), "T": 3.0,
                "nodes": 101, "model": app, "vmax": np.asarray(app.velocityLimit),
                "amax": np.array([2.5, 1.5, 1.5, 2.5, 2.0, 3.0]),
                "tmax": np.array(mo["max_torque"]), "jerks": [3.0, 10.0, 100.0]})
    ur5 = jk.robots.load("ur5")
    out.append({"name": "UR5, six axes, 2 s, torque limits", "key": "ur5",
                "q0": np.array([0.0, -1.2, 1.0, -0.5, 0.3, 0.0]),
                "q1": np.array([1.5, -0.4, 0.2, -1.5, -0.8, 1.0]), "T": 2.0, "nodes": 51,
                "model": ur5, "vmax": np.asarray(ur5.velocityLimit),
                "amax": np.array([3.0, 2.0, 2.0, 3.0, 3.0, 3.0]),
                "tmax": np.array([5.5, 150.0, 150.0, 0.49, 0.57, 28.0]),
                "jerks": [5.0, 20.0, 200.0]})
    return out


def run(quick=False):
    res = []
    for case in cases(quick):
        print(f"bench_smoothness: {case['key']}", file=sys.stderr)
        model = case.get("model")
        rows = {}
        ours = metrics(*jerkocp_plan(case), model)
        rows["jerkocp"] = ours
        for jm in case["jerks"]:
            try:
                rows[f"Ruckig, max_jerk {jm:g}"] = metrics(*ruckig_plan(case, jm), model)
            except (RuntimeError, ImportError) as exc:
                rows[f"Ruckig, max_jerk {jm:g}"] = {"error": str(exc)}
        try:
            plan, scale = toppra_equal_duration(case)
            m = metrics(*plan, model)
            m["scale"] = scale
            m["duration"] = float(plan[0][-1])
            rows["TOPP-RA"] = m
        except (RuntimeError, ImportError, ValueError) as exc:
            rows["TOPP-RA"] = {"error": str(exc)}
        res.append({"case": case, "rows": rows})
    return res


def markdown(res, figdir=None) -> str:
    out = ["## Smoothness at equal duration and limits", "",
           "Rest-to-rest with zero end accelerations, the same duration and the same "
           "velocity and acceleration limits (and torque limits where jerkocp and TOPP-RA "
           "take them). Ruckig: `minimum_duration` set to the same duration, a range of "
           "jerk limits. TOPP-RA: time-optimal along the straight joint path "
           "(`ParametrizeConstAccel`, 201 grid points), its velocity and acceleration "
           "limits scaled by c and c^2 until its duration equals ours. All metrics from "
           f"samples every {DT * 1e3:g} ms, jerk and torque rate by finite differences; "
           "ratios are peer / jerkocp (below 1 is smoother). A peer whose duration is "
           "longer than ours could not meet it under those limits (Ruckig with a low "
           "jerk limit, TOPP-RA with torque limits): its numbers are not at equal "
           "duration and are shown for reference.", ""]
    for item in res:
        case, rows = item["case"], item["rows"]
        ours = rows["jerkocp"]
        has_tau = "peak_torque" in ours
        header = ["planner", "duration [s]", "J (int jerk^2)", "J ratio", "peak jerk ratio"]
        if has_tau:
            header += ["peak torque ratio (max over joints)", "torque-rate ratio"]
        table = []
        for name, m in rows.items():
            if "error" in m:
                table.append([name, m["error"]] + ["-"] * (len(header) - 2))
                continue
            r = [name + (f" (limits x{m['scale']:.3f})" if "scale" in m else ""),
                 f"{m['duration']:.3f}", f"{m['J']:.4g}", fmt_ratio(m["J"] / ours["J"]),
                 fmt_ratio(m["peak_jerk"] / ours["peak_jerk"])]
            if has_tau:
                r += [fmt_ratio(float(np.max(m["peak_torque"] / ours["peak_torque"]))),
                      fmt_ratio(m["torque_rate"] / ours["torque_rate"])]
            table.append(r)
        out += [f"### {case['name']}", "", md_table(header, table), ""]
    if figdir is not None:
        out += [_plot(item, figdir) for item in res]
    return "\n".join(out)


def _plot(item, figdir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = item["rows"]
    has_tau = "tau" in rows["jerkocp"]
    fig, axes = plt.subplots(2 if has_tau else 1, 1, figsize=(9, 6.5 if has_tau else 3.5),
                             squeeze=False)
    j = 0
    for name, m in rows.items():
        if "error" in m:
            continue
        t = np.arange(m["jerk"].shape[0]) * DT
        axes[0, 0].plot(t, m["jerk"][:, j], lw=1, label=name)
        if has_tau:
            axes[1, 0].plot(t, m["tau"][:, j], lw=1, label=name)
    axes[0, 0].set_ylabel("jerk, joint 1 [rad/s$^3$]")
    axes[0, 0].set_yscale("symlog", linthresh=10)
    axes[0, 0].legend(fontsize=7)
    if has_tau:
        axes[1, 0].set_ylabel("torque, joint 1 [N m]")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(item["case"]["name"])
    return save_figure(fig, figdir, f"smoothness_{item['case']['key']}.png",
                       "jerk and torque profiles")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    print(markdown(run(a.quick)))
