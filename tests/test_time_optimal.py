"""time_optimal: the shortest motion through waypoints that meets the limits in
continuous time, and its slack; checked with independent oracles (the returned
spline's coefficients, pinocchio.rnea on dense samples)."""

import numpy as np
import pinocchio as pin
import pytest

import jerkocp as jk
from jerkocp import InfeasibleError, Limits

from conftest import assert_c2

WP = np.array([[0.0, 0.0], [0.6, -0.4], [1.1, 0.3], [0.7, 0.9]])
LIM = Limits(max_velocity=[1.0, 1.2], max_acceleration=3.0, max_jerk=20.0)


def peaks(traj):
    """Exact peaks of |v|, |a|, |j| of a piecewise cubic from its coefficients."""
    c = traj.c if traj.c.ndim == 3 else traj.c[..., None]
    h = np.diff(traj.x)[:, None]
    v_nodes = np.r_[c[2], (3 * c[0] * h**2 + 2 * c[1] * h + c[2])[-1:]]
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = -c[1] / (3 * c[0])
    inside = np.isfinite(tau) & (tau > 0) & (tau < h)
    tau = np.where(inside, tau, 0.0)
    v_in = np.where(inside, 3 * c[0] * tau**2 + 2 * c[1] * tau + c[2], 0.0)
    a = np.r_[2 * c[1], (6 * c[0] * h + 2 * c[1])[-1:]]
    return (np.maximum(np.abs(v_nodes).max(0), np.abs(v_in).max(0)), np.abs(a).max(0),
            np.abs(6 * c[0]).max(0))


def assert_limits(traj, lim, m):
    lim = lim.resolve(m)
    v, a, j = peaks(traj)
    tol = 1 + 1e-6
    assert np.all(v <= lim.max_velocity * tol)
    assert np.all(a <= lim.max_acceleration * tol)
    assert np.all(j <= lim.max_jerk * tol)


@pytest.mark.parametrize("dq, jmax", [(1.0, 4.0), (0.3, 50.0), (-2.0, 7.0)])
def test_bang_bang_jerk_profile_is_exact(dq, jmax):
    # +j, -j, -j, +j on four equal intervals: dq = j T^3 / 32
    sol = jk.time_optimal([0.0, dq], limits=Limits(max_jerk=jmax), subdivisions=4)
    T = (32 * abs(dq) / jmax) ** (1 / 3)
    assert sol.duration == pytest.approx(T, rel=1e-6)
    np.testing.assert_allclose(np.abs(sol.trajectory.jerks), jmax, rtol=1e-5)
    assert sol.objective == pytest.approx(sol.duration, rel=1e-9)


def test_waypoints_ends_and_limits():
    sol = jk.time_optimal(WP, limits=LIM)
    traj = sol.trajectory
    assert sol.waypoint_times.shape == (4,)
    assert sol.waypoint_times[0] == 0.0 and sol.waypoint_times[-1] == sol.duration
    np.testing.assert_allclose(traj(sol.waypoint_times), WP, atol=1e-8)
    for nu in (1, 2):  # at rest, zero acceleration at both ends
        np.testing.assert_allclose(traj([0.0, sol.duration], nu), 0.0, atol=1e-8)
    assert_limits(traj, LIM, 2)
    assert_c2(traj, rtol=1e-7)
    assert max(sol.check.ratios[k] for k in ("velocity", "acceleration", "jerk")) > 1 - 1e-6


def test_a_moving_start_and_a_free_end_acceleration():
    v0, a0 = [0.5, -0.3], [1.0, 0.5]
    sol = jk.time_optimal(WP, limits=LIM, v_start=v0, a_start=a0, a_end=None)
    traj = sol.trajectory
    np.testing.assert_allclose(traj(0.0, 1), v0, atol=1e-8)
    np.testing.assert_allclose(traj(0.0, 2), a0, atol=1e-7)
    np.testing.assert_allclose(traj(sol.duration, 1), 0.0, atol=1e-8)
    assert np.any(np.abs(traj(sol.duration, 2)) > 1e-3)  # free: not pinned to zero
    assert_limits(traj, LIM, 2)


