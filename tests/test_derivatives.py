"""The numpy rows and derivatives of the waypoint problems (ocp/polyrows.py,
ocp/derivatives.py) against CasADi's own differentiation of the same transcription, and
Ipopt's result with them against the result with CasADi's derivative graphs."""

import casadi as ca
import numpy as np
import pytest
import scipy.sparse as sp

import jerkocp as jk
from jerkocp.ocp import formulation
from jerkocp.ocp.derivatives import numpy_derivatives
from jerkocp.ocp.formulation import Refinement
from jerkocp.ocp.polyrows import PolyRows
from jerkocp.ocp.time_optimal import TimeOptimalProblem

LIMITS = jk.Limits(max_velocity=1.0, max_acceleration=2.0, max_jerk=5.0,
                   min_position=-5.0, max_position=5.0)


def transcription(phase, splits, problem="time"):
    """A transcription with every polynomial block: position and velocity hulls on
    some intervals (``splits`` pieces), ties, and in the jerk phase the duration cap."""
    rng = np.random.default_rng(splits)
    wp = rng.normal(size=(5, 3))
    if problem == "time":
        prob = TimeOptimalProblem(wp, limits=LIMITS, subdivisions=3)
        prob._phase, prob._cap = phase, 3.0
    else:  # "jerk": equal intervals per segment (the default), "jerk-free": free ones
        prob = jk.TimeJerkProblem(wp, time_weight=0.3, limits=LIMITS, subdivisions=2,
                                  equal_intervals=problem == "jerk")
    hull = {k.name: np.array([0, 2, 5]) for k in prob.kinds
            if k.name in ("velocity", "position")}
    tr, f, _, _ = prob._transcribe(splits, Refinement((np.zeros(0, int), np.zeros(0)), hull))
    return tr, f, prob._objective_terms()


def point(tr, seed):
    rng = np.random.default_rng(seed)
    w = rng.normal(size=tr.n_w)
    w[tr.index("d")] = rng.uniform(0.2, 1.5, tr.n - 1)
    p = rng.uniform(0.5, 2.0, tr.p.numel())
    return w, p


CASES = [("time", 1, "time"), ("jerk", 1, "time"), ("time", 2, "time"),
         ("jerk", 3, "time"), (None, 2, "jerk"), (None, 2, "jerk-free")]


@pytest.mark.parametrize("phase,splits,problem", CASES)
def test_rows_and_jacobian_equal_casadi(phase, splits, problem):
    tr, _, _ = transcription(phase, splits, problem)
    rows = PolyRows.from_transcription(tr)
    kinds = {b.kind + "/" + b.tag for b in tr.blocks}
    # with equal intervals per segment the NLP leaves the positions inside segments out
    # of its variables (bounded by rows) and a segment's intervals share one duration:
    # no tie rows
    assert (tr.inner > 1) == tr.tied == (problem != "jerk-free")
    want = {"velocity/hull", "position/hull"}
    want |= {"position/hidden"} if problem != "jerk-free" else set()
    want |= {"duration/cap"} if phase == "jerk" else set()
    assert want <= kinds
    g = tr.g()
    G = ca.Function("G", [tr.w, tr.p], [g, ca.jacobian(g, tr.w)])
    for seed in range(3):
        w, p = point(tr, seed)
        gv, Jv = (np.asarray(ca.DM(x)) for x in G(w, p))
        assert rows.n_rows == g.numel()
        np.testing.assert_allclose(rows.values(w), gv.ravel(), rtol=0, atol=1e-12)
        J = sp.coo_matrix((rows.jacobian_values(w), (rows.jac_rows, rows.jac_cols)),
                          shape=Jv.shape).toarray()
        np.testing.assert_allclose(J, Jv, rtol=0, atol=1e-12)


