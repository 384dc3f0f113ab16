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


def test_equal_intervals_exact_optimum():
    """Two waypoints at rest with zero end accelerations on 4 equal intervals: the
    spline is the grid's jerk-optimal one scaled in time, J = J_1 / T^5 with J_1 that of
    the unit grid (the closed form), so T* = (5 J_1 / k_T)^(1/6). Freed, the intervals
    do better."""
    J1 = jk.JerkProblem(np.linspace(0.0, 1.0, 5), 0.2, 0.8, a_start=0.0,
                        a_end=0.0).solve(method="linear").jerk_cost
    for kT in (0.5, 4.0):
        sol = TimeJerkProblem([0.2, 0.8], time_weight=kT, subdivisions=4, a_start=0.0,
                              a_end=0.0).solve()
        T = (5 * J1 / kT) ** (1 / 6)
        assert sol.duration == pytest.approx(T, rel=1e-7)
        np.testing.assert_allclose(np.diff(sol.times), T / 4, rtol=1e-9)
        assert sol.objective == pytest.approx(kT * T + J1 / T**5, rel=1e-9)
        free = TimeJerkProblem([0.2, 0.8], time_weight=kT, subdivisions=4, a_start=0.0,
                               a_end=0.0, equal_intervals=False).solve()
        assert free.objective < sol.objective * (1 - 1e-3)
        assert np.ptp(np.diff(free.times)) > 0.01 * T


def test_equal_intervals_on_both_layouts():
    """With limits, equal intervals per segment: the small layout (positions inside
    segments integrated) and the full one (every state a variable, tie rows) reach the
    same optimum; it meets the limits on a dense sampling, and the free intervals' is
    lower but close."""
    wp = np.array([[0.0, 0.0, 0.3], [0.6, -0.4, 0.1], [1.1, 0.2, -0.5], [0.4, 0.9, 0.0],
                   [0.0, 0.5, 0.6]])
    lim = Limits(max_velocity=[0.8, 1.0, 0.6], max_acceleration=2.0, max_jerk=10.0)

    def solve(**kw):
        prob = TimeJerkProblem(wp, time_weight=5.0, limits=lim, subdivisions=3,
                               a_start=0.0, a_end=0.0, **kw)
        return prob, prob.solve()

    small, sol = solve()
    assert small._hidden_layout()
    full = TimeJerkProblem(wp, time_weight=5.0, limits=lim, subdivisions=3, a_start=0.0,
                           a_end=0.0)
    full._full_layout = True
    ref = full.solve()
    assert sol.objective == pytest.approx(ref.objective, rel=1e-8)
    np.testing.assert_allclose(sol.times, ref.times, rtol=1e-6, atol=1e-6 * sol.duration)
    h = np.diff(sol.times).reshape(4, 3)
    assert np.ptp(h, axis=1).max() < 1e-9 * sol.duration
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), wp, atol=1e-8)
    ts = np.linspace(0.0, sol.duration, 40001)
    for nu, cap in ((1, lim.max_velocity), (2, 2.0)):
        assert np.all(np.abs(sol.trajectory(ts, nu)) <= np.asarray(cap) * (1 + 1e-6))
    assert np.abs(sol.trajectory.jerks).max() <= 10.0 * (1 + 1e-6)
    _, free = solve(equal_intervals=False)
    assert sol.objective * (1 - 0.05) < free.objective < sol.objective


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
    (dict(equal_intervals="no"), TypeError, "`equal_intervals` must be True or False"),
    (dict(equal_intervals=1), TypeError, "`equal_intervals` must be True or False"),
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
    """A fixed start acceleration with one interval per segment. Ipopt called this
    feasible problem infeasible from a first guess that missed the acceleration; the
    guess now meets it, and the default start gives the optimum that the known
    durations (h = 4 x [1.7033, 1.7988, 0.6991]) give. Where Ipopt still finds nothing
    (``[0, 1, 0]`` starting with zero acceleration: the start acceleration is positive
    for every pair of durations), on free durations that verdict is local: a
    SolverError that says so, never an InfeasibleError."""
    W = np.array([0.085, -0.379, -0.876, 0.205])
    lim = jk.Limits(max_velocity=1.0, max_acceleration=3.0, max_jerk=30.0)
    sol = jk.TimeJerkProblem(W, time_weight=1.0, limits=lim, a_start=0.0).solve()
    t = np.r_[0.0, np.cumsum(4 * np.array([1.7033, 1.7988, 0.6991]))]
    known = jk.TimeJerkProblem(W, time_weight=1.0, limits=lim, a_start=0.0,
                               initial_times=t).solve()
    assert sol.objective == pytest.approx(known.objective, rel=1e-7)
    for s in (sol, known):
        assert abs(float(s.trajectory(0.0, 2))) <= 1e-8
        np.testing.assert_allclose(s.trajectory(s.waypoint_times), W, atol=1e-8)
    with pytest.raises(jk.SolverError, match="local verdict, not a proof") as info:
        jk.TimeJerkProblem([0.0, 1.0, 0.0], time_weight=1.0, a_start=0.0).solve()
    assert not isinstance(info.value, jk.InfeasibleError)


