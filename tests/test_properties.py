"""Property-based tests (issue 12): hypothesis draws grids (2..2000 nodes, step ratios to
1e5, durations 1e-3..1e3 s, starts anywhere), boundary data (scalar and per-joint, 1..7
joints, end accelerations free or fixed) and limits, and checks what must hold for
every input: boundary conditions, C2 continuity, the variational lower bound,
optimality against perturbations, the NLP equal to the closed form when no limit is
active, invariance under time scaling, every limit met by whatever is returned, and
bit-identical results (also across a pickle).

Every check here is an independent oracle: PPoly evaluation, the coefficients' own
extrema, dense sampling denser than the library's check, ``pinocchio.rnea``. The CI
profile is small and derandomised; ``make fuzz`` runs the same properties for minutes
(tests/strategies.py, docs/fuzzing.md).
"""

from __future__ import annotations

import pickle
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import assume, event, example, given, note
from hypothesis import strategies as st

import jerkocp as jk
from jerkocp import InfeasibleError, JerkProblem, Limits, SolverError
from strategies import (
    NLP_MAX_DOF,
    NLP_MAX_N,
    TORQUE_MAX_N,
    Boundary,
    boundary_data,
    budget,
    factors,
    grids,
    log_uniform,
)

from conftest import assert_c2

#: every solve in these properties is bounded in time (Ipopt's wall clock, seconds)
WALL = 3.0
#: the library's documented tolerance of every limit (docs/theory.md): 1e-6 relative
LIMIT_RTOL = 1e-6
#: boundary conditions, relative to the data's scale (Boundary.scale)
BC_RTOL = 1e-8
#: the oracle's sampling density per interval (the library's check uses 20)
DENSITY = 64


# ---------------------------------------------------------------------------- oracles
def _coef(traj):
    c = np.asarray(traj.c, dtype=float)
    return c if c.ndim == 3 else c[..., None]


def _horner(c, tau):
    """Position, velocity, acceleration of each interval's cubic at local times ``tau``
    (n-1, K); ``c`` (4, n-1, m). Returns three arrays (n-1, K, m)."""
    c0, c1, c2, c3 = (x[:, None, :] for x in c)
    tt = tau[:, :, None]
    q = ((c0 * tt + c1) * tt + c2) * tt + c3
    v = (3.0 * c0 * tt + 2.0 * c1) * tt + c2
    a = 6.0 * c0 * tt + 2.0 * c1
    return q, v, a


def true_peaks(traj, density=DENSITY):
    """Peaks of ``traj`` (m,) per joint, from the coefficients and a dense sampling:
    ``velocity``, ``acceleration``, ``jerk`` (max of the magnitude), ``min_position``,
    ``max_position``. Every candidate is a value the spline takes on its interval
    (analytic extrema are clipped into the interval), so no peak is overstated."""
    c = _coef(traj)
    h = np.diff(traj.x)[:, None]
    c0, c1, c2 = c[0], c[1], c[2]
    # analytic candidates: interval ends, the acceleration's zero (velocity extremum),
    # the velocity's zeros (position extrema)
    with np.errstate(all="ignore"):
        tv = np.divide(-c1, 3.0 * c0, out=np.zeros_like(c1), where=c0 != 0)
        disc = np.sqrt(np.maximum(c1 * c1 - 3.0 * c0 * c2, 0.0))
        r1 = np.divide(-c1 + disc, 3.0 * c0, out=np.zeros_like(c1), where=c0 != 0)
        r2 = np.divide(-c1 - disc, 3.0 * c0, out=np.zeros_like(c1), where=c0 != 0)
        lin = np.divide(-c2, 2.0 * c1, out=np.zeros_like(c1), where=c1 != 0)
        r1 = np.where(c0 == 0, lin, r1)
    cand = [np.zeros_like(c1), np.broadcast_to(h, c1.shape), tv, r1, r2]
    cand = [np.clip(np.nan_to_num(x), 0.0, h) for x in cand]
    tau_a = np.stack(cand, axis=1)  # (n-1, 5, m)
    # dense samples, both ends of every interval
    frac = np.linspace(0.0, 1.0, density + 1)
    tau_d = h * frac  # (n-1, K)
    m = c.shape[2]
    peaks = {k: np.empty(m) for k in ("velocity", "acceleration", "min_position",
                                      "max_position")}
    for j in range(m):
        cj = c[:, :, j:j + 1]
        qa, va, aa = _horner(cj, tau_a[:, :, j])
        qd, vd, ad = _horner(cj, tau_d)
        q = np.concatenate([qa.ravel(), qd.ravel()])
        peaks["velocity"][j] = max(np.abs(va).max(), np.abs(vd).max())
        peaks["acceleration"][j] = max(np.abs(aa).max(), np.abs(ad).max())
        peaks["min_position"][j] = q.min()
        peaks["max_position"][j] = q.max()
    peaks["jerk"] = np.abs(6.0 * c[0]).max(axis=0)
    return peaks


