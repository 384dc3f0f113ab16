"""Torque limits on all six axes: Appendix A robot and UR5, checked independently with
pinocchio.rnea on a dense sampling."""

import numpy as np
import pinocchio as pin
import pytest

import jerkocp as jk
from jerkocp import InfeasibleError, JerkProblem, Limits


def dense_torque(model, traj, per_interval=25):
    data = model.createData()
    x = traj.x
    ts = np.unique(np.r_[np.linspace(x[0], x[-1], per_interval * x.size), x])
    q, v, a = traj(ts), traj(ts, 1), traj(ts, 2)
    return ts, np.array([pin.rnea(model, data, q[k], v[k], a[k]) for k in range(ts.size)])


def assert_kinematic_limits(traj, lim, ts):
    tol = 1 + 1e-6
    if lim.max_velocity is not None:
        assert np.all(np.abs(traj(ts, 1)) <= lim.max_velocity * tol)
    if lim.min_position is not None:
        assert np.all(traj(ts) >= lim.min_position - 1e-9)
        assert np.all(traj(ts) <= lim.max_position + 1e-9)


APPENDIX_Q0 = np.array([0.0, -0.3, 0.4, 0.0, 0.3, 0.0])
APPENDIX_Q1 = np.array([1.2, -1.1, 1.2, 1.5, -0.8, 2.0])


@pytest.fixture(scope="module")
def appendix():
    return jk.robots.appendix_a()


def test_appendix_a_torque_limited_plan(appendix):
    t = np.linspace(0.0, 3.0, 61)
    free = jk.minimize_jerk(t, APPENDIX_Q0, APPENDIX_Q1)
    _, tau_free = dense_torque(appendix, free)
    urdf = Limits.from_model(appendix)
    # tighter than the free optimum needs on joints 1, 4 and 6 (inertial loads)
    tight = np.minimum(urdf.max_torque, np.abs(tau_free).max(0) * [0.7, 2, 2, 0.8, 2, 0.8])
    lim = urdf.replace(max_torque=tight)
    sol = JerkProblem(t, APPENDIX_Q0, APPENDIX_Q1, robot=appendix, limits=lim).solve()
    assert sol.jerk_cost.sum() > free.jerk_cost.sum() * (1 + 1e-3)  # the limits are active
    ts, tau = dense_torque(appendix, sol.trajectory)
    assert np.all(np.abs(tau) <= tight * (1 + 1e-6))
    assert_kinematic_limits(sol.trajectory, lim.resolve(6), ts)
    active = np.abs(tau).max(0) / tight
    assert np.sum(active > 0.999) >= 2  # at least two torque limits active
    assert sol.jerk_cost.sum() > free.jerk_cost.sum()
    # Solution.torque equals Pinocchio along the result
    np.testing.assert_allclose(sol.torque(ts[::50]), tau[::50], rtol=1e-9, atol=1e-9)


def test_ur5_urdf_limits_plus_tighter_torques():
    ur5 = jk.robots.load("ur5")
    t = np.linspace(0.0, 2.0, 51)
    q0 = np.array([0.0, -1.2, 1.0, -0.5, 0.3, 0.0])
    q1 = np.array([1.5, -0.4, 0.2, -1.5, -0.8, 1.0])
    tight = np.array([5.5, 150.0, 150.0, 0.49, 0.57, 28.0])
    lim = Limits.from_model(ur5, max_torque=tight)
    sol = JerkProblem(t, q0, q1, robot=ur5, limits=lim).solve()
    ts, tau = dense_torque(ur5, sol.trajectory)
    assert np.all(np.abs(tau) <= tight * (1 + 1e-6))
    assert_kinematic_limits(sol.trajectory, lim.resolve(6), ts)
    assert np.sum(np.abs(tau).max(0) / tight > 0.999) >= 2
    assert sol.jerk_cost.sum() > jk.minimize_jerk(t, q0, q1).jerk_cost.sum()


def test_refinement_adds_instants_until_the_dense_check_holds(appendix):
    t = np.linspace(0.0, 3.0, 31)
    lim = Limits(max_torque=[404.0, 14000, 647, 104, 100, 8.06])
    sol = JerkProblem(t, APPENDIX_Q0, APPENDIX_Q1, robot=appendix, limits=lim).solve(
        torque_samples=0, torque_margin=0.0, max_refinements=8)
    assert sol.refinements >= 1  # nodes alone were not enough
    # the guarantee holds between the check's own instants too: an independent oracle on
    # 500 instants per interval (the check uses 67 and polishes the peaks)
    ts, tau = dense_torque(appendix, sol.trajectory, per_interval=500)
    assert np.all(np.abs(tau) <= lim.max_torque * (1 + 1e-6))
    assert np.abs(tau).max(0)[0] / lim.max_torque[0] > 1 - 1e-4  # the limit is active