@pytest.mark.parametrize("waypoints, time_weight", [
    ([0.0, 0.5, 0.5], 1.0), ([0.0, 1.0, 1.0, 2.0], 1.0), ([0.0, 1.0, 1.0, 2.0], 1e-3),
    ([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [0.0, 2.0]], 1.0)])
def test_repeated_waypoints(waypoints, time_weight):
    """Consecutive equal waypoints are passed at one instant: a loop between them only
    adds time and jerk, and the best motion through the distinct waypoints passes them
    all. Before the merge a loop came back as a local optimum ([0, 0], [1, 0.5],
    [1, 0.5], [2, -0.3], [2.5, 0.2] with limits: 11.30 against 9.25) or a SolverError."""
    lim = jk.Limits(max_velocity=1.0, max_acceleration=3.0, max_jerk=30.0)
    W = np.asarray(waypoints, float)
    sol = jk.TimeJerkProblem(waypoints, time_weight=time_weight, limits=lim).solve()
    t = sol.waypoint_times
    assert t.shape == (len(waypoints),)
    np.testing.assert_allclose(sol.trajectory(t), waypoints, atol=1e-8)
    W2 = W.reshape(len(W), -1)
    same = np.r_[False, np.all(W2[1:] == W2[:-1], axis=1)]
    assert np.all(np.diff(t)[same[1:]] == 0) and np.all(np.diff(t)[~same[1:]] > 0)
    ref = jk.TimeJerkProblem(W[~same], time_weight=time_weight, limits=lim).solve()
    assert sol.objective == pytest.approx(ref.objective, rel=1e-9)
    assert max(sol.check.ratios[k] for k in ("velocity", "acceleration", "jerk")) <= 1 + 1e-6


def test_repeated_waypoint_loop_is_worse():
    """The five-waypoint case that came back with a loop: the distinct waypoints'
    optimum, checked against scipy (its clamped spline through the distinct waypoints
    at the returned times has the same jerk integral) and below the old answer."""
    from scipy.interpolate import CubicSpline

    W = np.array([[0, 0], [1, 0.5], [1, 0.5], [2, -0.3], [2.5, 0.2]], float)
    lim = jk.Limits(max_velocity=2.0, max_acceleration=5.0, max_jerk=50.0)
    sol = jk.TimeJerkProblem(W, time_weight=1.0, limits=lim).solve()
    t = sol.waypoint_times
    assert t[1] == t[2]
    rest = (1, np.zeros(2))
    cs = CubicSpline(np.delete(t, 2), np.delete(W, 2, axis=0), bc_type=(rest, rest))
    J = float(np.sum((6 * cs.c[0]) ** 2 * np.diff(np.delete(t, 2))[:, None]))
    assert sol.objective == pytest.approx(t[-1] + J, rel=1e-9)
    assert sol.objective < 11.29  # the loop's local optimum was 11.2976