def hull_extremes(traj):
    """The largest magnitudes of the velocity's and the position's Bernstein
    coefficients on each interval (what the NLP bounds), per joint: generous limits
    must lie beyond these for no NLP row to be active."""
    c = _coef(traj)
    h = np.diff(traj.x)[:, None]
    q0, v0, a0 = c[3], c[2], 2.0 * c[1]
    q1 = ((c[0] * h + c[1]) * h + c[2]) * h + c[3]
    v1 = (3.0 * c[0] * h + 2.0 * c[1]) * h + c[2]
    vel = np.stack([v0, v0 + h * a0 / 2.0, v1])
    pos = np.stack([q0, q0 + h * v0 / 3.0, q1 - h * v1 / 3.0, q1])
    return np.abs(vel).max(axis=(0, 1)), pos.min(axis=(0, 1)), pos.max(axis=(0, 1))


def assert_shape(traj, bd, n):
    if bd.scalar:
        assert traj.c.shape == (4, n - 1), traj.c.shape
    else:
        assert traj.c.shape == (4, n - 1, bd.m), traj.c.shape


def assert_boundary(traj, bd, rtol=BC_RTOL):
    """Positions, velocities (and fixed accelerations) at both ends equal the data to
    ``rtol`` of the data's scale ``Q`` (``Q / T``, ``Q / T^2``)."""
    x = traj.x
    T = float(x[-1] - x[0])
    Q = bd.scale()
    for nu, keys in enumerate((("q_start", "q_end"), ("v_start", "v_end"),
                               ("a_start", "a_end"))):
        for key, t in zip(keys, (x[0], x[-1]), strict=True):
            want = bd.arrays[key]
            if want is None:
                continue
            got = np.asarray(traj(t, nu), dtype=float).reshape(bd.m)
            unit = Q / T**nu
            err = np.abs(got - want) / unit
            assert np.all(err <= rtol), (f"`{key}`: expected {want.tolist()}, got "
                                         f"{got.tolist()} (error / scale {err.max():.3g})")


def assert_limits(traj, lim, m, *, robot=None):
    """Every limit of ``lim`` (resolved to ``m`` joints) holds on the oracle's peaks."""
    pk = true_peaks(traj)
    tol = 1.0 + LIMIT_RTOL
    for kind, fld in (("velocity", "max_velocity"), ("acceleration", "max_acceleration"),
                      ("jerk", "max_jerk")):
        L = getattr(lim, fld)
        if L is not None:
            L = np.broadcast_to(L, (m,))
            assert np.all(pk[kind] <= L * tol), (
                f"{kind}: peak {pk[kind].tolist()} > limit {L.tolist()} "
                f"(ratio {np.max(pk[kind] / L):.10g})")
    lo = np.broadcast_to(-np.inf if lim.min_position is None else lim.min_position, (m,))
    hi = np.broadcast_to(np.inf if lim.max_position is None else lim.max_position, (m,))
    span = hi - lo
    for bound, peak, sign in ((hi, pk["max_position"], 1.0), (lo, pk["min_position"], -1.0)):
        fin = np.isfinite(bound)
        scale = np.where(np.isfinite(span), span, np.maximum(np.abs(bound), 1.0))
        over = sign * (peak - bound)
        assert np.all(over[fin] <= LIMIT_RTOL * scale[fin]), (
            f"position: peak {peak.tolist()} beyond {bound.tolist()}")
    if lim.max_torque is not None:
        L = np.broadcast_to(lim.max_torque, (m,))
        peak = rnea_peaks(robot, traj)
        assert np.all(peak <= L * tol), (
            f"torque: peak {peak.tolist()} > limit {L.tolist()} "
            f"(ratio {np.max(peak / L):.10g})")


