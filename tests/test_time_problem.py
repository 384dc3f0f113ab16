"""TimeJerkProblem: durations through fixed waypoints (Gasparetto and Zanotto's setting)."""

import numpy as np
import pytest

import jerkocp as jk
from jerkocp import Limits, TimeJerkProblem

WP = np.array([[0.0, 0.0], [0.5, 0.3], [1.2, -0.2], [1.0, 0.5]])


def objective(times, kT, kJ=1.0):
    s = jk.ClampedCubicSpline(times, WP)
    return kT * (times[-1] - times[0]) + kJ * s.jerk_cost.sum()


def test_two_waypoints_exact_optimum():
    # the clamped spline on one interval is the cubic law: min k_T T + 144 dq^2 / T^5
    for kT in (0.5, 1.0, 4.0):
        sol = TimeJerkProblem([0.2, 0.8], time_weight=kT).solve()
        T = (5 * 144 * 0.36 / kT) ** (1 / 6)
        assert sol.duration == pytest.approx(T, rel=1e-7)
        assert sol.objective == pytest.approx(kT * T + 144 * 0.36 / T**5, rel=1e-9)


def test_optimal_against_perturbed_durations(rng):
    sol = TimeJerkProblem(WP, time_weight=2.0, jerk_weight=1.5).solve()
    np.testing.assert_allclose(sol.trajectory(sol.times), WP, atol=1e-12)
    base = objective(sol.times, 2.0, 1.5)
    assert sol.objective == pytest.approx(base, rel=1e-9)
    h = np.diff(sol.times)
    for _ in range(30):
        t = np.r_[0.0, np.cumsum(h * (1 + 0.02 * rng.normal(size=h.size)))]
        assert objective(t, 2.0, 1.5) >= base * (1 - 1e-10)
    # a higher price of time gives a shorter motion
    faster = TimeJerkProblem(WP, time_weight=20.0).solve()
    assert faster.duration < sol.duration


def test_limits_hold_and_slow_the_motion():
    free = TimeJerkProblem(WP, time_weight=50.0).solve()
    lim = Limits(max_velocity=0.5, max_acceleration=1.5, max_jerk=5.0)
    sol = TimeJerkProblem(WP, time_weight=50.0, limits=lim).solve()
    assert sol.duration > free.duration
    ts = np.linspace(sol.times[0], sol.times[-1], 4001)
    assert np.abs(sol.trajectory(ts, 1)).max() <= 0.5 * (1 + 1e-6)
    assert np.abs(sol.trajectory(ts, 2)).max() <= 1.5 * (1 + 1e-6)
    assert np.abs(sol.trajectory(ts, 3)).max() <= 5.0 * (1 + 1e-6)
    # active up to the Bernstein bound on 8 pieces per interval (within 1 %)
    assert max(sol.check.ratios.values()) > 0.99


def test_torque_limits_with_a_robot():
    ur5 = jk.robots.load("ur5")
    wp = np.array([[0.0, -1.2, 1.0, -0.5, 0.3, 0.0], [0.8, -0.8, 0.6, -1.0, -0.2, 0.5],
                   [1.5, -0.4, 0.2, -1.5, -0.8, 1.0]])
    lim = Limits(max_torque=[3.0, 150.0, 150.0, 0.3, 0.4, 28.0])
    sol = TimeJerkProblem(wp, time_weight=50.0, robot=ur5, limits=lim).solve(torque_samples=3)
    ts = np.linspace(sol.times[0], sol.times[-1], 801)
    assert np.all(np.abs(sol.torque(ts)) <= lim.max_torque * (1 + 1e-6))


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(waypoints=[0.0]), ValueError, "`waypoints`"),
    (dict(waypoints=[0.0, np.nan]), ValueError, "`waypoints`"),
    (dict(time_weight=0.0), ValueError, "`time_weight`"),
    (dict(jerk_weight=-1.0), ValueError, "`jerk_weight`"),
    (dict(initial_times=[0.0, 1.0]), ValueError, "`initial_times` has 2"),
    (dict(initial_times=[0.0, 2.0, 1.0, 3.0]), ValueError, "`initial_times`"),
    (dict(v_start=[0.0, 0.0, 0.0]), ValueError, "`v_start` has 3 joints"),
    (dict(limits=Limits(max_torque=5.0)), ValueError, "needs a `robot`"),
    (dict(robot=jk.robots.load("ur5")), ValueError, "`robot` has 6 joints"),
])
def test_incorrect_inputs(kwargs, exc, match):
    args = dict(waypoints=WP, time_weight=1.0)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        TimeJerkProblem(**args)