@pytest.mark.parametrize("waypoints, time_weight, start", [
    ([0.0, 0.5, 0.45], 1e-3, (8.0, 2.0)), ([0.7, 0.8, -1.0], 648.9287041580816, (0.5, 1.3))])
def test_uneven_segments_against_scipy(waypoints, time_weight, start):
    """Segments whose best durations differ a lot from what their moves suggest (these
    ended in a SolverError: a guess shaped by the moves alone sent Ipopt's first steps
    far away). Oracle: scipy's clamped CubicSpline through the waypoints (the spline is
    unique for given times), its jerk integral from the cubic coefficients, and
    Nelder-Mead on the log-durations."""
    from scipy.interpolate import CubicSpline
    from scipy.optimize import minimize

    def F(x):
        t = np.r_[0.0, np.cumsum(np.exp(x))]
        cs = CubicSpline(t, waypoints, bc_type=((1, 0.0), (1, 0.0)))
        return time_weight * t[-1] + float(np.sum((6 * cs.c[0]) ** 2 * np.diff(t)))

    ref = minimize(F, np.log(start), method="Nelder-Mead",
                   options={"xatol": 1e-11, "fatol": 1e-16, "maxiter": 5000})
    sol = TimeJerkProblem(waypoints, time_weight=time_weight).solve()
    assert sol.objective == pytest.approx(ref.fun, rel=1e-7)
    np.testing.assert_allclose(np.diff(sol.waypoint_times), np.exp(ref.x), rtol=1e-4)


def test_jerk_through_gradient():
    """The envelope-theorem gradient of the jerk integral with respect to the interval
    durations (the first guess's descent direction) against central differences, with
    free inner nodes, moving ends and each kind of end acceleration."""
    from jerkocp.ocp.time_problem import jerk_through

    rng = np.random.default_rng(3)
    t = np.r_[0.0, np.cumsum(rng.uniform(0.3, 1.5, 8))]
    fixed = np.arange(0, 9, 2)
    qf = rng.normal(size=(fixed.size, 2))
    vs, ve = np.array([0.3, 0.0]), np.array([-0.2, 0.1])
    for acc in [(None, None), (np.array([0.5, 0.0]), None), (np.zeros(2), np.zeros(2))]:
        J, g = jerk_through(t, fixed, qf, vs, ve, *acc)
        fd = np.empty(g.size)
        for k in range(g.size):
            hp, hm = np.diff(t), np.diff(t)
            hp[k] += 1e-6
            hm[k] -= 1e-6
            Jp = jerk_through(np.r_[0.0, np.cumsum(hp)], fixed, qf, vs, ve, *acc)[0]
            Jm = jerk_through(np.r_[0.0, np.cumsum(hm)], fixed, qf, vs, ve, *acc)[0]
            fd[k] = (Jp - Jm) / 2e-6
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8 * np.abs(fd).max())
    # at rest, a uniform slow-down by lambda divides J by lambda^5: sum(h * g) = -5 J
    J, g = jerk_through(t, fixed, qf, np.zeros(2), np.zeros(2), np.zeros(2), None)
    assert np.dot(np.diff(t), g) == pytest.approx(-5 * J, rel=1e-9)


def test_static_waypoints_refused():
    """All waypoints equal and the ends at rest: nothing to time (the shortest takes no
    time, and the price of time alone had no scale: a 4.7 s answer for a null move)."""
    with pytest.raises(ValueError, match="`waypoints` are all equal"):
        TimeJerkProblem([[-0.6], [-0.6]], time_weight=20.7)
    with pytest.raises(ValueError, match="`waypoints` are all equal"):
        jk.time_optimal([0.5, 0.5, 0.5], limits=Limits(max_jerk=4.0))
    moving = TimeJerkProblem([0.5, 0.5], 1.0, time_weight=1.0).solve()  # v_start = 1
    assert moving.duration > 0 and float(moving.trajectory(0.0, 1)) == pytest.approx(1.0)


