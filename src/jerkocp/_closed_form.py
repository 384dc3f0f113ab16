"""The jerk-optimal spline on a fixed grid: the O(n) projection.

A C2 cubic spline is a triple integrator driven by a piecewise-constant jerk ``u_i``.
With the interior node positions free, section 5's problem is to choose the initial
acceleration ``alpha_1`` (free, or fixed) and the jerks ``u`` minimising
``sum u_i^2 h_i`` subject to linear end (and via) conditions. The optimal jerk is a
combination of the conditions' representers averaged over each interval, so the
whole solution costs a handful of O(n) sums and a tiny dense system (docs/theory.md, "the
optimum as a projection"). The paper's own route, eqs. (23)-(31), forms ``K^{-1}``
densely; it is kept as :func:`jerkocp.minimize_jerk_dense` for cross-checks and benchmarks.
"""

from __future__ import annotations

import numpy as np

from ._spline import ClampedCubicSpline
from ._validation import as_array, as_joint_values, as_times

__all__ = ["minimize_jerk"]


# ----------------------------------------------------------------------------------------
# the projection, in normalised time sigma = (t - t_1) / T in [0, 1]
# ----------------------------------------------------------------------------------------
def _kernel_means(s, hn, tau, order):
    """Mean over each interval of ``(tau - sigma)_+^order / order!``.

    Written as ``(d / h) * sum_j a^j b^(order-j) / (order+1)!`` with ``a, b`` the
    clipped distances from ``tau`` back to the interval ends and ``d = a - b``, so that
    no cancellation occurs for short steps. Used for via points; the end conditions
    (``tau = 1``) are built in ``_Projection.__init__`` directly.
    """
    a = np.clip(tau - s[:-1], 0.0, None)
    d = np.minimum(hn, a)
    b = a - d
    if order == 0:
        poly = np.ones_like(a)
    elif order == 1:
        poly = a + b
    else:
        poly = a * a + a * b + b * b
    return (d / hn) * poly / _FACT[order + 1]


_FACT = (1.0, 1.0, 2.0, 6.0)


