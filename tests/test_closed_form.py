import numpy as np
import pytest

import jerkocp as jk
from jerkocp import ClampedCubicSpline, JerkPlanner, minimize_jerk, minimize_jerk_dense

from conftest import assert_c2, random_grid

DQ2 = 0.6**2  # the paper's motion: 0.2 -> 0.8 rad in 2 s
T5 = 2.0**5


def _data(rng, n_dof):
    size = () if n_dof is None else (n_dof,)
    return [rng.normal(size=size) for _ in range(4)]


def test_paper_case_exact_value_and_formula():
    """docs/theory.md: J = 1.3501125003742822 at h = 0.02 and J = 1.35 (1 + h^2/4.8 + O(h^4))."""
    s = minimize_jerk(np.linspace(0.0, 2.0, 101), 0.2, 0.8)
    assert s.jerk_cost == pytest.approx(1.3501125003742822, rel=1e-13)
    for n in (11, 21, 51, 201, 1001, 10001):
        h = 2.0 / (n - 1)
        s = minimize_jerk(np.linspace(0.0, 2.0, n), 0.2, 0.8)
        rel = s.jerk_cost / (1.35 * (1 + h * h / 4.8)) - 1.0
        assert -1e-13 < rel < h**4 / 576.0 + 1e-13  # the next term is h^4/576


@pytest.mark.parametrize("n_dof", [None, 1, 4])
@pytest.mark.parametrize("fixed", [(False, False), (True, False), (False, True), (True, True)])
def test_boundary_conditions_and_continuity(rng, n_dof, fixed):
    for n in (5, 17, 80):
        t = random_grid(rng, n)
        q0, q1, v0, v1 = _data(rng, n_dof)
        size = () if n_dof is None else (n_dof,)
        a0 = rng.normal(size=size) if fixed[0] else None
        a1 = rng.normal(size=size) if fixed[1] else None
        s = minimize_jerk(t, q0, q1, v0, v1, a0, a1)
        assert isinstance(s, ClampedCubicSpline)
        assert s.positions.shape == ((n,) if n_dof is None else (n, n_dof))
        np.testing.assert_allclose(s(t[0]), q0, atol=1e-12)
        np.testing.assert_allclose(s(t[-1]), q1, atol=1e-9)
        np.testing.assert_allclose(s(t[0], 1), v0, atol=1e-12)
        np.testing.assert_allclose(s(t[-1], 1), v1, atol=1e-9)
        if fixed[0]:
            np.testing.assert_allclose(s(t[0], 2), a0, atol=1e-9)
        if fixed[1]:
            np.testing.assert_allclose(s(t[-1], 2), a1, atol=1e-8)
        assert_c2(s)
        # the spline is the clamped spline through its own nodes (K alpha = B holds)
        again = ClampedCubicSpline(t, s.positions, v0, v1)
        np.testing.assert_allclose(again.accelerations, s.accelerations, atol=1e-8)
        np.testing.assert_allclose(again.jerk_cost, s.jerk_cost, rtol=1e-9, atol=1e-12)


def test_free_ends_have_zero_jerk_in_the_limit():
    s = minimize_jerk(np.linspace(0.0, 2.0, 2001), 0.2, 0.8)
    assert abs(s.jerks[0]) < 1e-2 * np.abs(s.jerks).max()
    assert abs(s.jerks[-1]) < 1e-2 * np.abs(s.jerks).max()


@pytest.mark.parametrize("fixed", [False, True])
def test_optimal_against_perturbations(rng, fixed):
    t = random_grid(rng, 30)
    a = (0.0, 0.0) if fixed else (None, None)
    s = minimize_jerk(t, 0.3, -1.0, 0.5, 0.2, *a)
    q = s.positions
    for _ in range(50):
        dq = np.zeros_like(q)
        dq[1:-1] = 1e-3 * rng.normal(size=q.size - 2)
        if fixed:
            # with fixed end accelerations the perturbed nodes must keep them: project out
            # by comparing against the optimum of the perturbed problem restricted likewise
            s_pert = minimize_jerk(t, 0.3, -1.0, 0.5, 0.2, 0.0, 0.0,
                                   via=[(t[k], q[k] + dq[k]) for k in (7, 19)])
            assert s_pert.jerk_cost >= s.jerk_cost * (1 - 1e-12)
        else:
            pert = ClampedCubicSpline(t, q + dq, 0.5, 0.2)
            assert pert.jerk_cost > s.jerk_cost
    # stationarity: the first-order change along any direction vanishes
    if not fixed:
        d = np.zeros_like(q)
        d[1:-1] = rng.normal(size=q.size - 2)
        eps = 1e-4
        jp = ClampedCubicSpline(t, q + eps * d, 0.5, 0.2).jerk_cost
        jm = ClampedCubicSpline(t, q - eps * d, 0.5, 0.2).jerk_cost
        assert abs(jp - jm) / (2 * eps) < 1e-6 * (1 + abs(jp))