@pytest.mark.parametrize("dq", [3e-100, 1e-30, 1e-3, 1e3, 1e50])
def test_two_waypoints_exact_at_every_scale(dq):
    """Two waypoints: the cubic law, ``T = (720 dq^2 / k_T)^(1/6)`` exactly, from moves
    just above the smallest resolved one (half-range 1e-100) to 1e50; a move of 1e-100
    returned a duration 6 % off (its unit fell back to 1) and is now refused."""
    sol = TimeJerkProblem([0.0, dq], time_weight=1.0).solve()
    assert sol.duration == pytest.approx((720 * dq**2) ** (1 / 6), rel=1e-8)
    with pytest.raises(ValueError, match="`waypoints` spans"):
        TimeJerkProblem([0.0, 1e-100], time_weight=1.0)


def test_fixed_start_acceleration_through_every_node():
    """Every node a waypoint (subdivisions=1) and ``a_start`` fixed: the start
    acceleration is set by the durations (zero for ``[0, 1, 2]`` when h1/h2 = 1 +
    sqrt(2)), so the first guess must find durations that give it; from a guess that
    did not, Ipopt reported this feasible problem infeasible. Oracle: scipy's clamped
    CubicSpline on that ratio, the objective minimised over the remaining scale."""
    from scipy.interpolate import CubicSpline
    from scipy.optimize import minimize_scalar

    ratio = 1 + np.sqrt(2)

    def spline(h1):
        return CubicSpline([0.0, h1, h1 + h1 / ratio], [0.0, 1.0, 2.0],
                           bc_type=((1, 0.0), (1, 0.0)))

    def F(lh):
        cs = spline(np.exp(lh))
        return cs.x[-1] + float(np.sum((6 * cs.c[0]) ** 2 * np.diff(cs.x)))

    ref = minimize_scalar(F, bracket=(0.0, 2.0), tol=1e-12)
    assert abs(spline(np.exp(ref.x))(0.0, 2)) < 1e-12
    sol = TimeJerkProblem([0.0, 1.0, 2.0], time_weight=1.0, a_start=0.0).solve()
    assert sol.objective == pytest.approx(ref.fun, rel=1e-8)
    np.testing.assert_allclose(np.diff(sol.waypoint_times),
                               [np.exp(ref.x), np.exp(ref.x) / ratio], rtol=1e-5)
    assert abs(float(sol.trajectory(0.0, 2))) <= 1e-8


def test_acceleration_through_gradient():
    """The adjoint gradient of an end acceleration in the durations against central
    differences."""
    from jerkocp.ocp.time_problem import acceleration_through

    rng = np.random.default_rng(0)
    t = np.r_[0.0, np.cumsum(rng.uniform(0.5, 1.5, 5))]
    qf = rng.normal(size=(6, 2))
    vs, ve = np.array([0.2, 0.0]), np.zeros(2)
    for node in (0, 5):
        _, g = acceleration_through(t, np.arange(6), qf, vs, ve, node)
        fd = np.empty_like(g)
        for k in range(5):
            hp, hm = np.diff(t), np.diff(t)
            hp[k] += 1e-6
            hm[k] -= 1e-6
            ap = acceleration_through(np.r_[0.0, np.cumsum(hp)], np.arange(6), qf, vs, ve,
                                      node)[0]
            am = acceleration_through(np.r_[0.0, np.cumsum(hm)], np.arange(6), qf, vs, ve,
                                      node)[0]
            fd[:, k] = (ap - am) / 2e-6
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8 * np.abs(fd).max())


