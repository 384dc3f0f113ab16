"""What a returned solution promises holds, and what cannot be promised is refused:
interrupts, threads, continuous joints, URDFs without limits, every time scale, the
paper's dense route on graded grids, and the smaller reproducers of issue 12."""

import concurrent.futures as cf
import os
import signal
import sys
import threading
import time
import warnings

import numpy as np
import pinocchio as pin
import pytest

import jerkocp as jk
from jerkocp import InfeasibleError, JerkProblem, Limits

# ------------------------------------------------------------------ Ctrl-C


def test_ctrl_c_during_a_solve_is_a_keyboard_interrupt():
    """SIGINT while Ipopt iterates propagates as KeyboardInterrupt (not a SolverError
    that a retry loop would catch), promptly, and the problem still solves after. (On
    2001 nodes the interrupted solve took 0.2 s on a quiet machine, as long as the timer:
    it finished first; 6001 nodes take 0.67 s.)"""
    t = np.linspace(0.0, 2.0, 6001)
    prob = JerkProblem(t, 0.2, 0.8, limits=Limits(max_velocity=0.4, max_acceleration=0.9))
    first = prob.solve()  # built: the next solve is Ipopt's iterations only
    prob.set_boundary(q_end=0.79)
    start = time.perf_counter()
    timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            prob.solve()
    finally:
        timer.cancel()
    interrupted_after = time.perf_counter() - start
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    prob.set_boundary(q_end=0.8)
    again = prob.solve()
    assert again.jerk_cost == pytest.approx(first.jerk_cost, rel=1e-9)
    # the solve took seconds here; the interrupt stopped it within an iteration or two
    assert interrupted_after < 0.2 + 0.5 * (again.solve_time + 1.0)


# ------------------------------------------------------------------ threads


def _fd_identity(fd):
    st = os.fstat(fd)
    return st.st_dev, st.st_ino


@pytest.mark.parametrize("solver", ["ipopt", "highs"])
def test_a_thread_pool_gives_the_serial_results_and_leaves_stdout_alone(solver):
    t = np.linspace(0.0, 2.0, 61)
    lim = Limits(max_velocity=0.45, max_acceleration=1.2)
    ends = [0.7 + 0.01 * k for k in range(8)]

    def solve(q1):
        return JerkProblem(t, 0.2, q1, limits=lim).solve(solver=solver)

    serial = [solve(q1) for q1 in ends]
    before = (_fd_identity(1), _fd_identity(2))
    with cf.ThreadPoolExecutor(4) as pool:
        threaded = list(pool.map(solve, ends))
    assert (_fd_identity(1), _fd_identity(2)) == before
    assert not sys.stdout.closed and not sys.stderr.closed
    for a, b in zip(serial, threaded, strict=True):
        np.testing.assert_allclose(b.trajectory.c, a.trajectory.c, rtol=0, atol=1e-12)
        assert b.status == a.status
        assert b.check.ratios["velocity"] <= 1 + 1e-6
    print("still printing")  # the descriptors point where they did


def test_threads_write_to_the_real_stdout_afterwards(capfd):
    t = np.linspace(0.0, 1.0, 21)
    with cf.ThreadPoolExecutor(3) as pool:
        list(pool.map(lambda k: JerkProblem(t, 0.0, 1.0, limits=Limits(max_velocity=1.8))
                      .solve(solver="highs"), range(6)))
    os.write(1, b"fd one\n")
    os.write(2, b"fd two\n")
    out, err = capfd.readouterr()
    assert out == "fd one\n" and err == "fd two\n"  # nothing of the solvers, nothing lost


# ------------------------------------------------------------------ continuous joints


def _erd(path):
    return jk.robots.example_robot_data_dir() / path


def _pin_q(model, q):
    """Pinocchio's configuration of joint angles, written here independently of
    jk.dynamics: continuous joints are (cos, sin)."""
    out = []
    k = 0
    for j in range(1, model.njoints):
        if model.joints[j].nq == 2:
            out += [np.cos(q[k]), np.sin(q[k])]
        else:
            out.append(q[k])
        k += model.joints[j].nv
    return np.array(out)