def test_slack_trades_duration_for_smoothness():
    fastest = jk.time_optimal(WP, limits=LIM)
    smooth = jk.time_optimal(WP, limits=LIM, slack=0.05)
    assert fastest.duration < smooth.duration <= fastest.duration * 1.05 * (1 + 1e-6)
    assert smooth.jerk_cost.sum() < 0.7 * fastest.jerk_cost.sum()
    assert_limits(smooth.trajectory, LIM, 2)
    np.testing.assert_allclose(smooth.trajectory(smooth.waypoint_times), WP, atol=1e-8)


def test_smoothing_on_finer_intervals():
    """``smooth_subdivisions``: the smoothing solve starts from the fastest motion with
    its intervals split (the same spline), keeps the cap, and with three times the free
    nodes is smoother than on the fastest motion's grid; the waypoints (a repeat among
    them, passed once) at their times from a given start time, the 1-D shape kept."""
    from jerkocp.ocp.time_optimal import TimeOptimalProblem

    fastest = jk.time_optimal(WP, limits=LIM)
    coarse = jk.time_optimal(WP, limits=LIM, slack=0.05)
    fine = jk.time_optimal(WP, limits=LIM, slack=0.05, smooth_subdivisions=12)
    assert fine.trajectory.x.size == 3 * 12 + 1 and coarse.trajectory.x.size == 3 * 4 + 1
    assert fastest.duration < fine.duration <= fastest.duration * 1.05 * (1 + 1e-6)
    assert fine.jerk_cost.sum() < 0.97 * coarse.jerk_cost.sum()
    np.testing.assert_allclose(fine.trajectory(fine.waypoint_times), WP, atol=1e-8)
    assert_limits(fine.trajectory, LIM, 2)
    assert_c2(fine.trajectory, rtol=1e-7)
    # the start is the fastest motion on the finer grid, slowed down to the cap (at
    # rest at both ends); with a moving start, the fastest motion itself
    prob = TimeOptimalProblem(WP, limits=LIM, slack=0.05, smooth_subdivisions=8)
    start = prob._smoothing_problem(fastest)._start
    ts = np.linspace(0.0, fastest.duration, 1001)
    for nu in range(3):
        # to Ipopt's tolerance (1e-8): the fastest motion's pieces join to it, and the
        # start is the C2 spline through its nodes
        np.testing.assert_allclose(start(1.05 * ts, nu) * 1.05**nu,
                                   fastest.trajectory(ts, nu), atol=1e-8)
    np.testing.assert_allclose(start.jerk_cost * 1.05**5, fastest.jerk_cost, rtol=1e-9)
    assert start.x.size == 3 * 8 + 1
    moving = jk.time_optimal(WP, limits=LIM, v_start=[0.3, 0.0])
    prob = TimeOptimalProblem(WP, limits=LIM, v_start=[0.3, 0.0], slack=0.05,
                              smooth_subdivisions=8)
    start = prob._smoothing_problem(moving)._start
    ts = np.linspace(0.0, moving.duration, 1001)
    for nu in range(3):
        np.testing.assert_allclose(start(ts, nu), moving.trajectory(ts, nu), atol=1e-9)
    # set on a problem, it is validated as in the constructor
    prob.smooth_subdivisions = 12
    assert prob.smooth_subdivisions == 12
    with pytest.raises(ValueError, match="`smooth_subdivisions` must be a multiple"):
        prob.smooth_subdivisions = 6
    # without slack there is no smoothing for it to shape
    with pytest.raises(ValueError, match="`smooth_subdivisions` is for the smoothing"):
        jk.time_optimal(WP, limits=LIM, smooth_subdivisions=12)
    with pytest.raises(ValueError, match="give `slack` > 0"):
        TimeOptimalProblem(WP, limits=LIM).smooth_subdivisions = 8
    # nor can slack be taken away under it; slack is validated when set, too
    prob = TimeOptimalProblem(WP, limits=LIM, slack=0.05, smooth_subdivisions=8)
    with pytest.raises(ValueError, match="`slack` 0 leaves no smoothing"):
        prob.slack = 0.0
    with pytest.raises(ValueError, match="`slack` must be a finite number >= 0"):
        prob.slack = -0.5
    prob.smooth_subdivisions = None
    prob.slack = 0.0
    assert prob.solve().duration == pytest.approx(fastest.duration, rel=1e-9)
    # one joint, a repeat, a start time of 2 s
    wp = [0.0, 0.8, 0.8, -0.3]
    lim = Limits(max_velocity=1.0, max_acceleration=3.0, max_jerk=20.0)
    p = TimeOptimalProblem(wp, limits=lim, slack=0.1, smooth_subdivisions=8,
                           initial_times=[2.0, 3.0, 4.0, 5.0])
    sol = p.solve()
    assert sol.trajectory(2.5).shape == () and sol.trajectory.x[0] == 2.0
    wt = sol.waypoint_times
    assert wt.shape == (4,) and wt[0] == 2.0 and wt[1] == wt[2]
    np.testing.assert_allclose(sol.trajectory(wt), wp, atol=1e-8)
    assert sol.trajectory.x.size == 2 * 8 + 1


