"""The check of a returned trajectory: the true peak of every limit kind.

Velocity, acceleration, jerk and position peaks are found analytically (nodes, the
interior zero of the acceleration, the interior zeros of the velocity, the constant jerk
of each interval). Torque is not polynomial in time: it is sampled densely and every
sampled local peak that matters is polished by a bounded 1-D maximisation (golden
section, vectorised over all peaks) to 1e-10 s. No solution is returned unless every
peak is within ``RTOL`` (relative) of its limit.
"""

from __future__ import annotations

import math

import numpy as np

from ..dynamics import torque_along
from .constraints import registered
from .constraints.base import RTOL

__all__ = ["RTOL", "dense_instants", "Evaluation", "LimitCheck", "check"]

#: polish the sampled local peaks of |tau_j| that reach this fraction of the limit
POLISH_FRACTION = 0.9
#: ... and those of every joint within this fraction of its largest sample
POLISH_NEAR_MAX = 0.01
#: the polished instants are located to this accuracy (s)
POLISH_XTOL = 1e-10
_GOLD = (math.sqrt(5.0) - 1.0) / 2.0


def dense_instants(t, per_interval):
    """``per_interval`` equally spaced instants on every interval, both ends included."""
    h = np.diff(t)
    frac = np.arange(per_interval) / per_interval
    inner = (t[:-1, None] + h[:, None] * frac).ravel()
    return np.r_[inner, t[-1]]


