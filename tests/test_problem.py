"""The constrained NLP: equal to the closed form without limits, every limit respected
on a dense sampling, monotone costs, typed failures, via points, hooks."""

import numpy as np
import pytest

import jerkocp as jk
from jerkocp import InfeasibleError, JerkProblem, Limits, SolverError

from conftest import random_grid

T = np.linspace(0.0, 2.0, 101)  # the paper's grid, h = 0.02 s
Q0, Q1 = 0.2, 0.8


def dense(traj, k=50):
    x = traj.x
    return np.unique(np.r_[np.linspace(x[0], x[-1], k * x.size), x])


def assert_close_to_closed_form(sol, ref):
    np.testing.assert_allclose(sol.jerk_cost, ref.jerk_cost, rtol=1e-8)
    ts = dense(ref)
    for nu in range(3):
        np.testing.assert_allclose(sol.trajectory(ts, nu), ref(ts, nu), atol=1e-7)


@pytest.mark.parametrize("method", ["nlp", "linear"])
@pytest.mark.parametrize("case", ["one", "six", "fixed-acc", "via", "nonuniform"])
def test_without_limits_equals_minimize_jerk(rng, method, case):
    t, q0, q1, v0, v1, kw = T, Q0, Q1, 0.0, 0.0, {}
    if case == "six":
        q0, q1 = rng.normal(size=6), rng.normal(size=6)
        v0, v1 = rng.normal(size=6) * 0.1, 0.0
    elif case == "fixed-acc":
        kw = dict(a_start=0.0, a_end=[0.1, -0.2])
        q0, q1 = [0.0, 1.0], [1.0, 0.0]
    elif case == "via":
        kw = dict(via=[(0.537, [0.4, 0.1]), (1.5, [0.7, 0.5])])
        q0, q1 = [0.2, 0.0], [0.8, 1.0]
    elif case == "nonuniform":
        t = random_grid(rng, 60, t0=0.3, span=1.7)
        v0, v1 = 0.3, -0.2
    sol = JerkProblem(t, q0, q1, v0, v1, **kw).solve(method=method)
    assert sol.method == method
    assert sol.status in (("Solve_Succeeded", "Solved_To_Acceptable_Level")
                          if method == "nlp" else ("solved",))
    ref = jk.minimize_jerk(t, q0, q1, v0, v1, **kw)
    assert_close_to_closed_form(sol, ref)
    if case == "via":
        for tv, qv in kw["via"]:
            np.testing.assert_allclose(sol.trajectory(tv), qv, atol=1e-9)


def test_linear_quadratic_form_matches_paper_route():
    t = np.linspace(0.0, 2.0, 21)
    prob = JerkProblem(t, Q0, Q1)
    from jerkocp.ocp.linear import quadratic_form

    G, H, f0 = quadratic_form(prob)
    qs = np.linalg.solve(G, -H)  # eqs. (30)-(31)
    ref = jk.minimize_jerk(t, Q0, Q1)
    np.testing.assert_allclose(qs, ref.positions[1:-1], atol=1e-9)
    J = qs @ G @ qs + 2 * H @ qs + f0  # eq. (25)
    assert J == pytest.approx(ref.jerk_cost, abs=1e-10 * f0)  # f0 >> J: cancellation


KINDS = {
    "velocity": ("max_velocity", [0.5, 0.42, 0.36, 0.32]),
    "acceleration": ("max_acceleration", [0.74, 0.7, 0.66, 0.63]),
    "jerk": ("max_jerk", [1.1, 1.0, 0.95, 0.9]),
}


def _check_dense(traj, lim):
    ts = dense(traj)
    tol = 1 + 1e-6
    if lim.max_velocity is not None:
        assert np.abs(traj(ts, 1)).max() <= lim.max_velocity.max() * tol
    if lim.max_acceleration is not None:
        assert np.abs(traj(ts, 2)).max() <= lim.max_acceleration.max() * tol
    if lim.max_jerk is not None:
        # jerk is constant per interval: sample at interval midpoints
        mid = 0.5 * (traj.x[1:] + traj.x[:-1])
        assert np.abs(traj(mid, 3)).max() <= lim.max_jerk.max() * tol
    if lim.max_position is not None:
        assert traj(ts).max() <= lim.max_position.max() + 1e-6
    if lim.min_position is not None:
        assert traj(ts).min() >= lim.min_position.min() - 1e-6


