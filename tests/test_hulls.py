"""The position and velocity hulls, conservative on long intervals, are refined where
they hold the motion back (Formulation.finer_hulls): no false verdict of infeasibility,
a minimum duration at the true peaks, the shortest motion and the optimal jerk on
coarse grids."""

import numpy as np
import pytest

import jerkocp as jk

Q0, Q1 = -0.1757786841969012, 1.6001511422853196
VMAX, AMAX = 1.0655578958893324, 4.142314238170937
LIM = jk.Limits(max_velocity=VMAX, max_acceleration=AMAX)


def true_peak_velocity(traj):
    """max |v| per joint from the coefficients: nodes and each interval's vertex."""
    c = traj.c if traj.c.ndim == 3 else traj.c[..., None]
    h = np.diff(traj.x)[:, None]
    v = lambda t: (3 * c[0] * t + 2 * c[1]) * t + c[2]  # noqa: E731
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.clip(np.nan_to_num(-c[1] / (3 * c[0])), 0.0, h)
    return np.max([np.abs(v(0 * h)).max(0), np.abs(v(h)).max(0), np.abs(v(tau)).max(0)], 0)


def unique_spline(T):
    """At rest with zero end accelerations, the spline on 3 equal intervals through
    Q0, Q1 is unique (2 free inner positions, 2 conditions): the closed form's."""
    return jk.JerkProblem(np.linspace(0.0, T, 4), Q0, Q1, a_start=0.0,
                          a_end=0.0).solve(method="linear")


def test_a_long_enough_coarse_grid_is_not_reported_infeasible():
    """On one hull piece per interval this grid was "infeasible, needs at least 5 s" at
    4 s, where the only spline on it meets the velocity limit at 0.94 of it."""
    ref = unique_spline(4.0)
    assert true_peak_velocity(ref.trajectory)[0] < 0.95 * VMAX
    sol = jk.JerkProblem(np.linspace(0.0, 4.0, 4), Q0, Q1, limits=LIM, a_start=0.0,
                         a_end=0.0).solve()
    assert sol.jerk_cost == pytest.approx(ref.jerk_cost, rel=1e-8)
    ts = np.linspace(0.0, 4.0, 20011)
    assert np.abs(sol.trajectory(ts, 1)).max() <= VMAX * (1 + 1e-6)


def test_min_duration_of_a_coarse_grid_at_the_true_peak():
    """The spline scales with the grid: its peak velocity is p(4) 4 / T, so the minimum
    duration is exactly 4 p(4) / vmax (3.75 s; one hull piece per interval gave 5 s)."""
    exact = 4.0 * true_peak_velocity(unique_spline(4.0).trajectory)[0] / VMAX
    with pytest.raises(jk.InfeasibleError) as info:
        jk.JerkProblem(np.linspace(0.0, 3.0, 4), Q0, Q1, limits=LIM, a_start=0.0,
                       a_end=0.0).solve()
    assert info.value.min_duration == pytest.approx(exact, rel=1e-4)
    longer = jk.JerkProblem(np.linspace(0.0, exact * (1 + 2e-4), 4), Q0, Q1, limits=LIM,
                            a_start=0.0, a_end=0.0).solve()
    assert true_peak_velocity(longer.trajectory)[0] <= VMAX * (1 + 1e-6)


@pytest.mark.parametrize("k", [1, 2])
def test_time_optimal_is_not_held_back_by_its_hulls(k):
    """Velocity limit only, free end accelerations: on one hull piece the returned motion
    had no limit active (peaks 0.958 and 0.982 of it, 3.4 % too slow with k = 1). Now
    the velocity limit binds (within the hull gap, 1e-3) and no uniform speed-up of
    the result meets the limit."""
    rng = np.random.default_rng(2)
    W = np.cumsum(rng.normal(size=(4, 2)), axis=0)
    lim = jk.Limits(max_velocity=1.0)
    sol = jk.time_optimal(W, limits=lim, subdivisions=k, a_start=None, a_end=None)
    peak = true_peak_velocity(sol.trajectory)
    assert peak.max() <= 1.0 + 1e-6
    assert peak.max() >= 1.0 - 1e-3
    np.testing.assert_allclose(sol.trajectory(sol.waypoint_times), W, atol=1e-8)
    assert sol.duration < {1: 6.995, 2: 6.43}[k]  # 7.229 and 6.457 on one piece