def test_a_continuous_joint_arm_loads_plans_and_has_pinocchios_torques(rng):
    """Kinova Jaco (continuous joints 1, 4, 6): no position limit on them, a plan
    through more than a turn, and the library's torques equal pinocchio.rnea."""
    model = jk.robots.load(_erd("kinova_description/robots/kinova.urdf"))
    continuous = [model.joints[j].nq == 2 for j in range(1, model.njoints)]
    assert sum(continuous) == 3
    lim = Limits.from_model(model)
    assert np.all(np.isinf(lim.max_position[continuous]))
    assert np.all(np.isfinite(lim.max_position[~np.array(continuous)]))
    rnea = jk.inverse_dynamics(model)
    data = model.createData()
    for _ in range(10):
        q = rng.uniform(-7, 7, model.nv)
        v, a = rng.normal(size=model.nv), rng.normal(size=model.nv)
        ref = pin.rnea(model, data, _pin_q(model, q), v, a)
        np.testing.assert_allclose(np.asarray(rnea(q, v, a)).ravel(), ref, rtol=1e-10,
                                   atol=1e-10 * np.abs(ref).max())
    q0 = np.zeros(model.nv)
    q1 = np.where(continuous, 7.5, 0.2)  # more than a turn on the continuous joints
    sol = JerkProblem(np.linspace(0, 20, 41), q0, q1, robot=model,  # 0.63 rad/s at most
                      limits=Limits(max_velocity=lim.max_velocity)).solve()
    np.testing.assert_allclose(sol.trajectory(20.0), q1, atol=1e-9)
    assert sol.check.ratios["velocity"] <= 1 + 1e-6
    tau = sol.torque([0.0, 7.0, 20.0])
    for k, tk in enumerate([0.0, 7.0, 20.0]):
        tr = sol.trajectory
        ref = pin.rnea(model, data, _pin_q(model, tr(tk)), tr(tk, 1), tr(tk, 2))
        np.testing.assert_allclose(tau[k], ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_every_example_robot_data_arm_gives_its_limits():
    """Limits.from_model on every URDF of example-robot-data that loads: never a
    refusal; joints without a limit in the URDF (double pendulum: none at all) get inf;
    the three that do not load say why (no joints to plan, a URDF without a name)."""
    loaded = refused = 0
    for path in sorted(jk.robots.example_robot_data_dir().rglob("*.urdf")):
        try:
            model = jk.robots.load(path)
        except ValueError as exc:
            assert str(path.name) in str(exc) or "joint" in str(exc)
            refused += 1
            continue
        lim = Limits.from_model(model).resolve(model.nv)
        for field in ("max_velocity", "max_torque"):
            value = getattr(lim, field)  # None: no joint has one
            assert value is None or (value.shape == (model.nv,) and np.all(value > 0))
        if lim.max_position is not None:
            assert np.all(lim.min_position < lim.max_position)
        loaded += 1
    assert loaded >= 60 and refused <= 3
    pend = Limits.from_model(jk.robots.load(_erd(
        "double_pendulum_description/urdf/double_pendulum.urdf"))).resolve(2)
    assert pend.max_velocity is None and pend.max_torque is None  # its URDF gives none
    romeo = Limits.from_model(jk.robots.load(_erd("romeo_description/urdf/romeo.urdf")))
    assert np.any(np.isinf(romeo.max_velocity)) and np.any(np.isfinite(romeo.max_velocity))


# ------------------------------------------------------------------ time scales


@pytest.mark.parametrize("T", [1e-3, 1.0, 60.0, 1e3])
def test_j_t5_is_the_same_at_every_time_scale(T):
    """With max_velocity = 1.2 / T on 101 nodes, J T^5 is one number (time scaling):
    the solve is in scaled units, so Ipopt's tolerances mean the same at every T."""
    ref = 645.68328575976  # J T^5 of this motion (the same at T = 1 to 1e-14)
    t = np.linspace(0.0, T, 101)
    sol = JerkProblem(t, 0.0, 1.0, limits=Limits(max_velocity=1.2 / T)).solve()
    assert sol.jerk_cost * T**5 == pytest.approx(ref, rel=1e-9)
    assert sol.check.ratios["velocity"] <= 1 + 1e-6


def test_positions_of_1e8_rad_with_position_limits():
    lim = Limits(min_position=1e8 - 1, max_position=1e8 + 1.1, max_velocity=1.0)
    sol = JerkProblem(np.linspace(0, 2, 21), 1e8, 1e8 + 1, limits=lim).solve()
    shifted = JerkProblem(np.linspace(0, 2, 21), 0.0, 1.0,
                          limits=Limits(min_position=-1, max_position=1.1,
                                        max_velocity=1.0)).solve()
    assert sol.jerk_cost == pytest.approx(shifted.jerk_cost, rel=1e-6)


# ------------------------------------------------------------------ dense route


def test_the_dense_route_warns_where_it_loses_its_digits():
    graded = np.r_[0.0, 5e-7, np.linspace(0.001, 1.0, 50)]  # step ratio 4e4
    with pytest.warns(jk.IllConditionedWarning, match="step ratio 4.1e\\+04"):
        wrong = jk.minimize_jerk_dense(graded, 0.0, 1.0)
    assert abs(wrong.jerk_cost - jk.minimize_jerk(graded, 0.0, 1.0).jerk_cost) > 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        good = jk.minimize_jerk_dense(np.linspace(0, 1, 400), 0.0, 1.0)  # trusted: silent
    assert good.jerk_cost == pytest.approx(
        jk.minimize_jerk(np.linspace(0, 1, 400), 0.0, 1.0).jerk_cost, rel=1e-9)
    with pytest.warns(jk.IllConditionedWarning, match="G of eq. \\(26\\)"):
        jk.minimize_jerk_dense(np.linspace(0, 1, 101), 0.0, 1.0, literal=True)


# ------------------------------------------------------------------ smaller reproducers


def test_user_constraints_are_checked_like_limits():
    prob = JerkProblem(np.linspace(0, 2, 41), 0.2, 0.8)
    prob.subject_to(prob.velocity(1.0), upper=0.4)
    sol = prob.solve()
    assert float(sol.trajectory(1.0, 1)) <= 0.4 * (1 + 1e-6)
    assert 1 - 1e-6 <= sol.check.ratios["constraints"] <= 1 + 1e-6  # active, held


@pytest.mark.parametrize(("make", "exc", "match"), [
    (lambda: JerkProblem([0, 1, 2], 0, 1, a_start=0.0, a_end=0.0), ValueError,
     "`times` has 3 nodes, 1 interior: too few for the fixed `a_start` and `a_end`"),
    (lambda: JerkProblem(np.linspace(0, 1, 11), 0, 1, via=[(0.5, 0.3), (0.5 + 1e-12, 0.6)]),
     ValueError, "are 1e-12 s apart"),
    (lambda: JerkProblem(np.linspace(0, 1, 11), 0, 1, via=[(0.5, 0.3)])
     .set_boundary(via_positions=[[1, 2], [3, 4]]), ValueError,
     "`via_positions` must have shape \\(1, 1\\)"),
    (lambda: JerkProblem(np.linspace(0, 1, 11), 0, 1).set_boundary(via_positions=[0.3]),
     ValueError, "no via points"),
    (lambda: jk.minimize_jerk([0, 1, 2], 10**400, 1), ValueError,
     "`q_start` is too large for a float"),
    (lambda: jk.paper.table1(steps=(0,)), ValueError, "`steps` must be a positive"),
    (lambda: jk.paper.table1(steps=(0.3,)), ValueError, "whole number of intervals"),
    (lambda: jk.minimize_jerk([0, 1], 0, 1)(1.5), ValueError, "outside the trajectory's span"),
    (lambda: jk.minimize_jerk([0, 1], 0, 1).derivative()(1.5), ValueError, "outside the"),
    (lambda: jk.minimize_jerk([0, 1], 0, 1).integrate(0, 2), ValueError, "`b` = 2.0 lies"),
    (lambda: jk.minimize_jerk([0, 1, 2], None, 1), TypeError, "`q_start` must be numeric"),
    (lambda: jk.JerkPlanner([0, 1, 2]).plan(None, 1), TypeError, "`q_start` must be numeric"),
    (lambda: JerkProblem([0, 1, 2], 0, 1, v_end=None), TypeError, "`v_end` must be numeric"),
    (lambda: jk.minimize_jerk([0, 1e308, 1.7e308], 0, 1), ValueError, "`times` spans 1.7e"),
    (lambda: jk.minimize_jerk([0, 1e-310, 2e-310], 0, 1), ValueError, "`times` has a step"),
    (lambda: jk.minimize_jerk([0, 1, 2], -1e308, 1e308), ValueError, "`q_start` = -1e"),
    (lambda: jk.minimize_jerk([0, 1, 1], 0, 1), ValueError,
     "strictly increasing \\(entry 2 = 1.0 follows 1.0\\)"),
    # (a NaN iteration limit had run to Maximum_Iterations_Exceeded)
    (lambda: JerkProblem(np.linspace(0, 1, 5), 0, 1, limits=Limits(max_velocity=2.0)).solve(
        max_iter=np.nan), ValueError, "solver option `max_iter` is NaN"),
    # (without a limit that depends on the duration it had returned 2e-6 s)
    (lambda: JerkProblem(np.linspace(0, 1, 5), 0, 1, limits=Limits(max_position=2.0))
     .min_duration(), ValueError, "every duration meets the limits"),
    # (limits that hold however short the grid: it had returned 1e-65 s)
    (lambda: JerkProblem(np.linspace(0, 1, 11), 0, 0, 1.0, 0.0,
                         limits=Limits(max_velocity=2.0)).min_duration(), ValueError,
     "however short it is .* no minimum duration"),
    (lambda: JerkProblem(np.linspace(0, 1, 5), 0, 1, limits=Limits(max_velocity=2.0)).solve(
        max_iter=np.inf), ValueError, r"`max_iter` must be an integer in \[0, 2147483647\]"),
    (lambda: JerkProblem(np.linspace(0, 1, 5), 0, 1, limits=Limits(max_velocity=2.0)).solve(
        max_iter=2**31), ValueError, "`max_iter` must be an integer"),
    # (equal steps had been blamed: "the grid's steps differ 1-fold")
    (lambda: jk.minimize_jerk(np.linspace(0, 1e5, 4), 0, 1, a_start=1.0, a_end=1.0),
     ValueError, "fixed end accelerations times T\\^2 reach 1e\\+10 rad"),
])
def test_smaller_reproducers_get_a_clear_error(make, exc, match):
    with pytest.raises(exc, match=match):
        make()


def test_torques_past_the_end_are_refused():
    model = jk.robots.appendix_a()
    sol = JerkProblem(np.linspace(0, 1, 6), np.zeros(6), np.full(6, 0.1), robot=model).solve()
    assert sol.torque([0.0, 1.0]).shape == (2, 6)
    with pytest.raises(ValueError, match="`t` = 1.5 lies outside"):
        sol.torque([0.5, 1.5])
    with pytest.raises(ValueError, match="`t` must be a scalar or one-dimensional"):
        sol.torque(np.array([[0.1, 0.2]]))


def test_an_infeasible_duration_names_the_shortest_one():
    prob = JerkProblem(np.linspace(0, 2, 5), 0.2, 0.8,
                       limits=Limits(max_velocity=0.31, max_acceleration=0.2))
    with pytest.raises(InfeasibleError, match="need at least 3.618") as info:
        prob.solve()
    T = info.value.min_duration
    ok = JerkProblem(np.linspace(0, T * (1 + 1e-6), 5), 0.2, 0.8,
                     limits=Limits(max_velocity=0.31, max_acceleration=0.2)).solve()
    assert ok.check.ratios["acceleration"] <= 1 + 1e-6


# The check measures the returned spline's joins in real time, less what float64
# rounding of its own numbers explains: positions far from zero moved by little, and
# near-holds, come back (the helper's false positives of the first version of the
# check); a spline that really misses its waypoints does not (tests/test_time_problem.py).

def _max_knot_jump(traj, m):
    x = traj.x
    h = np.diff(x)
    left = np.array([traj(x[i + 1] - 1e-12 * h[i]) for i in range(h.size)]).reshape(-1, m)
    return np.abs(left - np.asarray(traj(x[1:])).reshape(-1, m)).max()


@pytest.mark.parametrize("offset", [0.0, 500.0, 1e4])
def test_small_moves_far_from_zero_are_returned(offset):
    sol = jk.JerkProblem(np.linspace(0.0, 1.0, 51), offset, offset + 1e-6).solve()
    assert sol.trajectory(1.0) == pytest.approx(offset + 1e-6, abs=4 * np.spacing(offset + 1.0))
    assert _max_knot_jump(sol.trajectory, 1) <= 4 * np.spacing(offset + 1.0)


def test_a_hold_with_ik_noise_is_returned():
    q0 = np.array([0.5, 1.0, -2.0])
    sol = jk.JerkProblem(np.linspace(0.0, 1.0, 21), q0, q0 + [1e-13, 1e-13, 0.0]).solve()
    assert _max_knot_jump(sol.trajectory, 3) <= 4 * np.spacing(2.0)


def test_time_optimal_near_ten_thousand_radians():
    W = np.array([[9999.99999871691, 10000.000000334821], [9999.999996941357, 10000.000001527154],
                  [9999.999995906343, 10000.000000897562], [9999.999996591054, 10000.0000013689],
                  [9999.999995548724, 10000.000001006874]])
    sol = jk.time_optimal(W, limits=jk.Limits(max_velocity=1.0, max_acceleration=5.0,
                                              max_jerk=50.0))
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), W, rtol=0,
                               atol=8 * np.spacing(1e4))


