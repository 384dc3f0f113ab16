import math

import numpy as np
import pytest

from jerkocp import ClampedCubicSpline, laws

LAWS = [laws.trigonometric, laws.cubic, laws.quintic, laws.minimum_jerk]
FACTORS = {laws.trigonometric: math.pi**6 / 8, laws.cubic: 144.0, laws.quintic: 120.0,
           laws.minimum_jerk: 720.0}


@pytest.mark.parametrize("law", LAWS)
def test_rest_to_rest_and_derivatives(law):
    f = law(0.2, 0.8, 1.0, 3.0)
    assert float(f(1.0)) == pytest.approx(0.2) and float(f(3.0)) == pytest.approx(0.8)
    assert abs(float(f(1.0, 1))) < 1e-12 and abs(float(f(3.0, 1))) < 1e-12
    t = np.linspace(1.0, 3.0, 41)[1:-1]
    eps = 1e-5
    for nu in (1, 2, 3):  # each derivative is the central difference of the one before
        fd = (f(t + eps, nu - 1) - f(t - eps, nu - 1)) / (2 * eps)
        np.testing.assert_allclose(f(t, nu), fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("law", LAWS)
def test_closed_form_jerk_against_quadrature(law):
    f = law(0.2, 0.8, 0.0, 2.0)
    x, w = np.polynomial.legendre.leggauss(40)
    t = 1.0 + x
    assert f.jerk_cost == pytest.approx(np.sum(w * f(t, 3) ** 2), rel=1e-12)
    assert f.jerk_cost == pytest.approx(FACTORS[law] * 0.36 / 32, rel=1e-14)


@pytest.mark.parametrize("law", LAWS)
def test_spline_of_samples_converges_to_the_law(law):
    f = law(0.2, 0.8, 0.0, 2.0)
    errs = []
    for n in (51, 101, 201):
        t = np.linspace(0.0, 2.0, n)
        s = ClampedCubicSpline(t, f(t))
        errs.append(abs(s.jerk_cost - f.jerk_cost) / f.jerk_cost)
    assert errs[-1] < 2e-3
    if law is laws.cubic:  # a cubic is its own clamped spline
        assert max(errs) < 1e-10
    else:
        assert errs[0] > errs[1] > errs[2]


def test_paper_values_and_end_accelerations():
    assert laws.trigonometric(0.2, 0.8, 0, 2).jerk_cost == pytest.approx(1.3519535534652)
    q = laws.quintic(0.2, 0.8, 0, 2)
    assert float(q(0.0, 2)) == pytest.approx(5 * 0.6 / 4)  # q''(t1) = 5 dq / T^2
    assert abs(float(q(0.0, 3))) < 1e-12 and abs(float(q(2.0, 3))) < 1e-12  # zero end jerk
    m = laws.minimum_jerk(0.2, 0.8, 0, 2)
    assert abs(float(m(0.0, 2))) < 1e-14 and abs(float(m(2.0, 2))) < 1e-12


def test_joint_axis():
    f = laws.cubic([0.0, 1.0], [1.0, 3.0], 0.0, 1.0)
    assert f(np.linspace(0, 1, 5)).shape == (5, 2)
    np.testing.assert_allclose(f.jerk_cost, [144.0, 576.0])


@pytest.mark.parametrize(
    "args, exc, match",
    [
        ((0.0, 1.0, 1.0, 1.0), ValueError, "`t_end`"),
        ((0.0, 1.0, 0.0, np.nan), ValueError, "finite"),
        ((0.0, [1.0, 2.0], 0.0, [1.0]), ValueError, "scalars"),
        (("a", 1.0), TypeError, "`q_start`"),
    ],
)
def test_incorrect_inputs(args, exc, match):
    with pytest.raises(exc, match=match):
        laws.cubic(*args)
    with pytest.raises(ValueError, match="`nu`"):
        laws.cubic(0, 1)(0.5, 4)