def test_time_jerk_problem_reaches_its_optimum_under_a_velocity_limit():
    """The same path with a price on time: no longer stopped by the hull (its objective
    was 3.4 % above the one on finer pieces); a slightly faster copy of the motion
    breaks the limit."""
    rng = np.random.default_rng(2)
    W = np.cumsum(rng.normal(size=(4, 2)), axis=0)
    sol = jk.TimeJerkProblem(W, time_weight=1000.0, limits=jk.Limits(max_velocity=1.0),
                             subdivisions=1).solve()
    assert true_peak_velocity(sol.trajectory).max() >= 1.0 - 1e-3
    assert sol.objective < 7000.0  # 7243.25 on one piece, 6995.8 on 16


def test_fine_hulls_only_where_they_hold_the_motion_back():
    """A 101-node velocity-limited grid: its hulls hug the curve (the jerk is small on
    short intervals), so nothing is refined and the NLP keeps its size."""
    t = np.linspace(0.0, 2.0, 101)
    prob = jk.JerkProblem(t, np.zeros(3), [0.5, 1.0, 1.5], limits=jk.Limits(max_velocity=0.9))
    sol = prob.solve()
    assert prob.fine_hulls_used == {}
    assert true_peak_velocity(sol.trajectory).max() == pytest.approx(0.9, rel=1e-6)


def test_min_duration_on_a_velocity_plateau():
    """Five equal intervals, 0 -> 1 at rest with zero end accelerations, velocity limit 1:
    on one piece per interval the minimum-time solve settles on a plateau at the limit,
    where no hull is above the curve, at 1.6667 s; the true minimum (an LP with cutting
    planes at the true peaks, a helper's oracle) is 1.636271 s. Whatever the span of the
    grid given, and at every scale of the move."""
    shape = np.linspace(0.0, 1.0, 6)
    lim = jk.Limits(max_velocity=1.0)
    for span in (1.0, 1.64, 10.0):
        got = jk.JerkProblem(shape * span, 0.0, 1.0, limits=lim, a_start=0.0,
                             a_end=0.0).min_duration()
        assert got == pytest.approx(1.636271, rel=2e-5)
    for span in (1e-4, 7.3, 100.0):  # 0 -> 1e-4 rad: from grids up to 6e5 times too long
        got = jk.JerkProblem(shape * span, 0.0, 1e-4, limits=lim, a_start=0.0,
                             a_end=0.0).min_duration()
        assert got == pytest.approx(1.636271e-4, rel=2e-5)
    sol = jk.JerkProblem(shape * 1.64, 0.0, 1.0, limits=lim, a_start=0.0, a_end=0.0).solve()
    assert true_peak_velocity(sol.trajectory)[0] <= 1.0 + 1e-6


VIA_T = np.array([0.0, 0.31322377895933157, 0.6116686286819406, 0.9256604314073276, 1.0])
VIA_Q = (-0.869691605259785, 0.41066740917890754)
VIA_P = (-1.0034625344632089, 1.0123445706951089)
VIA = [(0.40909208159800525, 0.8785736414916849)]  # 7 % of the range below the limit