def test_min_duration_far_from_zero():
    """The minimum-time solve behind InfeasibleError.min_duration at a 1e4 rad offset
    gives what it gives at 0 (it had tripped the first version of the join check, and
    the error came without min_duration)."""
    got = []
    for off in (0.0, 1e4):
        p = jk.JerkProblem(np.linspace(0, 1, 41), off, off + 1e-6,
                           limits=jk.Limits(max_velocity=1.2e-6, max_acceleration=4e-6))
        with pytest.raises(jk.InfeasibleError) as info:
            p.solve()
        got.append(info.value.min_duration)
    assert got[0] is not None and got[1] == pytest.approx(got[0], rel=1e-6)


def _ur5_grid(T):
    ur5 = jk.robots.load("ur5")
    q0 = np.array([0.0, -1.2, 1.0, -0.5, 0.3, 0.0])
    q1 = np.array([1.5, -0.4, 0.2, -1.5, -0.8, 1.0])
    lim = jk.Limits.from_model(ur5, max_torque=[150.0, 60.0, 40.0, 28.0, 28.0, 28.0],
                               max_velocity=None)
    return ur5, lim, jk.JerkProblem(np.linspace(0.0, T, 7), q0, q1, robot=ur5, limits=lim,
                                    a_start=0.0, a_end=0.0)