def test_rest_to_rest_bounds_and_convergence(rng):
    # J >= 120 dq^2/T^5 on any grid; -> 120 as O(h^2); with zero end accelerations -> 720
    for _ in range(10):
        t = random_grid(rng, int(rng.integers(3, 60)), t0=0.0, span=2.0)
        assert minimize_jerk(t, 0.2, 0.8).jerk_cost >= 120 * DQ2 / T5
    errs, errs720 = [], []
    for n in (11, 21, 41, 81, 161):
        t = np.linspace(0.0, 2.0, n)
        errs.append(minimize_jerk(t, 0.2, 0.8).jerk_cost - 120 * DQ2 / T5)
        errs720.append(minimize_jerk(t, 0.2, 0.8, a_start=0.0, a_end=0.0).jerk_cost
                       - 720 * DQ2 / T5)
    for e in (np.array(errs), np.array(errs720)):
        assert np.all(e > 0)
        order = np.log2(e[:-1] / e[1:])
        np.testing.assert_allclose(order[-2:], 2.0, atol=0.1)  # O(h^2)


def test_two_nodes_give_the_cubic_law():
    assert minimize_jerk([0.0, 2.0], 0.2, 0.8).jerk_cost == pytest.approx(144 * DQ2 / T5)
    assert minimize_jerk_dense([0.0, 2.0], 0.2, 0.8).jerk_cost == pytest.approx(144 * DQ2 / T5)


@pytest.mark.parametrize("n", [3, 4, 10, 57, 200])
def test_dense_route_equals_projection(rng, n):
    t = random_grid(rng, n)
    q0, q1, v0, v1 = _data(rng, 3)
    a = minimize_jerk(t, q0, q1, v0, v1)
    d = minimize_jerk_dense(t, q0, q1, v0, v1)
    np.testing.assert_allclose(d.jerk_cost, a.jerk_cost, rtol=1e-9)
    np.testing.assert_allclose(d.positions, a.positions, atol=1e-9)
    if n <= 60:  # the literal eqs. (26)-(31) keep fewer digits (n^6 condition number)
        lit = minimize_jerk_dense(t, q0, q1, v0, v1, literal=True)
        np.testing.assert_allclose(lit.jerk_cost, a.jerk_cost, rtol=1e-9)


def test_via_points_hit_anywhere(rng):
    t = random_grid(rng, 40, t0=0.0, span=3.0)
    via = [(0.77, [0.5, -0.2]), (t[20], [1.0, 0.3]), (2.5, 0.0)]
    s = minimize_jerk(t, [0.0, 0.0], [1.0, 1.0], via=via)
    for tv, qv in via:
        np.testing.assert_allclose(s(tv), np.broadcast_to(qv, (2,)), atol=1e-10)
    assert_c2(s)
    free = minimize_jerk(t, [0.0, 0.0], [1.0, 1.0])
    assert np.all(s.jerk_cost > free.jerk_cost)
    # a via point on the free optimum changes nothing
    tv = 1.234
    same = minimize_jerk(t, [0.0, 0.0], [1.0, 1.0], via=[(tv, free(tv))])
    np.testing.assert_allclose(same.jerk_cost, free.jerk_cost, rtol=1e-10)


