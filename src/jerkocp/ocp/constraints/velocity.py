"""Velocity limits: ``|q'(t)| <= max_velocity`` for all t."""

from __future__ import annotations

import numpy as np

from .base import Field, MagnitudeKind, Precheck, first_over, infeasible, magnitude_ratio, register

__all__ = ["VelocityLimit"]


@register
class VelocityLimit(MagnitudeKind):
    """Velocity bounds held in continuous time.

    The velocity is a quadratic on each interval: its node values are bounded directly
    and its middle Bernstein coefficient ``v_k + h a_k / 2`` (on ``hull_splits``
    pieces) by the convex-hull property, conservative by at most ``|jerk| h^2 / 8``
    per piece. The check takes the exact extremum where the acceleration crosses zero.
    """

    name = "velocity"
    fields = (Field("max_velocity", "magnitude"),)
    order = 1
    rank = 1
    symbol = "v"
    plural = "velocities"
    unit = "rad/s"

    def precheck(self, ctx: Precheck):
        for name, _, v, _ in ctx.ends:
            j = first_over(v, self.limit)
            if j is not None:
                raise infeasible(f"`{name}` exceeds `max_velocity` on joint index {j} "
                                  f"(|{v[j]:g}| > {self.limit[j]:g}).")
        timed = ctx.timed or []
        for (t0, n0, q0), (t1, n1, q1) in zip(timed[:-1], timed[1:], strict=True):
            need = np.abs(q1 - q0) / (t1 - t0)
            j = first_over(need, self.limit)
            if j is not None:
                where = ("" if (n0, n1) == ("q_start", "q_end")
                         else f" between `{n0}` and `{n1}`")
                raise infeasible(
                    f"`max_velocity` {self.limit[j]:g} on joint index {j} is below the "
                    f"average speed {need[j]:g} the motion needs{where} in {t1 - t0:g} s.")

    def transcribe(self, tr):
        tr.bound_nodes(self.name, "v", 1)
        tr.bound_hull(self.name, 1)

    def violating_intervals(self, ev, rtol):
        """Intervals whose velocity exceeds the limit between their nodes."""
        v = np.abs(ev.interior_extrema_velocity())
        with np.errstate(invalid="ignore"):
            bad = np.nan_to_num(v) > self.limit * (1 + rtol)
        return np.flatnonzero(bad.any(axis=1))

    def hull_ratio(self, ev, splits):
        """Per joint, the largest hull coefficient on ``splits`` pieces per interval
        over the limit (the hull rows hold where it is at most 1)."""
        hull = np.abs(ev.hull_control_points(1, splits)).max(axis=(0, 2))
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.nan_to_num(hull / self.limit, nan=0.0)

    def conservative_intervals(self, ev, splits, gap):
        """Intervals whose hull on ``splits`` pieces is at the limit (within 1e-6 of
        it) while the true peak stays more than ``gap`` (relative) below it: there the
        hull, not the limit, holds the motion back."""
        hull = np.abs(ev.hull_control_points(1, splits)).max(axis=-1)
        nodes = np.abs(ev.node_values(1))
        true = np.fmax(np.maximum(nodes[:-1], nodes[1:]),
                       np.abs(ev.interior_extrema_velocity()))
        with np.errstate(invalid="ignore"):
            held = (hull >= self.limit * (1 - 1e-6)) & (true < self.limit * (1 - gap))
        return np.flatnonzero(held.any(axis=1))

    def hull_bound_intervals(self, ev, splits):
        """Intervals where a hull coefficient inside the interval (not a node value) is
        at the limit (within 1e-6 of it) on ``splits`` pieces: there the hull, which is
        conservative, may be what holds the motion back, even where the curve touches
        the limit too (a plateau at the limit is what the hull allows, not always what
        the limit needs)."""
        pts = np.abs(ev.hull_control_points(1, splits))[..., 2:]  # the inner ones
        with np.errstate(invalid="ignore"):
            held = pts.max(axis=-1) >= self.limit * (1 - 1e-6)
        return np.flatnonzero(held.any(axis=1))

    def peaks(self, ev):
        v = np.concatenate([ev.node_values(1), ev.interior_extrema_velocity()], axis=0)
        peak = np.nanmax(np.abs(v), axis=0)
        return {self.name: (peak, self.limit, magnitude_ratio(peak, self.limit))}