def test_a_torque_limited_grid_too_short_names_its_minimum():
    """A helper's case: UR5, 7 nodes, torque limits. The minimum-time solve's torque
    peaks between its sampled instants still exceeded the limits by 0.13 % after the
    last refinement round, so a grid too short raised InfeasibleError without
    min_duration, and min_duration() a SolverError; and grids just longer than the
    minimum failed by 2e-5. Now: the same minimum from two spans, and the grid 1.0002
    times as long solves, its torques within the limits by pinocchio.rnea at 20001
    instants."""
    got = []
    for T in (0.3, 0.5):
        with pytest.raises(jk.InfeasibleError, match="need at least") as info:
            _ur5_grid(T)[2].solve()
        got.append(info.value.min_duration)
    assert got[0] is not None and got[1] == pytest.approx(got[0], rel=1e-6)
    assert 0.52 < got[0] < 0.54  # (a local minimum: 0.5245 s solves too, from 8 rounds)
    T = got[0] * 1.0002
    ur5, lim, prob = _ur5_grid(T)
    sol = prob.solve()
    t = np.linspace(0.0, T, 20001)
    q, v, a = (np.atleast_2d(sol.trajectory(t, k)) for k in range(3))
    data = ur5.createData()
    tau = np.array([pin.rnea(ur5, data, q[i], v[i], a[i]) for i in range(t.size)])
    assert np.all(np.abs(tau) <= np.asarray(lim.max_torque) * (1 + 1e-6))