def rnea_peaks(model, traj):
    """``max |tau_j|`` by ``pinocchio.rnea`` on a dense sampling, three times as dense
    as the library's check (which uses max(20, 2000 / intervals) per interval)."""
    import pinocchio as pin

    x = traj.x
    per = max(60, -(-6000 // (x.size - 1)))
    h = np.diff(x)
    ts = np.r_[(x[:-1, None] + h[:, None] * (np.arange(per) / per)).ravel(), x[-1]]
    q, v, a = (np.asarray(traj(ts, nu)).reshape(ts.size, -1) for nu in range(3))
    qp = jk.dynamics.pinocchio_configuration(model, q)
    data = model.createData()
    tau = np.array([pin.rnea(model, data, qp[k], v[k], a[k]) for k in range(ts.size)])
    return np.abs(tau).max(axis=0)


def solve(prob, **kw):
    """``prob.solve`` bounded in time; ``(solution, None)`` or ``(None, error)`` for the
    typed failures a limited problem may end in."""
    try:
        sol = prob.solve(max_wall_time=WALL, **kw)
    except (InfeasibleError, SolverError) as exc:
        event(f"raised {type(exc).__name__} ({exc.status})")
        return None, exc
    event("returned a solution")
    return sol, None


def limits_from(traj, bd, fac, *, position=None):
    """Limits of ``fac`` (kind -> per-joint factors or None) times the closed-form
    trajectory's peak (floored at a small fraction of the data's scale, so a joint that
    does not move still gets a positive limit)."""
    pk = true_peaks(traj)
    T = traj.x[-1] - traj.x[0]
    Q = bd.scale()
    kw = {}
    for kind, f in fac.items():
        if f is None:
            continue
        base = np.maximum(pk[kind], 1e-3 * Q / T ** ORDER[kind])
        kw["max_" + kind] = np.asarray(f, dtype=float)[:bd.m] * base
    if position is not None:
        kw.update(position)
    return Limits(**kw)


ORDER = {"velocity": 1, "acceleration": 2, "jerk": 3}


def j_floor(bd):
    """Where a jerk integral counts as zero: 1e-12 of the natural unit ``sum Q^2 / T^5``
    (a motion the data allows without jerk, such as a straight line, has J = 0 and its
    computed J is rounding; relative to 0, any rounding would fail), and never below
    :func:`j_tiny` (data so small that its squares underflow)."""
    return 1e-12 * float(np.sum(bd.scale() ** 2)) / bd.duration**5 + j_tiny(bd.duration)


def j_tiny(T):
    """A jerk integral at the floating-point underflow (positions of ~1e-140): below it
    J has no relative precision."""
    return 1e-280 / T**5


@st.composite
def problems(draw, grid=None, **boundary):
    """``(t, Boundary)``: a grid from :func:`grids` (keyword arguments ``grid``) and
    boundary data for it (``boundary``), with enough nodes for the fixed accelerations
    (one interval more per fixed end acceleration)."""
    t = draw(grids(**(grid or {})))
    bd = draw(boundary_data(t[-1] - t[0], **boundary))
    assume(t.size >= 2 + bd.n_fixed)
    return t, bd


def explicit(t, q_start, q_end, v_start=0.0, v_end=0.0, a_start=None, a_end=None):
    """An explicit ``(t, Boundary)`` for ``@example`` (found by the fuzz campaign)."""
    kw = dict(q_start=q_start, q_end=q_end, v_start=v_start, v_end=v_end,
              a_start=a_start, a_end=a_end)
    t = np.asarray(t, dtype=float)
    sizes = {np.size(v) for v in kw.values() if v is not None and np.ndim(v)}
    m = sizes.pop() if sizes else 1
    return t, Boundary(kw, m, not any(np.ndim(v) for v in kw.values() if v is not None),
                       t[-1] - t[0])


# ------------------------------------------------------------------ the closed form
@budget(ci=150)
@given(case=problems())
# bug: a well-posed problem (2 jerks, 2 conditions) refused as over-determined
@example(case=explicit([0.0, 0.999, 1.0], 0.0, 0.0, v_end=1.0, a_start=0.0))
# bug: the same on 102 nodes: 100 steps of 1e-5 s, then one of 0.999 s
@example(case=explicit(np.r_[0.0, np.cumsum(np.r_[np.ones(100), 1e5])] / (100 + 1e5),
                       0.0, 0.0, a_end=1.0))
# bug: the fixed a_end = 0 missed by 5.1e-7 (two short steps; see the exact-optimum test)
@example(case=explicit([0.0, 2e-5, 1e-3, 1.0], 0.0, 1.0, a_end=0.0))
@example(case=explicit([0.0, 9.99000999e-04, 1.0], 0.0, 0.0, a_end=1.0))  # square system
@example(case=explicit([0.0, 0.999001, 1.0], 0.0, 0.0, v_end=1.0, a_start=1.0))  # QR, fixed a1
def test_minimize_jerk_boundary_conditions_and_c2(case):
    """minimize_jerk meets its end positions, velocities and fixed accelerations to 1e-8
    of the data's scale on grids whose steps differ up to 1e3-fold, to 1e-6 beyond (the
    documented guarantee: the integration of the optimal jerk cancels digits there; past
    1e-6 it raises), and is C2 at every interior node."""
    t, bd = case
    try:
        s = jk.minimize_jerk(t, **bd.kwargs)
    except ValueError as exc:  # refused, with the reason, only on strongly graded grids
        assert step_ratio(t) > 1e4 and "steps differ" in str(exc), str(exc)
        return
    assert_shape(s, bd, t.size)
    assert np.all(np.isfinite(s.c))
    assert_boundary(s, bd, rtol=BC_RTOL if step_ratio(t) <= 1e3 else 1e-6)
    assert_c2(s)


def step_ratio(t):
    h = np.diff(np.asarray(t, dtype=float))
    return float(h.max() / h.min())


@budget(ci=100)
@given(data=st.data(), t=grids(), fixed=st.booleans())
# bug: refused as over-determined (3 jerks, 3 conditions; the unique spline has J 1.8e10)
@example(data=None, t=np.array([0.0, 0.998, 0.999, 1.0]), fixed=True)
def test_rest_to_rest_jerk_is_above_the_variational_bound(data, t, fixed):
    """At rest at both ends no C2 spline beats the variational optimum: J >= 120 dq^2/T^5
    with free end accelerations; with a_start = a_end = 0 the spline is in the class of
    the minimum-jerk quintic, so even J >= 720 dq^2/T^5 holds."""
    T = t[-1] - t[0]
    if data is None:
        bd = explicit(t, 0.0, 1.0, a_start=0.0, a_end=0.0)[1]
    else:
        bd = data.draw(boundary_data(T, rest=True, zero_accelerations=True,
                                     accelerations="fixed" if fixed else "free"))
    assume(t.size >= 2 + bd.n_fixed)
    s = jk.minimize_jerk(t, **bd.kwargs)
    dq = bd.arrays["q_end"] - bd.arrays["q_start"]
    J = np.atleast_1d(s.jerk_cost)
    # the exact J has a relative margin of at least ~h^2/4.8 over the bound; rounding
    # of J and of dq (a difference of two positions) stays far below 1e-9
    for c in (120.0, 720.0) if fixed else (120.0,):
        bound = c * dq**2 / T**5
        note(f"J / ({c:g} dq^2 / T^5) = {(J / np.maximum(bound, 1e-300)).tolist()}")
        assert np.all(J >= bound * (1 - 1e-9) - j_tiny(T))


@budget(ci=100)
@given(case=problems(grid=dict(min_n=3), accelerations="free"),
       eps=log_uniform(1e-6, 1.0), seed=st.integers(0, 2**32 - 1), single=st.booleans())
def test_optimum_beats_perturbed_interior_nodes(case, eps, seed, single):
    """The clamped spline through the optimum's nodes moved by ``eps`` of the data's
    scale (one node, or all interior nodes at random) has a J no lower than the
    optimum's (free end accelerations: the clamped spline's own)."""
    t, bd = case
    s = jk.minimize_jerk(t, **bd.kwargs)
    J = np.atleast_1d(s.jerk_cost)
    rng = np.random.default_rng(seed)
    q = np.asarray(s.positions, dtype=float).reshape(t.size, bd.m).copy()
    delta = np.zeros_like(q)
    if single:
        delta[rng.integers(1, t.size - 1)] = rng.choice([-1.0, 1.0], bd.m)
    else:
        delta[1:-1] = rng.normal(size=(t.size - 2, bd.m))
    qp = q + eps * bd.scale() * delta
    a = bd.arrays
    pert = jk.ClampedCubicSpline(t, qp, a["v_start"], a["v_end"])
    Jp = np.atleast_1d(pert.jerk_cost)
    note(f"J = {J.tolist()}, perturbed {Jp.tolist()}")
    # J is only as exact as its floating-point evaluation: 1e-9 relative
    assert np.all(Jp >= J * (1 - 1e-9) - j_tiny(t[-1] - t[0]))


def _gauss(A, b):
    """Solve ``A x = b`` exactly (Fractions; Gaussian elimination with row pivoting)."""
    n = len(A)
    M = [list(row) + [b[i]] for i, row in enumerate(A)]
    for c in range(n):
        p = next(r for r in range(c, n) if M[r][c] != 0)
        M[c], M[p] = M[p], M[c]
        for r in range(n):
            if r != c and M[r][c] != 0:
                f = M[r][c] / M[c][c]
                M[r] = [x - f * y for x, y in zip(M[r], M[c], strict=True)]
    return [M[i][n] / M[i][i] for i in range(n)]


def exact_optimum(t, q0, q1, v0, v1, a0=None, a1=None):
    """The optimum's J in exact rational arithmetic on the floats' exact values, by the
    paper's own route: node accelerations ``alpha = K^-1 B(q)`` (eqs. 7-10), ``J = sum
    (alpha_{i+1} - alpha_i)^2 / h_i`` (eq. 12) minimised over the interior positions
    (eqs. 25-31), fixed end accelerations as equality constraints of a KKT system."""
    t = [Fraction(float(x)) for x in t]
    q0, q1, v0, v1 = (Fraction(float(x)) for x in (q0, q1, v0, v1))
    n, k = len(t), len(t) - 2
    h = [t[i + 1] - t[i] for i in range(n - 1)]

    def alphas(inner):
        q = [q0, *inner, q1]
        K = [[Fraction(0)] * n for _ in range(n)]
        B = [Fraction(0)] * n
        K[0][0], K[0][1] = h[0] / 3, h[0] / 6
        B[0] = (q[1] - q[0]) / h[0] - v0
        for i in range(1, n - 1):
            K[i][i - 1], K[i][i], K[i][i + 1] = h[i - 1] / 6, (h[i - 1] + h[i]) / 3, h[i] / 6
            B[i] = (q[i + 1] - q[i]) / h[i] - (q[i] - q[i - 1]) / h[i - 1]
        K[-1][-2], K[-1][-1] = h[-1] / 6, h[-1] / 3
        B[-1] = v1 - (q[-1] - q[-2]) / h[-1]
        return _gauss(K, B)

    zero = [Fraction(0)] * k
    base = alphas(zero)
    cols = []
    for j in range(k):
        e = list(zero)
        e[j] = Fraction(1)
        cols.append([x - y for x, y in zip(alphas(e), base, strict=True)])

    def diff(a):
        return [a[i + 1] - a[i] for i in range(n - 1)]

    Db, Dc = diff(base), [diff(c) for c in cols]
    cons = [(node, Fraction(float(a))) for node, a in ((0, a0), (n - 1, a1)) if a is not None]
    size = k + len(cons)
    A = [[Fraction(0)] * size for _ in range(size)]
    rhs = [Fraction(0)] * size
    for i in range(k):
        for j in range(k):
            A[i][j] = sum(Dc[i][s] * Dc[j][s] / h[s] for s in range(n - 1))
        rhs[i] = -sum(Dc[i][s] * Db[s] / h[s] for s in range(n - 1))
    for c, (node, val) in enumerate(cons):
        for j in range(k):
            A[k + c][j] = A[j][k + c] = cols[j][node]
        rhs[k + c] = val - base[node]
    x = _gauss(A, rhs)[:k]
    alpha = [base[i] + sum(cols[j][i] * x[j] for j in range(k)) for i in range(n)]
    return sum(d * d / h[i] for i, d in enumerate(diff(alpha)))


@budget(ci=40)
@given(case=problems(grid=dict(min_n=3, max_n=6), max_dof=3))
# bug: a_end = 0 fixed on a grid with two short steps: J 5e-7 below the exact optimum
# (the returned spline misses a_end by 5e-7)
@example(case=explicit([0.0, 2e-5, 1e-3, 1.0], 0.0, 1.0, a_end=0.0))
@example(case=explicit([0.0, 0.99976673, 0.99999, 1.0], 0.0, 0.0, a_start=0.001))
@example(case=explicit([0.0, 0.999001, 1.0], 0.0, 0.0, v_end=1.0, a_start=1.0))
@example(case=explicit([0.0, 9.9999e-06, 1.0], 0.0, 0.0, a_end=1.0))  # square, ratio 1e5
def test_minimize_jerk_equals_the_exact_optimum_on_small_grids(case):
    """On grids of 3 to 6 nodes the closed form's J equals the exact rational optimum of
    eqs. (7)-(31) of the same floating-point data, to 1e-9."""
    t, bd = case
    J = np.atleast_1d(jk.minimize_jerk(t, **bd.kwargs).jerk_cost)
    a = bd.arrays
    for j in range(bd.m):
        fixed = [None if a[k] is None else a[k][j] for k in ("a_start", "a_end")]
        want = float(exact_optimum(t, a["q_start"][j], a["q_end"][j], a["v_start"][j],
                                   a["v_end"][j], *fixed))
        note(f"joint {j}: J {J[j]!r}, exact {want!r}")
        rtol = 1e-9 if step_ratio(t) <= 1e3 else 1e-6  # as for the boundary conditions
        assert abs(J[j] - want) <= rtol * want + j_floor(bd)


def time_scales():
    """``c`` in 1e-3..1e3: powers of two (``c t`` exact, the scaled problem exactly the
    scaled problem) or any factor."""
    return st.one_of(st.integers(-10, 10).map(lambda k: 2.0**k), log_uniform(1e-3, 1e3))


def scaled_grid(t, c):
    """``(c t, shape error)``: the scaled grid and the largest relative error of its steps
    against ``c`` times the original steps (rounding of ``c t`` far from zero: the
    scaled problem is then a slightly different problem)."""
    tc = c * t
    assume(bool(np.all(np.diff(tc) > 0)))
    h = c * np.diff(t)
    return tc, float(np.max(np.abs(np.diff(tc) - h) / h))


def jt5_tolerance(rtol, delta):
    """``rtol`` plus what a relative change ``delta`` of the steps may do to J T^5."""
    return rtol + 100.0 * delta


@budget(ci=100)
@given(case=problems(), c=time_scales())
def test_minimize_jerk_jT5_is_invariant_under_time_scaling(case, c):
    """Scaling the time axis by c (velocities / c, accelerations / c^2) scales J by
    c^-5: J T^5 is invariant (1e-6 relative)."""
    t, bd = case
    T = t[-1] - t[0]
    tc, delta = scaled_grid(t, c)
    bc = bd.scaled_time(c)
    J1 = np.atleast_1d(jk.minimize_jerk(t, **bd.kwargs).jerk_cost) * T**5
    J2 = np.atleast_1d(jk.minimize_jerk(tc, **bc.kwargs).jerk_cost) * (tc[-1] - tc[0]) ** 5
    note(f"step shape error of c t: {delta:.3g}")
    np.testing.assert_allclose(J2, J1, rtol=jt5_tolerance(1e-6, delta),
                               atol=j_floor(bd) * T**5)


# ------------------------------------------------------------------------ the NLP
NLP_GRID = dict(min_n=3, max_n=NLP_MAX_N)


def seven(lo, hi):
    """Limit factors for up to seven joints (the first ``m`` are used), or ``None``."""
    return factors(lo, hi, 7)


@budget(ci=20)
@given(case=problems(grid=NLP_GRID, max_dof=NLP_MAX_DOF),
       generous=st.one_of(st.none(), st.fixed_dictionaries(
           {"velocity": seven(1.5, 100.0), "acceleration": seven(1.5, 100.0),
            "jerk": seven(1.5, 100.0),
            "position": st.one_of(st.none(), log_uniform(0.5, 100.0))})))
# bug: no limits at all, yet SolverError "violates equalities": the fixed a_start is lost
# when the trajectory is rebuilt from the node positions next to a short first step
@example(case=explicit([0.0, 3e-5, 1.0], 0.0, 1.0, a_start=0.0), generous=None)
# bug: the same, within the library's own 1e-7 but not the 1e-8 asked: a_start = -1.8e-8
@example(case=explicit([0.0, 5e-5, 1.0], 0.0, 1.0, a_start=0.0), generous=None)
# bug: free accelerations, no limits: Ipopt's 0-iteration solution is the optimum, but the
# returned spline (rebuilt from the node positions) has J 1.5e-4 above it
@example(case=explicit([0.0, 5e-6, 0.5, 1.0 - 5e-6, 1.0], 0.0, 0.0, v_end=1.0),
         generous=None)
# bug: a valid but tiny end velocity: ZeroDivisionError (RuntimeWarning: r**2 underflows)
@example(case=explicit([0.0, 0.5, 1.0], 0.0, 0.0, v_end=1e-200), generous=None)
@example(case=explicit([0.0, 0.999001, 1.0], 0.0, 0.0, v_end=1.0, a_start=1.0), generous=None)
def test_nlp_equals_closed_form_when_no_limit_is_active(case, generous):
    """JerkProblem with no limits, or with limits beyond everything the NLP bounds at
    the closed-form optimum (the velocity's and position's Bernstein coefficients),
    returns the closed form: J to 1e-7, the boundary conditions and C2 continuity."""
    t, bd = case
    ref = jk.minimize_jerk(t, **bd.kwargs)
    lim = None
    if generous is not None:
        m = bd.m
        vh, plo, phi = hull_extremes(ref)
        pk = true_peaks(ref)
        kw = {}
        if generous["velocity"] is not None:
            kw["max_velocity"] = np.asarray(generous["velocity"][:m]) * np.maximum(vh, 1e-300)
        for kind in ("acceleration", "jerk"):
            if generous[kind] is not None:
                kw["max_" + kind] = (np.asarray(generous[kind][:m])
                                     * np.maximum(pk[kind], 1e-300))
        if generous["position"] is not None:
            room = generous["position"] * np.maximum(phi - plo, 1e-3 * bd.scale())
            kw.update(min_position=plo - room, max_position=phi + room)
        lim = Limits(**kw)
    note(f"limits: {lim!r}")
    sol, err = solve(JerkProblem(t, limits=lim, **bd.kwargs))
    assert err is None, f"a problem with no active limit failed: {err!r}"
    assert_shape(sol.trajectory, bd, t.size)
    assert_boundary(sol.trajectory, bd)
    assert_c2(sol.trajectory)
    J, Jr = np.atleast_1d(sol.jerk_cost), np.atleast_1d(ref.jerk_cost)
    total = float(Jr.sum())
    note(f"J nlp {J.tolist()} closed form {Jr.tolist()}")
    tol = 1e-7 * total + j_floor(bd)
    assert abs(J.sum() - total) <= tol
    assert np.all(np.abs(J - Jr) <= tol)


def reference(t, bd):
    """The closed-form optimum the limits are set against; where minimize_jerk refuses a
    well-posed problem (a bug of its own, see the boundary-condition test) the clamped
    spline through straight-line nodes, so that the NLP properties still see the case."""
    try:
        return jk.minimize_jerk(t, **bd.kwargs)
    except ValueError:
        event("minimize_jerk refused the problem")
        a = bd.arrays
        q = np.linspace(a["q_start"], a["q_end"], t.size)
        return jk.ClampedCubicSpline(t, q, a["v_start"], a["v_end"])


def _closed_form_or_error(t, bd):
    try:
        return jk.minimize_jerk(t, **bd.kwargs)
    except ValueError as exc:
        return exc


@st.composite
def limited_problems(draw, max_n=NLP_MAX_N, lo=0.3, hi=3.0):
    """``(t, boundary, limits)``: kinematic limits at ``lo..hi`` times the closed-form
    optimum's peaks (each kind set or not, per joint or scalar, inf on some joints),
    position limits around the ends, inside or outside the optimum's overshoot."""
    t, bd = draw(problems(grid=dict(min_n=3, max_n=max_n), max_dof=NLP_MAX_DOF))
    ref = reference(t, bd)
    fac = {k: draw(factors(lo, hi, bd.m)) for k in ORDER}
    position = None
    if draw(st.booleans()):
        pk = true_peaks(ref)
        a = bd.arrays
        ends_lo = np.minimum(a["q_start"], a["q_end"])
        ends_hi = np.maximum(a["q_start"], a["q_end"])
        floor = 1e-3 * bd.scale()
        # the room below the lower end and above the upper one
        f_lo, f_hi = (np.asarray(draw(factors(lo, hi, bd.m, none_ok=False, inf_ok=False)))
                      for _ in range(2))
        position = dict(
            min_position=ends_lo - f_lo * np.maximum(ends_lo - pk["min_position"], floor),
            max_position=ends_hi + f_hi * np.maximum(pk["max_position"] - ends_hi, floor))
    return t, bd, limits_from(ref, bd, fac, position=position)


@budget(ci=60)
@given(case=limited_problems())
def test_returned_solution_meets_every_limit(case):
    """Whatever JerkProblem returns meets every limit on the oracle's dense sampling and
    analytic extrema, its boundary conditions (1e-8) and C2 continuity; raising
    InfeasibleError or SolverError instead is allowed."""
    t, bd, lim = case
    note(f"limits: {lim!r}")
    sol, err = solve(JerkProblem(t, limits=lim, **bd.kwargs))
    if sol is None:
        return
    assert_shape(sol.trajectory, bd, t.size)
    assert_boundary(sol.trajectory, bd)
    assert_c2(sol.trajectory)
    assert_limits(sol.trajectory, lim.resolve(bd.m), bd.m)


@pytest.fixture(scope="module")
def ur5():
    return jk.robots.load("ur5")


_UR5_HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])