def test_gravity_exceeding_limits_are_infeasible():
    ur5 = jk.robots.load("ur5")
    t = np.linspace(0.0, 2.0, 21)
    q0 = np.array([0.0, -1.2, 1.0, -0.5, 0.3, 0.0])
    q1 = np.array([1.5, -0.4, 0.2, -1.5, -0.8, 1.0])
    low = [150.0, 5.0, 150.0, 28.0, 28.0, 28.0]  # joint 2 holds ~30 N m of gravity
    with pytest.raises(InfeasibleError, match="`max_torque` 5 on joint index 1 is below"):
        JerkProblem(t, q0, q1, robot=ur5, limits=Limits(max_torque=low),
                    a_start=0.0, a_end=0.0).solve()
    with pytest.raises(InfeasibleError) as info:  # free end accelerations: Ipopt's verdict
        # (a coarse grid: Ipopt's restoration phase needs many iterations to give up)
        JerkProblem(t[::4], q0, q1, robot=ur5, limits=Limits(max_torque=low)).solve()
    assert info.value.status == "Infeasible_Problem_Detected"


def test_robot_joint_count_must_match(appendix):
    with pytest.raises(ValueError, match="`q_start` has 3 joints but `robot` has 6"):
        JerkProblem(np.linspace(0, 1, 5), np.zeros(3), np.ones(3), robot=appendix)
    with pytest.raises(ValueError, match="`q_end` has 2 joints but `robot` has 6"):
        JerkProblem(np.linspace(0, 1, 5), 0.0, np.ones(2), robot=appendix)


def test_inertia_weights(appendix):
    t = np.linspace(0.0, 3.0, 31)
    prob = JerkProblem(t, APPENDIX_Q0, APPENDIX_Q1, robot=appendix, weights="inertia")
    M = pin.crba(appendix, appendix.createData(), 0.5 * (APPENDIX_Q0 + APPENDIX_Q1))
    np.testing.assert_allclose(prob.weights, np.diag(M), rtol=1e-9)
    sol = prob.solve()
    # without limits the joints decouple: weights do not change the optimum
    ref = jk.minimize_jerk(t, APPENDIX_Q0, APPENDIX_Q1)
    np.testing.assert_allclose(sol.jerk_cost, ref.jerk_cost, rtol=1e-8)
    assert sol.objective == pytest.approx(float(prob.weights @ ref.jerk_cost), rel=1e-8)


def test_callable_and_function_robots(appendix):
    rnea = jk.inverse_dynamics(appendix)
    t = np.linspace(0.0, 3.0, 21)
    lim = Limits(max_torque=[450.0, 14000, 2000, 400, 100, 40])
    a = JerkProblem(t, APPENDIX_Q0, APPENDIX_Q1, robot=rnea, limits=lim).solve()
    b = JerkProblem(t, APPENDIX_Q0, APPENDIX_Q1, robot=lambda q, v, a: rnea(q, v, a),
                    limits=lim).solve()
    np.testing.assert_allclose(a.jerk_cost, b.jerk_cost, rtol=1e-7)


def test_without_compiled_kernels_the_sx_path_gives_the_same_plan(appendix, monkeypatch):
    import jerkocp.ocp.torque as torque

    t = np.linspace(0.0, 3.0, 11)
    lim = Limits(max_torque=[420.0, 14000, 2000, 400, 100, 40])
    fast = JerkProblem(t, APPENDIX_Q0, APPENDIX_Q1, robot=appendix, limits=lim).solve()
    monkeypatch.setattr(torque, "kernels", lambda rnea: None)
    slow = JerkProblem(t, APPENDIX_Q0, APPENDIX_Q1, robot=appendix, limits=lim).solve()
    np.testing.assert_allclose(slow.jerk_cost, fast.jerk_cost, rtol=1e-6)
    np.testing.assert_allclose(slow.trajectory.c, fast.trajectory.c, rtol=1e-5, atol=1e-6)


def test_free_duration_with_torque_limits():
    ur5 = jk.robots.load("ur5")
    t = np.linspace(0.0, 2.0, 11)
    q0 = np.array([0.0, -1.2, 1.0, -0.5, 0.3, 0.0])
    q1 = np.array([1.5, -0.4, 0.2, -1.5, -0.8, 1.0])
    lim = Limits(max_torque=[3.0, 150.0, 150.0, 0.3, 0.4, 28.0])
    sol = JerkProblem(t, q0, q1, robot=ur5, limits=lim, time_weight=20.0).solve()
    ts, tau = dense_torque(ur5, sol.trajectory)
    assert np.all(np.abs(tau) <= lim.max_torque * (1 + 1e-6))
    assert sol.objective == pytest.approx(20.0 * sol.duration + sol.jerk_cost.sum(), rel=1e-7)