@pytest.mark.parametrize("phase,splits,problem", CASES)
def test_callbacks_equal_casadi_derivatives(phase, splits, problem):
    """grad_f, jac_g and the upper triangle of the Lagrangian's Hessian (objective
    weighted by lam_f) from the numpy callbacks, against CasADi's of the same f and g."""
    tr, f, terms = transcription(phase, splits, problem)
    funcs = numpy_derivatives(tr, terms)
    g = tr.g()
    lam = ca.MX.sym("lam", g.numel())
    sigma = ca.MX.sym("sigma")
    H = ca.triu(ca.hessian(sigma * f + ca.dot(lam, g), tr.w)[0])
    ref = ca.Function("ref", [tr.w, tr.p, sigma, lam],
                      [f, ca.gradient(f, tr.w), g, ca.jacobian(g, tr.w), H])
    rng = np.random.default_rng(5)
    for seed in range(3):
        w, p = point(tr, seed)
        lv, s = rng.normal(size=g.numel()), rng.uniform(0.1, 2.0)
        fv, gf, gv, Jv, Hv = (np.asarray(ca.DM(x)) for x in ref(w, p, s, lv))
        f1, gf1 = (np.asarray(x) for x in funcs["grad_f"](w, p))
        g1, J1 = funcs["jac_g"](w, p)
        H1 = funcs["hess_lag"](w, p, s, lv)
        assert f1.item() == pytest.approx(fv.item(), rel=1e-13)
        np.testing.assert_allclose(gf1.ravel(), gf.ravel(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(g1).ravel(), gv.ravel(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(ca.DM(J1)), Jv, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(ca.DM(H1)), Hv, rtol=0, atol=1e-11)
        # the patterns hold every structural nonzero of CasADi's
        assert ca.DM(J1).sparsity().is_subset(ca.jacobian_sparsity(g, tr.w))
        assert ca.jacobian_sparsity(g, tr.w).is_subset(ca.DM(J1).sparsity())


@pytest.mark.parametrize("tied", [False, True])
def test_hidden_positions_are_the_full_layouts_rows(tied):
    """The layout without the positions inside each segment (and with one duration per
    segment): at the same spline, packed into both, its rows are the full layout's
    rows less the position relations that hold by construction and the ties, and the
    positions it integrates are the spline's."""
    from jerkocp.ocp.transcription import FREE, Transcription

    rng = np.random.default_rng(7)
    n, m, K = 13, 2, 3
    full = Transcription(n, m, FREE, None, 2)
    small = Transcription(n, m, FREE, None, 2, inner=K, tied=tied)
    for tr in (full, small):
        tr.add_block("position", "hull", tr.hull_points(0), 0,
                     intervals=np.arange(n - 1), hull_order=0)
        tr.add_block("velocity", "hull", tr.hull_points(1), 1,
                     intervals=np.arange(n - 1), hull_order=1)
    assert small.n_w == full.n_w - m * (n - 1) // K * (K - 1) - (
        (n - 1) // K * (K - 1) if tied else 0)
    # a spline: states integrated interval by interval from random jerks and durations
    d = rng.uniform(0.3, 1.2, (n - 1) // K).repeat(K) if tied else rng.uniform(0.3, 1.2, n - 1)
    u = rng.normal(size=(n - 1, m))
    q, v, a = (np.zeros((n, m)) for _ in range(3))
    q[0], v[0], a[0] = rng.normal(size=(3, m))
    for k in range(n - 1):
        h = d[k]
        q[k + 1] = q[k] + h * (v[k] + h * (a[k] / 2 + h * u[k] / 6))
        v[k + 1] = v[k] + h * (a[k] + h * u[k] / 2)
        a[k + 1] = a[k] + h * u[k]
    wf, ws = full.pack(q, v, a, u, d), small.pack(q, v, a, u, d)
    np.testing.assert_allclose(small.unpack(ws)[0], q, rtol=0, atol=1e-12)
    p = rng.uniform(0.5, 2.0, full.p.numel())
    gf = np.asarray(ca.Function("f", [full.w, full.p], [full.g()])(wf, p)).ravel()
    gs = np.asarray(ca.Function("s", [small.w, small.p], [small.g()])(ws, p)).ravel()
    nrel = 3 * m * (n - 1)
    np.testing.assert_allclose(gf[:nrel], 0.0, atol=1e-12)
    np.testing.assert_allclose(gs[:small.n_relations], 0.0, atol=1e-12)
    assert small.n_relations == nrel - m * (n - 1) // K * (K - 1)
    # the hull rows: the same
    np.testing.assert_allclose(gs[small.n_relations:], gf[nrel:], rtol=0, atol=1e-12)
    # the exact rows of the hidden positions (what a position limit bounds them by)
    small.bound_nodes("position", "q", 0)
    hidden = np.flatnonzero(small.hidden)
    assert small.blocks[-1].tag == "hidden"
    np.testing.assert_array_equal(small.blocks[-1].meta["nodes"], hidden)
    gs = np.asarray(ca.Function("s", [small.w, small.p], [small.g()])(ws, p)).ravel()
    np.testing.assert_allclose(gs[-m * hidden.size:], q[hidden].ravel(), rtol=0, atol=1e-12)
    # and the numpy rows of the small layout equal CasADi's at a random point
    rows = PolyRows.from_transcription(small)
    w = rng.normal(size=small.n_w)
    w[small.index("d")] = rng.uniform(0.2, 1.5, n - 1) if not tied else w[small.index("d")] ** 2
    G = ca.Function("G", [small.w, small.p], [small.g(), ca.jacobian(small.g(), small.w)])
    gv, Jv = (np.asarray(ca.DM(x)) for x in G(w, p))
    np.testing.assert_allclose(rows.values(w), gv.ravel(), rtol=0, atol=1e-12)
    J = sp.coo_matrix((rows.jacobian_values(w), (rows.jac_rows, rows.jac_cols)),
                      shape=Jv.shape).toarray()
    np.testing.assert_allclose(J, Jv, rtol=0, atol=1e-12)


def _full_layout(monkeypatch, solve):
    """``solve()`` with every node's state a variable, its solver built anew (the
    layout is part of the cache key, through ``_structure``; the cache is cleared
    before and after all the same, so that no test sees another's solvers)."""
    with monkeypatch.context() as mp:
        mp.setattr(TimeOptimalProblem, "_hide_positions", False)
        formulation.BUILT.clear()
        try:
            return solve()
        finally:
            formulation.BUILT.clear()


@pytest.mark.parametrize("k", [2, 3, 4])
def test_hidden_positions_solve_as_the_full_layout(monkeypatch, k):
    """time_optimal on the small layout (positions inside segments integrated, durations
    one per segment) reaches the full layout's optimum: the same duration to 1e-8,
    every waypoint passed."""
    rng = np.random.default_rng(4)
    wp = np.cumsum(rng.normal(scale=0.5, size=(6, 3)), axis=0)
    lim = jk.Limits(max_velocity=1.2, max_acceleration=3.0, max_jerk=20.0)
    assert TimeOptimalProblem(wp, limits=lim, subdivisions=k)._hidden_layout()
    small = jk.time_optimal(wp, limits=lim, a_end=None, subdivisions=k)
    ref = _full_layout(monkeypatch, lambda: jk.time_optimal(wp, limits=lim, a_end=None,
                                                             subdivisions=k))
    assert small.duration == pytest.approx(ref.duration, rel=1e-8)
    np.testing.assert_allclose(small.trajectory(small.waypoint_times), wp, atol=1e-8)


def test_hidden_positions_bound_by_exact_rows(monkeypatch):
    """A hidden position near or over a position limit gets an exact row on its node
    (not its interval's conservative hull): joint 0 passes 1 twice while joint 1 moves,
    and without a position limit bulges to 1.73 between; with the limit at 1.2 (the
    waypoints 0.2 from it, more than a tenth of the range: the small layout) the same
    optimum as the full layout, the limit held on a dense sampling."""
    from jerkocp.ocp.transcription import Transcription

    wp = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0], [0.0, 3.0]])
    base = {"max_jerk": 8.0, "max_velocity": 1.0}
    free = jk.time_optimal(wp, limits=jk.Limits(**base))
    assert free.trajectory(free.trajectory.x)[:, 0].max() > 1.5
    lim = jk.Limits(**base, min_position=[-0.5, -1.0], max_position=[1.2, 4.0])
    assert TimeOptimalProblem(wp, limits=lim)._hidden_layout()
    rows = []
    add = Transcription.add_block

    def record(self, kind, tag, expr, order, **meta):
        if tag == "hidden":
            rows.append(meta["nodes"])
        return add(self, kind, tag, expr, order, **meta)

    monkeypatch.setattr(Transcription, "add_block", record)
    formulation.BUILT.clear()
    sol = jk.time_optimal(wp, limits=lim)
    assert rows and all(np.all(r % 4) for r in rows)  # rows on hidden nodes only
    q = sol.trajectory(np.linspace(0.0, sol.duration, 40001))
    assert q[:, 0].max() <= 1.2 + 1.7e-6
    ref = _full_layout(monkeypatch, lambda: jk.time_optimal(wp, limits=lim))
    assert sol.duration == pytest.approx(ref.duration, rel=1e-8)
    assert sol.duration > 1.005 * free.duration