@pytest.mark.parametrize("kind", list(KINDS))
def test_each_limit_active_respected_and_monotone(kind):
    field, values = KINDS[kind]
    free = jk.minimize_jerk(T, Q0, Q1).jerk_cost
    costs = []
    for v in values:
        lim = Limits(**{field: v})
        sol = JerkProblem(T, Q0, Q1, limits=lim).solve()
        assert sol.status == "Solve_Succeeded"
        ratio = sol.check.ratios[kind]
        order = {"velocity": 1, "acceleration": 2, "jerk": 3}[kind]
        free_traj = jk.minimize_jerk(T, Q0, Q1)
        binding = np.abs(free_traj(dense(free_traj), order)).max() > v
        assert ratio <= 1 + 1e-6 and (ratio >= 1 - 1e-6 if binding else ratio < 1)
        _check_dense(sol.trajectory, lim.resolve(1))
        costs.append(sol.jerk_cost)
        assert sol.check.ratios[kind] <= 1 + 1e-6
    assert costs[0] >= free * (1 - 1e-9)
    assert all(b > a for a, b in zip(costs, costs[1:], strict=False)), costs
    assert sol.check.ratios[kind] > 1 - 1e-4  # the tightest bound is active


def test_position_limits_hold_between_nodes():
    # arriving while moving back makes the free optimum overshoot q_end
    free = jk.minimize_jerk(T, 0.0, 1.0, 0.0, -1.5)
    assert free(dense(free)).max() > 1.1
    costs = []
    for hi in (1.1, 1.05, 1.02):
        lim = Limits(max_position=hi, min_position=-0.1)
        sol = JerkProblem(T, 0.0, 1.0, 0.0, -1.5, limits=lim).solve()
        _check_dense(sol.trajectory, lim.resolve(1))
        costs.append(sol.jerk_cost)
    assert costs[0] > free.jerk_cost and costs[0] < costs[1] < costs[2]


def test_several_limits_and_joints_together(rng):
    q0 = np.zeros(3)
    q1 = np.array([0.6, -0.9, 0.3])
    lim = Limits(max_velocity=[0.6, 0.7, 0.5], max_acceleration=1.2, max_jerk=[4.0, 3.0, 5.0])
    sol = JerkProblem(T, q0, q1, limits=lim).solve()
    _check_dense(sol.trajectory, lim.resolve(3))
    for j in range(3):
        v = np.abs(sol.trajectory(dense(sol.trajectory), 1)[:, j]).max()
        assert v <= lim.resolve(3).max_velocity[j] * (1 + 1e-6)
    assert np.all(sol.jerk_cost >= jk.minimize_jerk(T, q0, q1).jerk_cost * (1 - 1e-9))


def test_velocity_bound_is_continuous_time_not_nodes():
    """The analytic interior extrema are checked, not only the nodes."""
    t = np.linspace(0.0, 2.0, 6)  # coarse: the velocity peaks between nodes
    sol = JerkProblem(t, Q0, Q1, limits=Limits(max_velocity=0.4)).solve()
    ts = dense(sol.trajectory, 400)
    assert np.abs(sol.trajectory(ts, 1)).max() <= 0.4 * (1 + 1e-6)


def test_infeasible_limits_raise():
    with pytest.raises(InfeasibleError, match="max_velocity.*average speed") as info:
        JerkProblem(T, Q0, Q1, limits=Limits(max_velocity=0.29)).solve()
    assert isinstance(info.value, jk.JerkOCPError)
    # feasible on average but not with this acceleration: the solver finds out
    with pytest.raises(InfeasibleError) as info:
        JerkProblem(T, Q0, Q1, limits=Limits(max_velocity=0.31, max_acceleration=0.2)).solve()
    assert info.value.status == "Infeasible_Problem_Detected"
    with pytest.raises(InfeasibleError, match="v_start"):
        JerkProblem(T, Q0, Q1, v_start=1.0, limits=Limits(max_velocity=0.5)).solve()
    with pytest.raises(InfeasibleError, match="q_end"):
        JerkProblem(T, Q0, Q1, limits=Limits(max_position=0.7)).solve()


