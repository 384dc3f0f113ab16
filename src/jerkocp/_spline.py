"""The clamped cubic spline of the paper (eqs. 1-14) as a ``scipy.interpolate.PPoly``."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PPoly
from scipy.linalg import solveh_banded

from ._validation import as_joint_values, as_positions, as_times

__all__ = ["ClampedCubicSpline", "SpanPPoly", "within_span", "stiffness_banded", "rhs",
           "jerk_of_accelerations"]


def stiffness_banded(h: np.ndarray) -> np.ndarray:
    """The tridiagonal matrix ``K`` of eq. (8) in ``solveh_banded``'s upper form.

    Row 0 holds the super-diagonal ``h_i / 6`` (first entry unused), row 1 the
    diagonal ``(h_{i-1} + h_i) / 3``.
    """
    n = h.size + 1
    ab = np.zeros((2, n))
    ab[0, 1:] = h / 6.0
    ab[1, :-1] = h / 3.0
    ab[1, 1:] += h / 3.0
    return ab


def rhs(h, q, v_start, v_end):
    """The right-hand side ``B`` of eq. (10) for node positions ``q`` (n, ...)."""
    slope = np.diff(q, axis=0) / h.reshape((-1,) + (1,) * (q.ndim - 1))
    b = np.empty_like(q)
    b[0] = slope[0] - v_start
    b[1:-1] = slope[1:] - slope[:-1]
    b[-1] = v_end - slope[-1]
    return b


def jerk_of_accelerations(h, alpha):
    """The exact global jerk ``J = sum (alpha_{i+1} - alpha_i)^2 / h_i`` of eq. (12)."""
    d = np.diff(alpha, axis=0)
    return np.einsum("i...,i->...", d * d, 1.0 / h)


def _coefficients(h, q, alpha):
    """PPoly coefficients (4, n-1, ...) of the spline through ``q`` with node
    accelerations ``alpha``, from eqs. (1)-(4) expanded in powers of ``t - t_i``."""
    hh = h.reshape((-1,) + (1,) * (q.ndim - 1))
    c = np.empty((4, h.size) + q.shape[1:])
    c[0] = (alpha[1:] - alpha[:-1]) / (6.0 * hh)
    c[1] = 0.5 * alpha[:-1]
    c[2] = (q[1:] - q[:-1]) / hh - hh * (2.0 * alpha[:-1] + alpha[1:]) / 6.0
    c[3] = q[:-1]
    return c


class ClampedCubicSpline(PPoly):
    """Cubic spline with clamped end velocities, the paper's motion law (eqs. 1-10).

    On each interval the position is the cubic of eq. (1); the node accelerations
    ``alpha`` solve the tridiagonal system ``K alpha = B`` of eqs. (7)-(10), which
    makes velocity and acceleration continuous at the interior nodes and sets the
    end velocities.

    Parameters
    ----------
    times : array_like, shape (n,)
        Strictly increasing node times, n >= 2, in seconds. Any spacing.
    positions : array_like, shape (n,) or (n, n_dof)
        Node positions; several joints lie on the trailing axis.
    v_start, v_end : float or array_like, shape (n_dof,), optional
        Velocities at the first and last node (default 0, rest).

    Attributes
    ----------
    x : ndarray, shape (n,)
        The node times (PPoly's breakpoints).
    c : ndarray, shape (4, n-1) or (4, n-1, n_dof)
        PPoly coefficients in powers of ``t - t_i``.
    positions, velocities, accelerations : ndarray, shape (n,) or (n, n_dof)
        Values at the nodes.
    jerks : ndarray, shape (n-1,) or (n-1, n_dof)
        The constant jerk on each interval, eq. (4).
    jerk_cost : float or ndarray of shape (n_dof,)
        The exact global jerk ``J = integral of q'''(t)^2 dt`` of eq. (12).

    Notes
    -----
    Evaluate with ``s(t, nu)``: ``nu = 0, 1, 2, 3`` gives position, velocity,
    acceleration and jerk. ``K`` is symmetric positive definite for any
    increasing grid, so the spline always exists; it is solved by a banded
    Cholesky factorisation in O(n).

    Examples
    --------
    >>> import numpy as np
    >>> from jerkocp import ClampedCubicSpline
    >>> s = ClampedCubicSpline([0.0, 1.0, 2.0], [0.0, 0.5, 1.0])
    >>> float(s(1.0)), float(s(0.0, 1)), float(s(2.0, 1))
    (0.5, 0.0, 0.0)
    >>> round(float(s.jerk_cost), 6)
    4.5
    """

    def __init__(self, times, positions, v_start=0.0, v_end=0.0):
        t = as_times(times)
        q = as_positions(positions, t.size)
        n_dof = None if q.ndim == 1 else q.shape[1]
        joints = as_joint_values(n_dof, v_start=v_start, v_end=v_end)
        v0, v1 = joints.values["v_start"], joints.values["v_end"]
        if q.ndim == 1:
            if not joints.scalar:
                raise ValueError(
                    "`v_start` and `v_end` are per-joint but `positions` is one-dimensional."
                )
            v0, v1 = v0[0], v1[0]
        h = np.diff(t)
        alpha = solveh_banded(stiffness_banded(h), rhs(h, q, v0, v1), check_finite=False)
        super().__init__(_coefficients(h, q, alpha), t, extrapolate=False)

    @classmethod
    def from_nodes(cls, times, positions, accelerations):
        """Build from node positions and accelerations that already satisfy
        ``K alpha = B`` (no checks, no solve); velocities follow from eq. (2)."""
        c = _coefficients(np.diff(times), positions, accelerations)
        return cls.construct_fast(c, times, False, 0)

    # -- node values, all derived from the coefficients (no duplicated state) --
    @property
    def times(self) -> np.ndarray:
        """The node times, shape (n,)."""
        return self.x

    @property
    def n_dof(self) -> int:
        """Number of joints (1 for a one-dimensional spline)."""
        return 1 if self.c.ndim == 2 else self.c.shape[2]

    def _nodes(self, k: int) -> np.ndarray:
        c = self.c
        h = np.diff(self.x).reshape((-1,) + (1,) * (c.ndim - 2))
        # value of the k-th derivative at the interval starts and at the last node
        fact = (1.0, 1.0, 2.0, 6.0)[k]
        start = fact * c[3 - k]
        last = sum(
            c[3 - j][-1] * h[-1] ** (j - k) * _falling(j, k) for j in range(k, 4)
        )
        return np.concatenate([start, last[np.newaxis]], axis=0)

    @property
    def positions(self) -> np.ndarray:
        """Node positions."""
        return self._nodes(0)

    @property
    def velocities(self) -> np.ndarray:
        """Node velocities."""
        return self._nodes(1)

    @property
    def accelerations(self) -> np.ndarray:
        """Node accelerations ``alpha`` (the solution of ``K alpha = B``)."""
        return self._nodes(2)

    @property
    def jerks(self) -> np.ndarray:
        """Constant jerk on each interval, eq. (4)."""
        return 6.0 * self.c[0]

    @property
    def jerk_cost(self):
        """Exact global jerk, eq. (12): ``sum_i jerk_i^2 h_i``."""
        j = self.c[0]
        val = 36.0 * np.einsum("i...,i->...", j * j, np.diff(self.x))
        return float(val) if np.ndim(val) == 0 else val

    @property
    def duration(self) -> float:
        """``t_n - t_1``."""
        return float(self.x[-1] - self.x[0])

    def __call__(self, x, nu=0, extrapolate=None):
        """Evaluate the ``nu``-th derivative at ``x`` (s), within the span only.

        A trajectory is not extrapolated: past its ends the last cubic would go on
        (a move that ends at rest would move away again), so a time outside
        ``[t_1, t_n]`` by more than 1e-9 of the span raises ``ValueError`` (clip the
        times to hold the end state: ``s(np.clip(t, *s.x[[0, -1]]))``). Times within
        that rounding of an end are evaluated at the end. The same holds for
        :meth:`derivative`, :meth:`antiderivative` and :meth:`integrate`; ``roots``
        and ``solve`` look within the span.
        """
        return PPoly.__call__(self, within_span(self, x, "x"), nu, False)

    def integrate(self, a, b, extrapolate=None):
        """The integral from ``a`` to ``b`` (both within the span)."""
        a, b = (float(within_span(self, v, n)) for v, n in ((a, "a"), (b, "b")))
        return PPoly.integrate(self, a, b, False)

    def roots(self, discontinuity=True, extrapolate=None):
        """The times in the span where the trajectory is 0 (``extrapolate`` is
        ignored: a trajectory is not extrapolated). Like ``PPoly.roots``, an interval
        on which it is identically zero gives its start followed by ``nan``."""
        return PPoly.roots(self, discontinuity, False)

    def solve(self, y=0.0, discontinuity=True, extrapolate=None):
        """The times in the span where the trajectory equals ``y`` (``extrapolate`` is
        ignored)."""
        return PPoly.solve(self, y, discontinuity, False)

    def extend(self, c, x):
        raise TypeError("a trajectory is not extended in place: build a new one.")

    # PPoly's derivative/antiderivative would build this class around a polynomial of
    # another degree; return plain piecewise polynomials, bounded to the span likewise.
    def derivative(self, nu=1):
        return SpanPPoly.construct_fast(self.c, self.x, False, self.axis).derivative(nu)

    def antiderivative(self, nu=1):
        return SpanPPoly.construct_fast(self.c, self.x, False, self.axis).antiderivative(nu)

    def __repr__(self):
        shape = "" if self.n_dof == 1 and self.c.ndim == 2 else f", n_dof={self.n_dof}"
        return (
            f"ClampedCubicSpline(n={self.x.size}, t=[{self.x[0]:g}, {self.x[-1]:g}]{shape})"
        )


def within_span(pp, x, name):
    """``x`` as an array clipped to the span of ``pp``; ``ValueError`` naming ``name``
    when it lies outside by more than 1e-9 of the span (or is not a number)."""
    xa = np.asarray(x, dtype=float)
    lo, hi = pp.x[0], pp.x[-1]
    if xa.size:
        tol = 1e-9 * (hi - lo)
        bad = ~((xa >= lo - tol) & (xa <= hi + tol))
        if np.any(bad):
            first = float(xa[bad].flat[0])
            raise ValueError(
                f"`{name}` = {first!r} lies outside the trajectory's span [{float(lo)!r}, "
                f"{float(hi)!r}] s: a trajectory is not extrapolated (clip the times to "
                "hold the end state).")
        if np.any((xa < lo) | (xa > hi)):
            xa = np.clip(xa, lo, hi)
    return xa


class SpanPPoly(PPoly):
    """A ``PPoly`` (a trajectory's derivative or antiderivative) that, like the
    trajectory, is evaluated and integrated within its span only."""

    def __call__(self, x, nu=0, extrapolate=None):
        return PPoly.__call__(self, within_span(self, x, "x"), nu, False)

    def integrate(self, a, b, extrapolate=None):
        a, b = (float(within_span(self, v, n)) for v, n in ((a, "a"), (b, "b")))
        return PPoly.integrate(self, a, b, False)

    def roots(self, discontinuity=True, extrapolate=None):
        return PPoly.roots(self, discontinuity, False)

    def solve(self, y=0.0, discontinuity=True, extrapolate=None):
        return PPoly.solve(self, y, discontinuity, False)

    def extend(self, c, x):
        raise TypeError("a trajectory's derivative is not extended in place.")

    def derivative(self, nu=1):
        p = PPoly.derivative(self, nu)
        return SpanPPoly.construct_fast(p.c, p.x, False, p.axis)

    def antiderivative(self, nu=1):
        p = PPoly.antiderivative(self, nu)
        return SpanPPoly.construct_fast(p.c, p.x, False, p.axis)


def _falling(j: int, k: int) -> float:
    """j! / (j-k)!: the factor of the k-th derivative of t^j."""
    out = 1.0
    for i in range(k):
        out *= j - i
    return out