def test_a_via_point_near_a_position_limit_is_not_infeasible():
    """Position limits only: on one piece per interval the hulls left no room for the via
    point ("infeasible"); a spline meeting every limit exists (a helper's witness, J
    within 1e-5 of 25128.1). Solved now, the positions within the limits at 40001
    samples."""
    lim = jk.Limits(min_position=VIA_P[0], max_position=VIA_P[1])
    sol = jk.JerkProblem(VIA_T, *VIA_Q, limits=lim, via=VIA).solve()
    assert float(np.sum(sol.jerk_cost)) == pytest.approx(25128.1, rel=1e-3)
    q = sol.trajectory(np.linspace(0.0, 1.0, 40001))
    assert VIA_P[0] - 1e-9 <= q.min() and q.max() <= VIA_P[1] + 1e-9
    assert float(np.ravel(sol.trajectory(VIA[0][0]))[0]) == pytest.approx(VIA[0][1], abs=1e-8)


@pytest.mark.parametrize("amax, exact", [(None, 14.5653), (True, 28.6166)])
def test_min_duration_with_a_via_point_near_a_position_limit(amax, exact):
    """The same path timed (velocity, position and sometimes acceleration limits): the
    minimum duration by a helper's LP oracle; jerkocp's had diverged (Diverging_Iterates)
    with the acceleration limit, and a grid above the minimum was "infeasible"."""
    q0, q1 = VIA_Q
    kw = dict(max_velocity=0.40488170139339147, min_position=VIA_P[0],
              max_position=VIA_P[1])
    if amax:
        kw["max_acceleration"] = 0.06788468867277826
    lim = jk.Limits(**kw)
    T = 1.5 * exact
    prob = jk.JerkProblem(VIA_T * T, q0, q1, limits=lim, via=[(VIA[0][0] * T, VIA[0][1])])
    assert prob.min_duration() == pytest.approx(exact, rel=1e-4)
    sol = prob.solve()
    q = sol.trajectory(np.linspace(0.0, T, 40001))
    assert VIA_P[0] - 1e-9 <= q.min() and q.max() <= VIA_P[1] + 1e-9


def test_min_duration_of_uneven_intervals_refined_to_the_end():
    """Five uneven intervals, velocity limit only, zero end accelerations: the minimum by
    a helper's exact LP oracle is 1.186858 s. Refining the hulls from one piece to four
    gains nothing here (the same local optimum, 1.2006 s), from four to sixteen it
    reaches the minimum: the minimum-time solve refines its plateaus to the end, not
    only while a round gains. A grid 1.001 times the minimum is then solved."""
    shape = np.array([0.0, 0.12947877572832864, 0.3436102261800507, 0.6050317955493587,
                      0.9006565578350155, 1.0])
    q0, q1, vmax = 0.4336542700031274, -0.3199926202001584, 0.9264687980724668
    lim = jk.Limits(max_velocity=vmax)
    for span in (0.6, 1.2, 4.8):
        got = jk.JerkProblem(shape * span, q0, q1, limits=lim, a_start=0.0,
                             a_end=0.0).min_duration()
        assert got == pytest.approx(1.186858, rel=1e-5)
    sol = jk.JerkProblem(shape * 1.186858 * 1.001, q0, q1, limits=lim, a_start=0.0,
                         a_end=0.0).solve()
    assert true_peak_velocity(sol.trajectory)[0] <= vmax * (1 + 1e-6)


