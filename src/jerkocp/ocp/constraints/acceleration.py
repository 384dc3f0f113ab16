"""Acceleration limits: ``|q''(t)| <= max_acceleration`` for all t."""

from __future__ import annotations

import numpy as np

from .base import Field, MagnitudeKind, Precheck, first_over, infeasible, magnitude_ratio, register

__all__ = ["AccelerationLimit"]


@register
class AccelerationLimit(MagnitudeKind):
    """Acceleration bounds: the acceleration is linear on each interval, so bounding the
    node values bounds it exactly for all t."""

    name = "acceleration"
    fields = (Field("max_acceleration", "magnitude"),)
    order = 2
    rank = 2
    symbol = "a"
    plural = "accelerations"
    unit = "rad/s^2"

    def precheck(self, ctx: Precheck):
        for name, _, _, a in ctx.ends:
            if a is None:
                continue
            j = first_over(a, self.limit)
            if j is not None:
                key = name.replace("v_", "a_")
                raise infeasible(f"`{key}` exceeds `max_acceleration` on joint index {j} "
                                  f"(|{a[j]:g}| > {self.limit[j]:g}).")

    def transcribe(self, tr):
        tr.bound_nodes(self.name, "a", 2)

    def peaks(self, ev):
        peak = np.max(np.abs(ev.node_values(2)), axis=0)
        return {self.name: (peak, self.limit, magnitude_ratio(peak, self.limit))}