@pytest.mark.parametrize("smooth", [None, 12])
def test_a_large_slack_is_used_whole(smooth):
    """Far beyond the limits' reach (slack 1 and 100: no limit active) the smoothest
    motion within the cap is one motion at every scale: it uses the whole cap and its
    jerk integral falls as T^-5 (the helper found slack 100 stopping at 0.67 of the
    cap with 14 times the jerk integral: the objective's unit was the fastest motion's,
    (1 + slack)^5 too large)."""
    fastest = jk.time_optimal(WP, limits=LIM)
    J = []
    for slack in (1.0, 100.0):
        sol = jk.time_optimal(WP, limits=LIM, slack=slack, smooth_subdivisions=smooth)
        assert sol.duration == pytest.approx(fastest.duration * (1 + slack), rel=1e-6)
        J.append(sol.jerk_cost.sum() * (1 + slack) ** 5)
    assert J[1] == pytest.approx(J[0], rel=1e-5)


def test_a_large_slack_from_a_moving_start():
    """A moving start does not stay put under a slow-down: the smoothing starts from
    the jerk-optimal spline through the waypoints on the stretched durations, which
    meets the ends and here every limit. With slack 100 the whole cap is used (from
    the fastest motion it stopped 5e-5 short after 455 iterations); the start state
    is exact."""
    v0 = [0.3, 0.0]
    fastest = jk.time_optimal(WP, limits=LIM, v_start=v0)
    sol = jk.time_optimal(WP, limits=LIM, v_start=v0, slack=100.0)
    assert sol.duration == pytest.approx(101.0 * fastest.duration, rel=1e-7)
    np.testing.assert_allclose(sol.trajectory(0.0, 1), v0, atol=1e-8)
    np.testing.assert_allclose(sol.trajectory(0.0, 2), 0.0, atol=1e-8)
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), WP, atol=1e-8)
    assert_limits(sol.trajectory, LIM, 2)


def ur5_through_three():
    """The UR5 through three waypoints with torque limits (shoulder 60, elbow 40 N m)."""
    ur5 = jk.robots.load("ur5")
    wp = np.array([[0.0, -1.2, 1.0, -0.5, 0.3, 0.0], [0.8, -0.8, 0.6, -1.0, -0.2, 0.5],
                   [1.5, -0.4, 0.2, -1.5, -0.8, 1.0]])
    lim = Limits.from_model(ur5, max_acceleration=6.0, max_jerk=60.0,
                            max_torque=[150.0, 60.0, 40.0, 28.0, 28.0, 28.0])
    return ur5, wp, lim


def test_a_large_slack_with_torque_limits():
    """With a robot the slowed-down start is taken when its torques meet the limits
    (gravity does not slow down): the UR5 through three waypoints with slack 100 uses
    the whole cap (started from the fastest motion instead it stops 1e-5 short, after
    267 iterations) and meets its torque limits by pinocchio.rnea between the nodes."""
    ur5, wp, lim = ur5_through_three()
    fastest = jk.time_optimal(wp, limits=lim, robot=ur5)
    sol = jk.time_optimal(wp, limits=lim, robot=ur5, slack=100.0)
    assert sol.duration == pytest.approx(101.0 * fastest.duration, rel=1e-7)
    traj = sol.trajectory
    data = ur5.createData()
    ts = np.linspace(0.0, sol.duration, 3001)
    tau = np.array([pin.rnea(ur5, data, traj(t), traj(t, 1), traj(t, 2)) for t in ts])
    assert np.all(np.abs(tau) <= lim.max_torque * (1 + 1e-6))


