"""Position limits: ``min_position <= q(t) <= max_position`` for all t."""

from __future__ import annotations

import numpy as np

from .base import Field, LimitKind, Precheck, infeasible, register, resolved

__all__ = ["PositionLimit"]


@register
class PositionLimit(LimitKind):
    """Bounds on the joint positions, held in continuous time.

    The nodes are bounded directly and each cubic's inner Bernstein coefficients
    ``q_k + h v_k / 3`` and ``q_{k+1} - h v_{k+1} / 3`` (on ``hull_splits`` pieces) by
    the convex-hull property; the check finds the true extrema at the interior roots of
    the velocity.
    """

    name = "position"
    fields = (Field("min_position", "lower"), Field("max_position", "upper"))
    order = 0
    rank = 0
    symbol = "q"
    plural = "positions"
    unit = "rad"

    def __init__(self, limits):
        super().__init__(limits)
        m = limits.n_dof or 1
        self.lo = resolved(self.values["min_position"], m, -np.inf)
        self.hi = resolved(self.values["max_position"], m, np.inf)

    @classmethod
    def unlimited(cls, m):
        obj = cls.__new__(cls)
        obj.values = {"min_position": None, "max_position": None}
        obj.lo, obj.hi = np.full(m, -np.inf), np.full(m, np.inf)
        return obj

    keys = ("min_position", "max_position")

    def real_bounds(self, tag=None):
        return self.lo, self.hi

    def precheck(self, ctx: Precheck):
        for name, q in ctx.points:
            bad = np.flatnonzero((q < self.lo) | (q > self.hi))
            if bad.size:
                j = int(bad[0])
                raise infeasible(
                    f"`{name}` lies outside the position limits (joint index {j}: "
                    f"{q[j]:g} not in [{self.lo[j]:g}, {self.hi[j]:g}]).")

    def transcribe(self, tr):
        tr.bound_nodes(self.name, "q", 0)
        tr.bound_hull(self.name, 0)

    def _outside(self, q, rtol):
        """Where positions ``q`` (K, m) lie beyond the limits by more than ``rtol`` of
        the range (``rtol`` < 0: within ``-rtol`` of the range from a limit)."""
        span = np.where(np.isfinite(self.hi - self.lo), self.hi - self.lo, 1.0)
        with np.errstate(invalid="ignore"):
            return (q < self.lo - rtol * span) | (q > self.hi + rtol * span)

    def violating_intervals(self, ev, rtol):
        """Intervals whose position leaves the limits between their nodes."""
        bad = self._outside(ev.interior_extrema_position(), rtol)  # two roots each
        ni = bad.shape[0] // 2
        return np.flatnonzero((bad[:ni] | bad[ni:]).any(axis=1))

    def violating_nodes(self, ev, rtol):
        """Nodes whose position leaves the limits (see :meth:`_outside`), for the
        positions that are not variables (bounded by rows, lazily)."""
        return np.flatnonzero(self._outside(ev.node_values(0), rtol).any(axis=1))

    def _hull_scale(self):
        """Per joint, what the hull tests measure positions in: the range, or with a
        one-sided limit the bound's size (at least 1)."""
        span = np.where(np.isfinite(self.hi - self.lo), self.hi - self.lo,
                        np.maximum(np.maximum(np.abs(self.lo), np.abs(self.hi)), 1.0))
        return np.where(np.isfinite(span), span, 1.0)

    def conservative_intervals(self, ev, splits, gap):
        """Intervals whose hull on ``splits`` pieces reaches a limit (within 1e-6 of
        the range) while the true extremum on that side stays more than ``gap`` of the
        range inside it (see :meth:`VelocityLimit.conservative_intervals`)."""
        pts = ev.hull_control_points(0, splits)
        nodes = ev.node_values(0)
        ends = np.stack([nodes[:-1], nodes[1:]], axis=-1)
        inner = ev.interior_extrema_position()
        ni = inner.shape[0] // 2
        true = np.concatenate([ends, inner[:ni, :, None], inner[ni:, :, None]], axis=-1)
        span = self._hull_scale()
        with np.errstate(invalid="ignore"):
            top = ((pts.max(axis=-1) >= self.hi - 1e-6 * span)
                   & (np.nanmax(true, axis=-1) < self.hi - gap * span))
            low = ((pts.min(axis=-1) <= self.lo + 1e-6 * span)
                   & (np.nanmin(true, axis=-1) > self.lo + gap * span))
        return np.flatnonzero((top | low).any(axis=1))

    def hull_bound_intervals(self, ev, splits):
        """Intervals where a hull coefficient inside the interval (not a node value)
        reaches a limit (within 1e-6 of the range) on ``splits`` pieces (see
        :meth:`VelocityLimit.hull_bound_intervals`)."""
        pts = ev.hull_control_points(0, splits)[..., 2:]  # the inner ones
        span = self._hull_scale()
        with np.errstate(invalid="ignore"):
            held = ((pts.max(axis=-1) >= self.hi - 1e-6 * span)
                    | (pts.min(axis=-1) <= self.lo + 1e-6 * span))
        return np.flatnonzero(held.any(axis=1))

    def peaks(self, ev):
        q_all = np.concatenate([ev.node_values(0), ev.interior_extrema_position()], axis=0)
        lo_peak = np.nanmin(q_all, axis=0)
        hi_peak = np.nanmax(q_all, axis=0)
        span = self.hi - self.lo
        out = {}
        for key, peak, bound, over in (("min_position", lo_peak, self.lo, self.lo - lo_peak),
                                       ("max_position", hi_peak, self.hi, hi_peak - self.hi)):
            finite = np.isfinite(bound)
            if not np.any(finite):
                out[key] = (peak, bound, None)
                continue
            # the overshoot relative to the range (or to the bound's size when one-sided)
            scale = np.where(np.isfinite(span), span, np.maximum(np.abs(bound), 1.0))
            out[key] = (peak, bound, float(1.0 + np.max(over[finite] / scale[finite])))
        return out