def least_position_excess(shape, q0, q1, lo, hi, a_zero, via, samples=200):
    """The least ``t`` with ``lo - t <= q <= hi + t`` at ``samples`` instants per interval
    over every cubic spline on ``shape`` at rest at both ends (zero end accelerations when
    ``a_zero``) through ``via``, by scipy's LP; the positions of such splines do not
    change when the grid is scaled, so ``t > 0`` proves that no duration meets the
    limits (sampling relaxes them)."""
    from scipy.optimize import linprog

    n = shape.size - 1
    h = np.diff(shape)
    nv = 4 * n + 1

    def row(i, s, k):
        x = np.zeros(nv)
        x[4 * i:4 * i + 4] = [[1, s, s * s, s**3], [0, 1, 2 * s, 3 * s * s], [0, 0, 2, 6 * s]][k]
        return x

    eq = [row(i, h[i], k) - row(i + 1, 0, k) for i in range(n - 1) for k in range(3)]
    rhs = [0.0] * len(eq)
    eq += [row(0, 0, 0), row(0, 0, 1), row(n - 1, h[-1], 0), row(n - 1, h[-1], 1)]
    rhs += [q0, 0.0, q1, 0.0]
    if a_zero:
        eq += [row(0, 0, 2), row(n - 1, h[-1], 2)]
        rhs += [0.0, 0.0]
    for tv, qv in via:
        i = min(int(np.searchsorted(shape, tv, side="right")) - 1, n - 1)
        eq.append(row(i, tv - shape[i], 0))
        rhs.append(qv)
    ub, bound = [], []
    for i in range(n):
        for s in np.linspace(0.0, h[i], samples + 1):
            up, down = row(i, s, 0), -row(i, s, 0)
            up[-1] = down[-1] = -1.0
            ub += [up, down]
            bound += [hi, -lo]
    cost = np.zeros(nv)
    cost[-1] = 1.0
    res = linprog(cost, A_ub=ub, b_ub=bound, A_eq=eq, b_eq=rhs, bounds=[(None, None)] * nv,
                  method="highs")
    assert res.status == 0
    return float(res.x[-1])


def test_no_duration_when_every_spline_breaks_a_position_limit():
    """Zero end accelerations, a via point near the upper position limit: every spline of
    this shape leaves the position limits by at least 0.24 rad, so no duration will do.
    The minimum-time solve had "converged" at 1.1e9 s from a 1 s grid (and 1.1e18 s from
    a 1e9 s one, a helper's case): its fixed end accelerations were rows ``a / s^2 = 0``,
    which hold within Ipopt's tolerance for any ``a`` once the time scale ``s`` is large
    (now ``a = 0``, exactly). The verdict now comes before any solve, from the linear
    program of ``jerkocp.ocp.position_lp``, naming the joint and the excess."""
    shape = np.array([0.0, 0.3791949843189285, 0.4703777982308168, 0.8489247319480949, 1.0])
    q0, q1, lo, hi = 0.0, 1.1349896734588634, -0.2732601557311211, 1.2624772530347745
    via = [(0.47209873368839095, 1.2258749268864022)]
    assert least_position_excess(shape, q0, q1, lo, hi, True, via) > 0.24
    lim = jk.Limits(max_velocity=1.7415538907306627, max_acceleration=2.973171594528768,
                    max_jerk=22.85188015156939, min_position=lo, max_position=hi)
    for span in (1.0, 1e9):
        prob = jk.JerkProblem(shape * span, q0, q1, limits=lim, a_start=0.0, a_end=0.0,
                              via=[(via[0][0] * span, via[0][1])])
        with pytest.raises(jk.InfeasibleError, match="joint index 0 by at least 0.24(.|\n)*"
                                                     "whatever the duration") as info:
            prob.min_duration()
        assert info.value.min_duration is None
    with pytest.raises(jk.InfeasibleError, match="whatever the duration") as info:
        prob.solve()
    assert info.value.min_duration is None


