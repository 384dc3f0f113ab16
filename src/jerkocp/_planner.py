"""Many jerk-optimal plans on one grid: the grid's work done once."""

from __future__ import annotations

import math
import operator

import numpy as np

from ._closed_form import _integrate, _Projection
from ._native import streaming as _streaming
from ._spline import ClampedCubicSpline
from ._validation import as_array, as_joint_values, as_times

__all__ = ["JerkPlanner"]


_BOUNDARY = ("q_start", "q_end", "v_start", "v_end")
_WHICH = {"a_start": "start", "a_end": "end"}
_F64 = np.dtype(np.float64)  # the native one; any other float64 takes the slow path


def _finite(x):
    """Whether the small array ``x`` may take a fast path: its sum in Python floats
    (a third of ``ndarray.sum``'s time at this size, and no floating-point warnings)
    is non-finite for any inf or NaN; a sum that overflows only sends the call down
    the slow path, which accepts it."""
    return math.isfinite(sum(x.ravel().tolist()))


class JerkPlanner:
    """Jerk-optimal plans on one grid, with everything that does not depend on the
    boundary data computed once.

    The optimum of :func:`minimize_jerk` is linear in ``(q_start, q_end, v_start,
    v_end, a_start, a_end)`` for a fixed grid (the accelerations only where they are
    fixed), so the planner stores the node values of the four to six basis solutions
    and each plan is a small matrix product.

    Parameters
    ----------
    times : array_like, shape (n,)
        Strictly increasing node times in seconds.
    a_start, a_end : float or array_like, shape (n_dof,), optional
        ``None`` (default) leaves that end acceleration free in every plan, the
        paper's case. A value constrains it in every plan and is the value used when
        a call of :meth:`plan` or :meth:`nodes` passes none; a call may pass its own
        (a moving start, as from the state a robot is in). Per-joint values fix the
        number of joints of every plan.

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

    A moving start: the start acceleration constrained, to a value given per plan.

    >>> moving = JerkPlanner(np.linspace(0.0, 2.0, 101), a_start=0.0)
    >>> s = moving.plan(0.2, 0.8, v_start=0.3, a_start=-1.0)
    >>> float(s(0.0, 1)), float(s(0.0, 2))
    (0.3, -1.0)
    """

    def __init__(self, times, a_start=None, a_end=None):
        t = as_times(times)
        acc = as_joint_values(a_start=a_start, a_end=a_end)
        self.times = t
        self._acc_joints = None if acc.scalar else acc.n_dof
        # the constrained end accelerations, in basis order, with their default values
        # (a float, or an (n_dof,) array), as plan() and nodes() fill them in
        self._defaults = {name: (float(v[0]) if acc.scalar else v)
                          for name, v in acc.values.items() if v is not None}
        self._default_args = tuple(self._defaults.values())
        self._names = _BOUNDARY + tuple(self._defaults)
        # a zero default adds nothing: calls that leave it so drop its column (the
        # last columns only, so that what is used is always a leading block)
        self._nonzero = tuple(bool(np.any(v != 0.0)) for v in self._default_args)
        self._fixed = slice(0 if a_start is not None else 1, 1 if a_end is None else 2)
        self._default_width = self._accelerations(None, None)[1]
        a1, an = acc.values["a_start"], acc.values["a_end"]
        proj = _Projection(t, a1 is not None, an is not None)
        if proj.overdetermined:
            raise ValueError(
                f"`times` has {t.size} nodes: too few for fixed end accelerations."
            )
        k = len(self._names)
        eye = np.eye(k)
        extra = iter(eye[4:])
        # basis directions q_start, q_end, v_start, v_end, then the fixed accelerations
        a1_basis, u = proj.solve(eye[0], eye[1], eye[2], eye[3],
                                 None if a1 is None else next(extra),
                                 None if an is None else next(extra))
        pos, vel, acc_, jerk = self._node_matrices(proj, a1_basis, u, eye[0], eye[2])
        # plan(): one matmul from the boundary data to all PPoly coefficients, (4(n-1),
        # k) in Fortran order so that its leading columns (the two q columns of a
        # plan at rest, the four to six of the others) are contiguous views of it
        self._coef = np.asfortranarray(np.concatenate(
            [jerk / 6.0, 0.5 * acc_[:-1], vel[:-1], pos[:-1]], axis=0))
        self._coef_shape = (4, t.size - 1)
        self._set_views()
        # plan() at rest with the default accelerations: the q columns plus, when a
        # default is not zero, its fixed contribution
        self._coef_offset = None
        if any(self._nonzero):
            xd = np.zeros((k, 1 if acc.scalar else acc.n_dof))
            for i, v in enumerate(self._default_args, start=4):
                xd[i] = v
            self._coef_offset = self._coef.dot(xd).reshape(self._coef_shape + (-1,))
        # nodes(): one GEMM (or the streaming kernel) from (batch*n_dof, k) to
        # positions and accelerations
        self._nodes_mat_t = np.ascontiguousarray(
            np.concatenate([pos, acc_], axis=0).T)  # (k, 2n); its leading rows are
        # the matrices of fewer columns, C-contiguous as the kernel wants them

    def _set_views(self):
        """The leading columns of ``_coef`` as views (rebuilt on unpickling, so that a
        pickle holds ``_coef`` once)."""
        self._coef_q = self._coef[:, :2]
        self._coef_cols = {j: self._coef[:, :j] for j in range(4, self._coef.shape[1] + 1)}

    def __getstate__(self):
        state = self.__dict__.copy()
        del state["_coef_q"], state["_coef_cols"]
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._set_views()

    @staticmethod
    def _node_matrices(proj, a1, u, q1, v1):
        """Node positions, velocities, accelerations (n, k) and jerks (n-1, k)."""
        c, last = _integrate(proj.h, q1, v1, a1, u)
        pos, vel, acc = (np.vstack([c[3 - j], last[j][None]]) for j in range(3))
        acc[:-1] *= 2.0
        return pos, vel, acc, 6.0 * c[0]

    def _accelerations(self, a_start, a_end):
        """This call's values of the constrained end accelerations, in basis order
        (``None`` where the call leaves the planner's default), and how many basis
        columns it needs: 4, plus the accelerations up to the last one that is given
        or has a nonzero default."""
        for name, value in (("a_start", a_start), ("a_end", a_end)):
            if value is not None and name not in self._defaults:
                raise ValueError(
                    f"`{name}` was given, but this planner leaves the {_WHICH[name]} "
                    f"acceleration free: build it with `JerkPlanner(times, {name}=0.0)` "
                    "to constrain it (the value given there is only the default)."
                )
        given = (a_start, a_end)[self._fixed]
        width = 4
        for i, g in enumerate(given):
            if g is not None or self._nonzero[i]:
                width = 5 + i
        return given, width

    def _inputs(self, values, names):
        arrays = [as_array(x, nm) for x, nm in zip(values, names, strict=True)]
        for x, nm in zip(arrays, names, strict=True):
            if not np.all(np.isfinite(x)):
                raise ValueError(f"`{nm}` must contain only finite values.")
        try:
            shape = np.broadcast_shapes(*(x.shape for x in arrays))
        except ValueError:
            raise ValueError(
                ", ".join(f"`{nm}`" for nm in names) + " have shapes "
                f"{[x.shape for x in arrays]} that do not broadcast (batch..., n_dof)."
            ) from None
        return arrays, shape

    def _fast_inputs(self, args):
        """``(x (k, n_dof), scalar)`` when every argument is a float, an int or a finite
        1-D float64 array of one length; ``(None, False)`` sends the caller to full
        validation."""
        k = None
        for a in args:
            ta = type(a)
            if ta is np.ndarray:
                if a.dtype is not _F64 or a.ndim != 1 or (k is not None and a.size != k):
                    return None, False
                k = a.size
            elif ta is not float and ta is not int:
                return None, False
        if k is None:
            if self._acc_joints is not None:
                return None, False
            x = np.array(args, dtype=float).reshape(-1, 1)
            return (x, True) if _finite(x) else (None, False)
        if k == 0 or (self._acc_joints is not None and k != self._acc_joints):
            return None, False
        x = np.empty((len(args), k))
        if len(args) == 4:  # unpacking: quicker than a loop
            x[0], x[1], x[2], x[3] = args
        elif len(args) == 5:
            x[0], x[1], x[2], x[3], x[4] = args
        else:
            x[0], x[1], x[2], x[3], x[4], x[5] = args
        if not _finite(x):
            return None, False
        return x, False

    def plan(self, q_start, q_end, v_start=0.0, v_end=0.0, a_start=None, a_end=None):
        """The jerk-optimal spline for one set of boundary data.

        Parameters
        ----------
        q_start, q_end, v_start, v_end : float or array_like, shape (n_dof,)
            As for :func:`minimize_jerk`.
        a_start, a_end : float or array_like, shape (n_dof,), optional
            This plan's end accelerations, for a planner built with that end
            constrained; ``None`` takes the planner's value. Passing one to a
            planner that leaves that end free raises ``ValueError``.

        Returns
        -------
        ClampedCubicSpline
            Equal to ``minimize_jerk(times, q_start, q_end, v_start, v_end,
            a_start, a_end)`` with the planner's accelerations filled in, to rounding.
        """
        if (a_start is None and a_end is None
                and type(q_start) is np.ndarray and type(q_end) is np.ndarray
                and (type(v_start) is float or type(v_start) is int) and v_start == 0
                and (type(v_end) is float or type(v_end) is int) and v_end == 0
                and q_start.dtype is _F64 and q_end.dtype is _F64
                and q_start.ndim == 1 and q_start.shape == q_end.shape and q_start.size
                and (self._acc_joints is None or q_start.size == self._acc_joints)):
            # rest to rest, the common case: two of the basis columns
            x = np.array((q_start, q_end))
            if _finite(x):
                coef = self._coef_q.dot(x).reshape(self._coef_shape + (x.shape[1],))
                if self._coef_offset is not None:
                    coef += self._coef_offset
                return ClampedCubicSpline.construct_fast(coef, self.times, False, 0)
        args = (q_start, q_end, v_start, v_end)
        if a_start is None and a_end is None:
            width = self._default_width
            if width > 4:
                args += self._default_args[:width - 4]
        else:
            given, width = self._accelerations(a_start, a_end)
            d = self._default_args
            if width > 4:
                args += (d[0] if given[0] is None else given[0],)
            if width > 5:
                args += (d[1] if given[1] is None else given[1],)
        x, scalar = self._fast_inputs(args)
        if x is None:
            names = self._names[:width]
            jd = as_joint_values(self._acc_joints, **dict(zip(names, args, strict=True)))
            x = np.stack([jd.values[k] for k in names])
            scalar = jd.scalar
        coef = self._coef_cols[width].dot(x).reshape(self._coef_shape + (x.shape[1],))
        if scalar:
            coef = coef[..., 0]
        return ClampedCubicSpline.construct_fast(coef, self.times, False, 0)

    def nodes(self, q_start, q_end, v_start=0.0, v_end=0.0, a_start=None, a_end=None, *,
              out=None):
        """Optimal node positions and accelerations for a batch, without spline objects.

        Parameters
        ----------
        q_start, q_end, v_start, v_end : array_like, shape (..., n_dof)
            Boundary data; leading axes are batch axes, all broadcast together.
        a_start, a_end : array_like, shape (..., n_dof), optional
            End accelerations per trajectory and joint, broadcast like the others, for
            a planner built with that end constrained; ``None`` takes the planner's
            value. Passing one to a planner that leaves that end free raises
            ``ValueError``.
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
        the two agree to rounding (2e-16 relative). Each fixed acceleration that a
        call passes, or whose default is not zero, is one more basis column (five or
        six instead of four), some 10-15 % more time each in the kernel; one with a
        zero default that the call leaves alone costs nothing.
        """
        given, width = self._accelerations(a_start, a_end)
        values = [q_start, q_end, v_start, v_end]
        names = list(_BOUNDARY)
        for name, g in zip(self._defaults, given, strict=True):
            if g is not None:
                values.append(g)
                names.append(name)
        arrays, shape = self._inputs(values, names)
        n = self.times.size
        if self._acc_joints is not None and (not shape or shape[-1] != self._acc_joints):
            raise ValueError(
                f"the boundary data must have {self._acc_joints} joints on the last axis "
                "to match the planner's end accelerations."
            )
        x = np.empty(shape + (width,))
        for i, arr in enumerate(arrays[:4]):
            x[..., i] = arr
        rest = iter(arrays[4:])
        for i, (g, d) in enumerate(zip(given[:width - 4], self._default_args, strict=False),
                                   start=4):
            x[..., i] = d if g is None else next(rest)
        if out is None:
            out = np.empty(shape + (2 * n,))
        elif (type(out) is not np.ndarray or out.shape != shape + (2 * n,)
              or out.dtype != np.float64 or not out.flags.c_contiguous):
            raise ValueError(
                f"`out` must be a C-contiguous float64 array of shape {shape + (2 * n,)} "
                "(see `empty_nodes`)."
            )
        x2, out2 = x.reshape(-1, width), out.reshape(-1, 2 * n)
        mat = self._nodes_mat_t[:width]
        if not _streaming.matmul_rows(x2, mat, out2):
            np.matmul(x2, mat, out=out2)
        pos, acc = out[..., :n], out[..., n:]
        if shape:
            pos, acc = pos.swapaxes(-1, -2), acc.swapaxes(-1, -2)
        return pos, acc

    def empty_nodes(self, shape):
        """A reusable output buffer for :meth:`nodes` on boundary data of ``shape``
        (``(..., n_dof)``, the broadcast shape of the inputs)."""
        try:
            shape = (operator.index(shape),) if np.ndim(shape) == 0 else \
                tuple(operator.index(k) for k in shape)
        except TypeError:
            raise TypeError(f"`shape` must be an int or a tuple of ints, got {shape!r}.") \
                from None
        if any(k < 0 for k in shape):
            raise ValueError(f"`shape` must not have negative entries, got {shape}.")
        full = shape + (2 * self.times.size,)
        try:
            return np.empty(full)
        except MemoryError:
            size = 8.0 * math.prod(full)
            raise MemoryError(f"`shape` {shape} needs {size / 2**30:.3g} GiB for the node "
                              "values of this grid.") from None
