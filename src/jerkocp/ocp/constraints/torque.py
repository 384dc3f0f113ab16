"""Joint-torque limits: ``|tau(t)| <= max_torque`` with ``tau`` from inverse dynamics."""

from __future__ import annotations

import numpy as np

from .base import Field, MagnitudeKind, Precheck, first_over, infeasible, magnitude_ratio, register

__all__ = ["TorqueLimit"]


@register
class TorqueLimit(MagnitudeKind):
    """Torque bounds. ``tau = M(q) q'' + C(q, q') q' + g(q)`` is nonlinear in time along
    the spline, so it is enforced at sample instants (the nodes and ``torque_samples``
    instants inside each interval, backed off by ``torque_margin``); the check then finds
    the true maximum of every ``|tau_j(t)|``: dense samples, each sampled local peak
    polished by a bounded 1-D maximisation to 1e-10 s, and the solve is repeated with
    the polished instants added until the true peaks meet the limit."""

    name = "torque"
    fields = (Field("max_torque", "magnitude"),)
    order = None
    symbol = "tau"
    plural = "efforts"
    unit = "N m"
    needs_robot = True
    rank = 10

    def precheck(self, ctx: Precheck):
        if ctx.dynamics is None:
            return
        for name, q, v, a in ctx.ends:
            if a is None:
                continue  # the end acceleration is free: no torque is known there
            tau = np.asarray(ctx.dynamics(q, v, a), dtype=float).ravel()
            j = first_over(tau, self.limit)
            if j is not None:
                end = "start" if name.endswith("start") else "end"
                raise infeasible(
                    f"`max_torque` {self.limit[j]:g} on joint index {j} is below the torque "
                    f"{abs(tau[j]):g} needed at the {end} (gravity load and the fixed end "
                    "acceleration).")

    def transcribe(self, tr):
        samples = tr.torque_samples
        q, v, a = tr.states_at(samples[0], samples[1])
        tr.add_block(self.name, "samples", tr.torque_expression(q, v, a), None,
                     samples=samples)

    def real_bounds(self, tag=None):
        b = self.limit * (1.0 - self.margin)
        return -b, b

    margin = 0.0

    def peaks(self, ev):
        if not ev.has_torque:
            return {}
        peak, _ = ev.torque_peaks(self.limit)
        return {self.name: (peak, self.limit, magnitude_ratio(peak, self.limit))}