@budget(ci=8)
@given(t=grids(min_n=3, max_n=TORQUE_MAX_N, max_ratio=20.0, min_duration=0.3,
               max_duration=10.0),
       start=st.lists(st.floats(-1.5, 1.5), min_size=6, max_size=6),
       move=st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6),
       rest=st.booleans(), fac=factors(0.4, 2.0, 6, none_ok=False),
       urdf=st.booleans())
def test_returned_torque_limited_solution_meets_every_limit(ur5, t, start, move, rest,
                                                            fac, urdf):
    """On the UR5, torque limits at 0.4..2 times the closed form's peak torques (with or
    without the URDF's velocity and position limits): a returned plan meets every
    limit by pinocchio.rnea on a sampling three times as dense as the library's check,
    and its boundary conditions."""
    q0 = _UR5_HOME + np.asarray(start)
    q1 = q0 + np.asarray(move)
    acc = 0.0 if rest and t.size >= 4 else None
    t, bd = explicit(t, q0.tolist(), q1.tolist(), a_start=acc, a_end=acc)
    ref = reference(t, bd)
    tight = np.asarray(fac) * np.maximum(rnea_peaks(ur5, ref), 1e-3)
    lim = Limits.from_model(ur5, max_torque=tight) if urdf else Limits(max_torque=tight)
    note(f"limits: {lim!r}")
    sol, err = solve(JerkProblem(t, robot=ur5, limits=lim, **bd.kwargs))
    if sol is None:
        return
    assert_boundary(sol.trajectory, bd)
    assert_c2(sol.trajectory)
    assert_limits(sol.trajectory, lim.resolve(6), 6, robot=ur5)