class Evaluation:
    """A trajectory's values where the limit kinds look for their peaks."""

    def __init__(self, traj, dynamics=None, density=20):
        self.traj = traj
        self.c = traj.c if traj.c.ndim == 3 else traj.c[..., None]
        self.x = traj.x
        self.h = np.diff(self.x)[:, None]
        self.dynamics = dynamics
        self.density = density

    @property
    def has_torque(self):
        return self.dynamics is not None

    def node_values(self, nu):
        """Values of the ``nu``-th derivative at the nodes (n, m)."""
        c, h = self.c, self.h
        fact = (1.0, 1.0, 2.0, 6.0)[nu]
        start = fact * c[3 - nu]
        last = sum(c[3 - j][-1] * h[-1] ** (j - nu) * math.perm(j, nu) for j in range(nu, 4))
        return np.concatenate([start, last[None]], axis=0)

    def jerks(self):
        return 6.0 * self.c[0]

    def interior_extrema_velocity(self):
        """Velocity where the (linear) acceleration crosses zero inside an interval (NaN
        where it does not)."""
        c, h = self.c, self.h
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = -c[1] / (3.0 * c[0])
        ok = np.isfinite(tau) & (tau > 0) & (tau < h)
        tau = np.where(ok, tau, 0.0)
        v = 3 * c[0] * tau**2 + 2 * c[1] * tau + c[2]
        return np.where(ok, v, np.nan)

    def interior_extrema_position(self):
        """Positions at the interior roots of the velocity of each interval (NaN if none)."""
        c, h = self.c, self.h
        A, B, C = 3 * c[0], 2 * c[1], c[2]
        out = []
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            disc = B * B - 4 * A * C
            sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
            quad = np.abs(A) > 1e-300
            for sign in (1.0, -1.0):
                # the numerically stable pair of roots: q = -(B + sign sq) / 2, r = C / q
                qq = -0.5 * (B + np.where(B >= 0, 1.0, -1.0) * sq)
                r = np.where(quad, qq / A if sign > 0 else C / qq, -C / B)
                ok = np.isfinite(r) & (r > 0) & (r < h)
                r = np.where(ok, r, 0.0)
                qv = ((c[0] * r + c[1]) * r + c[2]) * r + c[3]
                out.append(np.where(ok, qv, np.nan))
        return np.concatenate(out, axis=0)

    def hull_control_points(self, nu, splits):
        """The Bernstein control points of the ``nu``-th derivative (0: position, a
        cubic; 1: velocity, a quadratic) on ``splits`` equal pieces of every interval,
        shape (n - 1, m, K): the values the hull rows bound (each piece's values lie
        within their range), the node values first (``[..., :2]``), then the inner
        ones."""
        c, h = self.c, self.h[..., None]
        f = np.arange(splits + 1) / splits
        t = h * f  # (n - 1, 1, splits + 1)
        c0, c1, c2, c3 = (x[..., None] for x in c)
        dt = h / splits
        if nu == 1:
            v = (3 * c0 * t + 2 * c1) * t + c2
            mid = v[..., :-1] + (6 * c0 * t[..., :-1] + 2 * c1) * dt / 2
            return np.concatenate([v[..., [0, -1]], v[..., 1:-1], mid], axis=-1)
        q = ((c0 * t + c1) * t + c2) * t + c3
        v = (3 * c0 * t + 2 * c1) * t + c2
        return np.concatenate([q[..., [0, -1]], q[..., 1:-1], q[..., :-1] + v[..., :-1] * dt / 3,
                               q[..., 1:] - v[..., 1:] * dt / 3], axis=-1)

    # -- torque ----------------------------------------------------------------------
    def torque(self, instants):
        return torque_along(self.dynamics, self.traj, np.asarray(instants, dtype=float))

    def torque_peaks(self, limit=None):
        """``(peak (m,), instants)``: the true maximum of each ``|tau_j|`` and the
        polished instants of the local peaks that were refined (those within
        ``POLISH_FRACTION`` of the limit, or near the joint's largest sample)."""
        x = self.x
        per = max(self.density, -(-2000 // (x.size - 1)))
        ts = dense_instants(x, per)
        tau = np.abs(self.torque(ts))  # (N, m)
        N, m = tau.shape
        peak = tau.max(axis=0)
        lim = np.full(m, np.inf) if limit is None else np.asarray(limit, dtype=float)
        left = np.r_[-np.inf * np.ones((1, m)), tau[:-1]]
        right = np.r_[tau[1:], -np.inf * np.ones((1, m))]
        local = (tau >= left) & (tau >= right)
        wanted = local & ((tau >= POLISH_FRACTION * lim) | (tau >= (1 - POLISH_NEAR_MAX) * peak))
        idx, joint = np.nonzero(wanted)
        self.peak_instants = np.empty(0)
        if idx.size == 0:
            return peak, self.peak_instants
        a = ts[np.maximum(idx - 1, 0)]
        b = ts[np.minimum(idx + 1, N - 1)]
        t_best, v_best = self._golden(a, b, joint)
        for j in range(m):
            sel = joint == j
            if np.any(sel):
                peak[j] = max(peak[j], float(v_best[sel].max()))
        over = v_best > lim[joint] * (1.0 + RTOL)
        self.peak_instants = np.unique(t_best[over])
        return peak, self.peak_instants

    def _golden(self, a, b, joint):
        """Maximise ``|tau_joint(t)|`` on each bracket ``[a, b]`` at once (golden section);
        returns the best instants and values found (samples included)."""
        rows = np.arange(a.size)

        def f(t):
            return np.abs(self.torque(t))[rows, joint]

        width = float(np.max(b - a))
        iters = 0 if width <= POLISH_XTOL else int(math.ceil(math.log(POLISH_XTOL / width,
                                                                        _GOLD)))
        c = b - _GOLD * (b - a)
        d = a + _GOLD * (b - a)
        fc, fd = f(c), f(d)
        for _ in range(iters):
            right = fc < fd  # the maximum lies in [c, b]
            a = np.where(right, c, a)
            b = np.where(right, b, d)
            c_new = np.where(right, d, b - _GOLD * (b - a))
            d_new = np.where(right, a + _GOLD * (b - a), c)
            fc_new = np.where(right, fd, np.nan)
            fd_new = np.where(right, np.nan, fc)
            need = np.where(right, d_new, c_new)
            fn = f(need)
            c, d = c_new, d_new
            fc = np.where(right, fc_new, fn)
            fd = np.where(right, fn, fd_new)
        ends_a, ends_b = f(a), f(b)
        cand_t = np.stack([a, b, c, d])
        cand_v = np.stack([ends_a, ends_b, fc, fd])
        best = np.argmax(cand_v, axis=0)
        return cand_t[best, rows], cand_v[best, rows]


class LimitCheck:
    """Peak values of a trajectory next to its limits.

    Attributes
    ----------
    peaks : dict of str -> ndarray (n_dof,)
        ``max |v|``, ``max |a|``, ``max |j|``, ``max |tau|`` (with a robot) and
        ``min q`` / ``max q``: the true peaks over the whole trajectory.
    limits : dict of str -> ndarray (n_dof,)
        The limits that were checked (``inf`` on joints without one).
    ratios : dict of str -> float
        Worst ``peak / limit`` over the limited joints (position: ``1 +`` the worst
        overshoot relative to the range); 1 means exactly at the limit. ``constraints``
        is ``1 +`` the worst violation of constraints added with ``subject_to``
        (relative to ``max(1, |bound|)``).
    """

    def __init__(self, peaks, limits, ratios):
        self.peaks, self.limits, self.ratios = peaks, limits, ratios
        self.torque_instants = np.empty(0)

    def violations(self, rtol=RTOL):
        """Names of the limits exceeded by more than ``rtol``."""
        return [k for k, r in self.ratios.items() if r > 1.0 + rtol]

    def __repr__(self):
        body = ", ".join(f"{k}: {v:.6g}" for k, v in self.ratios.items())
        return f"LimitCheck({body})"


def check(traj, kinds, m, dynamics=None, density=20):
    """Check ``traj`` against the limit kinds ``kinds`` (instances, one per limited
    kind); peaks of the unlimited kinds are reported too. Returns a :class:`LimitCheck`."""
    ev = Evaluation(traj, dynamics, density)
    have = {k.name: k for k in kinds}
    peaks, limits, ratios = {}, {}, {}
    for cls in registered():
        kind = have.get(cls.name)
        if kind is None:
            if cls.needs_robot and dynamics is None:
                continue
            kind = cls.unlimited(m)
        found = kind.peaks(ev)
        for key, (peak, limit, ratio) in found.items():
            peaks[key] = peak
            if ratio is not None and np.any(np.isfinite(limit)):
                limits[key] = limit
                ratios[key] = ratio
    out = LimitCheck(peaks, limits, ratios)
    out.torque_instants = getattr(ev, "peak_instants", np.empty(0))
    return out
