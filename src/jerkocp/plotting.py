"""Plots of trajectories and of the paper's figures (matplotlib is imported here only)."""

from __future__ import annotations

import numpy as np

__all__ = ["plot_trajectory", "plot_fig2", "plot_fig3", "save"]

_QUANT = [("position", "rad", 0), ("velocity", "rad/s", 1), ("acceleration", "rad/s$^2$", 2),
          ("jerk", "rad/s$^3$", 3)]


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "svg", "pdf", "ps", "cairo") and \
            not _has_display():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _has_display():
    import os

    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def plot_trajectory(traj, limits=None, robot=None, samples_per_interval=20, joint_names=None):
    """Per-joint panels of position, velocity, acceleration, jerk (and torque).

    Parameters
    ----------
    traj : ClampedCubicSpline
    limits : Limits, optional
        Drawn as shaded bands beyond each bound.
    robot : pinocchio.Model or casadi.Function, optional
        Adds a torque row (inverse dynamics along the trajectory).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from .ocp.constraints import registered

    plt = _plt()
    x = traj.x
    t = np.unique(np.r_[np.linspace(x[0], x[-1], samples_per_interval * (x.size - 1) + 1), x])
    m = traj.n_dof
    lim = limits.resolve(m) if limits is not None else None
    rows = []  # (label, unit, values (N, m), (lower, upper) per joint or None)
    for kind in registered():  # one row per limit kind, with the kind's label and bounds
        if kind.order is not None:
            vals = traj(t, kind.order)
        elif kind.needs_robot and robot is not None:
            from .dynamics import torques

            vals = torques(robot, traj, t)
        else:
            continue
        vals = vals[:, None] if vals.ndim == 1 else vals
        active = None if lim is None else kind.from_limits(lim)
        bounds = None if active is None else active.real_bounds()
        unit = kind.unit.replace("^2", "$^2$").replace("^3", "$^3$")
        rows.append((kind.name, unit, vals, bounds))
    fig, axes = plt.subplots(len(rows), m, sharex=True, squeeze=False,
                             figsize=(3.2 * m + 1.0, 2.0 * len(rows) + 0.8))
    names = joint_names or [f"joint {j + 1}" for j in range(m)]
    for r, (name, unit, vals, bounds) in enumerate(rows):
        for j in range(m):
            ax = axes[r, j]
            ax.plot(t, vals[:, j], lw=1.2, color="C0")
            if bounds is not None:
                lo, hi = (None if not np.isfinite(b[j]) else float(b[j]) for b in bounds)
                span = np.ptp(vals[:, j]) or 1.0
                top = max(vals[:, j].max(), hi if hi is not None else -np.inf) + 0.1 * span
                bot = min(vals[:, j].min(), lo if lo is not None else np.inf) - 0.1 * span
                if hi is not None:
                    ax.axhspan(hi, top, color="C3", alpha=0.15, lw=0)
                    ax.axhline(hi, color="C3", lw=0.8, ls="--")
                if lo is not None:
                    ax.axhspan(bot, lo, color="C3", alpha=0.15, lw=0)
                    ax.axhline(lo, color="C3", lw=0.8, ls="--")
                ax.set_ylim(bot, top)
            if r == 0:
                ax.set_title(names[j])
            if j == 0:
                ax.set_ylabel(f"{name} [{unit}]")
            if r == len(rows) - 1:
                ax.set_xlabel("time [s]")
            ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


_STYLE = {  # the paper's colours (Fig. 2)
    "Trigonometric variation": "red",
    "Cubic polynomial variation": "cyan",
    "MATLAB spline curve": "green",
    "Gasparetto and Zanotto spline": "darkblue",
    "Original optimization": "blue",
    "MATLAB optimization": "black",
    "Variational optimization": "magenta",
}


def plot_fig2(data):
    """Fig. 2: position, velocity, acceleration and jerk of every motion of section 7.

    ``data`` is :func:`jerkocp.paper.fig2_data`'s result."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    for (name, unit, nu), ax in zip(_QUANT, axes.ravel(), strict=True):
        for method, series in data["methods"].items():
            ls = "--" if method == "Variational optimization" else "-"
            ax.plot(series["t"], series["qvaj"[nu]], ls, color=_STYLE.get(method), lw=1.0,
                    label=method)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Fig. 2: the motions of section 7 (h = {data['h']:g} s, "
                 f"sampled every {data['dt']:g} s)")
    fig.tight_layout()
    return fig


def plot_fig3(data):
    """Fig. 3: the jerk integral against the sampling step, every method (log axis)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5.5))
    steps = np.asarray(data["steps"])
    for method, values in data["values"].items():
        ls = "--" if method == "Variational optimization" else "-o"
        ax.plot(steps, values, ls, color=_STYLE.get(method), ms=3, lw=1.0, label=method)
    ax.set_xscale("log")
    ax.set_xlabel("sampling step h [s]")
    ax.set_ylabel("global jerk J [rad$^2$/s$^5$]")
    ax.set_title("Fig. 3: global jerk against the sampling step")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def save(fig, path, svg=True):
    """Save a figure as PNG (and SVG beside it); returns the paths written."""
    from pathlib import Path

    path = Path(path)
    out = [path.with_suffix(".png")]
    fig.savefig(out[0], dpi=120)
    if svg:
        out.append(path.with_suffix(".svg"))
        fig.savefig(out[1])
    import matplotlib.pyplot as plt

    plt.close(fig)
    return out