def test_fixed_start_acceleration_with_a_short_segment():
    """The durations that give the asked start acceleration include a short middle
    segment (h = [2.0917, 0.0627, 20.679]); a floor on short segments applied after the
    search broke the equality and Ipopt gave up. Reference: scipy's clamped CubicSpline
    and SLSQP on the log-durations, from several starts (objective 1173.03155)."""
    W = [0.12664707101879102, -0.5747997306920205, -0.8359220383566655,
         -0.7943833394555839]
    a0 = 2.894488814299443
    sol = TimeJerkProblem(W, time_weight=9.409409333582445, a_start=a0).solve()
    assert sol.objective == pytest.approx(1173.03155, rel=1e-8)
    np.testing.assert_allclose(np.diff(sol.waypoint_times), [2.091651, 0.0626836, 20.679306],
                               rtol=1e-5)
    assert float(sol.trajectory(0.0, 2)) == pytest.approx(a0, abs=1e-8)


def test_fixed_start_accelerations_of_three_joints():
    """Three joints with a moving start and their own start accelerations: the search
    for durations that give them is nonconvex, and from the balanced durations alone it
    found none (SolverError). Reference: scipy's clamped CubicSpline and SLSQP on the
    log-durations from several starts (objective 157.498938)."""
    W = [[-0.968599064359337, -0.6246208462361407, 0.7157801290822499],
         [-0.8476027314643715, -0.5978195111091518, 0.2602019987461335],
         [-0.8028757329580514, -0.6955911909794006, -0.639509985174582],
         [-0.7361432239640164, 0.9682339591979114, 0.5303064223618792],
         [-0.49306417051890516, -0.01875803242100216, -0.5778345302775465]]
    vs = [-0.27902909681109755, 0.8262505895692784, -0.8744665969462941]
    a0 = [1.7034460594839853, -2.348855072947287, 2.3354405593058214]
    sol = TimeJerkProblem(W, vs, time_weight=0.5755415167503272, a_start=a0).solve()
    assert sol.objective == pytest.approx(157.498938, rel=1e-8)
    np.testing.assert_allclose(sol.trajectory(0.0, 2), a0, atol=1e-8)
    np.testing.assert_allclose(sol.trajectory(0.0, 1), vs, atol=1e-8)