def test_python_dash_m_runs_the_command_line():
    import subprocess

    out = subprocess.run([sys.executable, "-m", "jerkocp", "--version"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip().endswith(jk.__version__)


@pytest.mark.parametrize("options, match", [
    (dict(tol=-1.0), "`tol` must be a finite number > 0, got -1.0"),
    (dict(tol=np.inf), "`tol` must be a finite number > 0"),
    (dict(mu_init=np.inf), "`mu_init` must be a finite number > 0"),
    (dict(max_wall_time=True), "`max_wall_time` must be a finite number > 0, got True"),
    (dict(print_level=2**31), r"`print_level` must be an integer in \[0, 12\]"),
    (dict(print_level=3.5), r"`print_level` must be an integer in \[0, 12\]"),
    (dict(**{"resto.max_iter": -1}), r"`resto.max_iter` must be an integer"),
])
def test_bad_ipopt_option_values_are_refused_before_ipopt_prints(capfd, options, match):
    """Ipopt printed a refused value's "is not a valid setting" block on stdout before the
    ValueError, wrapped 2^31 round, and ran an infinite barrier start into NaNs (a
    helper's cases); None is "not set", as for the library's own arguments."""
    prob = JerkProblem(np.linspace(0, 1, 5), 0, 1, limits=Limits(max_velocity=2.0))
    with pytest.raises(ValueError, match=match):
        prob.solve(**options)
    assert prob.solve(print_level=None, max_iter=None).status == "Solve_Succeeded"
    out, err = capfd.readouterr()
    assert out == "" and err == ""