@st.composite
def active_limit_problems(draw):
    """A problem whose closed-form optimum breaks one kinematic limit (0.5..0.95 of its
    peak on every joint), and a time scale ``c``."""
    t, bd = draw(problems(grid=NLP_GRID, max_dof=NLP_MAX_DOF))
    kind = draw(st.sampled_from(sorted(ORDER)))
    f = draw(factors(0.5, 0.95, bd.m, none_ok=False, inf_ok=False))
    lim = limits_from(reference(t, bd), bd, {kind: f})
    return t, bd, lim, draw(time_scales())


def _scaled_limits(lim, c):
    kw = {}
    for fld, p in (("max_velocity", 1), ("max_acceleration", 2), ("max_jerk", 3)):
        v = getattr(lim, fld)
        if v is not None:
            kw[fld] = np.asarray(v) / c**p
    kw["min_position"], kw["max_position"] = lim.min_position, lim.max_position
    return Limits(**kw)


_TIMEOUTS = {"Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded"}


def _far_start():
    """Found by the fuzz campaign: alternating steps (ratio 1000) starting at t = 1e5,
    at rest with a_start fixed, one jerk limit; scaled by c = 10 the grid starts at 1e6."""
    w = np.tile([1.0, 1000.0], 4)
    t = 1e5 + np.r_[0.0, np.cumsum(w)] / w.sum()
    t, bd = explicit(t, 1.0, 1.0, a_start=1.0)
    return t, bd, Limits(max_jerk=5.156577638902039), 10.0