def test_infeasible_end_velocity():
    with pytest.raises(jk.InfeasibleError, match="v_end"):
        TimeJerkProblem(WP, v_end=[1.0, 0.0], time_weight=1.0,
                        limits=Limits(max_velocity=0.5)).solve()


def _random_walk(n, model, seed):
    """The waypoint paths of benchmarks/bench_waypoints.py."""
    rng = np.random.default_rng([seed, n])
    lo = np.asarray(model.lowerPositionLimit) + 0.2
    hi = np.asarray(model.upperPositionLimit) - 0.2
    q = np.empty((n, model.nq))
    q[0] = rng.uniform(-1.0, 1.0, model.nq) * np.minimum(1.0, hi)
    for k in range(1, n):
        x = q[k - 1] + rng.normal(0.0, 0.3, model.nq)
        x = np.where(x > hi, 2 * hi - x, x)
        q[k] = np.where(x < lo, 2 * lo - x, x)
    return q


@pytest.mark.parametrize("time_weight", [1.0, 1e-2, 1e3])
def test_free_durations_are_never_reported_infeasible(time_weight):
    """Kinematic limits on free durations can always be met by slowing down; Ipopt's
    restoration phase used to end some of these (51 UR5 waypoints, time_weight 1 and
    0.01) in a false Infeasible_Problem_Detected. From a first guess that meets every
    limit the solve now starts gently and retries other barrier strategies."""
    model = jk.robots.load("ur5")
    wp = _random_walk(51, model, 20240611)
    lim = jk.Limits(max_velocity=np.asarray(model.velocityLimit), max_acceleration=5.0,
                    max_jerk=50.0)
    sol = jk.TimeJerkProblem(wp, time_weight=time_weight, limits=lim).solve()
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), wp, atol=1e-8)
    assert max(sol.check.ratios[k] for k in ("velocity", "acceleration", "jerk")) <= 1 + 1e-6


def test_ipopt_infeasible_on_free_durations_is_not_a_proof():
    """A fixed start acceleration with one interval per segment: Ipopt calls it
    infeasible, yet durations exist that meet it (h = 4 x [1.7033, 1.7988, 0.6991]
    solves from initial_times). On free durations that verdict is local: a SolverError
    that says so, never an InfeasibleError."""
    W = np.array([0.085, -0.379, -0.876, 0.205])
    lim = jk.Limits(max_velocity=1.0, max_acceleration=3.0, max_jerk=30.0)
    with pytest.raises(jk.SolverError, match="local verdict, not a proof") as info:
        jk.TimeJerkProblem(W, time_weight=1.0, limits=lim, a_start=0.0).solve()
    assert not isinstance(info.value, jk.InfeasibleError)
    t = np.r_[0.0, np.cumsum(4 * np.array([1.7033, 1.7988, 0.6991]))]
    sol = jk.TimeJerkProblem(W, time_weight=1.0, limits=lim, a_start=0.0,
                             initial_times=t).solve()
    assert abs(float(sol.trajectory(0.0, 2))) <= 1e-8
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), W, atol=1e-8)


@pytest.mark.parametrize("waypoints, time_weight", [
    ([0.0, 0.5, 0.5], 1.0), ([0.0, 1.0, 1.0, 2.0], 1.0), ([0.0, 1.0, 1.0, 2.0], 1e-3),
    ([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [0.0, 2.0]], 1.0)])
def test_repeated_waypoints(waypoints, time_weight):
    """A segment between two equal waypoints still turns the motion round: its first
    guess is a fifth of a typical segment, not a vanishing one (these ended in a
    SolverError)."""
    lim = jk.Limits(max_velocity=1.0, max_acceleration=3.0, max_jerk=30.0)
    sol = jk.TimeJerkProblem(waypoints, time_weight=time_weight, limits=lim).solve()
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), waypoints, atol=1e-8)
    assert np.all(np.diff(sol.waypoint_times) > 0)
    assert max(sol.check.ratios[k] for k in ("velocity", "acceleration", "jerk")) <= 1 + 1e-6