def test_iterations_and_time_count_every_solver_call(monkeypatch):
    """``iterations`` sums the solver's iterations over every call, as ``solve_time``
    sums their time: both solves of a slack and the torque refinement rounds (the
    helper found 35 reported for 299 run)."""
    import jerkocp.ocp.solve as solve

    calls = []
    real = solve.raise_for_status

    def spy(spec, stats):
        calls.append(stats["iter_count"])
        return real(spec, stats)

    monkeypatch.setattr(solve, "raise_for_status", spy)
    sol = jk.time_optimal(WP, limits=LIM, slack=0.1)
    assert len(calls) >= 2 and sol.iterations == sum(calls)
    ur5 = jk.robots.load("ur5")
    calls.clear()
    lim = Limits.from_model(ur5, max_torque=[150.0, 60.0, 40.0, 28.0, 28.0, 28.0])
    prob = jk.JerkProblem(np.linspace(0.0, 1.2, 13), [0.0, -1.2, 1.0, -0.5, 0.3, 0.0],
                          [1.0, -0.4, 0.3, -1.2, -0.5, 0.8], limits=lim, robot=ur5)
    sol = prob.solve(torque_samples=0)
    assert sol.refinements >= 1 and len(calls) == sol.refinements + 1
    assert sol.iterations == sum(calls) > sol.stats["iter_count"]


def test_a_start_at_unix_time():
    """Breakpoints near 1.7e9 s round to 2.4e-7 s: the end acceleration of the last
    piece, evaluated over a difference of two rounded breakpoints, misses zero by the
    jerk times that, which the check excuses as it excuses the joins (the helper's
    reproducer was a SolverError); the motion is the one that starts at 0."""
    at0 = jk.TimeOptimalProblem(WP, limits=LIM).solve()
    t0 = 1.7e9
    sol = jk.TimeOptimalProblem(WP, limits=LIM, initial_times=t0 + np.arange(4.0)).solve()
    assert sol.trajectory.x[0] == t0
    assert sol.duration == pytest.approx(at0.duration, abs=1e-6)
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), WP, atol=1e-8)
    np.testing.assert_allclose(sol.waypoint_times - t0, at0.waypoint_times, atol=1e-6)
    # at 1e13 s breakpoints round to 2e-3 s: far beyond what the excuse covers (the
    # helper found 1e15 returned with a_end 0.34 instead of 0 and a waypoint missed)
    with pytest.raises(jk.SolverError, match="violates equalities"):
        jk.TimeOptimalProblem(WP, limits=LIM, initial_times=1e13 + np.arange(4.0)).solve()


