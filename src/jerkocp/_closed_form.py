"""The jerk-optimal spline on a fixed grid: the O(n) projection and the paper's dense route.

A C2 cubic spline is a triple integrator driven by a piecewise-constant jerk ``u_i``.
With the interior node positions free, section 5's problem is to choose the initial
acceleration ``alpha_1`` (free, or fixed) and the jerks ``u`` minimising
``sum u_i^2 h_i`` subject to linear end (and via) conditions. The optimal jerk is a
combination of the conditions' representers averaged over each interval, so the
whole solution costs a handful of O(n) sums and a tiny dense system (MATH.md, "the
optimum as a projection"). The paper's own route, eqs. (23)-(31), forms ``K^{-1}``
densely; it is kept as :func:`minimize_jerk_dense` for cross-checks and benchmarks.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from scipy.linalg import solveh_banded

from . import _streaming
from ._grid import as_array, as_joint_values, as_times
from ._spline import ClampedCubicSpline, jerk_of_accelerations, rhs, stiffness_banded

__all__ = ["minimize_jerk", "minimize_jerk_dense", "JerkPlanner"]


# ----------------------------------------------------------------------------------------
# the projection, in normalised time sigma = (t - t_1) / T in [0, 1]
# ----------------------------------------------------------------------------------------
def _kernel_means(s, hn, tau, order):
    """Mean over each interval of ``(tau - sigma)_+^order / order!``.

    Written as ``(d / h) * sum_j a^j b^(order-j) / (order+1)!`` with ``a, b`` the
    clipped distances from ``tau`` back to the interval ends and ``d = a - b``, so that
    no cancellation occurs for short steps.
    """
    if tau >= 1.0:  # the end conditions: every interval lies wholly before tau
        a = 1.0 - s[:-1]
        b = 1.0 - s[1:]
        if order == 0:
            return np.ones_like(a)
        if order == 1:
            a += b
            a *= 0.5
            return a
        out = a * a
        a *= b
        out += a
        b *= b
        out += b
        out *= 1.0 / 6.0
        return out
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
        if np.max(np.abs(residual), initial=0.0) > 1e-8 * scale:
            raise ValueError(
                "the boundary conditions, fixed accelerations and via points over-determine "
                f"the spline on this grid of {self.t.size} nodes: add nodes to `times`."
            )
        return a1n / T**2, self.M.T @ (lam / T**3)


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
    return ClampedCubicSpline.construct_fast(c, t, True, 0)


def _as_via(via, t, n_dof):
    """Validate ``via``: a sequence of (time, position) with time strictly inside the span."""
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
                f"`via[{k}]` time {tv!r} must lie strictly inside the span "
                f"({t[0]!r}, {t[-1]!r})."
            )
        qv = as_joint_values(n_dof, **{f"via[{k}] position": qv})
        times.append(tv)
        qs.append(next(iter(qv.values.values())))
    if len(set(times)) != len(times):
        raise ValueError("`via` times must be distinct.")
    return tuple(times), np.array(qs)


def minimize_jerk(times, q_start, q_end, v_start=0.0, v_end=0.0, a_start=None, a_end=None,
                  *, via=None):
    """The jerk-optimal clamped cubic spline on a given grid, in O(n).

    Minimises the global jerk ``J`` of eq. (12) over the interior node positions
    (section 5, eqs. 25-31) with the end positions and velocities given. The
    solution is computed as a projection (MATH.md): a tiny dense system built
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
    return _spline_from_projection(t, proj, a1, u, v["q_start"], v["v_start"], jd.scalar)


# ----------------------------------------------------------------------------------------
# many plans on one grid
# ----------------------------------------------------------------------------------------
def _local_refs():
    """What ``sys.getrefcount`` says of an array held by one local variable only (2 up to
    CPython 3.13; newer interpreters may count the argument differently)."""
    local = np.empty(1)
    return sys.getrefcount(local)


_LOCAL_REFS = _local_refs()