def test_hidden_layout_where_it_applies():
    """The small layout: equal intervals per segment (time_optimal, and TimeJerkProblem
    unless ``equal_intervals=False``), 2 to 4 of them, no robot, and waypoints a tenth
    of the range or more from every position limit."""
    wp = np.array([[0.0, 0.0], [1.0, 0.5], [0.2, 1.0]])
    lim = jk.Limits(max_jerk=8.0, max_velocity=1.0)

    def hidden(limits=lim, **kw):
        return TimeOptimalProblem(wp, limits=limits, **kw)._hidden_layout()

    assert hidden() and hidden(subdivisions=2) and hidden(subdivisions=3)
    assert not hidden(subdivisions=1, a_end=None) and not hidden(subdivisions=5)
    assert jk.TimeJerkProblem(wp, time_weight=1.0, limits=lim,
                              subdivisions=4)._hidden_layout()
    assert not jk.TimeJerkProblem(wp, time_weight=1.0, limits=lim, subdivisions=4,
                                  equal_intervals=False)._hidden_layout()
    far = jk.Limits(max_jerk=8.0, min_position=[-0.2, -0.5], max_position=[1.2, 1.5])
    assert hidden(far)
    near = jk.Limits(max_jerk=8.0, min_position=[-0.2, -0.5], max_position=[1.05, 1.5])
    assert not hidden(near)  # joint 0's waypoint 1.0 is 0.05 from 1.05, range 1.25
    one_sided = jk.Limits(max_jerk=8.0, max_position=[1.5, 1.09])  # 0.09 of the span 1
    assert not hidden(one_sided)


