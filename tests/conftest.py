import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


def random_grid(rng, n, t0=None, span=None, ratio=3.0):
    """A non-uniform grid: steps drawn in [1, ratio] times a base step."""
    t0 = rng.uniform(-1.0, 1.0) if t0 is None else t0
    span = rng.uniform(0.5, 4.0) if span is None else span
    h = rng.uniform(1.0, ratio, n - 1)
    return t0 + np.r_[0.0, np.cumsum(h)] * span / h.sum()


def interval_gauss(t, order=3):
    """Gauss-Legendre points and weights on every interval of ``t``."""
    x, w = np.polynomial.legendre.leggauss(order)
    a, b = t[:-1, None], t[1:, None]
    pts = 0.5 * (a + b) + 0.5 * (b - a) * x
    wts = 0.5 * (b - a) * w
    return pts.ravel(), wts.ravel()


def assert_c2(s, rtol=1e-9):
    """Position, velocity and acceleration of each interval's cubic at its right end
    equal the next interval's at its left end (C2 at every interior node)."""
    c = s.c
    h = np.diff(s.x).reshape((-1,) + (1,) * (c.ndim - 2))
    for nu in range(3):
        terms = [c[3 - j][:-1] * h[:-1] ** (j - nu) * np.prod(range(j - nu + 1, j + 1))
                 for j in range(nu, 4)]
        right = sum(terms)
        left = c[3 - nu][1:] * np.prod(range(1, nu + 1))
        # the rounding scale: the largest term summed (a derivative that is ~0 at a
        # node is the difference of terms as large as the motion's)
        scale = 1.0 + max(np.abs(left).max(initial=0.0),
                          max(np.abs(x).max(initial=0.0) for x in terms))
        np.testing.assert_allclose(right, left, rtol=0, atol=rtol * scale)