@budget(ci=30)
@given(case=active_limit_problems())
# bug: the original solves (J T^5 = 9.5547); the scaled copy (its grid from t = 1e6 on)
# raises SolverError "violates jerk (peak/limit = 1.0000015)", though jerk is a linear
# constraint; the same grid shifted to start at 1e6 fails the same way with c = 1
@example(case=_far_start())
def test_nlp_jT5_is_invariant_under_time_scaling(case):
    """The same limited problem with the times scaled by c (velocities and the velocity
    limit / c, accelerations / c^2, jerk limit / c^3): J T^5 equal to 1e-6, and both
    solve or both fail."""
    t, bd, lim, c = case
    tc, delta = scaled_grid(t, c)
    limc = _scaled_limits(lim, c)
    note(f"limits {lim!r}; scaled {limc!r}")
    s1, e1 = solve(JerkProblem(t, limits=lim, **bd.kwargs))
    s2, e2 = solve(JerkProblem(tc, limits=limc, **bd.scaled_time(c).kwargs))
    if any(e is not None and e.status in _TIMEOUTS for e in (e1, e2)):
        event("a solve ran out of time")
        return
    assert (s1 is None) == (s2 is None), f"one solve failed: {e1!r} vs {e2!r}"
    if s1 is None:
        return
    J1 = np.atleast_1d(s1.jerk_cost) * (t[-1] - t[0]) ** 5
    J2 = np.atleast_1d(s2.jerk_cost) * (tc[-1] - tc[0]) ** 5
    note(f"J T^5: {J1.tolist()} vs {J2.tolist()}; ratios {s1.check.ratios}; "
         f"step shape error of c t: {delta:.3g}")
    total = float(J1.sum())
    tol = jt5_tolerance(1e-6, delta) * total + j_floor(bd) * (t[-1] - t[0]) ** 5
    assert abs(J2.sum() - total) <= tol
    assert np.all(np.abs(J2 - J1) <= tol)