def test_first_guess_optimisations_run_blas_on_one_thread(monkeypatch):
    """The L-BFGS-B of the balanced durations runs inside a one-thread BLAS limit (its
    BLAS calls are on a few dozen numbers; a woken thread pool costs more than they do),
    and the caller's setting is back afterwards."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    import scipy.optimize as so

    def blas_threads():
        return {i["filepath"]: i["num_threads"] for i in threadpoolctl.threadpool_info()
                if i["user_api"] == "blas"}

    seen = []
    orig = so.minimize

    def spy(*args, **kwargs):
        seen.append(blas_threads())
        return orig(*args, **kwargs)

    monkeypatch.setattr(so, "minimize", spy)
    with threadpoolctl.threadpool_limits(2, user_api="blas"):  # the caller's setting
        before = blas_threads()
        TimeJerkProblem([[0.0, 0.1], [0.5, -0.2], [0.4, 0.6]], time_weight=0.1).solve()
        after = blas_threads()
    assert seen and before and set(before.values()) == {2}
    assert all(set(s.values()) == {1} for s in seen)
    assert after == before


@pytest.mark.parametrize("W, a0, tw", [
    ([[0.0033212360763532857, 0.004124841929920701, -0.004626284684277958],
      [7.115827039807017e-05, 3.4486632628846066e-05, -5.505251107799584e-05],
      [153.14597233524694, 19.93989654605779, -141.3462154496636]],
     [-22.291453320853982, 60.99479227184146, -331.1108223227972], 1.822456321687802e-07),
    ([[-0.0022605229483215507, 0.0016311904571775753, 0.002044423672463524],
      [-655.6983854468325, -120.95119659781949, 234.21831918419215],
      [-2.061838604628861, -0.3544370074440741, 0.1342621282236096]],
     [739.1276912634613, 306.5440640803802, -563.4347380888399], 4.610567249984417e-08),
])
def test_a_spline_that_misses_its_waypoints_is_never_returned(W, a0, tw):
    """A fixed start acceleration and a tiny price of time make the solve's position
    unit a T0^2 (1e11 times the path): these results held their relations in it but,
    evaluated in real time, missed the waypoints by 36 % and 6.3x the largest move,
    and were returned as solutions. Either a SolverError now, or a spline that passes
    the waypoints and joins up in position (independent check at the node times)."""
    W = np.asarray(W)
    try:
        sol = TimeJerkProblem(W, time_weight=tw, a_start=a0, subdivisions=2).solve()
    except jk.SolverError:
        return
    traj = sol.trajectory
    move = np.abs(np.diff(W, axis=0)).max()
    assert np.abs(traj(sol.waypoint_times) - W).max() <= 1e-6 * move
    x = traj.x
    left = np.array([traj(x[i + 1] - 1e-12 * (x[i + 1] - x[i])) for i in range(x.size - 1)])
    assert np.abs(left - traj(x[1:])).max() <= 1e-6 * move


def test_a_stop_on_free_durations_says_what_may_help(monkeypatch):
    """Ipopt's iteration limit (or a failed restoration) on free durations, a
    nonconvex problem solved from a guess, says what may help; under an iteration
    limit of the caller's, and on a fixed grid, Ipopt's own message stays."""
    import jerkocp.ocp.solve as solve
    from jerkocp import SolverError

    def stop(spec, stats):
        raise SolverError("Ipopt did not converge", status="Maximum_Iterations_Exceeded")

    monkeypatch.setattr(solve, "raise_for_status", stop)
    wp = [[0.0, 0.0], [0.6, -0.4], [1.1, 0.3]]
    with pytest.raises(SolverError, match=r"free durations \(a nonconvex problem, solved "
                       r"from a guess\): give `initial_times`, raise `subdivisions`, or "
                       r"free `a_start` / `a_end` \(solver status: "
                       r"Maximum_Iterations_Exceeded\)$") as got:
        TimeJerkProblem(wp, time_weight=1.0).solve()
    assert got.value.status == "Maximum_Iterations_Exceeded"
    # tied intervals: freeing them may help too (a fuzz case solved only free)
    with pytest.raises(SolverError, match=r"raise `subdivisions`, free each interval's "
                       r"duration \(`equal_intervals=False`\), or free `a_start`"):
        TimeJerkProblem(wp, time_weight=1.0, subdivisions=3).solve()
    with pytest.raises(SolverError, match=r"^Ipopt did not converge \(solver status"):
        TimeJerkProblem(wp, time_weight=1.0).solve(max_iter=5)

    def failed_restoration(spec, stats):
        raise SolverError("Ipopt did not converge", status="Restoration_Failed")

    monkeypatch.setattr(solve, "raise_for_status", failed_restoration)
    with pytest.raises(SolverError, match=r"give `initial_times`.*Restoration_Failed"):
        TimeJerkProblem(wp, time_weight=1.0).solve(max_iter=5)
    with pytest.raises(SolverError, match=r"^Ipopt did not converge \(solver status"):
        jk.JerkProblem(np.linspace(0, 1, 11), 0.0, 1.0,
                       limits=jk.Limits(max_velocity=2.0)).solve()


def _binding_velocity_case(seed):
    """Random walks whose velocity limit binds (the first guess reaches it): four of
    80 such problems that ended in "violates velocity after 4 refinement rounds"."""
    r = np.random.default_rng([11, seed])
    m, n = int(r.integers(1, 7)), int(r.integers(3, 21))
    W = np.cumsum(r.normal(size=(n, m)), axis=0)
    mv = float(np.abs(np.diff(W, axis=0)).max())
    lim = {"max_velocity": mv * 10 ** r.uniform(-0.7, 0.3)}
    if seed % 4 == 1:
        lim["max_acceleration"] = mv * 10 ** r.uniform(-0.5, 0.5)
    return W, Limits(**lim), float(10 ** r.uniform(-1, 3))


def _velocity_peaks(traj, samples=997):
    """|v| per joint: the analytic extremum of each interval's quadratic, and a dense
    sampling at a prime count per interval (nothing the library evaluates)."""
    c = traj.c if traj.c.ndim == 3 else traj.c[..., None]
    h = np.diff(traj.x)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.clip(np.nan_to_num(-c[1] / (3 * c[0])), 0, h)
    v = [3 * c[0] * tau**2 + 2 * c[1] * tau + c[2]]
    s = h[:, :, None] * np.linspace(0, 1, samples)  # (n-1, 1, K)
    v.append((3 * c[0][..., None] * s**2 + 2 * c[1][..., None] * s + c[2][..., None])
             .transpose(0, 2, 1).reshape(-1, c.shape[2]))
    return np.max([np.abs(x).max(0) for x in v], axis=0)


@pytest.mark.parametrize("seed", [20, 21, 60, 68])
def test_a_binding_velocity_limit_holds_between_nodes(seed):
    W, lim, tw = _binding_velocity_case(seed)
    sol = TimeJerkProblem(W, time_weight=tw, limits=lim, subdivisions=4).solve()
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), W, atol=1e-8)
    assert np.all(_velocity_peaks(sol.trajectory) <= lim.max_velocity * (1 + 1e-6))
    assert sol.refinements == 0  # every interval bounded from the start


def test_the_last_refinement_round_bounds_every_interval(monkeypatch):
    """With the guess's nearness rule off, bounding only the exceeded intervals chases
    the velocity peak; the last round allowed bounds them all, so one round is enough."""
    import jerkocp.ocp.time_problem as tp

    monkeypatch.setattr(tp, "LAZY_NEAR", np.inf)
    W, lim, tw = _binding_velocity_case(20)
    sol = TimeJerkProblem(W, time_weight=tw, limits=lim, subdivisions=4).solve(
        max_refinements=1)
    assert sol.refinements == 1
    assert np.all(_velocity_peaks(sol.trajectory) <= lim.max_velocity * (1 + 1e-6))


def test_no_refinement_round_bounds_every_interval():
    """``max_refinements=0``: the one solve bounds every interval's velocity, whatever
    the first guess (here below 0.9 of the limit; with the nodes alone bounded it came
    back 13 % over, a SolverError)."""
    wp = np.array([[0, 0], [1.3698, -1.1560], [1.9109, -1.8326], [2.4550, 1.7515],
                   [2.1309, 2.3662], [3.2652, 2.8612], [3.1176, 0.8640], [1.0815, 0.1084],
                   [0.4471, 0.2143]])
    lim = Limits(max_velocity=3.124, max_acceleration=3.806)
    sol = jk.time_optimal(wp, limits=lim, subdivisions=2, max_refinements=0)
    assert sol.refinements == 0
    assert np.all(_velocity_peaks(sol.trajectory) <= lim.max_velocity * (1 + 1e-6))
    ref = jk.time_optimal(wp, limits=lim, subdivisions=2)
    assert sol.duration == pytest.approx(ref.duration, rel=1e-6)


@pytest.mark.parametrize("start", [[0.0, 1.5, 3.0], [0.0, 1.0, 2.5], [1.0, 2.0, 3.5]])
def test_a_reasonable_start_solves(start):
    """Starts from which Ipopt's first step traded the relations for a lower objective
    and never recovered (SolverError after every barrier strategy); the retry that
    keeps such steps out solves them, to the optimum from the default start."""
    wp = [0.2, 0.8, 0.3]
    ref = TimeJerkProblem(wp, time_weight=1.0).solve()
    sol = TimeJerkProblem(wp, time_weight=1.0, initial_times=start).solve()
    assert sol.objective == pytest.approx(ref.objective, rel=1e-9)
    assert sol.times[0] == start[0]
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), wp, atol=1e-8)


def test_far_starts_are_rescaled_and_never_return_a_false_optimum():
    """Scaled by the jerk integral of a start 400x too fast, the objective's gradient
    fell below Ipopt's tolerance anywhere: [0, 0.001, 0.002] stopped at 200.0 where the
    optimum is 5.88, as a success. The units now come from the library's own guess,
    and a given start is rescaled to the best uniform speed (its shape kept); a start
    whose shape is absurd may still fail, with a SolverError that says so."""
    wp = [0.2, 0.8, 0.3]
    ref = TimeJerkProblem(wp, time_weight=1.0).solve()
    for start in ([0.0, 0.001, 0.002], [0.0, 0.01, 0.02], [0.0, 100.0, 200.0]):
        sol = TimeJerkProblem(wp, time_weight=1.0, initial_times=start).solve()
        assert sol.objective == pytest.approx(ref.objective, rel=1e-9), start
    for start in ([0.0, 10.0, 10.001], [0.0, 0.001, 1000.0], [0.0, 0.01, 100.0]):
        try:
            sol = TimeJerkProblem(wp, time_weight=1.0, initial_times=start).solve()
        except jk.SolverError as exc:
            assert "give other `initial_times` (or none" in str(exc)
        else:
            assert sol.objective == pytest.approx(ref.objective, rel=1e-9), start


def test_acceptable_fallback_is_not_a_success(monkeypatch):
    """With the acceptable stop off, Ipopt reports Solved_To_Acceptable_Level only after
    failing past an "acceptable" point; on free durations that is a SolverError with
    the waypoint problems' hint, even where the point would pass the check. A caller
    who sets ``acceptable_iter`` asked for such stops and gets them."""
    from jerkocp.ocp import solve as solve_mod

    real = solve_mod.raise_for_status

    def acceptable(spec, stats):
        real(spec, stats)  # converged, then reported as Ipopt's acceptable fallback
        return real(spec, {**stats, "return_status": "Solved_To_Acceptable_Level"})

    monkeypatch.setattr(solve_mod, "raise_for_status", acceptable)
    wp = [[0.0, 0.0], [0.5, 0.3], [1.2, -0.2]]
    lim = jk.Limits(max_velocity=1.0, max_acceleration=2.0, max_jerk=10.0)
    for solve in (lambda **o: jk.time_optimal(wp, limits=lim, **o),
                  lambda **o: TimeJerkProblem(wp, time_weight=1.0, limits=lim).solve(**o)):
        with pytest.raises(jk.SolverError, match="nonconvex") as err:
            solve()
        assert err.value.status == "Solved_To_Acceptable_Level"
        assert solve(acceptable_iter=15).status == "Solved_To_Acceptable_Level"


def test_no_acceptable_stop_far_from_the_optimum():
    """From this start (segments of 277, 46, 0.004, 0.04 and 305 s) Ipopt's
    "acceptable" stop returned Solved_To_Acceptable_Level at an objective of 9.5e5,
    where the optimum is 6.56: a success. The waypoint problems run without that stop:
    a solution is the optimum the default start finds, or a SolverError."""
    rng = np.random.default_rng(6)  # a helper's random case: six waypoints, two joints
    m, n, tw = int(rng.integers(1, 4)), int(rng.integers(3, 9)), 10 ** rng.uniform(-2, 3)
    wp = np.cumsum(rng.uniform(-1, 1, (n, m)), axis=0)
    assert wp.shape == (6, 2) and tw == pytest.approx(0.52042044)
    ref = TimeJerkProblem(wp, time_weight=tw).solve()
    assert ref.objective == pytest.approx(6.5610826, rel=1e-6)  # Nelder-Mead's too
    start = [0.0, 277.485974, 323.953547, 323.957394, 323.995504, 628.668648]
    try:
        sol = TimeJerkProblem(wp, time_weight=tw, initial_times=start).solve()
    except jk.SolverError:
        return
    assert sol.status == "Solve_Succeeded"
    assert sol.objective == pytest.approx(ref.objective, rel=1e-6)