class JerkPlanner:
    """Jerk-optimal plans on one grid, with everything that does not depend on the
    boundary data computed once.

    The optimum of :func:`minimize_jerk` is linear in ``(q_start, q_end, v_start,
    v_end)`` for a fixed grid (and affine when end accelerations are fixed), so the
    planner stores the node values of the four basis solutions and each plan is a
    small matrix product.

    Parameters
    ----------
    times : array_like, shape (n,)
        Strictly increasing node times in seconds.
    a_start, a_end : float or array_like, shape (n_dof,), optional
        Fixed end accelerations for every plan (``None``: free, the paper's case).

    Examples
    --------
    >>> import numpy as np
    >>> from jerkocp import JerkPlanner
    >>> p = JerkPlanner(np.linspace(0.0, 2.0, 101))
    >>> s = p.plan([0.2, 0.0], [0.8, 1.0])
    >>> s.jerk_cost.round(6)
    array([1.350113, 3.750313])
    >>> q, a = p.nodes(np.zeros((1000, 6)), np.ones((1000, 6)))
    >>> q.shape, a.shape
    ((1000, 101, 6), (1000, 101, 6))
    """

    def __init__(self, times, a_start=None, a_end=None):
        t = as_times(times)
        acc = as_joint_values(a_start=a_start, a_end=a_end)
        a1, an = acc.values["a_start"], acc.values["a_end"]
        self.times = t
        self._acc_joints = None if acc.scalar else acc.n_dof
        proj = _Projection(t, a1 is not None, an is not None)
        if proj.overdetermined:
            raise ValueError(
                f"`times` has {t.size} nodes: too few for fixed end accelerations."
            )
        eye = np.eye(4)
        zero = np.zeros(4)
        # basis directions (q_start, q_end, v_start, v_end), end accelerations zero
        a1_basis, u = proj.solve(eye[0], eye[1], eye[2], eye[3],
                                 zero if a1 is not None else None,
                                 zero if an is not None else None)
        self._pos, self._vel, self._acc, self._jerk = self._node_matrices(
            proj, a1_basis, u, eye[0], eye[2])
        self._offset = None
        if a1 is not None or an is not None:
            zero_k = np.zeros(acc.n_dof)
            a1_off, u = proj.solve(zero_k, zero_k, zero_k, zero_k, a1, an)
            self._offset = self._node_matrices(proj, a1_off, u, zero_k, zero_k)
        # plan(): one matmul from the boundary data to all PPoly coefficients
        self._coef = np.concatenate(
            [self._jerk / 6.0, 0.5 * self._acc[:-1], self._vel[:-1], self._pos[:-1]], axis=0
        )  # (4(n-1), 4)
        if self._offset is not None:
            op, ov, oa, oj = self._offset
            self._coef_offset = np.stack([oj / 6.0, 0.5 * oa[:-1], ov[:-1], op[:-1]])
        self._coef_shape = (4, t.size - 1)
        self._coef_q = np.ascontiguousarray(self._coef[:, :2])
        # nodes(): one GEMM from (batch*n_dof, 4) to positions and accelerations
        self._nodes_mat_t = np.ascontiguousarray(
            np.concatenate([self._pos, self._acc], axis=0).T)  # (4, 2n)
        self._nodes_offset = None if self._offset is None else np.ascontiguousarray(
            np.concatenate([self._offset[0], self._offset[2]], axis=0).T)  # (n_dof, 2n)

    @staticmethod
    def _node_matrices(proj, a1, u, q1, v1):
        """Node positions, velocities, accelerations (n, k) and jerks (n-1, k)."""
        c, last = _integrate(proj.h, q1, v1, a1, u)
        pos, vel, acc = (np.vstack([c[3 - j], last[j][None]]) for j in range(3))
        acc[:-1] *= 2.0
        return pos, vel, acc, 6.0 * c[0]

    def _inputs(self, q_start, q_end, v_start, v_end):
        names = ("q_start", "q_end", "v_start", "v_end")
        arrays = [as_array(x, nm) for x, nm in zip((q_start, q_end, v_start, v_end), names,
                                                    strict=True)]
        for x, nm in zip(arrays, names, strict=True):
            if not np.all(np.isfinite(x)):
                raise ValueError(f"`{nm}` must contain only finite values.")
        try:
            shape = np.broadcast_shapes(*(x.shape for x in arrays))
        except ValueError:
            raise ValueError(
                "`q_start`, `q_end`, `v_start`, `v_end` have shapes "
                f"{[x.shape for x in arrays]} that do not broadcast (batch..., n_dof)."
            ) from None
        return arrays, shape

    def _fast_inputs(self, args):
        """``(x (4, k), scalar)`` when every argument is a float, an int or a finite 1-D
        float64 array of one length; ``(None, False)`` sends the caller to full
        validation."""
        k = None
        for a in args:
            ta = type(a)
            if ta is np.ndarray:
                if a.dtype != np.float64 or a.ndim != 1 or (k is not None and a.size != k):
                    return None, False
                k = a.size
            elif ta is not float and ta is not int:
                return None, False
        if k is None:
            if self._acc_joints is not None:
                return None, False
            x = np.array(args, dtype=float).reshape(4, 1)
            return (x, True) if math.isfinite(x.sum()) else (None, False)
        if k == 0 or (self._acc_joints is not None and k != self._acc_joints):
            return None, False
        x = np.empty((4, k))
        x[0], x[1], x[2], x[3] = args
        # a NaN or inf makes the sum non-finite; an overflowing finite sum only sends
        # the call down the slow path, which accepts it
        if not math.isfinite(x.sum()):
            return None, False
        return x, False

    def plan(self, q_start, q_end, v_start=0.0, v_end=0.0):
        """The jerk-optimal spline for one set of boundary data.

        Parameters are as for :func:`minimize_jerk` (scalars or per-joint arrays).
        Returns a :class:`ClampedCubicSpline`.
        """
        if (type(q_start) is np.ndarray and type(q_end) is np.ndarray
                and (type(v_start) is float or type(v_start) is int) and v_start == 0
                and (type(v_end) is float or type(v_end) is int) and v_end == 0
                and q_start.dtype == np.float64 and q_end.dtype == np.float64
                and q_start.ndim == 1 and q_start.shape == q_end.shape and q_start.size
                and (self._acc_joints is None or q_start.size == self._acc_joints)):
            # rest to rest, the common case: two of the four basis columns
            x = np.array((q_start, q_end))
            if math.isfinite(x.sum()):
                coef = self._coef_q.dot(x).reshape(self._coef_shape + (x.shape[1],))
                if self._offset is not None:
                    coef += self._coef_offset
                return ClampedCubicSpline.construct_fast(coef, self.times, True, 0)
        x, scalar = self._fast_inputs((q_start, q_end, v_start, v_end))
        if x is None:
            jd = as_joint_values(self._acc_joints, q_start=q_start, q_end=q_end,
                                 v_start=v_start, v_end=v_end)
            x = np.stack([jd.values[k] for k in ("q_start", "q_end", "v_start", "v_end")])
            scalar = jd.scalar
        coef = self._coef.dot(x).reshape(self._coef_shape + (x.shape[1],))
        if self._offset is not None:
            coef += self._coef_offset
        if scalar:
            coef = coef[..., 0]
        return ClampedCubicSpline.construct_fast(coef, self.times, True, 0)

    def nodes(self, q_start, q_end, v_start=0.0, v_end=0.0, *, out=None):
        """Optimal node positions and accelerations for a batch, without spline objects.

        Parameters
        ----------
        q_start, q_end, v_start, v_end : array_like, shape (..., n_dof)
            Boundary data; leading axes are batch axes, all broadcast together.
        out : ndarray, optional
            A buffer from :meth:`empty_nodes` for the batch's shape, reused from call
            to call: large batches then skip the allocation (and its page faults),
            which otherwise costs as much as the computation. The results are views
            of it and are overwritten by the next call that passes it. Without it
            the results are new, except that the planner reuses its own previous
            output of 32 to 256 MiB once the caller holds no view of it any more
            (it keeps that one array until its next call or its deletion).

        Returns
        -------
        positions, accelerations : ndarray, shape (..., n, n_dof)
            Node values of each optimal spline (scalar inputs give shape (n,)). They
            are views of one array laid out (..., n_dof, 2n), written in one pass.

        Notes
        -----
        Outputs of 32 MiB and more (from about 3,500 six-joint trajectories on 101
        nodes) are written by a small C kernel, compiled on first use with the system
        compiler and cached like the torque kernels, with streaming stores that
        bypass the caches, on all cores: 1.8-4x the rate of numpy's GEMM there (on
        the benchmark machine, idle or loaded), which is limited by reading every
        output line from memory before writing it. Smaller outputs, and every output
        without a C compiler or on a CPU without AVX2 and FMA, go through the GEMM;
        the two agree to rounding (2e-16 relative).
        """
        arrays, shape = self._inputs(q_start, q_end, v_start, v_end)
        n = self.times.size
        if self._acc_joints is not None and (not shape or shape[-1] != self._acc_joints):
            raise ValueError(
                f"the boundary data must have {self._acc_joints} joints on the last axis "
                "to match the planner's end accelerations."
            )
        x = np.empty(shape + (4,))
        for k, arr in enumerate(arrays):
            x[..., k] = arr
        if out is None:
            out = self._output(shape + (2 * n,))
        elif (type(out) is not np.ndarray or out.shape != shape + (2 * n,)
              or out.dtype != np.float64 or not out.flags.c_contiguous):
            raise ValueError(
                f"`out` must be a C-contiguous float64 array of shape {shape + (2 * n,)} "
                "(see `empty_nodes`)."
            )
        x2, out2 = x.reshape(-1, 4), out.reshape(-1, 2 * n)
        off = self._nodes_offset
        if not _streaming.affine_rows(x2, self._nodes_mat_t, off, out2):
            np.matmul(x2, self._nodes_mat_t, out=out2)
            if off is not None:
                out2.reshape(-1, off.shape[0], 2 * n)[...] += off
        pos, acc = out[..., :n], out[..., n:]
        if shape:
            pos, acc = pos.swapaxes(-1, -2), acc.swapaxes(-1, -2)
        return pos, acc

    def _output(self, full):
        """A new output array, or the previous call's once its caller holds no part of it.

        Fresh memory of a large batch costs a page fault per 4 KiB, as much as the
        computation; so the planner keeps its last output of 32 to 256 MiB
        (``_streaming.RECYCLE_MIN``, ``RECYCLE_MAX``) and reuses it when no view of
        it is alive any more (its reference count says so): a loop that consumes
        each batch before asking for the next then runs as fast as with ``out=``,
        and nothing a caller still holds is ever overwritten.
        """
        nbytes = 8 * math.prod(full)
        if not _streaming.RECYCLE_MIN <= nbytes <= _streaming.RECYCLE_MAX:
            return np.empty(full)
        spare = self.__dict__.pop("_spare", None)  # atomic: no two calls share it
        # any view of it alive adds a reference to the count of a bare local
        if spare is None or spare.shape != full or sys.getrefcount(spare) > _LOCAL_REFS:
            spare = np.empty(full)
        self._spare = spare
        return spare

    def __getstate__(self):
        state = self.__dict__.copy()
        state.pop("_spare", None)  # a scratch buffer, not part of the planner
        return state

    def empty_nodes(self, shape):
        """A reusable output buffer for :meth:`nodes` on boundary data of ``shape``
        (``(..., n_dof)``, the broadcast shape of the inputs)."""
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        return np.empty(shape + (2 * self.times.size,))


