"""The ``jerkocp`` command."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["main", "CommandError"]


class CommandError(Exception):
    """A user-facing failure: printed as one line on stderr, exit status 2."""


def _error(msg):
    return CommandError(msg)


def _cmd_figures(args) -> int:
    from .paper import write_figures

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


def _cmd_table1(args) -> int:
    from .paper import format_table1, table1

    tab = table1()
    if args.json:
        print(json.dumps(tab, indent=2))
    else:
        print(format_table1(tab, args.digits))
    return 0


def _cmd_demo(args) -> int:
    from .paper.demo import run_demo

    return run_demo(args.out)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jerkocp",
        description="Jerk-optimal robot joint motion planning (Lupu & Negroiu).",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"jerkocp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("table1", help="compute the paper's Table 1")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--digits", type=int, default=4, help="decimals in the text table")
    p.set_defaults(func=_cmd_table1)

    p = sub.add_parser("demo", help="Table 1, the paper's motion, and a limited robot plan")
    p.add_argument("--out", default="demo-output", help="folder for plots and CSV files")
    p.set_defaults(func=_cmd_demo)

    add_commands(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CommandError as exc:
        print(f"jerkocp {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
