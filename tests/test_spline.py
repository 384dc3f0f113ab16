import numpy as np
import pytest
from scipy.interpolate import CubicSpline, PPoly

from jerkocp import ClampedCubicSpline

from conftest import assert_c2, interval_gauss, random_grid


@pytest.mark.parametrize("n_dof", [None, 1, 3])
def test_interpolation_c2_and_clamped_ends(rng, n_dof):
    for n in (2, 3, 7, 60):
        t = random_grid(rng, n)
        shape = (n,) if n_dof is None else (n, n_dof)
        q = rng.normal(size=shape)
        vs = rng.normal(size=() if n_dof is None else (n_dof,))
        ve = rng.normal(size=() if n_dof is None else (n_dof,))
        s = ClampedCubicSpline(t, q, vs, ve)
        assert isinstance(s, PPoly)
        np.testing.assert_allclose(s(t), q, atol=1e-12)
        np.testing.assert_allclose(s(t[0], 1), vs, atol=1e-10)
        np.testing.assert_allclose(s(t[-1], 1), ve, atol=1e-10)
        assert_c2(s)
        # accelerations are the spline's own second derivative at the nodes
        np.testing.assert_allclose(s.accelerations, s(t, 2), atol=1e-9)
        np.testing.assert_allclose(s.velocities, s(t, 1), atol=1e-9)
        np.testing.assert_allclose(s.positions, q, atol=1e-12)


def test_k_alpha_equals_b_by_dense_solve(rng):
    t = random_grid(rng, 9)
    q = rng.normal(size=9)
    h = np.diff(t)
    K = np.zeros((9, 9))
    for i in range(8):
        K[i, i] += h[i] / 3
        K[i + 1, i + 1] += h[i] / 3
        K[i, i + 1] = K[i + 1, i] = h[i] / 6
    B = np.empty(9)
    B[0] = (q[1] - q[0]) / h[0] - 0.3
    B[1:-1] = q[:-2] / h[:-1] - (1 / h[:-1] + 1 / h[1:]) * q[1:-1] + q[2:] / h[1:]
    B[-1] = -0.7 + (q[-2] - q[-1]) / h[-1]
    s = ClampedCubicSpline(t, q, 0.3, -0.7)
    np.testing.assert_allclose(s.accelerations, np.linalg.solve(K, B), rtol=1e-10, atol=1e-10)


def test_jerk_cost_equals_independent_integral(rng):
    t = random_grid(rng, 25)
    q = rng.normal(size=(25, 2))
    s = ClampedCubicSpline(t, q, [0.1, -0.2], [0.0, 1.0])
    x, w = interval_gauss(t)
    # evaluate strictly inside each interval so that each point sees its own cubic
    independent = np.einsum("i,ij->j", w, s(x, 3) ** 2)
    np.testing.assert_allclose(s.jerk_cost, independent, rtol=1e-11)
    # and from eq. (12), alpha^T E alpha
    a = s.accelerations
    h = np.diff(t)
    np.testing.assert_allclose(s.jerk_cost, (np.diff(a, axis=0) ** 2 / h[:, None]).sum(0),
                               rtol=1e-11)
    assert isinstance(ClampedCubicSpline(t, q[:, 0]).jerk_cost, float)


def test_two_nodes_is_the_cubic_law():
    s = ClampedCubicSpline([0.0, 2.0], [0.2, 0.8])
    assert s.jerk_cost == pytest.approx(144 * 0.6**2 / 2**5, rel=1e-13)