def test_ur5_torque_limits_hold_between_samples():
    ur5, wp, lim = ur5_through_three()
    sol = jk.time_optimal(wp, limits=lim, robot=ur5)
    traj = sol.trajectory
    ts = np.unique(np.r_[np.linspace(0, sol.duration, 6001), traj.x])
    data = ur5.createData()
    tau = np.array([pin.rnea(ur5, data, traj(t), traj(t, 1), traj(t, 2)) for t in ts])
    assert np.all(np.abs(tau) <= lim.max_torque * (1 + 1e-6))
    np.testing.assert_allclose(sol.torque(ts[::300]), tau[::300], rtol=1e-9, atol=1e-9)
    assert np.abs(tau).max(0)[1:3].max() / 60.0 > 0.5  # the torque limits matter
    np.testing.assert_allclose(traj(sol.waypoint_times), wp, atol=1e-8)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(waypoints=[0.0]), ValueError, "`waypoints` must have shape"),
    (dict(waypoints=[0.0, np.nan]), ValueError, "`waypoints` must contain only finite"),
    (dict(limits=Limits(max_velocity=1.0, max_position=1.0)), InfeasibleError,
     "`waypoints\\[2\\]` lies outside the position limits"),
    (dict(v_start=[2.0, 0.0]), InfeasibleError, "`v_start` exceeds `max_velocity`"),
    (dict(a_start=[5.0, 0.0]), InfeasibleError, "`a_start` exceeds `max_acceleration`"),
    (dict(slack=-0.1), ValueError, "`slack` must be a finite number >= 0"),
    (dict(slack=np.inf), ValueError, "`slack`"),
    (dict(limits=None), TypeError, "`limits` is required"),
    (dict(limits=Limits(min_position=-5.0)), ValueError, "must bound velocity"),
    (dict(subdivisions=0), ValueError, "`subdivisions` must be an integer >= 1"),
    (dict(slack=0.1, smooth_subdivisions=6), ValueError,
     "`smooth_subdivisions` must be a multiple of `subdivisions` \\(4\\), got 6"),
    (dict(slack=0.1, smooth_subdivisions=0), ValueError,
     "`smooth_subdivisions` must be an integer >= 1"),
    (dict(slack=0.1, smooth_subdivisions=4 * 10**9), ValueError,
     "`smooth_subdivisions=4000000000` make .* the memory budget is"),
    (dict(limits=Limits(max_torque=5.0)), ValueError, "needs a `robot`"),
    # rest to rest with zero end accelerations on two intervals: infeasible for any
    # durations (a = u1 d1 + u2 d2 = 0 and v = u1 d1 (d1 + d2) / 2 = 0 leave no jerk)
    (dict(waypoints=[[0.0, 0.0], [1.0, 0.5]], subdivisions=2), ValueError,
     "a move needs at least 3"),
    (dict(waypoints=[[0.0, 0.0], [1.0, 0.5], [2.0, 0.0]], subdivisions=1), ValueError,
     "a move needs at least 3"),
    (dict(waypoints=[[0.5, 0.5]] * 3), ValueError, "`waypoints` are all equal"),
    (dict(waypoints=[0.0, 1e-300]), ValueError, "`waypoints` spans 1e-300 at most"),
    (dict(waypoints=[0.0, 1e200]), ValueError, "`waypoints` holds 1e\\+200"),
    # a few digits that would allocate terabytes (the kernel killed it at 24 GB)
    (dict(subdivisions=10**9), ValueError, "`subdivisions=1000000000` make .* the memory "
     "budget is"),
])
def test_bad_input_is_refused_before_solving(kwargs, exc, match, monkeypatch):
    import jerkocp.ocp.solve as solve

    def never(*a, **k):
        raise AssertionError("a solver ran")

    monkeypatch.setattr(solve, "raise_for_status", never)
    args = dict(waypoints=WP, limits=LIM)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        jk.time_optimal(**args)


def test_time_jerk_problem_with_subdivisions_and_end_accelerations():
    sol = jk.TimeJerkProblem(WP, time_weight=5.0, limits=LIM, subdivisions=3,
                             a_start=0.0, a_end=[0.2, -0.1]).solve()
    traj = sol.trajectory
    assert traj.x.size == 3 * 3 + 1 and sol.waypoint_times.size == 4
    np.testing.assert_allclose(traj(sol.waypoint_times), WP, atol=1e-8)
    np.testing.assert_allclose(traj(0.0, 2), 0.0, atol=1e-8)
    np.testing.assert_allclose(traj(sol.duration, 2), [0.2, -0.1], atol=1e-7)
    assert_limits(traj, LIM, 2)
    # the objective is what it says
    assert sol.objective == pytest.approx(5.0 * sol.duration + sol.jerk_cost.sum(), rel=1e-7)


def test_no_hidden_cap_on_a_free_duration():
    # k_T T + J_1 / T^5 (rest to rest, free end accelerations: J scales exactly as T^-5)
    t = np.linspace(0.0, 0.1, 21)
    J1 = jk.minimize_jerk(np.linspace(0.0, 1.0, 21), 0.0, 1.0).jerk_cost
    for kT in (1e-9, 1e3):
        sol = jk.JerkProblem(t, 0.0, 1.0, time_weight=kT).solve()
        assert sol.duration == pytest.approx((5 * J1 / kT) ** (1 / 6), rel=1e-6)
    # a waypoint problem likewise: T = (5 J_1 / k_T)^(1/6) with J_1 = 144 dq^2 (cubic law)
    sol = jk.TimeJerkProblem([0.0, 1.0], time_weight=1e-9).solve()
    assert sol.duration == pytest.approx((5 * 144 / 1e-9) ** (1 / 6), rel=1e-6)


