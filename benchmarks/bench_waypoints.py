"""Time-optimal motion through waypoints: planners that time a path through given joint
waypoints "as fast as the limits allow", on the UR5 (six joints).

Peers: TOPP-RA (``toppra``, velocity and acceleration limits, a cubic spline through
the waypoints) and COPP (``copp-py``: TOPP2-RA, acceleration-limited, and the
jerk-limited TOPP3 as an LP and as an SOCP, on COPP's own quintic spline through the
waypoints). jerkocp's own planners enter through :func:`jerkocp_rows` once
``jerkocp.time_optimal`` exists. Every plan is sampled on the same 1 kHz grid and
measured by the same code (:func:`measure`).

Run ``python benchmarks/bench_waypoints.py [--quick] [--figdir DIR]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import jerkocp as jk

sys.path.insert(0, str(Path(__file__).parent))
from _common import fmt_ratio, fmt_time, md_table, save_figure, timeit  # noqa: E402

DT = 1e-3  # sampling step of every metric (s)
FINE = 10  # the second J is sampled FINE times as often
SEED = 20240611  # the waypoint generator's seed (one stream per waypoint count)
STEP = 0.3  # standard deviation of a joint's move per waypoint (rad)
MARGIN = 0.2  # waypoints keep this far inside the position limits (rad)
AMAX = 5.0  # rad/s^2, every joint
JMAX = 50.0  # rad/s^3, every joint
WAYPOINTS = (11, 21, 51, 101)
PLOT_CASE = 21  # waypoint count of the plotted case
REPEAT = 3  # timed runs per planner and case (the median is reported)
COPP_ROUNDS = 2  # TOPP3 linearisation rounds (the first around TOPP2-RA's profile)
SMOOTH_SUBDIVISIONS = 12  # time_optimal's smoothing intervals per segment in its own row


# --------------------------------------------------------------------------- cases


def random_walk(n, model, rng):
    """``n`` waypoints (n, dof): a random walk from a mid-range start, each joint moving
    by normal(0, STEP) per waypoint, reflected at the position limits less MARGIN."""
    lo = np.asarray(model.lowerPositionLimit) + MARGIN
    hi = np.asarray(model.upperPositionLimit) - MARGIN
    q = np.empty((n, model.nq))
    q[0] = rng.uniform(-1.0, 1.0, model.nq) * np.minimum(1.0, hi)
    for k in range(1, n):
        x = q[k - 1] + rng.normal(0.0, STEP, model.nq)
        x = np.where(x > hi, 2 * hi - x, x)
        q[k] = np.where(x < lo, 2 * lo - x, x)
    return q


def cases(quick=False):
    model = jk.robots.load("ur5")
    vmax = np.asarray(model.velocityLimit, float)
    out = []
    for n in WAYPOINTS[:1] if quick else WAYPOINTS:
        wp = random_walk(n, model, np.random.default_rng([SEED, n]))
        out.append({"name": f"UR5, {n} waypoints", "key": f"ur5_{n}", "n": n,
                    "waypoints": wp, "model": model, "vmax": vmax,
                    "amax": np.full(model.nq, AMAX), "jmax": np.full(model.nq, JMAX),
                    "chord": float(np.linalg.norm(np.diff(wp, axis=0), axis=1).sum())})
    return out


# --------------------------------------------------------------------- measurement


class Plan:
    """A planner's answer: its duration and ``evaluate(t) -> (q, v, a)`` (each
    (len(t), dof)) on any times in [0, duration]."""

    def __init__(self, duration, evaluate, note=""):
        self.duration = float(duration)
        self.evaluate = evaluate
        self.note = note


def sample(plan, case, dt=None):
    """Samples every ``dt`` (default DT; the last step adjusted to end at the duration),
    with one sample at rest before the start and one after the end: a step of
    acceleration at either end counts as jerk, as it does between any two samples."""
    T = plan.duration
    dt = DT if dt is None else dt
    t = np.linspace(0.0, T, max(2, int(round(T / dt)) + 1))
    q, v, a = (np.asarray(x, float) for x in plan.evaluate(t))
    h = t[1] - t[0]
    wp = case["waypoints"]
    zero = np.zeros((1, wp.shape[1]))
    t = np.concatenate([[-h], t, [T + h]])
    q = np.concatenate([wp[:1], q, wp[-1:]])
    v = np.concatenate([zero, v, zero])
    a = np.concatenate([zero, a, zero])
    return t, q, v, a


def measure(plan, case, keep_profile=False):
    """The same metrics for every planner, from the samples of :func:`sample`:
    J = integral of jerk^2 summed over joints and peak |jerk| (jerk by central
    differences of the acceleration), peak |d tau/dt| over joints (torques by
    ``pinocchio.rnea``, rate by central differences), the worst ratio to the limit of
    |v|, |a| and |jerk| over samples and joints, and the largest position error at
    the two ends (``end_error``)."""
    t, q, v, a = sample(plan, case)
    j = np.gradient(a, t, axis=0)
    # the same J sampled ten times as often: a planner's whose accelerations jump grows
    # with the rate (about tenfold), an exact integral's does not
    tf, _, _, af = sample(plan, case, DT / FINE)
    jf = np.gradient(af, tf, axis=0)
    model = case["model"]
    data = model.createData()
    tau = np.array([pin.rnea(model, data, q[k], v[k], a[k]) for k in range(t.size)])
    dtau = np.gradient(tau, t, axis=0)
    wp = case["waypoints"]
    out = {"duration": plan.duration,
           "J": float(np.sum(np.trapezoid(j**2, t, axis=0))),
           "J_fine": float(np.sum(np.trapezoid(jf**2, tf, axis=0))),
           "peak_jerk": float(np.abs(j).max()),
           "torque_rate": float(np.abs(dtau).max()),
           "over_v": float((np.abs(v) / case["vmax"]).max()) - 1.0,
           "over_a": float((np.abs(a) / case["amax"]).max()) - 1.0,
           "over_j": float((np.abs(j) / case["jmax"]).max()) - 1.0,
           "end_error": float(max(np.abs(q[1] - wp[0]).max(), np.abs(q[-2] - wp[-1]).max())),
           "note": plan.note}
    if keep_profile:
        out["profile"] = {"t": t, "v": v[:, 0], "a": a[:, 0], "j": j[:, 0]}
    return out


def fresh_build():
    """Forget jerkocp's built solvers: the next call builds its NLP as a first call in
    a process does (the compiled dynamics kernels stay on disk)."""
    jk.ocp.solvers.BUILT.clear()


def first_and_median(solve, repeat):
    """``(result, first, median)``: the result and wall time of a first call of
    ``solve()`` (jerkocp's NLP built anew), and the median of ``repeat`` more."""
    fresh_build()
    t0 = time.perf_counter()
    result = solve()
    first = time.perf_counter() - t0
    return result, first, timeit(solve, repeat=repeat, number=1, warmup=0)


def run_planner(solve, case, repeat, keep_profile=False):
    """Wall time of the first call of ``solve()`` (for jerkocp with its NLP built anew:
    build + solve), the median of ``repeat`` more (the whole call a user makes, up to a
    trajectory object; the 1 kHz sampling is not timed), and the metrics of its plan."""
    try:
        plan, first, t = first_and_median(solve, repeat)
        out = measure(plan, case, keep_profile)
    except ImportError as exc:
        return {"error": f"not installed ({exc.name})"}
    except Exception as exc:  # noqa: BLE001 - a peer's failure is a result, not a crash
        msg = (str(exc).splitlines() or [""])[0][:120]
        return {"error": f"{type(exc).__name__}: {msg}"}
    out["time"] = t
    out["first"] = first
    return out


# ------------------------------------------------------------------------- TOPP-RA


def toppra_solve(case, gridpoints=None):
    """TOPP-RA through the waypoints: ``SplineInterpolator`` (scipy CubicSpline,
    not-a-knot) on the cumulative chord length (the path parameter toppra's examples
    ask for), joint velocity and acceleration constraints (default collocation),
    ``ParametrizeConstAccel``; ``gridpoints`` uniform in the path parameter, or
    ``None``: toppra's own choice, as its examples call it (``propose_gridpoints``:
    segments halved until each is at most 0.05 long in the path parameter and its
    estimated interpolation error ``0.5 |p''| ds^2`` is below 1e-3)."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    wp = case["waypoints"]
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
    path = ta.SplineInterpolator(ss, wp)
    v, a = case["vmax"], case["amax"]
    cons = [constraint.JointVelocityConstraint(np.c_[-v, v]),
            constraint.JointAccelerationConstraint(np.c_[-a, a])]
    grid = None if gridpoints is None else np.linspace(0.0, ss[-1], gridpoints)
    inst = algo.TOPPRA(cons, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory()
    if traj is None:
        raise RuntimeError(f"TOPP-RA: no parametrization ({inst.problem_data.return_code})")

    def evaluate(t):
        t = np.clip(t, 0.0, traj.duration)
        return traj(t), traj(t, 1), traj(t, 2)

    note = f"{len(inst.problem_data.gridpoints)} gridpoints" if gridpoints is None else ""
    return Plan(traj.duration, evaluate, note)


# ---------------------------------------------------------------------------- COPP


def copp_solve(case, order, intervals, solver="lp", rounds=COPP_ROUNDS):
    """COPP through the waypoints: ``Path.from_waypoints`` (COPP's quintic spline,
    uniform parameter s in [0, 1], zero end derivatives), ``intervals + 1`` uniform
    stations, axial velocity, acceleration (and for ``order == 3`` jerk) limits, then
    TOPP2-RA; for ``order == 3`` its profile caps a(s) (``amax_substitute``) and is the
    first linearisation of ``rounds`` TOPP3 solves (``solver``: "lp" or "socp"), each
    linearised around the previous one's a(s). Rest to rest (a = b = 0 at both ends)."""
    import copp_py as copp

    wp = np.ascontiguousarray(case["waypoints"], dtype=np.float64)
    dof = wp.shape[1]
    path = copp.Path.from_waypoints(wp)
    n = intervals + 1
    s = np.linspace(*path.s_range, n)
    robot = copp.Robot(dof, capacity=n)
    robot.append_s(s)
    if order == 2:
        robot.set_q_from_path_2nd(path, 0, n)
    else:
        robot.set_q_from_path_3rd(path, 0, n)
    v, a, j = case["vmax"], case["amax"], case["jmax"]
    robot.add_velocity_limits(v, -v, start_idx_s=0, length=n)
    robot.add_acceleration_limits(a, -a, start_idx_s=0, length=n)
    if order == 3:
        robot.add_jerk_limits(j, -j, start_idx_s=0, length=n)
    prob2 = copp.solver.topp2_ra.Problem(robot.constraints, idx_s_interval=(0, n - 1),
                                         a_boundary=(0.0, 0.0))
    a_ra = copp.solver.topp2_ra.solve(prob2, copp.solver.topp2_ra.Options())
    if order == 2:
        t_final, t_s = copp.interpolation.s_to_t_topp2(s, a_ra, 0.0)
        prof = {"a": np.asarray(a_ra), "b": None, "stationary": (0, 0)}
        return Plan(t_final, _copp_evaluator(copp, path, s, prof, t_s))
    robot.constraints.amax_substitute(a_ra, 0)
    mod = copp.solver.topp3_lp if solver == "lp" else copp.solver.topp3_socp
    options = mod.Options(allow_almost_solved=True)
    lin = a_ra
    for _ in range(rounds):
        prob3 = mod.Problem(robot.constraints, lin, idx_s_start=0, a_boundary=(0.0, 0.0),
                            b_boundary=(0.0, 0.0), num_stationary_max=1)
        profile = mod.solve(prob3, options)
        lin = profile.a
    t_final, t_s = copp.interpolation.s_to_t_topp3(s, profile, 0.0)
    prof = {"a": np.asarray(profile.a), "b": np.asarray(profile.b),
            "stationary": tuple(profile.num_stationary), "profile": profile}
    return Plan(t_final, _copp_evaluator(copp, path, s, prof, t_s))


def _copp_evaluator(copp, path, s, prof, t_s):
    """``evaluate(t)`` of a COPP plan: s(t) from COPP's own inverse map
    (``t_to_s_topp{2,3}_samples``), then ds/dt and d2s/dt2 at s(t) from the profile
    under COPP's between-station model, and the chain rule through the path:
    v = q' sd, a = q'' sd^2 + q' sdd."""

    def evaluate(t):
        t = np.clip(np.asarray(t, float), 0.0, t_s[-1])
        if prof["b"] is None:
            st = copp.interpolation.t_to_s_topp2_samples(s, prof["a"], t_s, t)
        else:
            st = copp.interpolation.t_to_s_topp3_samples(s, prof["profile"], t_s, t)
        st = np.clip(np.nan_to_num(np.asarray(st), nan=s[-1]), s[0], s[-1])
        sd2, sdd = copp_speed(s, prof, st)
        d = path.evaluate_up_to_2nd(st)
        dq, ddq = np.asarray(d.dq), np.asarray(d.ddq)
        sd = np.sqrt(np.maximum(sd2, 0.0))[:, None]
        return np.asarray(d.q), dq * sd, ddq * sd**2 + dq * sdd[:, None]

    return evaluate


def copp_speed(s, prof, st):
    """(ds/dt)^2 and d2s/dt2 at path positions ``st`` under COPP's model between
    stations (its ``s_to_t``/``t_to_s`` functions): second order, a(s) linear on each
    interval (d2s/dt2 constant); third order, b = d2s/dt2 linear in s on each interval
    (a(s) quadratic), and a stationary start (end) interval of constant d3s/dt3 from
    (to) rest, on which s - s0 grows as t^3."""
    a, b = prof["a"], prof["b"]
    k = np.clip(np.searchsorted(s, st, side="right") - 1, 0, s.size - 2)
    x = st - s[k]
    h = s[k + 1] - s[k]
    if b is None:
        slope = (a[k + 1] - a[k]) / h
        return a[k] + slope * x, 0.5 * slope
    c = (b[k + 1] - b[k]) / h
    sd2 = a[k] + 2.0 * b[k] * x + c * x**2
    sdd = b[k] + c * x
    n0, n1 = prof["stationary"]
    if n0 > 0:  # s - s0 = d t^3 up to station n0: a = a_n0 (x/L)^(4/3)
        L, a_st = s[n0] - s[0], a[n0]
        m = st <= s[n0]
        x0 = np.maximum(st[m] - s[0], 0.0)
        sd2[m] = a_st * (x0 / L) ** (4.0 / 3.0)
        sdd[m] = 2.0 / 3.0 * a_st * np.cbrt(x0) / L ** (4.0 / 3.0)
    if n1 > 0:
        i = s.size - 1 - n1
        L, a_st = s[-1] - s[i], a[i]
        m = st >= s[i]
        x1 = np.maximum(s[-1] - st[m], 0.0)
        sd2[m] = a_st * (x1 / L) ** (4.0 / 3.0)
        sdd[m] = -2.0 / 3.0 * a_st * np.cbrt(x1) / L ** (4.0 / 3.0)
    return sd2, sdd


# ------------------------------------------------------------------ jerkocp's hook


def _jk_plan(sol):
    traj = sol.trajectory

    def evaluate(t):
        t = np.clip(t, 0.0, sol.duration)
        return traj(t), traj(t, 1), traj(t, 2)

    return Plan(sol.duration, evaluate, f"{sol.iterations} it")


#: TimeJerkProblem's weight on the duration (min k_T T + J; rad^2/s^5 per second)
TIME_WEIGHT = 1e3


def jerkocp_rows(case, repeat=REPEAT, keep_profile=False, peers=None):
    """jerkocp's planners on the case, measured like the peers: ``time_optimal`` (the
    shortest motion), ``time_optimal`` with the ``slack`` that gives COPP TOPP3's
    duration (equal duration: compare the jerk), the same on ``SMOOTH_SUBDIVISIONS``
    intervals per segment in the smoothing solve, and ``TimeJerkProblem`` with a weight
    on the duration (four equal intervals per segment, then four free ones; rest to
    rest with zero end accelerations like the others)."""
    limits = jk.Limits(max_velocity=case["vmax"], max_acceleration=AMAX, max_jerk=JMAX)
    wp = case["waypoints"]
    rows = {}
    rows["jerkocp time_optimal"] = run_planner(
        lambda: _jk_plan(jk.time_optimal(wp, limits=limits)), case, repeat, keep_profile)
    fastest = rows["jerkocp time_optimal"].get("duration")
    copp = next((m for name, m in (peers or {}).items()
                 if name.startswith("COPP TOPP3-SOCP") and "error" not in m), None)
    if fastest and copp and copp["duration"] > fastest:
        slack = copp["duration"] / fastest - 1.0
        rows[f"jerkocp time_optimal, slack {100 * slack:.1f} % (COPP TOPP3's duration)"] = \
            run_planner(lambda: _jk_plan(jk.time_optimal(wp, limits=limits, slack=slack)),
                        case, repeat, keep_profile)
        # the smoothing on three times the intervals (not plotted: it would overlay the
        # row above)
        rows[f"jerkocp time_optimal, slack {100 * slack:.1f} %, smooth_subdivisions "
             f"{SMOOTH_SUBDIVISIONS}"] = run_planner(
            lambda: _jk_plan(jk.time_optimal(wp, limits=limits, slack=slack,
                                             smooth_subdivisions=SMOOTH_SUBDIVISIONS)),
            case, repeat)
    rows[f"jerkocp TimeJerkProblem, time_weight {TIME_WEIGHT:g}"] = run_planner(
        lambda: _jk_plan(jk.TimeJerkProblem(wp, time_weight=TIME_WEIGHT, limits=limits,
                                            a_start=0.0, a_end=0.0,
                                            subdivisions=4).solve()),
        case, repeat, keep_profile)
    # the same with every interval's duration free (a 0.2 % lower optimum of k_T T + J,
    # a harder NLP; not plotted: it would overlay the row above)
    rows[f"jerkocp TimeJerkProblem, time_weight {TIME_WEIGHT:g}, equal_intervals=False"] = \
        run_planner(lambda: _jk_plan(jk.TimeJerkProblem(
            wp, time_weight=TIME_WEIGHT, limits=limits, a_start=0.0, a_end=0.0,
            subdivisions=4, equal_intervals=False).solve()), case, repeat)
    return rows


# ----------------------------------------------------------------------------- run


def planners(quick=False):
    """(name, solve(case)) of every peer: TOPP-RA on its default gridpoints, then on
    N + 1 uniform ones and COPP on N + 1 stations, N = 1000 and 200 (quick: 200 only)."""
    out = [("TOPP-RA, its default gridpoints", toppra_solve)]
    for n in (200,) if quick else (1000, 200):
        if n == 1000 or quick:
            out.append((f"TOPP-RA, {n + 1} gridpoints",
                        lambda c, n=n: toppra_solve(c, n + 1)))
        out.append((f"COPP TOPP2-RA, N={n}", lambda c, n=n: copp_solve(c, 2, n)))
        for solver in ("lp", "socp"):
            out.append((f"COPP TOPP3-{solver.upper()}, N={n}",
                        lambda c, n=n, solver=solver: copp_solve(c, 3, n, solver)))
    return out


def _import_peers():
    """Import the peers before timing (their first call is then not an import)."""
    for name in ("toppra", "copp"):
        try:
            __import__(name)
        except ImportError:
            pass


#: the torque case: UR5 joint limits, these torque limits (shoulder 60 N m, elbow 40 N m)
TORQUE_LIMITS = [150.0, 60.0, 40.0, 28.0, 28.0, 28.0]
TORQUE_WAYPOINTS = [[0.0, -1.2, 1.0, 0.0, 0.0, 0.0], [0.8, -0.4, 0.2, 0.3, 0.2, 0.1],
                    [1.5, -1.4, 1.3, 0.5, 0.5, 0.2]]


def torque_case(repeat):
    """``time_optimal`` through three UR5 waypoints with torque limits: first call
    (build + solve; the dynamics kernels compiled beforehand, as by ``jerkocp compile``),
    median of ``repeat`` more, and the true peak torque over its limit from
    ``pinocchio.rnea`` at 1 kHz and at every node."""
    model = jk.robots.load("ur5")
    lim = jk.Limits.from_model(model, max_acceleration=6.0, max_jerk=60.0,
                               max_torque=TORQUE_LIMITS)
    wp = np.array(TORQUE_WAYPOINTS)

    def solve():
        return jk.time_optimal(wp, limits=lim, robot=model)

    solve()  # compiles the kernels if they are not cached yet
    sol, first, t = first_and_median(solve, repeat)
    traj = sol.trajectory
    ts = np.unique(np.r_[np.arange(0.0, sol.duration, DT), traj.x])
    data = model.createData()
    tau = np.array([pin.rnea(model, data, traj(x), traj(x, 1), traj(x, 2)) for x in ts])
    return {"first": first, "time": t, "duration": sol.duration,
            "iterations": sol.iterations,
            "over_tau": float((np.abs(tau) / lim.max_torque).max()) - 1.0}


def run(quick=False):
    repeat = 1 if quick else REPEAT
    t0 = time.perf_counter()
    _import_peers()
    res = []
    for case in cases(quick):
        keep = case["n"] == PLOT_CASE or quick
        rows = {}
        for name, solve in planners(quick):
            print(f"bench_waypoints: {case['key']}: {name}", file=sys.stderr)
            rows[name] = run_planner(lambda s=solve, c=case: s(c), case, repeat, keep)
        rows.update(jerkocp_rows(case, repeat, keep, peers=rows))
        res.append({"case": {k: v for k, v in case.items() if k != "model"}, "rows": rows})
    print("bench_waypoints: UR5 through 3 waypoints with torque limits", file=sys.stderr)
    torque = torque_case(repeat)
    return {"cases": res, "quick": quick, "repeat": repeat, "torque": torque,
            "wall": time.perf_counter() - t0}


# ------------------------------------------------------------------------ markdown


def _pct(x):
    return f"{100 * x:+.1f} %"


def markdown(res, figdir=None) -> str:
    out = ["## Time-optimal through waypoints", "",
           "Random-walk joint paths for the UR5 (six joints; each joint moves by "
           f"normal(0, {STEP:g}) rad per waypoint, reflected {MARGIN:g} rad inside the "
           f"position limits; seeded), rest to rest, limits: the URDF's velocity limits, "
           f"{AMAX:g} rad/s^2 and {JMAX:g} rad/s^3 on every joint. Each planner is "
           "asked for the fastest motion through the waypoints its own way. TOPP-RA "
           "(`toppra`): `SplineInterpolator` (cubic, not-a-knot) on the cumulative "
           "chord length, `JointVelocityConstraint` + `JointAccelerationConstraint`, "
           "`ParametrizeConstAccel`; no jerk limit; the gridpoints its own choice, as "
           "toppra's examples call it (`propose_gridpoints`: segments halved until each "
           "is at most 0.05 long in the path parameter and its estimated interpolation "
           "error below 1e-3; the reference of the ratios), or N+1 uniform in the path "
           "parameter. COPP (`copp-py`): its quintic spline through the waypoints on a "
           "uniform parameter, N+1 uniform stations; TOPP2-RA (velocity and "
           "acceleration), TOPP3 (also jerk; Clarabel as LP or SOCP) seeded by "
           f"TOPP2-RA and linearised {COPP_ROUNDS} times. So the geometric paths differ "
           "(cubic on chord length against quintic on a uniform parameter) and the "
           "durations also compare the paths.", "",
           "First call: the first in the process (jerkocp: its NLP built anew, build + "
           "solve; the peers imported beforehand). "
           f"Time: median of {res['repeat']} more runs of the whole call a user makes "
           "(path, constraints, solve, up to a trajectory object or s-t map; not the "
           "sampling), ratio to TOPP-RA with its default gridpoints; jerkocp reuses its "
           "built NLP for a path of the same length. All metrics from samples every "
           f"{DT * 1e3:g} ms (COPP: its own s(t) inverse map at those times, speeds "
           "from its profile, velocities and accelerations by the chain rule through "
           "the path), with the robot at rest one sample before and after: jerk by "
           "central differences of the acceleration (a planner without a jerk limit "
           "shows its acceleration steps as jerk of order step/2 ms), J = integral of "
           "jerk^2 summed over joints (each acceleration step adds step^2 / 2 ms to it, "
           "so a planner without a jerk limit has a J that doubles with the sampling "
           "rate and is infinite in continuous time; jerkocp's is the exact integral of "
           "its piecewise-constant jerk, at any rate; the next column samples "
           f"{FINE:g} times as often, DT / {FINE:g}), torque rate by central "
           "differences of "
           "`pinocchio.rnea` torques. v, a, j over: the largest of |v|/vmax, |a|/amax, "
           "|j|/jmax over samples and joints, minus 1 (negative: under the limit).", ""]
    header = ["planner", "first call", "time", "time / TOPP-RA", "duration [s]",
              "duration / TOPP-RA",
              "J [rad^2/s^5]", f"J at {FINE * 1e-3 / DT:g} kHz", "peak jerk [rad/s^3]",
              "peak dtau/dt [N m/s]",
              "v over", "a over", "j over"]
    for item in res["cases"]:
        case, rows = item["case"], item["rows"]
        ref = next((m for name, m in rows.items()
                    if name.startswith("TOPP-RA") and "error" not in m), None)
        table = []
        for name, m in rows.items():
            if "error" in m:
                table.append([name, m["error"]] + ["-"] * (len(header) - 2))
                continue
            label = name + (f" ({m['note']})" if m.get("note") else "")
            table.append([label, fmt_time(m["first"]), fmt_time(m["time"]),
                          fmt_ratio(m["time"] / ref["time"]) if ref else "n/a",
                          f"{m['duration']:.3f}",
                          fmt_ratio(m["duration"] / ref["duration"]) if ref else "n/a",
                          f"{m['J']:.4g}", f"{m['J_fine']:.4g}", f"{m['peak_jerk']:.4g}",
                          f"{m['torque_rate']:.4g}", _pct(m["over_v"]), _pct(m["over_a"]),
                          _pct(m["over_j"])])
        out += [f"### {case['name']} (chord length {case['chord']:.2f} rad)", "",
                md_table(header, table), ""]
    tq = res["torque"]
    out += ["### UR5 through 3 waypoints, torque limits", "",
            "`time_optimal` with the URDF's velocity and position limits, acceleration "
            "6 rad/s^2, jerk 60 rad/s^3 and torque limits "
            f"{', '.join(f'{x:g}' for x in TORQUE_LIMITS)} N m (shoulder 60, elbow 40), "
            "rest to rest. First call: the NLP built anew (the dynamics kernels compiled "
            "beforehand, as `jerkocp compile ur5` does); then the median of "
            f"{res['repeat']} calls. Torque over: the largest |tau|/limit minus 1 by "
            f"`pinocchio.rnea` every {DT * 1e3:g} ms and at every node.", "",
            md_table(["first call", "time", "duration [s]", "Ipopt iterations",
                      "torque over"],
                     [[fmt_time(tq["first"]), fmt_time(tq["time"]),
                       f"{tq['duration']:.4f}", str(tq["iterations"]),
                       _pct(tq["over_tau"])]]), ""]
    if figdir is not None:
        out.append(_plot(res, figdir))
    return "\n".join(out)


def _plot(res, figdir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    item = next((c for c in res["cases"] if c["case"]["n"] == PLOT_CASE), res["cases"][0])
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for name, m in item["rows"].items():
        if "profile" not in m or "N=200" in name and not res["quick"]:
            continue
        p = m["profile"]
        ls = "--" if "LP" in name else "-"  # TOPP3-LP and -SOCP nearly coincide
        for ax, key in zip(axes, ("v", "a", "j"), strict=True):
            ax.plot(p["t"], p[key], lw=0.9, ls=ls, label=name)
    c = item["case"]
    for ax, key, unit, lim in zip(axes, ("velocity", "acceleration", "jerk"),
                                  ("rad/s", "rad/s$^2$", "rad/s$^3$"),
                                  (c["vmax"][0], c["amax"][0], c["jmax"][0]), strict=True):
        ax.axhline(lim, color="k", lw=0.6, ls=":")
        ax.axhline(-lim, color="k", lw=0.6, ls=":")
        ax.set_ylabel(f"{key}, joint 1 [{unit}]")
        ax.grid(alpha=0.3)
    axes[2].set_yscale("symlog", linthresh=JMAX)
    axes[2].set_yticks([-1e4, -1e3, -JMAX, 0, JMAX, 1e3, 1e4],
                       ["$-10^4$", "$-10^3$", f"{-JMAX:g}", "0", f"{JMAX:g}", "$10^3$",
                        "$10^4$"])
    axes[0].legend(fontsize=7, ncol=2)
    axes[2].set_xlabel("time [s]")
    fig.suptitle(f"{c['name']}: joint 1 (dotted: the limits)")
    return save_figure(fig, figdir, "waypoints_profiles.png",
                       f"joint 1 profiles through {c['n']} waypoints")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--figdir", default=None, help="where to write waypoints_profiles.png")
    a = ap.parse_args()
    r = run(a.quick)
    print(markdown(r, a.figdir))
    print(f"\n(bench_waypoints: {r['wall']:.0f} s)", file=sys.stderr)
