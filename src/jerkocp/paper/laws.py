"""Closed-form motion laws of section 7 of the paper, each with its exact jerk integral.

Every law is rest-to-rest from ``q_start`` at ``t_start`` to ``q_end`` at ``t_end``,
callable as ``law(t, nu)`` (``nu = 0..3``: position, velocity, acceleration, jerk),
with ``law.jerk_cost`` from the paper's closed formula. Per-joint arrays for the
end positions give a trailing joint axis.

Examples
--------
>>> from jerkocp import laws
>>> law = laws.trigonometric(0.2, 0.8, 0.0, 2.0)
>>> round(law.jerk_cost, 4), float(law(1.0))
(1.352, 0.5)
>>> round(laws.minimum_jerk(0.2, 0.8, 0.0, 2.0).jerk_cost, 4)
8.1
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import polynomial as P

from .._validation import as_array, as_joint_values

__all__ = ["MotionLaw", "trigonometric", "cubic", "quintic", "minimum_jerk"]


class MotionLaw:
    """Base class: ``q(t) = q_start + (q_end - q_start) * f(s)``, ``s = (t - t_start) / T``.

    Subclasses define ``_shape(s, nu)`` (the nu-th derivative of ``f`` in ``s``) and
    ``_jerk_factor`` (``J = factor * dq^2 / T^5``).
    """

    name = "law"
    equation = ""
    _jerk_factor = float("nan")

    def __init__(self, q_start, q_end, t_start=0.0, t_end=1.0):
        jd = as_joint_values(q_start=q_start, q_end=q_end)
        t0 = as_array(t_start, "t_start")
        t1 = as_array(t_end, "t_end")
        if t0.ndim or t1.ndim:
            raise ValueError("`t_start` and `t_end` must be scalars.")
        if not (np.isfinite(t0) and np.isfinite(t1)):
            raise ValueError("`t_start` and `t_end` must be finite.")
        if not t1 > t0:
            raise ValueError(f"`t_end` ({float(t1)!r}) must be greater than `t_start`.")
        self.t_start, self.t_end = float(t0), float(t1)
        self.duration = self.t_end - self.t_start
        q0, q1 = jd.values["q_start"], jd.values["q_end"]
        self._scalar = jd.scalar
        self.q_start = float(q0[0]) if jd.scalar else q0
        self.q_end = float(q1[0]) if jd.scalar else q1
        self._dq = q1 - q0

    def __call__(self, t, nu=0):
        """Evaluate the ``nu``-th derivative (0..3) at times ``t``."""
        if nu not in (0, 1, 2, 3):
            raise ValueError(f"`nu` must be 0, 1, 2 or 3, got {nu!r}.")
        t = as_array(t, "t")
        s = (t - self.t_start) / self.duration
        f = self._shape(s, nu) / self.duration**nu
        out = f[..., None] * self._dq
        if nu == 0:
            out = out + (self.q_start if self._scalar else np.asarray(self.q_start))
        if self._scalar:
            out = out[..., 0]
        return out

    @property
    def jerk_cost(self):
        """The exact ``integral of q'''(t)^2 dt`` from the law's closed formula."""
        j = self._jerk_factor * self._dq**2 / self.duration**5
        return float(j[0]) if self._scalar else j

    def __repr__(self):
        return (f"{type(self).__name__}(q_start={self.q_start!r}, q_end={self.q_end!r}, "
                f"t_start={self.t_start!r}, t_end={self.t_end!r})")


class _PolynomialLaw(MotionLaw):
    _coef: tuple = ()

    def _shape(self, s, nu):
        c = np.asarray(self._coef, dtype=float)
        return P.polyval(s, P.polyder(c, nu) if nu else c)


class trigonometric(MotionLaw):  # noqa: N801 - the paper's names, used as functions
    """The cosine law of eq. (43): ``q = q1 + dq/2 (1 - cos(pi s))``.

    Jerk integral eq. (44): ``J = pi^6 dq^2 / (8 T^5)`` (the paper's 120.17 rounded).
    """

    name = "trigonometric"
    equation = "(44)"
    _jerk_factor = math.pi**6 / 8.0

    def _shape(self, s, nu):
        w = math.pi
        if nu == 0:
            return 0.5 * (1.0 - np.cos(w * s))
        # d^nu/ds^nu of -cos(w s)/2 = -(w^nu / 2) cos(w s + nu pi / 2)
        return -0.5 * w**nu * np.cos(w * s + nu * math.pi / 2.0)


class cubic(_PolynomialLaw):  # noqa: N801
    """The cubic polynomial of eq. (45): ``f = 3 s^2 - 2 s^3``; ``J = 144 dq^2/T^5`` (46)."""

    name = "cubic polynomial"
    equation = "(46)"
    _coef = (0.0, 0.0, 3.0, -2.0)
    _jerk_factor = 144.0


class quintic(_PolynomialLaw):  # noqa: N801
    """The variational optimum of eq. (41): ``f = 5/2 s^2 - 5/2 s^4 + s^5``.

    Zero end velocities, free end accelerations (zero end jerk, docs/theory.md's erratum to
    eqs. 39-40); ``J = 120 dq^2 / T^5``, eq. (42), the least of any rest-to-rest motion.
    """

    name = "variational"
    equation = "(42)"
    _coef = (0.0, 0.0, 2.5, 0.0, -2.5, 1.0)
    _jerk_factor = 120.0


class minimum_jerk(_PolynomialLaw):  # noqa: N801
    """The classic minimum-jerk quintic ``f = 10 s^3 - 15 s^4 + 6 s^5``.

    Zero end velocities and accelerations; ``J = 720 dq^2 / T^5``.
    """

    name = "minimum jerk"
    equation = "720 law"
    _coef = (0.0, 0.0, 0.0, 10.0, -15.0, 6.0)
    _jerk_factor = 720.0