@pytest.mark.parametrize("span", [0.01, 1.0, 100.0])
def test_free_duration_with_moving_ends_reaches_its_optimum(span):
    """A weight on the duration with nonzero end velocities and accelerations (rows
    ``X - s^k F = 0`` on the scaled grid): the optimum of ``k_T T + J(T)`` by scipy's
    scalar minimisation over the closed form's J (no limit binds), from every span, with
    the end states exact."""
    from scipy.optimize import minimize_scalar

    shape = np.array([0.0, 0.2, 0.45, 0.7, 0.85, 1.0])
    ends = dict(v_start=[0.4, 0.0], v_end=[0.0, -0.2], a_start=[0.5, 0.0], a_end=[0.0, 0.1])
    q0, q1, kT = [0.0, 0.3], [1.0, -0.5], 2.0

    def cost(log_T):
        T = np.exp(log_T)
        return kT * T + float(np.sum(jk.minimize_jerk(shape * T, q0, q1, **ends).jerk_cost))

    best = float(np.exp(minimize_scalar(cost, bracket=(-2, 2), tol=1e-12).x))
    sol = jk.JerkProblem(shape * span, q0, q1, time_weight=kT, **ends).solve()
    assert sol.duration == pytest.approx(best, rel=1e-8)
    assert sol.objective == pytest.approx(cost(np.log(best)), rel=1e-10)
    tr = sol.trajectory
    for nu, t, want in ((1, tr.x[0], ends["v_start"]), (1, tr.x[-1], ends["v_end"]),
                        (2, tr.x[0], ends["a_start"]), (2, tr.x[-1], ends["a_end"])):
        np.testing.assert_allclose(tr(t, nu), want, rtol=0, atol=1e-9)


def test_min_duration_is_tight_from_both_sides():
    t = np.linspace(0.0, 2.0, 51)
    lim = Limits(max_velocity=0.4, max_acceleration=0.5, max_jerk=2.0)
    with pytest.raises(InfeasibleError, match="needs at least|need at least") as info:
        jk.JerkProblem(t, 0.0, 1.0, limits=lim).solve()
    T = info.value.min_duration
    assert T > 2.0 and f"{T:.6g} s (the grid spans 2 s)" in str(info.value)
    jk.JerkProblem(t * T / 2 * (1 + 1e-4), 0.0, 1.0, limits=lim).solve()
    with pytest.raises(InfeasibleError) as shorter:
        jk.JerkProblem(t * T / 2 * (1 - 1e-4), 0.0, 1.0, limits=lim).solve()
    assert shorter.value.min_duration == pytest.approx(T, rel=1e-6)
    # a duration that is long enough gives no min_duration: the limits are the reason
    # arriving at the upper position limit while moving back down: never feasible
    with pytest.raises(InfeasibleError, match="whatever the duration") as info:
        jk.JerkProblem(t, 0.0, 1.0, v_end=-0.5,
                       limits=Limits(max_velocity=1.0, max_position=1.0)).solve()
    assert info.value.min_duration is None


def test_min_duration_of_a_feasible_grid():
    t = np.linspace(0.0, 5.0, 31)
    lim = Limits(max_velocity=0.4, max_acceleration=0.5)
    prob = jk.JerkProblem(t, 0.0, 1.0, limits=lim)
    T = prob.min_duration()
    assert 2.5 < T < 5.0  # at least dq / v_max
    sol = jk.JerkProblem(t * T / 5.0 * (1 + 1e-4), 0.0, 1.0, limits=lim).solve()
    assert sol.check.ratios["velocity"] > 0.999 or sol.check.ratios["acceleration"] > 0.999


def test_over_determined_waypoint_problems_are_refused_before_solving():
    """One interval per segment with both end accelerations fixed leaves fewer free
    variables than conditions: a ValueError that says so, not the solver's
    'infeasible' (and no CasADi warning)."""
    lim = Limits(max_velocity=1.0, max_acceleration=5.0, max_jerk=50.0)
    wp = [[0, 0], [0.5, 0.3], [1.2, -0.2], [1.0, 0.5]]
    with pytest.raises(ValueError, match="18 conditions for 17 free variables; raise "
                                         "`subdivisions`"):
        jk.time_optimal(wp, limits=lim, subdivisions=1)
    sol = jk.time_optimal(wp, limits=lim, subdivisions=2)
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), wp, atol=1e-8)