class _Projection:
    """Grid data of the optimum: interval means of the condition representers and
    the small KKT matrix. Conditions, in order: position and velocity at the end,
    acceleration at the end (when fixed), then one position per via time."""

    def __init__(self, t, fix_start, fix_end, via_times=()):
        self.t = t
        self.T = T = float(t[-1] - t[0])
        self.h = np.diff(t)  # exact differences of t (kept for the integration) ...
        hn = self.h * (1.0 / T)  # ... then one rounding: not diff of rounded sigma
        self.fix_start, self.fix_end = fix_start, fix_end
        self.via_tau = np.asarray([(tv - t[0]) / T for tv in via_times], dtype=float)
        m = 2 + int(fix_end) + self.via_tau.size
        M = self.M = np.empty((m, hn.size))  # (m, n-1), filled in place: n is up to 10^6
        # the end conditions (tau = 1): with r = 1 - sigma at the nodes, the means of
        # r and r^2/2 over interval i are (a + b)/2 and (a^2 + ab + b^2)/6 for a = r_i,
        # b = r_{i+1}; a, b >= 0, so 4((a + b)/2)^2 - ab loses no digits
        r = np.subtract(t[-1], t)
        r *= 1.0 / T
        r[0], r[-1] = 1.0, 0.0
        a, b = r[:-1], r[1:]
        np.add(a, b, out=M[1])
        M[1] *= 0.5
        np.multiply(a, b, out=M[0])
        np.multiply(M[1], M[1], out=r[:-1])  # r is no longer needed
        r[:-1] *= 4.0
        np.subtract(r[:-1], M[0], out=M[0])
        M[0] *= 1.0 / 6.0
        g = [0.5, 1.0]
        if fix_end:
            M[2] = 1.0
            g.append(1.0)
        if self.via_tau.size:
            s = (t - t[0]) / T
            s[-1] = 1.0
            for k, tau in enumerate(self.via_tau):
                M[m - self.via_tau.size + k] = _kernel_means(s, hn, tau, 2)
                g.append(0.5 * tau * tau)
        self.g = np.array(g)
        # Gram matrix sum_i hn_i M_k,i M_l,i: a dot product per entry, no (m, n) copy
        gram = np.empty((m, m))
        weighted = np.empty(hn.size)
        for k in range(m):
            np.multiply(M[k], hn, out=weighted)
            for j in range(k, m):
                gram[k, j] = gram[j, k] = np.dot(weighted, M[j])
        if fix_start:
            kkt = gram
        else:
            kkt = np.zeros((m + 1, m + 1))
            kkt[:m, :m] = gram
            kkt[:m, m] = kkt[m, :m] = self.g
        self.kkt = kkt
        self.hn = hn
        self._kkt_pinv = None
        unknowns = hn.size + (0 if fix_start else 1)
        self.overdetermined = unknowns < kkt.shape[0] - (0 if fix_start else 1)

    def _kkt_solve(self, rhs):
        """Solve the tiny KKT system; a singular one (fewer intervals than conditions,
        e.g. two nodes) goes through the pseudo-inverse, whose minimum-norm multipliers
        still give the unique jerk when the conditions are consistent."""
        kkt = self.kkt
        if self._kkt_pinv is None:
            try:
                sol = np.linalg.solve(kkt, rhs)
                scale = 1.0 + np.abs(rhs).max(initial=0.0)
                if np.all(np.isfinite(sol)) and np.abs(sol).max(initial=0.0) < 1e12 * scale:
                    return sol, kkt @ sol - rhs
            except np.linalg.LinAlgError:
                pass
            self._kkt_pinv = np.linalg.pinv(kkt, rcond=1e-13)
        sol = self._kkt_pinv @ rhs
        return sol, kkt @ sol - rhs

    def solve(self, q1, qn, v1, vn, a1=None, an=None, via_q=None):
        """Optimal (alpha_1, u) in real units for columns of boundary data.

        Each argument has shape (k,) (k columns: joints, or basis directions).
        Returns ``alpha1`` (k,) and ``u`` (n-1, k); the system is solved in normalised
        time and scaled back (``/ T^2``, ``/ T^3``) through the multipliers, so that
        no extra pass over n is made.
        """
        T = self.T
        v1n, vnn = v1 * T, vn * T
        r = [qn - q1 - v1n, vnn - v1n]
        if self.fix_end:
            r.append(an * T * T)
        for i, tau in enumerate(self.via_tau):
            r.append(via_q[i] - q1 - v1n * tau)
        r = np.array(r, dtype=float)  # (m, k)
        if self.fix_start:
            a1n = a1 * T * T
            r -= np.outer(self.g, a1n)
            lam, residual = self._kkt_solve(r)
        else:
            rhs_ = np.vstack([r, np.zeros((1, r.shape[1]))])
            sol, residual = self._kkt_solve(rhs_)
            lam, a1n = sol[:-1], sol[-1]
        scale = 1.0 + np.max(np.abs(r))
        if np.max(np.abs(residual), initial=0.0) <= 1e-12 * scale:
            return a1n / T**2, self.M.T @ (lam / T**3)
        # the Gram matrix squares the representers' condition number (strongly graded
        # grids): solve the same minimum-norm problem through a QR factorisation instead
        a1q, uq, res_q = self._qr_solve(r, None if not self.fix_start else a1n)
        if np.max(np.abs(res_q), initial=0.0) <= 1e-8 * scale:
            return a1q / T**2, uq / T**3
        if np.max(np.abs(residual), initial=0.0) <= 1e-8 * scale:
            return a1n / T**2, self.M.T @ (lam / T**3)
        raise ValueError(
            "the boundary conditions, fixed accelerations and via points over-determine "
            f"the spline on this grid of {self.t.size} nodes: add nodes to `times`."
        )

    def _qr_solve(self, r, a1n=None):
        """``(alpha_1, u, residual)`` in normalised time: the least-norm jerk meeting the
        conditions ``B u_w + g alpha_1 = r`` with ``u_w = sqrt(hn) u`` and ``B`` the
        representers' interval means weighted by ``sqrt(hn)``, through ``B^T = Q R``
        (the condition number of ``B``, not of its Gram matrix). A free ``alpha_1`` is
        the weighted least-squares fit of the conditions."""
        if self.hn.size < self.M.shape[0]:  # fewer intervals than conditions
            if a1n is not None or self.hn.size + 1 != self.M.shape[0]:
                return a1n, None, np.full_like(r, np.inf)
            # as many unknowns (the jerks and alpha_1) as conditions: a square solve
            A = np.c_[self.M * self.hn, self.g]
            with np.errstate(all="ignore"):
                try:  # LU with pivoting: more digits than least squares on graded grids
                    sol = np.linalg.solve(A, r)
                except np.linalg.LinAlgError:
                    sol = np.linalg.lstsq(A, r, rcond=None)[0]
                res = A @ sol - r
            if not np.all(np.isfinite(res)):
                res = np.full_like(res, np.inf)
            return sol[-1], sol[:-1], res
        fixed = a1n is not None
        w = np.sqrt(self.hn)
        Bt = (self.M * w).T  # (n-1, m)
        Q, R = np.linalg.qr(Bt)
        with np.errstate(all="ignore"):
            rhat = np.linalg.solve(R.T, r)
            if a1n is None:
                ghat = np.linalg.solve(R.T, self.g)
                a1n = (ghat @ rhat) / (ghat @ ghat)
                rhat = rhat - np.outer(ghat, a1n)
            uw = Q @ rhat
            u = uw / w[:, None]
            # ``r`` already holds the conditions less g alpha_1 when alpha_1 is fixed
            res = (self.M * self.hn) @ u - r if fixed else \
                (self.M * self.hn) @ u + np.outer(self.g, a1n) - r
        if not np.all(np.isfinite(res)):
            res = np.full_like(res, np.inf)
        return a1n, u, res