def test_iteration_limit_raises_solver_error():
    prob = JerkProblem(T, Q0, Q1, limits=Limits(max_velocity=0.35))
    with pytest.raises(SolverError) as info:
        prob.solve(max_iter=2)
    assert info.value.status == "Maximum_Iterations_Exceeded"
    assert isinstance(info.value, jk.JerkOCPError)
    sol = prob.solve()  # the same problem converges without the cap
    assert sol.status == "Solve_Succeeded" and sol.iterations > 2


@pytest.mark.parametrize("solver", ["qpoases", "highs"])
def test_qp_plugins_agree_with_ipopt(solver):
    lim = Limits(max_velocity=0.4, max_acceleration=1.0)
    prob = JerkProblem(T, Q0, Q1, limits=lim)
    ref = prob.solve()
    sol = prob.solve(solver=solver)
    assert sol.solver == solver
    np.testing.assert_allclose(sol.jerk_cost, ref.jerk_cost, rtol=1e-5)
    _check_dense(sol.trajectory, lim.resolve(1))


def test_build_once_solve_many():
    prob = JerkProblem(T, Q0, Q1, limits=Limits(max_velocity=0.5))
    a = prob.solve()
    prob.set_boundary(q_end=1.0)
    b = prob.solve()
    ref = JerkProblem(T, Q0, 1.0, limits=Limits(max_velocity=0.5)).solve()
    np.testing.assert_allclose(b.jerk_cost, ref.jerk_cost, rtol=1e-8)
    assert b.jerk_cost > a.jerk_cost
    assert b.build_time == 0.0 and ref.build_time == 0.0  # one solver built, shared
    with pytest.raises(ValueError, match="`a_start` was free"):
        prob.set_boundary(a_start=0.0)


def test_weights_and_free_duration():
    q0, q1 = np.zeros(2), np.ones(2)
    lim = Limits(max_velocity=[0.55, 10.0])
    light = JerkProblem(T, q0, q1, limits=lim, weights=[1.0, 1.0]).solve()
    heavy = JerkProblem(T, q0, q1, limits=lim, weights=[1.0, 100.0]).solve()
    assert heavy.jerk_cost[1] <= light.jerk_cost[1] + 1e-9
    with pytest.raises(ValueError, match="`weights`"):
        JerkProblem(T, q0, q1, weights=[1.0, -1.0])
    # k_T T + J with J = 120 dq^2 / T^5 in the limit: optimum T = (600 dq^2 / k_T)^(1/6)
    sol = JerkProblem(np.linspace(0, 1, 201), 0.0, 1.0, time_weight=2.0).solve()
    T_star = (600 / 2.0) ** (1 / 6)
    assert sol.duration == pytest.approx(T_star, rel=1e-3)
    assert sol.objective == pytest.approx(2.0 * sol.duration + sol.jerk_cost, rel=1e-9)
    # with a velocity limit the free duration grows until the limit holds
    sol = JerkProblem(np.linspace(0, 1, 101), 0.0, 1.0, time_weight=2.0,
                      limits=Limits(max_velocity=0.5)).solve()
    assert sol.duration > T_star
    _check_dense(sol.trajectory, Limits(max_velocity=0.5).resolve(1))