def test_compiled_torque_route_equals_the_casadi_graph(monkeypatch):
    """Free durations through the compiled dynamics kernels (Jacobian ``J_k Z'(w)`` and
    Hessian ``Z'^T H_k Z' + d2(mu^T z)``) against the plain route, the RNEA inside the
    CasADi graph differentiated by CasADi: the same iterates, so the same iterations
    and the same shortest duration."""
    from jerkocp.ocp import torque
    from jerkocp.ocp.solvers import BUILT

    ur5 = jk.robots.load("ur5")
    wp = np.array([[0.0, -1.2, 1.0, 0.0, 0.0, 0.0], [0.8, -0.4, 0.2, 0.3, 0.2, 0.1],
                   [1.5, -1.4, 1.3, 0.5, 0.5, 0.2]])
    lim = Limits.from_model(ur5, max_acceleration=6.0, max_jerk=60.0,
                            max_torque=[150.0, 60.0, 40.0, 28.0, 28.0, 28.0])
    BUILT.clear()
    fast = jk.time_optimal(wp, limits=lim, robot=ur5)
    BUILT.clear()
    monkeypatch.setattr(torque, "kernels", lambda *a, **k: None)
    plain = jk.time_optimal(wp, limits=lim, robot=ur5)
    BUILT.clear()
    assert fast.duration == pytest.approx(plain.duration, rel=1e-9)
    assert fast.stats["iter_count"] == plain.stats["iter_count"]  # the last round's
    assert fast.refinements == plain.refinements
    assert fast.check.ratios["torque"] <= 1.0 and fast.check.ratios["torque"] > 0.99


def _walk(seed):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(scale=0.8, size=(6, 2)), axis=0)


WALK_LIMITS = Limits(max_velocity=[0.6, 0.9], max_acceleration=6.0, max_jerk=60.0)


def test_first_guess_does_not_run_away():
    """Retiming each segment towards its own worst limit moves its neighbours' peaks too
    (the spline through the waypoints is global): on this walk the rounds had stretched
    the segments to 5.9e3..1.4e8 s, a start 7e7 away from meeting the spline relations
    in Ipopt's units, which ended in Maximum_Iterations_Exceeded after 3000 iterations.
    The rounds are now kept by the duration they give once slowed down to the limits."""
    prob = jk.ocp.time_optimal.TimeOptimalProblem(_walk(3), limits=WALK_LIMITS)
    h = prob._guess_durations()
    needs = prob._segment_needs()
    assert np.all(h <= 10 * needs) and np.all(h >= 0.1 * needs)
    from jerkocp.ocp.check import check
    assert not check(prob._through(h), prob.kinds, prob.m, None).violations()


@pytest.mark.parametrize("seed", [2, 3, 13])
def test_random_walks_that_failed_from_a_runaway_guess(seed):
    """Six waypoints, two joints: 8 of 40 such walks raised SolverError (the iteration
    limit, or an end acceleration off by 1.2e-6 after a refinement round); every limit
    now holds on an independent 20 kHz sampling and the waypoints are passed."""
    wp = _walk(seed)
    sol = jk.time_optimal(wp, limits=WALK_LIMITS)
    traj = sol.trajectory
    np.testing.assert_allclose(traj(sol.waypoint_times), wp, atol=1e-8)
    t = np.linspace(0.0, sol.duration, int(sol.duration * 20000) + 2)
    lim = WALK_LIMITS.resolve(2)
    for nu, bound in ((1, lim.max_velocity), (2, lim.max_acceleration)):
        assert np.all(np.abs(traj(t, nu)) <= bound * (1 + 1e-6))
    assert np.all(np.abs(traj.jerks) <= lim.max_jerk * (1 + 1e-6))
    np.testing.assert_allclose(traj([0.0, sol.duration], 2), 0.0, atol=1e-8)


