"""Many jerk-optimal plans on one grid: the grid's work done once."""

from __future__ import annotations

import math

import numpy as np

from ._closed_form import _integrate, _Projection
from ._native import streaming as _streaming
from ._spline import ClampedCubicSpline
from ._validation import as_array, as_joint_values, as_times

__all__ = ["JerkPlanner"]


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
            every call returns new memory.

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
            out = np.empty(shape + (2 * n,))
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

    def empty_nodes(self, shape):
        """A reusable output buffer for :meth:`nodes` on boundary data of ``shape``
        (``(..., n_dof)``, the broadcast shape of the inputs)."""
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        return np.empty(shape + (2 * self.times.size,))