def _integrate(h, q1, v1, a1, u):
    """Exact integration of the triple integrator with piecewise-constant jerk ``u``.

    All arguments are in real units: the steps ``h`` (n-1,), ``q1, v1, a1`` (k,) and
    ``u`` (n-1, k). Returns the PPoly coefficients ``c`` (4, n-1, k) in powers of
    ``t - t_i`` (``c = [u/6, alpha_i/2, v_i, q_i]``) and the last node's (q, v, alpha).
    """
    h = h[:, None]
    k = u.shape[1]
    c = np.empty((4, h.shape[0], k))
    jerk6, acc2, vel, pos = c
    np.multiply(u, 1.0 / 6.0, out=jerk6)
    du = u * h  # alpha_{i+1} - alpha_i
    acc2[0] = a1
    np.cumsum(du[:-1], axis=0, out=acc2[1:])
    acc2[1:] += a1  # alpha_i
    a_end = acc2[-1] + du[-1]
    # v_{i+1} - v_i = h (alpha_i + du/2)
    inc = np.multiply(du, 0.5)
    inc += acc2
    inc *= h
    vel[0] = v1
    np.cumsum(inc[:-1], axis=0, out=vel[1:])
    vel[1:] += v1
    v_end = vel[-1] + inc[-1]
    acc2 *= 0.5  # alpha_i / 2 from here on, as the coefficient wants
    # q_{i+1} - q_i = h (v_i + h (alpha_i / 2 + du / 6))
    np.multiply(du, 1.0 / 6.0, out=inc)
    inc += acc2
    inc *= h
    inc += vel
    inc *= h
    pos[0] = q1
    np.cumsum(inc[:-1], axis=0, out=pos[1:])
    pos[1:] += q1
    q_end = pos[-1] + inc[-1]
    return c, (q_end, v_end, a_end)


def _spline_from_projection(t, proj, a1, u, q1, v1, scalar):
    """The spline of the optimum ``(a1, u)`` from ``proj.solve``."""
    c, _ = _integrate(proj.h, q1, v1, a1, u)
    if scalar:
        c = c[..., 0]
    return ClampedCubicSpline.construct_fast(c, t, False, 0)


def _as_via(via, t, n_dof):
    """Validate ``via``: a sequence of (time, position) with time strictly inside the span
    (an empty one is none)."""
    if via is None:
        return (), None
    try:
        items = list(via)
    except TypeError:
        raise TypeError("`via` must be a sequence of (time, position) pairs.") from None
    times, qs = [], []
    for k, item in enumerate(items):
        try:
            tv, qv = item
        except (TypeError, ValueError):
            raise ValueError(f"`via[{k}]` must be a (time, position) pair.") from None
        tv = as_array(tv, f"via[{k}] time")
        if tv.ndim != 0 or not np.isfinite(tv):
            raise ValueError(f"`via[{k}]` time must be a finite scalar.")
        tv = float(tv)
        if not t[0] < tv < t[-1]:
            raise ValueError(
                f"`via[{k}]` time {float(tv)!r} must lie strictly inside the span "
                f"({float(t[0])!r}, {float(t[-1])!r})."
            )
        qv = as_joint_values(n_dof, **{f"via[{k}] position": qv})
        times.append(tv)
        qs.append(next(iter(qv.values.values())))
    if len(set(times)) != len(times):
        raise ValueError("`via` times must be distinct.")
    if not times:  # an empty sequence: no via points, as None
        return (), None
    return tuple(times), np.array(qs)


