"""The ``plan`` and ``figures`` sub-commands, registered by :mod:`jerkocp.cli`."""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["add_commands", "write_figures", "CommandError"]


class CommandError(Exception):
    """A user-facing failure: printed as one line on stderr, exit status 2."""


def _error(msg):
    return CommandError(msg)


def write_figures(out) -> list:
    """Write Fig. 2 and Fig. 3 of the paper as PNG and SVG under ``out``."""
    from . import paper, plotting

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = plotting.save(plotting.plot_fig2(paper.fig2_data()), out / "fig2")
    paths += plotting.save(plotting.plot_fig3(paper.fig3_data()), out / "fig3")
    return paths


def _cmd_figures(args) -> int:
    for p in write_figures(args.out):
        print(p)
    return 0


def _cmd_plan(args) -> int:
    from . import io
    from .exceptions import JerkOCPError

    out = Path(args.out)
    fmt = out.suffix.lower()
    if fmt not in (".csv", ".json"):
        raise _error(f"--out must end in .csv or .json, not {fmt or 'nothing'!r}")
    if not (args.rate > 0):
        raise _error("--rate must be positive")
    if args.plot is not None and Path(args.plot).suffix.lower() not in (".png", ".svg", ".pdf"):
        raise _error("--plot must end in .png, .svg or .pdf")
    try:
        kwargs, solver = io.load_problem(args.problem)
        traj, sol = io.solve_problem(kwargs, solver)
    except io.ProblemError as exc:
        raise _error(f"{args.problem}: {exc}") from None
    except JerkOCPError as exc:
        raise _error(f"{args.problem}: no plan: {exc}") from None
    except (ValueError, TypeError) as exc:
        raise _error(f"{args.problem}: {exc}") from None
    names = None
    robot = kwargs.get("robot")
    if robot is not None:
        names = [robot.names[i] for i in range(1, robot.njoints)]
    if fmt == ".csv":
        io.to_csv(traj, out, args.rate)
    else:
        extra = {"jerk_cost": _listify(traj.jerk_cost)}
        if sol is not None:
            extra.update(status=sol.status, solve_time=sol.solve_time,
                         iterations=sol.iterations)
        io.to_json(traj, out, args.rate, names, extra)
    if args.plot is not None:
        from . import plotting

        fig = plotting.plot_trajectory(traj, kwargs.get("limits"), robot, joint_names=names)
        fig.savefig(args.plot, dpi=110)
    jc = _listify(traj.jerk_cost)
    print(f"planned {traj.x.size} nodes over {traj.duration:g} s; jerk integral {jc}; "
          f"wrote {out}" + (f" and {args.plot}" if args.plot else ""), file=sys.stderr)
    return 0


def _listify(x):
    import numpy as np

    return float(x) if np.ndim(x) == 0 else [float(v) for v in x]


def add_commands(sub) -> None:
    """Register ``plan`` and ``figures``."""
    p = sub.add_parser("plan", help="plan from a problem file (JSON or YAML)")
    p.add_argument("problem", help="problem file, .json or .yaml")
    p.add_argument("--out", required=True, help="output file, .csv or .json")
    p.add_argument("--rate", type=float, default=100.0, help="samples per second (100)")
    p.add_argument("--plot", default=None, help="also write a plot (.png, .svg, .pdf)")
    p.set_defaults(func=_cmd_plan)
    p = sub.add_parser("figures", help="write the paper's Fig. 2 and Fig. 3")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_cmd_figures)