def test_hidden_layout_iteration_budget():
    """A solve on the small layout gets at most HIDDEN_MAX_ITER iterations before the
    full layout takes over, unless the caller set ``max_iter``; other problems keep
    their options."""
    from jerkocp.ocp.solvers import SolverSpec
    from jerkocp.ocp.time_problem import HIDDEN_MAX_ITER

    wp = np.array([[0.0, 0.0], [1.0, 0.5], [0.2, 1.0]])
    lim = jk.Limits(max_jerk=8.0, max_velocity=1.0)
    prob = TimeOptimalProblem(wp, limits=lim)
    assert prob.layout_options(SolverSpec("ipopt", {})).options["max_iter"] == HIDDEN_MAX_ITER
    given = prob.layout_options(SolverSpec("ipopt", {"max_iter": 5000}))
    assert given.options["max_iter"] == 5000
    full = TimeOptimalProblem(wp, limits=lim, subdivisions=6)
    assert "max_iter" not in full.layout_options(SolverSpec("ipopt", {})).options


def test_failed_hidden_layout_falls_back_to_the_full_one(monkeypatch):
    """Where a solve on the small layout fails (a helper's fuzz case: from this start
    its Newton path ends in a SolverError), the attempts go on with every node's state
    a variable, as before the small layout, and find the full layout's optimum."""
    from jerkocp.ocp.time_problem import WaypointProblem

    w = np.array([[-0.4723085749632519], [-0.47258970152054486], [-1.1319771145578477],
                  [-1.0857826635976182]])
    lim = jk.Limits(max_velocity=1.7356209189316216, max_jerk=0.9509411793448695)
    left = []
    leave = WaypointProblem.leave_hidden_layout

    def spy(self):
        out = leave(self)
        left.append(out)
        return out

    monkeypatch.setattr(WaypointProblem, "leave_hidden_layout", spy)
    formulation.BUILT.clear()
    sol = jk.time_optimal(w, limits=lim, v_start=[0.905866482517404], a_end=None)
    assert left[0] is True  # the small layout failed first
    ref = _full_layout(monkeypatch, lambda: jk.time_optimal(
        w, limits=lim, v_start=[0.905866482517404], a_end=None))
    assert sol.duration == pytest.approx(ref.duration, rel=1e-9)
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), w, atol=1e-8)


def test_unknown_block_keeps_the_graph():
    tr, _, _ = transcription("time", 1)
    tr.add_block("user", "rows", ca.reshape(tr.q[0, :2], 1, 2), None)
    assert PolyRows.from_transcription(tr) is None
    assert numpy_derivatives(tr) is None


def test_ipopt_with_numpy_derivatives_equals_the_graph(monkeypatch):
    """The same Ipopt iterates from either derivative route: same iterations, same
    duration to 1e-9, through a case whose refinement adds velocity hull rows."""
    rng = np.random.default_rng(3)
    wp = np.cumsum(rng.normal(scale=0.6, size=(7, 3)), axis=0)
    lim = jk.Limits(max_velocity=[1.0, 1.5, 0.8], max_acceleration=4.0, max_jerk=30.0)
    got = jk.time_optimal(wp, limits=lim, slack=0.05)
    built = [e[0] for e in formulation.BUILT._items.values()]
    assert any(b.keep for b in built)  # the numpy route was taken
    monkeypatch.setattr(formulation.Formulation, "_numpy_derivatives",
                        lambda self, *args: {})
    formulation.BUILT.clear()
    ref = jk.time_optimal(wp, limits=lim, slack=0.05)
    assert got.iterations == ref.iterations
    assert got.duration == pytest.approx(ref.duration, rel=1e-9)
    assert float(np.sum(got.jerk_cost)) == pytest.approx(float(np.sum(ref.jerk_cost)), rel=1e-7)
    assert got.refinements == ref.refinements