@pytest.mark.parametrize("empty", [[], (), np.zeros((0, 2))])
def test_an_empty_via_is_none(empty):
    """``via=[]`` is no via point (it had been an IndexError from deep inside)."""
    t = np.linspace(0.0, 2.0, 11)
    ref = minimize_jerk(t, 0.2, 0.8)
    got = minimize_jerk(t, 0.2, 0.8, via=empty)
    np.testing.assert_array_equal(got.c, ref.c)
    sol = jk.JerkProblem(t, 0.2, 0.8, via=empty).solve()
    assert sol.jerk_cost == pytest.approx(float(ref.jerk_cost), rel=1e-8)


def test_via_point_whose_time_rounds_to_the_end():
    """A via time one ulp before the end whose normalised time rounds to exactly 1 (the
    case the end conditions' own formula once served): the general interval means
    give the end condition again, so a consistent via point changes nothing."""
    t = np.linspace(-1.0, 1.0, 11)
    tv = np.nextafter(1.0, 0.0)
    assert (tv - t[0]) / (t[-1] - t[0]) == 1.0
    free = minimize_jerk(t, 0.2, 0.8)
    same = minimize_jerk(t, 0.2, 0.8, via=[(tv, 0.8)])
    np.testing.assert_allclose(same.c, free.c, rtol=0, atol=1e-13)