def test_a_walk_whose_old_guess_led_to_a_three_times_longer_motion():
    """Nine waypoints, five joints: from the run-away guess Ipopt settled in a local
    optimum of 57.10 s; from the kept round it finds 17.918 s."""
    wp = np.array([
        [1.2047, -0.3605, 0.0655, 0.6356, 0.0742], [1.4363, 0.2261, -0.3845, 1.5128, 0.1856],
        [1.5948, -1.1533, 1.0009, 1.4356, 0.2824], [0.1375, -1.0539, 1.3455, 2.0668, -0.0688],
        [1.8367, -1.6186, 1.4227, 1.2666, 0.0994], [1.5671, -1.8089, 0.6565, 0.9617, 1.0601],
        [0.582, -1.5616, -0.3817, 0.8945, 0.2946], [0.44, -1.1037, -0.7589, 1.4948, -0.1105],
        [0.8714, -0.9777, 0.4842, 0.8285, -1.306]])
    lim = Limits(max_velocity=[0.359, 2.277, 1.654, 1.744, 1.175],
                 max_acceleration=[7.254, 3.705, 6.255, 3.451, 1.134],
                 max_jerk=[59.713, 92.655, 51.288, 13.913, 63.658])
    sol = jk.time_optimal(wp, limits=lim)
    assert sol.duration < 18.0
    assert_limits(sol.trajectory, lim, 5)
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), wp, atol=1e-8)


def test_repeated_waypoints_are_passed_once():
    """Consecutive equal waypoints make a segment whose shortest duration is zero, which
    Ipopt can only approach (Error_In_Step_Computation on about one random walk with
    repeats in eight); they are merged, and their times repeated."""
    lim = Limits(max_velocity=1.0, max_acceleration=2.0, max_jerk=10.0)
    wp = [[0.0, 0.2], [1.0, -0.4], [1.0, -0.4], [1.0, -0.4], [2.0, 0.3]]
    sol = jk.time_optimal(wp, limits=lim)
    ref = jk.time_optimal([wp[0], wp[1], wp[4]], limits=lim)
    assert sol.duration == pytest.approx(ref.duration, rel=1e-9)
    t = sol.waypoint_times
    assert t.shape == (5,) and t[1] == t[2] == t[3]
    np.testing.assert_allclose(sol.trajectory(t), wp, atol=1e-8)
    # one scalar joint keeps its shape, and a repeat at the start is merged too
    s1 = jk.time_optimal([0.5, 0.5, 1.5], limits=lim)
    assert s1.waypoint_times.shape == (3,) and s1.waypoint_times[1] == 0.0
    assert s1.duration == pytest.approx(jk.time_optimal([0.5, 1.5], limits=lim).duration,
                                        rel=1e-9)
    # kept as given when merging would leave too few intervals for the end conditions
    s2 = jk.time_optimal([0.0, 1.0, 1.0], limits=lim, subdivisions=2)
    assert s2.waypoint_times[2] > s2.waypoint_times[1]
    np.testing.assert_allclose(s2.trajectory(s2.waypoint_times), [0.0, 1.0, 1.0], atol=1e-8)


@pytest.mark.parametrize("seed", [0, 6, 8, 16, 18, 20])
def test_random_walks_with_repeats(seed):
    """Walks with repeated waypoints that ended in SolverError before the merge."""
    rng = np.random.default_rng([7, seed])
    n = int(rng.integers(2, 8))
    m = int(rng.integers(1, 4))
    wp = np.cumsum(rng.normal(size=(n, m)), axis=0)
    for i in range(1, n):
        if rng.random() < 0.4:
            wp[i] = wp[i - 1]
    lim = Limits(max_velocity=rng.uniform(0.5, 2), max_acceleration=rng.uniform(1, 5),
                 max_jerk=rng.uniform(5, 50))
    sol = jk.time_optimal(wp, limits=lim, subdivisions=int(rng.choice([2, 4])))
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), wp, atol=1e-8)
    assert_limits(sol.trajectory, lim, m)


def test_initial_times_are_checked_as_given_when_repeats_merge():
    """Merging a repeat drops one of its times, which must not hide a time that goes
    backwards ([0, 2, 1, 3] through [0, 1, 1, 2] would be increasing once merged)."""
    lim = Limits(max_velocity=1.0, max_acceleration=2.0, max_jerk=10.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        jk.TimeOptimalProblem([0.0, 1.0, 1.0, 2.0], limits=lim, initial_times=[0, 2, 1, 3])
    with pytest.raises(ValueError, match="5 entries for 4 waypoints"):
        jk.TimeOptimalProblem([0.0, 1.0, 1.0, 2.0], limits=lim, initial_times=[0, 1, 2, 3, 4])
    prob = jk.TimeOptimalProblem([0.0, 1.0, 1.0, 2.0], limits=lim, initial_times=[0, 1, 2, 3])
    np.testing.assert_array_equal(prob.waypoints.ravel(), [0.0, 1.0, 2.0])