# ----------------------------------------------------------------------------------------
# the paper's route, eqs. (15)-(31)
# ----------------------------------------------------------------------------------------
def minimize_jerk_dense(times, q_start, q_end, v_start=0.0, v_end=0.0, *, literal=False):
    """The optimum of section 5 by the paper's own dense route, eqs. (23)-(31).

    Forms ``K^{-1}`` (eq. 23), ``G`` (26) and ``H`` (27) densely and solves
    ``G q* = -H^T`` (30)-(31), with ``B0*`` of eq. (21) as corrected in MATH.md.
    O(n^3) time and O(n^2) memory: a cross-check of :func:`minimize_jerk` and a
    benchmark baseline, not for large grids.

    With ``literal=True`` eqs. (26)-(31) are evaluated as printed (``G`` formed and
    solved); its condition number grows like n^6 and the optimum loses digits
    (about 1e-5 in positions at n = 200). The default uses ``E = D^T W D`` to write
    ``G = C^T C`` and solves eq. (30) as the least-squares problem it is the normal
    equation of: the same optimum with the square root of the condition number.

    Returns a :class:`ClampedCubicSpline` through the optimal nodes.

    Examples
    --------
    >>> import numpy as np
    >>> from jerkocp import minimize_jerk_dense
    >>> round(minimize_jerk_dense(np.linspace(0.0, 2.0, 101), 0.2, 0.8).jerk_cost, 10)
    1.3501125004
    """
    t = as_times(times)
    jd = as_joint_values(q_start=q_start, q_end=q_end, v_start=v_start, v_end=v_end)
    v = jd.values
    q1, qn, v1, vn = v["q_start"], v["q_end"], v["v_start"], v["v_end"]
    n = t.size
    h = np.diff(t)
    if n == 2:
        q = np.stack([q1, qn])
    else:
        K = _dense_K(h)  # eq. (8)
        E = _dense_E(h)  # eq. (13)
        Bfull = -E  # eq. (18)
        Bstar = Bfull[:, 1:-1]  # eq. (22)
        B0 = np.zeros((n, jd.n_dof))  # eq. (21), corrected
        B0[0] = -q1 / h[0] - v1
        B0[1] += q1 / h[0]
        B0[-2] += qn / h[-1]
        B0[-1] = -qn / h[-1] + vn
        Kinv = np.linalg.inv(K)  # eq. (23)
        A = Kinv @ Bstar
        A0 = Kinv @ B0
        if literal:
            G = A.T @ E @ A  # eq. (26)
            H = A0.T @ E @ A  # eq. (27)
            qstar = np.linalg.solve(G, -H.T)  # eq. (31)
        else:
            # E = D^T W D with D the difference matrix and W = diag(1/h): G = C^T C and
            # H^T = C^T C0, so eq. (30) is the normal equation of min |C q* + C0|,
            # solved by least squares with the square root of G's condition number.
            w = np.sqrt(1.0 / h)[:, None]
            C = w * np.diff(A, axis=0)
            C0 = w * np.diff(A0, axis=0)
            qstar = np.linalg.lstsq(C, -C0, rcond=None)[0]
        q = np.vstack([q1, qstar, qn])
    alpha = np.linalg.solve(_dense_K(h), rhs(h, q, v1, vn))
    if jd.scalar:
        q, alpha = q[:, 0], alpha[:, 0]
    return ClampedCubicSpline._from_nodes(t, q, alpha)


def _dense_K(h):
    ab = stiffness_banded(h)
    return np.diag(ab[1]) + np.diag(ab[0, 1:], 1) + np.diag(ab[0, 1:], -1)


def _dense_E(h):
    w = 1.0 / h
    diag = np.r_[w, 0.0] + np.r_[0.0, w]
    return np.diag(diag) - np.diag(w, 1) - np.diag(w, -1)


def jerk_cost_of_nodes(times, positions, v_start=0.0, v_end=0.0):
    """``J(q)`` of eq. (12) for node positions (the objective of eqs. 25 and 29)."""
    t = np.asarray(times, dtype=float)
    h = np.diff(t)
    alpha = solveh_banded(stiffness_banded(h), rhs(h, np.asarray(positions, float),
                                                  v_start, v_end), check_finite=False)
    return jerk_of_accelerations(h, alpha)
