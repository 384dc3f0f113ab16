"""Jerk limits: ``|q'''(t)| <= max_jerk`` for all t."""

from __future__ import annotations

import numpy as np

from .base import Field, MagnitudeKind, magnitude_ratio, register

__all__ = ["JerkLimit"]


@register
class JerkLimit(MagnitudeKind):
    """Jerk bounds: the jerk is constant on each interval, one bound per interval."""

    name = "jerk"
    fields = (Field("max_jerk", "magnitude"),)
    order = 3
    rank = 3
    symbol = "j"
    plural = "jerks"
    unit = "rad/s^3"

    def transcribe(self, tr):
        tr.bound_jerk(self.name)

    def peaks(self, ev):
        peak = np.max(np.abs(ev.jerks()), axis=0)
        return {self.name: (peak, self.limit, magnitude_ratio(peak, self.limit))}