def test_derivative_is_a_ppoly_bounded_to_the_span():
    s = ClampedCubicSpline([0.0, 1.0, 2.0], [0.0, 1.0, 0.0])
    d = s.derivative()
    assert isinstance(d, PPoly) and not isinstance(d, ClampedCubicSpline)
    assert d.c.shape[0] == 3  # a quadratic, not a cubic spline object around it
    np.testing.assert_allclose(d(0.5), s(0.5, 1))
    np.testing.assert_allclose(d.derivative()(1.5), s(1.5, 2))
    a = s.antiderivative()
    assert a.c.shape[0] == 5
    np.testing.assert_allclose(a(2.0) - a(0.0), s.integrate(0.0, 2.0))
    assert "n=3" in repr(s)
    for f in (lambda: d(2.5), lambda: a(-0.1), lambda: d.derivative()(3.0),
              lambda: s.integrate(0.0, 5.0), lambda: d.integrate(-1.0, 1.0)):
        with pytest.raises(ValueError, match="outside the trajectory's span"):
            f()
    # roots and solve stay within the span (the last cubic would cross 0 again later)
    m = ClampedCubicSpline(np.linspace(0, 2, 11), np.linspace(0, 1, 11) ** 2)
    assert np.all((m.roots() >= 0) & (m.roots() <= 2))
    assert np.all((m.solve(0.5) >= 0) & (m.solve(0.5) <= 2))
    s2 = ClampedCubicSpline(np.linspace(0, 2, 11), np.linspace(0.2, 0.8, 11))
    # asking for extrapolation changes nothing (the last cubic crosses 0 at 3.37 s)
    for got in (s2.roots(extrapolate=True), s2.solve(-5.0, extrapolate=True),
                s2.derivative().solve(-5.0, extrapolate=True),
                s2.antiderivative().roots(extrapolate=True)):
        assert np.all((got >= 0) & (got <= 2))
    with pytest.raises(TypeError, match="not extended in place"):
        s2.extend(np.zeros((4, 1)), np.array([3.0]))


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(times=[0, 1], positions=[0, 1, 2]), ValueError, "`positions`"),
        (dict(times=[0, 1, 1], positions=[0, 1, 2]), ValueError, "`times`"),
        (dict(times=[0, 1], positions=[[0, 1], [1, 2]], v_start=[0, 0, 0]), ValueError,
         "`v_start`"),
        (dict(times=[0, 1], positions=[0, 1], v_start=[0, 0]), ValueError, "per-joint"),
        (dict(times=[0, 1], positions=[0, 1], v_end=np.nan), ValueError, "`v_end`"),
        (dict(times=[0, 1], positions=["a", "b"]), TypeError, "`positions`"),
        (dict(times=[0, 1], positions=[0, 1], v_start="x"), TypeError, "`v_start`"),
        (dict(times=[0, 1], positions=np.zeros((2, 2, 2))), ValueError, "`positions`"),
    ],
)
def test_incorrect_inputs(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        ClampedCubicSpline(**kwargs)


@pytest.mark.parametrize("n_dof", [None, 3])
def test_equals_scipy_cubic_spline_with_first_derivative_ends(rng, n_dof):
    """Oracle: scipy's CubicSpline with the end velocities as first-derivative
    conditions is the same C2 interpolant (an independent implementation)."""
    t = np.cumsum(rng.uniform(0.05, 1.0, 40)) - 0.3
    shape = (t.size,) if n_dof is None else (t.size, n_dof)
    q = rng.normal(size=shape)
    v0 = rng.normal(size=() if n_dof is None else (n_dof,))
    v1 = rng.normal(size=() if n_dof is None else (n_dof,))
    ours = ClampedCubicSpline(t, q, v0, v1)
    ref = CubicSpline(t, q, bc_type=((1, v0), (1, v1)))
    ts = np.linspace(t[0], t[-1], 4001)
    for nu in range(4):
        scale = np.abs(ref(ts, nu)).max()
        np.testing.assert_allclose(ours(ts, nu), ref(ts, nu), rtol=0, atol=1e-10 * scale)


def test_evaluation_outside_the_span_is_refused():
    s = ClampedCubicSpline([0.0, 0.4, 1.0], [0.0, 0.3, 1.0])
    assert float(s(1.0 + 1e-12)) == float(s(1.0))  # rounding at an end is the end
    for x in (1.5, -0.01, np.nan, [0.5, 2.0]):
        with pytest.raises(ValueError, match="outside the trajectory's span"):
            s(x)