def test_planner_equals_minimize_jerk(rng):
    t = random_grid(rng, 101)
    for a in [(None, None), (0.0, 0.0), ([0.1, -0.2, 0.3], None), (None, 1.0)]:
        p = JerkPlanner(t, *a)
        q0, q1, v0, v1 = _data(rng, 3)
        ref = minimize_jerk(t, q0, q1, v0, v1, *a)
        s = p.plan(q0, q1, v0, v1)
        np.testing.assert_allclose(s.c, ref.c, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(s.jerk_cost, ref.jerk_cost, rtol=1e-9)
        q, acc = p.nodes(q0, q1, v0, v1)
        np.testing.assert_allclose(q, ref.positions, atol=1e-9)
        np.testing.assert_allclose(acc, ref.accelerations, atol=1e-8)
        # rest to rest takes a shorter path through plan(): the same result
        rest = minimize_jerk(t, q0, q1, 0.0, 0.0, *a)
        np.testing.assert_allclose(p.plan(q0, q1).c, rest.c, rtol=1e-9, atol=1e-9)
        with pytest.raises(ValueError, match="`q_end`.*finite"):
            p.plan(q0, np.full(3, np.nan))
    p = JerkPlanner(t)
    s = p.plan(0.2, 0.8)
    assert s.c.shape == (4, 100) and isinstance(s.jerk_cost, float)


def test_planner_batches(rng):
    t = np.linspace(0.0, 1.5, 31)
    p = JerkPlanner(t)
    q0 = rng.normal(size=(4, 5, 6))
    q1 = rng.normal(size=(4, 5, 6))
    v1 = rng.normal(size=(6,))
    q, a = p.nodes(q0, q1, 0.0, v1)
    assert q.shape == a.shape == (4, 5, 31, 6)
    ref = minimize_jerk(t, q0[2, 3], q1[2, 3], 0.0, v1)
    np.testing.assert_allclose(q[2, 3], ref.positions, atol=1e-10)
    np.testing.assert_allclose(a[2, 3], ref.accelerations, atol=1e-9)
    q, a = p.nodes(0.0, 1.0)
    assert q.shape == (31,)
    with pytest.raises(ValueError, match="broadcast"):
        p.nodes(np.zeros((3, 6)), np.zeros((4, 6)))
    with pytest.raises(ValueError, match="`q_end`.*finite"):
        p.nodes(0.0, np.nan)
    with pytest.raises(TypeError, match="`v_start`"):
        p.nodes(0.0, 1.0, "x")


def test_large_grid_is_exact():
    n = 10**6
    s = minimize_jerk(np.linspace(0.0, 2.0, n), 0.2, 0.8)
    h = 2.0 / (n - 1)
    assert s.jerk_cost == pytest.approx(1.35 * (1 + h * h / 4.8), rel=1e-10)
    assert abs(float(s(2.0)) - 0.8) < 1e-10 and abs(float(s(2.0, 1))) < 1e-10


@pytest.mark.parametrize(
    "args, kwargs, exc, match",
    [
        (([0.0], 0, 1), {}, ValueError, "`times`"),
        (([0.0, 1.0, 0.5], 0, 1), {}, ValueError, "`times`"),
        (([0.0, 1.0], [0, 0], [1, 1, 1]), {}, ValueError, "`q_end` has 3 joints"),
        (([0.0, 1.0], 0, np.inf), {}, ValueError, "`q_end`"),
        (([0.0, 1.0], 0, 1), {"v_start": np.nan}, ValueError, "`v_start`"),
        (([0.0, 1.0], "a", 1), {}, TypeError, "`q_start`"),
        (([0.0, 1.0], 0, 1), {"a_start": 0.0, "a_end": 0.0}, ValueError, "over-determine"),
        ((np.linspace(0, 1, 5), 0, 1), {"via": [(1.0, 0.5)]}, ValueError, "strictly inside"),
        ((np.linspace(0, 1, 5), 0, 1), {"via": [(0.5, 0.1), (0.5, 0.2)]}, ValueError,
         "distinct"),
        ((np.linspace(0, 1, 5), 0, 1), {"via": [0.5]}, ValueError, "pair"),
        ((np.linspace(0, 1, 5), [0, 0], [1, 1]), {"via": [(0.5, [1, 2, 3])]}, ValueError,
         "joints"),
        ((np.linspace(0, 1, 5), 0, 1), {"via": 3}, TypeError, "`via`"),
    ],
)
def test_incorrect_inputs(args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        minimize_jerk(*args, **kwargs)


def test_planner_incorrect_inputs():
    with pytest.raises(ValueError, match="`times`"):
        JerkPlanner([1.0, 0.0])
    with pytest.raises(ValueError, match="too few"):
        JerkPlanner([0.0, 1.0], 0.0, 0.0)
    p = JerkPlanner(np.linspace(0, 1, 5), a_start=[0.0, 0.0])
    with pytest.raises(ValueError, match="2 joints"):
        p.nodes(np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="joints"):
        p.plan(np.zeros(3), np.ones(3))


def test_planner_nodes_into_a_reused_buffer(rng):
    p = JerkPlanner(np.linspace(0.0, 1.0, 11), a_start=0.0)
    buf = p.empty_nodes((3, 2))
    q0, q1 = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
    q, a = p.nodes(q0, q1, out=buf)
    q_ref, a_ref = p.nodes(q0, q1)
    np.testing.assert_array_equal(q, q_ref)
    np.testing.assert_array_equal(a, a_ref)
    assert np.shares_memory(q, buf)
    with pytest.raises(ValueError, match="`out`"):
        p.nodes(q0, q1, out=p.empty_nodes((4, 2)))


def _assert_rel(got, ref, rtol=1e-12):
    """Equal to ``rtol`` relative to the largest entry of ``ref``."""
    np.testing.assert_allclose(got, ref, rtol=0, atol=rtol * np.abs(ref).max())


# which ends the planner constrains, and its default values (None: free)
MOVING = [(0.0, None), (None, 0.0), (0.0, 0.0), (0.4, -0.7), ([0.3, 0.0, -0.2], None)]


@pytest.mark.parametrize("fixed", MOVING)
@pytest.mark.parametrize("n", [4, 11, 101])
def test_planner_per_call_accelerations_equal_minimize_jerk(rng, fixed, n):
    """Moving starts (and ends): the accelerations a call passes, else the planner's
    defaults, give minimize_jerk's optimum with those accelerations, for plan() and
    nodes(), per joint or one value for all."""
    t = random_grid(rng, n)
    p = JerkPlanner(t, *fixed)
    names = [k for k, d in zip(("a_start", "a_end"), fixed, strict=True) if d is not None]
    q0, q1, v0, v1, a0, a1 = (rng.normal(size=3) for _ in range(6))
    calls = [{}]  # the defaults
    calls += [{k: v} for k, v in zip(("a_start", "a_end"), (a0, a1), strict=True)
              if k in names]  # one given (the other, if fixed, its default)
    calls += [{k: v for k, v in zip(("a_start", "a_end"), (a0, a1), strict=True)
               if k in names}]  # every fixed one given
    calls += [{k: -1.5 for k in names}]  # a scalar for every joint
    for given in calls:
        acc = {k: given.get(k, d) for k, d in zip(("a_start", "a_end"), fixed, strict=True)}
        ref = minimize_jerk(t, q0, q1, v0, v1, **acc)
        s = p.plan(q0, q1, v0, v1, **given)
        for row in range(4):  # each coefficient (jerk ... position) to its own scale
            _assert_rel(s.c[row], ref.c[row])
        for k, tk in (("a_start", t[0]), ("a_end", t[-1])):
            if acc[k] is not None:
                np.testing.assert_allclose(s(tk, 2), np.broadcast_to(acc[k], (3,)),
                                           rtol=1e-12, atol=1e-12)
        q, a = p.nodes(q0, q1, v0, v1, **given)
        _assert_rel(q, ref.positions)
        _assert_rel(a, ref.accelerations)
        if acc["a_start"] is not None or acc["a_end"] is not None:
            # rest to rest with these accelerations (plan's shortest path when none given)
            ref0 = minimize_jerk(t, q0, q1, 0.0, 0.0, **acc)
            _assert_rel(p.plan(q0, q1, **given).c, ref0.c)


@pytest.mark.parametrize("fixed", [(0.0, None), (None, 0.0), (0.0, 0.0)])
def test_planner_scalar_plans_with_per_call_accelerations(rng, fixed):
    t = random_grid(rng, 21)
    p = JerkPlanner(t, *fixed)
    given = {k: 0.8 for k, d in zip(("a_start", "a_end"), fixed, strict=True) if d is not None}
    ref = minimize_jerk(t, 0.2, -0.5, 0.3, 0.1, **{**dict(zip(("a_start", "a_end"), fixed,
                                                             strict=True)), **given})
    s = p.plan(0.2, -0.5, 0.3, 0.1, **given)
    assert s.c.shape == (4, 20) and isinstance(s.jerk_cost, float)
    _assert_rel(s.c, ref.c)
    q, a = p.nodes(0.2, -0.5, 0.3, 0.1, **given)
    assert q.shape == a.shape == (21,)
    _assert_rel(q, ref.positions)
    _assert_rel(a, ref.accelerations)


@pytest.mark.parametrize("fixed", [(0.0, None), (0.0, 0.0), (None, 0.0)])
def test_planner_nodes_per_row_accelerations(rng, fixed):
    """A batch where every trajectory starts (or ends) moving differently: the
    accelerations broadcast like the other boundary data, per row and joint."""
    t = random_grid(rng, 31)
    p = JerkPlanner(t, *fixed)
    names = [k for k, d in zip(("a_start", "a_end"), fixed, strict=True) if d is not None]
    q0 = rng.normal(size=(5, 4, 3))
    q1 = rng.normal(size=(3,))  # one goal for all
    v0 = rng.normal(size=(5, 1, 3))
    acc = {"a_start": rng.normal(size=(5, 4, 3)), "a_end": rng.normal(size=(4, 1))}
    given = {k: acc[k] for k in names}
    q, a = p.nodes(q0, q1, v0, 0.0, **given)
    assert q.shape == a.shape == (5, 4, 31, 3)
    for i, j in [(0, 0), (2, 1), (4, 3)]:
        kw = {k: np.broadcast_to(given[k], (5, 4, 3))[i, j] if k in given else d
              for k, d in zip(("a_start", "a_end"), fixed, strict=True)}
        ref = minimize_jerk(t, q0[i, j], q1, v0[i, 0], 0.0, **kw)
        _assert_rel(q[i, j], ref.positions)
        _assert_rel(a[i, j], ref.accelerations)
        for k, node in (("a_start", 0), ("a_end", -1)):
            if kw[k] is not None:
                np.testing.assert_allclose(a[i, j, node], np.broadcast_to(kw[k], (3,)),
                                           rtol=1e-12, atol=1e-12)


def test_planner_accelerations_of_a_free_end_are_refused():
    free = JerkPlanner(np.linspace(0.0, 1.0, 11))
    for call in (free.plan, free.nodes):
        for name in ("a_start", "a_end"):
            with pytest.raises(ValueError, match=f"`{name}`.*free.*JerkPlanner"):
                call(np.zeros(2), np.ones(2), **{name: 0.0})
            with pytest.raises(ValueError, match=f"`{name}`"):
                call(0.0, 1.0, **{name: np.zeros(2)})
    start_only = JerkPlanner(np.linspace(0.0, 1.0, 11), a_start=0.0)
    start_only.plan(0.0, 1.0, a_start=0.5)  # fine
    with pytest.raises(ValueError, match="`a_end`.*end acceleration free"):
        start_only.plan(0.0, 1.0, a_start=0.5, a_end=0.0)
    with pytest.raises(ValueError, match="`a_end`"):
        start_only.nodes(np.zeros((3, 2)), 1.0, a_end=np.zeros((3, 2)))


def test_planner_incorrect_per_call_accelerations():
    p = JerkPlanner(np.linspace(0.0, 1.0, 11), a_start=0.0, a_end=0.0)
    with pytest.raises(ValueError, match="`a_start`.*finite"):
        p.plan(np.zeros(2), np.ones(2), a_start=np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="`a_end`.*finite"):
        p.nodes(np.zeros(2), np.ones(2), a_end=np.inf)
    with pytest.raises(ValueError, match="`a_end` has 3 joints"):
        p.plan(np.zeros(2), np.ones(2), a_end=np.zeros(3))
    with pytest.raises(ValueError, match="`a_start`.*broadcast"):
        p.nodes(np.zeros((4, 2)), np.ones((4, 2)), a_start=np.zeros((3, 2)))
    with pytest.raises(TypeError, match="`a_start`"):
        p.plan(0.0, 1.0, a_start="x")
    per_joint = JerkPlanner(np.linspace(0.0, 1.0, 11), a_start=[0.0, 0.0])
    with pytest.raises(ValueError, match="`a_start` has 3 joints"):
        per_joint.plan(np.zeros(2), np.ones(2), a_start=np.zeros(3))
    with pytest.raises(ValueError, match="2 joints"):
        per_joint.nodes(np.zeros((4, 3)), 1.0, a_start=0.0)
    # a scalar for a per-joint planner is that value for each of its joints
    s = per_joint.plan(0.0, 1.0, a_start=0.25)
    assert s.c.shape == (4, 10, 2)
    np.testing.assert_allclose(s(0.0, 2), [0.25, 0.25], atol=1e-12)


def test_planner_fast_paths_refuse_what_the_slow_path_refuses():
    """plan()'s fast paths check finiteness with one sum: infs that cancel, or an inf
    beside zeros, still fall through to the checks that name the argument, with no
    floating-point warning on the way (the suite turns those into errors)."""
    p = JerkPlanner(np.linspace(0.0, 1.0, 11))
    with pytest.raises(ValueError, match="`q_start`.*finite"):
        p.plan(np.array([np.inf, 1.0]), np.array([0.0, 0.0]))
    with pytest.raises(ValueError, match="`q_start`.*finite"):
        p.plan(np.array([np.inf, -np.inf]), np.array([1.0, -1.0]))
    with pytest.raises(ValueError, match="`q_end`.*finite"):
        p.plan(np.zeros(2), np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="`v_end`.*finite"):
        p.plan(np.zeros(2), np.ones(2), np.zeros(2), np.array([np.inf, -np.inf]))
    with pytest.raises(ValueError, match="`q_start`.*finite"):
        p.plan(np.inf, -np.inf)
    moving = JerkPlanner(np.linspace(0.0, 1.0, 11), a_start=0.0)
    with pytest.raises(ValueError, match="`a_start`.*finite"):
        moving.plan(np.zeros(2), np.ones(2), a_start=np.array([np.inf, -np.inf]))


def test_planner_with_fixed_accelerations_pickles(rng):
    import pickle

    p = JerkPlanner(random_grid(rng, 21), a_start=0.3, a_end=0.0)
    clone = pickle.loads(pickle.dumps(p))
    q0, q1, a0 = rng.normal(size=(3, 2))
    for call in ({}, {"a_start": a0}, {"a_end": a0}):
        np.testing.assert_array_equal(clone.plan(q0, q1, **call).c, p.plan(q0, q1, **call).c)
        np.testing.assert_array_equal(clone.nodes(q0, q1, **call)[1], p.nodes(q0, q1, **call)[1])
    assert "_coef_cols" not in p.__getstate__()  # views of _coef: not pickled as copies
    assert np.shares_memory(clone._coef_q, clone._coef)