@pytest.mark.parametrize("case", ["free ends", "a_end fixed"])
def test_min_duration_does_not_depend_on_the_grid_span(case):
    """Two helpers' cases, velocity and position limits with a via point near a position
    limit: from some spans the minimum came out at 1.1e12 s (free end accelerations:
    their rows, ``a / s^2``, held for any ``a`` at large ``s``) or 0.28 % long (``a_end =
    0``), against a helper's LP oracle (a lower bound: its limits are sampled). From every
    span now the same minimum, within 2e-4 of the oracle, and a grid 1.001 times it is
    solved."""
    if case == "free ends":
        shape = np.array([0.0, 0.2082396698566803, 0.4808014568526237, 0.5250009772950452,
                          0.7324915816719125, 1.0])
        lim = jk.Limits(max_velocity=1.007586036479185, min_position=-0.2408035548401944,
                        max_position=1.274705731792535)
        q1, via, kw, oracle = 1.2135247662814619, (0.2286280313320458, 1.2542014822736327), \
            {}, 7.79056
    else:
        shape = np.array([0.0, 0.13508648947292048, 0.3111083665900607, 0.6753329995600307,
                          0.9440112128334652, 1.0])
        lim = jk.Limits(max_velocity=1.7185455494440771, max_jerk=25.423363820961953,
                        min_position=-2.098140174928036, max_position=0.5416561020687584)
        q1, via, kw, oracle = -1.829598997172837, (0.46538013623183494, -1.9918164119267097), \
            {"a_end": 0.0}, 3.534275

    def prob(T):
        return jk.JerkProblem(shape * T, 0.0, q1, limits=lim, via=[(via[0] * T, via[1])], **kw)

    got = [prob(f * oracle).min_duration() for f in (0.3, 1.0, 3.0)]
    assert got == pytest.approx([got[2]] * 3, rel=1e-6)
    assert oracle * (1 - 1e-5) <= got[2] <= oracle * (1 + 2e-4)
    T = 1.001 * got[2]
    sol = prob(T).solve()
    assert true_peak_velocity(sol.trajectory)[0] <= lim.max_velocity * (1 + 1e-6)
    q = sol.trajectory(np.linspace(0.0, T, 40001))
    assert lim.min_position - 1e-9 <= q.min() and q.max() <= lim.max_position + 1e-9


def test_min_duration_with_a_moving_start_does_not_depend_on_the_span():
    """A moving start changes the closed form's shape with the duration: the first
    guess's search started from one step of the grid's own span, and from 1000 times
    the minimum a helper's case came out 80 % long (5.173 s) or failed after a minute.
    Against the helper's LP oracle (a lower bound), 2.867848 s."""
    u = np.array([0.0, 0.16590474728345547, 0.233405328723982, 0.4171285798304373,
                  0.5679641632139184, 0.6209458799781136, 0.6818500753891267, 1.0])
    lim = jk.Limits(max_velocity=0.9057332846817459, max_acceleration=0.8300393039823694,
                    max_jerk=24.4167787222796, min_position=0.2630650355849013,
                    max_position=2.0520485787854446)
    oracle = 2.867848

    def prob(T):
        return jk.JerkProblem(u * T, 0.3881357647151733, 1.7764363393177687,
                              0.45403371342897103, 0.0, limits=lim, a_start=0.0,
                              via=[(0.5706136759280298 * T, 1.1574083104539106)])

    got = [prob(f * oracle).min_duration() for f in (1.0, 1000.0, 3000.0)]
    assert got == pytest.approx([got[0]] * 3, rel=1e-8)
    assert oracle * (1 - 1e-5) <= got[0] <= oracle * (1 + 1e-4)



@pytest.mark.parametrize("scale, offset", [(1.0, 0.0), (1e-6, 0.0), (1e3, 1e4)])
def test_position_program_is_well_scaled(scale, offset):
    """A helper's case: 22 equal intervals, zero end accelerations, a via point 1e-3 rad
    inside the lower limit. In the powers of ``t - t_i`` HiGHS failed at unit scale (no
    proof) and solved it at 1e3; on each interval's own time in [0, 1], about the start
    and in the positions' units, it gives the same excess at every scale and offset,
    near the helper's interior-point answer, 7.7026 rad."""
    from jerkocp.ocp.position_lp import least_position_excess as program

    u = np.linspace(0.0, 1.0, 23)
    q0, q1, vt, vq = 0.20319687, -0.5503706, 0.03403283, -0.99034745
    lo, hi = -0.99134745, 0.30319687
    got = program(u, offset + scale * q0, offset + scale * q1, True, True, [vt],
                  [offset + scale * vq], offset + scale * lo, offset + scale * hi) / scale
    assert got == pytest.approx(7.7023, rel=1e-4)