# ------------------------------------------------------------------------ determinism
@budget(ci=12)
@given(case=limited_problems(max_n=min(NLP_MAX_N, 60), lo=0.5, hi=3.0))
def test_same_input_same_bits_also_across_pickle(case):
    """The same problem solved twice, built anew, and unpickled and solved after the
    cache of built solvers was emptied: bit-identical coefficients (or the same error);
    minimize_jerk bit-identical twice."""
    from jerkocp.ocp.solvers import BUILT

    t, bd, lim = case
    a, b = (_closed_form_or_error(tt, bd) for tt in (t, t.copy()))
    if isinstance(a, ValueError):  # a bug of its own (see the boundary-condition test)
        assert isinstance(b, ValueError) and str(a) == str(b)
    else:
        assert np.array_equal(a.c, b.c)
    prob = JerkProblem(t, limits=lim, **bd.kwargs)
    blob = pickle.dumps(prob)
    s1, e1 = solve(prob)
    s2, e2 = solve(prob)
    s3, e3 = solve(JerkProblem(t.copy(), limits=lim, **bd.kwargs))
    BUILT.clear()
    s4, e4 = solve(pickle.loads(blob))
    s5, e5 = solve(pickle.loads(pickle.dumps(prob)))
    runs = [(s1, e1), (s2, e2), (s3, e3), (s4, e4), (s5, e5)]
    if any(e is not None and e.status in _TIMEOUTS for _, e in runs):
        event("a solve ran out of time")
        return
    if s1 is None:
        for _, e in runs:
            assert type(e) is type(e1) and e.status == e1.status, (e1, e)
        return
    for k, (s, e) in enumerate(runs[1:], start=2):
        assert e is None, f"run {k} raised {e!r} where run 1 returned"
        assert np.array_equal(s.trajectory.c, s1.trajectory.c), (
            f"run {k} differs by {np.max(np.abs(s.trajectory.c - s1.trajectory.c)):.3g}")
        assert np.array_equal(s.trajectory.x, s1.trajectory.x)