def minimize_jerk(times, q_start, q_end, v_start=0.0, v_end=0.0, a_start=None, a_end=None,
                  *, via=None):
    """The jerk-optimal clamped cubic spline on a given grid, in O(n).

    Minimises the global jerk ``J`` of eq. (12) over the interior node positions
    (section 5, eqs. 25-31) with the end positions and velocities given. The
    solution is computed as a projection (docs/theory.md): a tiny dense system built
    from O(n) sums, then exact integration of the optimal piecewise-constant jerk.

    Parameters
    ----------
    times : array_like, shape (n,)
        Strictly increasing node times in seconds, n >= 2, any spacing.
    q_start, q_end : float or array_like, shape (n_dof,)
        End positions (rad or m). Per-joint arrays give a spline with a joint axis.
    v_start, v_end : float or array_like, optional
        End velocities (default 0).
    a_start, a_end : float or array_like, optional
        End accelerations. ``None`` (default) leaves an end acceleration free, as in
        the paper; with both zero the optimum converges to the minimum-jerk
        quintic, ``J -> 720 dq^2 / T^5``.
    via : sequence of (time, position), optional
        Positions to pass through at times strictly inside the span (not only at nodes).

    Returns
    -------
    ClampedCubicSpline
        Positions (n,) or (n, n_dof). ``jerk_cost`` is the optimal ``J``.

    Raises
    ------
    ValueError
        For a bad grid or boundary data, or conditions that over-determine a short grid.
    TypeError
        For non-numeric input.

    Examples
    --------
    >>> import numpy as np
    >>> from jerkocp import minimize_jerk
    >>> s = minimize_jerk(np.linspace(0.0, 2.0, 101), 0.2, 0.8)
    >>> round(s.jerk_cost, 10)
    1.3501125004
    >>> round(minimize_jerk([0.0, 2.0], 0.2, 0.8).jerk_cost, 6)  # two nodes: the cubic law
    1.62
    """
    t = as_times(times)
    jd = as_joint_values(q_start=q_start, q_end=q_end, v_start=v_start, v_end=v_end,
                         a_start=a_start, a_end=a_end)
    via_times, via_q = _as_via(via, t, None if jd.scalar else jd.n_dof)
    if via_q is not None and via_q.shape[1] != jd.n_dof:
        if jd.scalar:
            jd = as_joint_values(via_q.shape[1], **{k: v for k, v in jd.values.items()})
        else:
            raise ValueError(
                f"`via` positions have {via_q.shape[1]} joints but the boundary data "
                f"has {jd.n_dof}."
            )
        jd.scalar = False
    v = jd.values
    proj = _Projection(t, v["a_start"] is not None, v["a_end"] is not None, via_times)
    a1, u = proj.solve(v["q_start"], v["q_end"], v["v_start"], v["v_end"],
                       v["a_start"], v["a_end"], via_q)
    c, last = _integrate(proj.h, v["q_start"], v["v_start"], a1, u)
    err = _end_error(t, last, v)
    if not err <= 1e-6:
        ratio = float(np.max(np.diff(t)) / np.min(np.diff(t)))
        T = float(t[-1] - t[0])
        acc = max([float(np.max(np.abs(v[k]))) * T * T for k in ("a_start", "a_end")
                   if v[k] is not None], default=0.0)
        # (the causes: uneven steps, or fixed end accelerations held over a long grid,
        # a T^2 far above the positions; a helper's equal steps had been blamed)
        why = (f"fixed end accelerations times T^2 reach {acc:.3g} rad, far beyond the "
               "positions: a shorter grid or smaller end accelerations"
               if acc > 1e4 * (1.0 + float(np.max(np.abs(np.r_[v["q_start"], v["q_end"]]))))
               else f"its steps differ {ratio:.3g}-fold: steps within ~1e4 of each other")
        raise ValueError(
            f"the optimum's end conditions come out only to {err:.2g} of the motion's scale "
            f"on this grid ({why} are better conditioned).")
    return ClampedCubicSpline.construct_fast(c[..., 0] if jd.scalar else c, t, False, 0)


def _end_error(t, last, v):
    """How far the integrated end state misses the end conditions, relative to the
    motion's scale (positions, and velocities and accelerations times T and T^2): about
    1e-16 on ordinary grids, up to ~1e-7 when the steps differ 1e4-fold or more."""
    T = t[-1] - t[0]
    q_end, v_end, a_end = last
    scale = 1.0 + np.max(np.abs(np.r_[v["q_start"], v["q_end"], v["v_start"] * T,
                                      v["v_end"] * T]))
    err = [np.abs(q_end - v["q_end"]), np.abs(v_end - v["v_end"]) * T]
    if v["a_end"] is not None:
        err.append(np.abs(a_end - v["a_end"]) * T * T)
    err = float(np.max(np.concatenate(err))) / scale
    return err if np.isfinite(err) else np.inf


