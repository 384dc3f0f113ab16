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
    else:
        prob = jk.TimeJerkProblem(wp, time_weight=0.3, limits=LIMITS, subdivisions=2)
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
         ("jerk", 3, "time"), (None, 2, "jerk")]


@pytest.mark.parametrize("phase,splits,problem", CASES)
def test_rows_and_jacobian_equal_casadi(phase, splits, problem):
    tr, _, _ = transcription(phase, splits, problem)
    rows = PolyRows.from_transcription(tr)
    kinds = {b.kind + "/" + b.tag for b in tr.blocks}
    want = {"velocity/hull", "position/hull"} | ({"tie/durations"} if problem == "time" else set())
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