def test_extension_hooks_constraint_and_cost():
    prob = JerkProblem(T, Q0, Q1)
    # keep the velocity at t = 1 s at most 0.4 rad/s and penalise the acceleration at 0.5 s
    prob.subject_to(prob.velocity(1.0), upper=0.4)
    prob.add_cost(10.0 * prob.acceleration(0.5)[0] ** 2)
    sol = prob.solve()
    assert float(sol.trajectory(1.0, 1)) <= 0.4 + 1e-7
    assert sol.objective == pytest.approx(
        sol.jerk_cost + 10.0 * float(sol.trajectory(0.5, 2)) ** 2, rel=1e-7)
    assert prob.position([0.0, 1.0]).shape == (2, 1)
    assert prob.jerk(0.3).shape == (1, 1)
    with pytest.raises(ValueError, match="span"):
        prob.position(3.0)
    with pytest.raises(ValueError, match="scalar"):
        prob.add_cost(prob.position([0.1, 0.2]))
    with pytest.raises(ValueError, match="added cost terms"):
        prob.solve(method="linear")
    import casadi as ca

    with pytest.raises(ValueError, match="not this problem's variables"):
        prob.subject_to(ca.MX.sym("y") + prob.position(0.5), upper=1.0)
    with pytest.raises(TypeError, match="`expr`"):
        prob.subject_to(ca.SX.sym("y"), upper=1.0)
    with pytest.raises(ValueError, match="`upper` of shape"):
        prob.subject_to(prob.position([0.1, 0.2]), upper=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="`lower` must not exceed"):
        prob.subject_to(prob.position(0.1), lower=1.0, upper=0.0)
    with pytest.raises(TypeError, match="`expr`"):
        prob.add_cost("cheap")


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(times=[0.0, 1.0]), ValueError, "three nodes"),
        (dict(limits={"max_velocity": 1.0}), TypeError, "`limits`"),
        (dict(limits=Limits(max_velocity=[1.0, 2.0])), ValueError, "`max_velocity` has 2"),
        (dict(limits=Limits(max_torque=10.0)), ValueError, "needs a `robot`"),
        (dict(weights="mass"), ValueError, "`weights`"),
        (dict(weights="inertia"), ValueError, "needs a `robot`"),
        (dict(time_weight=-1.0), ValueError, "`time_weight`"),
        (dict(torque_samples=1), TypeError, "unexpected keyword argument\\(s\\) \\['tq'\\]"),
        (dict(robot=42), TypeError, "`robot`"),
        (dict(via=[(5.0, 0.5)]), ValueError, "strictly inside"),
    ],
)
def test_incorrect_inputs(kwargs, exc, match):
    args = dict(times=T, q_start=Q0, q_end=Q1)
    args.update(kwargs)
    if "torque_samples" in kwargs:  # an unknown keyword next to a deprecated one
        args["tq"] = args.pop("torque_samples")
    with pytest.raises(exc, match=match):
        JerkProblem(**args)


@pytest.mark.parametrize("kwargs, match", [
    (dict(torque_samples=-1), "`torque_samples` must be an integer >= 0"),
    (dict(check_density=5), "`check_density` must be an integer >= 20"),
    (dict(max_refinements=1.5), "`max_refinements` must be an integer >= 0"),
    (dict(torque_margin=0.5), "`torque_margin` must be a scalar in \\[0, 0.5\\)"),
    (dict(hull_splits=0), "`hull_splits` must be an integer >= 1"),
])
def test_bad_solve_settings(kwargs, match):
    prob = JerkProblem(T, Q0, Q1, limits=Limits(max_velocity=0.5))
    with pytest.raises(ValueError, match=match):
        prob.solve(**kwargs)


def test_solve_settings_in_the_constructor_are_deprecated_but_work():
    with pytest.warns(DeprecationWarning, match="pass them to solve\\(\\) instead"):
        old = JerkProblem(T, Q0, Q1, limits=Limits(max_velocity=0.4), check_density=40)
    new = JerkProblem(T, Q0, Q1, limits=Limits(max_velocity=0.4)).solve(check_density=40)
    assert old.solve().jerk_cost == new.jerk_cost


def test_solve_arguments():
    prob = JerkProblem(T, Q0, Q1, limits=Limits(max_velocity=0.5))
    with pytest.raises(ValueError, match="`method`"):
        prob.solve(method="magic")
    with pytest.raises(ValueError, match="`solver`"):
        prob.solve(solver="gurobi")
    with pytest.raises(ValueError, match="without limits"):
        prob.solve(method="linear")
    with pytest.raises(SolverError):
        prob.solve(max_iter=0)
