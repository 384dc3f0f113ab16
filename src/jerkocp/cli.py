"""The ``jerkocp`` command.

A bad command line, problem file or option, and a plan the solver cannot make, exit
with status 2 after one line on stderr, ``jerkocp COMMAND: error: ...``, naming the
option or field in backticks; ``jerkocp plan`` then writes no output at all (every
output goes to a temporary first and is moved into place only when all succeeded).
``jerkocp plan A B ... --out-dir DIR`` plans many files (:mod:`jerkocp._plan_many`).
The library's INFO lines (a robot's dynamics kernels being compiled on first use) go to
stderr too, as ``jerkocp COMMAND: ...``; a bad command line, file or robot fails before
anything is compiled.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import re
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

__all__ = ["main", "build_parser", "CommandError"]

_OUT_SUFFIXES = (".csv", ".json")
_PLOT_SUFFIXES = (".png", ".svg", ".pdf")
_WALL_TIME = "Maximum_WallTime_Exceeded"


class CommandError(Exception):
    """A user-facing failure: printed as one line on stderr, exit status 2."""


class _UsageError(CommandError):
    def __init__(self, prog, message):
        super().__init__(message)
        self.prog = prog


def _backticks(message):
    """argparse's messages with the options and arguments in backticks."""
    m = re.match(r"^argument (\S+?)(?:/\S+)?: (.*)$", message)
    if m:
        return f"`{m.group(1)}`: {m.group(2)}"
    m = re.match(r"^the following arguments are required: (.*)$", message)
    if m:
        return "missing " + ", ".join(f"`{a.strip()}`" for a in m.group(1).split(","))
    m = re.match(r"^unrecognized arguments: (.*)$", message)
    if m:
        return "unrecognized arguments: " + " ".join(f"`{a}`" for a in m.group(1).split())
    return message


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (no usage block), raised to
    :func:`main` instead of exiting."""

    def error(self, message):
        raise _UsageError(self.prog, f"{_backticks(message)} (see `{self.prog} --help`)")


# --- jerkocp plan --------------------------------------------------------------------

@dataclass(frozen=True)
class PlanOptions:
    out: Path
    fmt: str
    rate: float
    plot: Path | None
    max_time: float | None


def positive(text, option, what):
    try:
        val = float(text)
    except ValueError:
        raise CommandError(f"`{option}` must be a number of {what}, got {text!r}") from None
    if not (math.isfinite(val) and val > 0):
        raise CommandError(f"`{option}` must be a positive finite number of {what}, "
                           f"got {text!r}")
    return val


def _suffix(path, option, allowed):
    suffix = Path(path).suffix.lower()
    if not path or suffix not in allowed:
        names = ", ".join(allowed[:-1]) + f" or {allowed[-1]}"
        raise CommandError(f"`{option}` must end in {names}, not {suffix or 'nothing'!r}")
    return suffix


def _plan_options(args):
    fmt = _suffix(args.out, "--out", _OUT_SUFFIXES)
    rate = positive(args.rate, "--rate", "samples per second")
    plot = None
    if args.plot is not None:
        _suffix(args.plot, "--plot", _PLOT_SUFFIXES)
        plot = Path(args.plot)
    max_time = None if args.max_time is None else positive(args.max_time, "--max-time",
                                                             "seconds")
    return PlanOptions(Path(args.out), fmt, rate, plot, max_time)


@contextlib.contextmanager
def quiet_native(enabled=True):
    """Silence what the libraries print while a problem is read and solved (urdfdom's
    parse errors on file descriptor 2, Ipopt's option complaints through CasADi on
    Python's ``sys.stdout``): the one line on stderr is ours."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink), \
            contextlib.redirect_stderr(sink):
        try:
            saved = [os.dup(1), os.dup(2)]
        except OSError:  # no real file descriptors
            yield
            return
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            yield
        finally:
            for fd, copy in zip((1, 2), saved, strict=True):
                os.dup2(copy, fd)
                os.close(copy)
            os.close(devnull)


def read_problem(path):
    from . import io

    try:
        with quiet_native():
            return io.read_problem(path)
    except io.ProblemError as exc:
        raise CommandError(f"{path}: {exc}") from None


def solver_options(pf, opts):
    """The file's ``solver_options`` with ``--max-time`` as Ipopt's ``max_wall_time``
    (the command line wins over the file)."""
    options = dict(pf.solver_options)
    if opts.max_time is None or not pf.needs_nlp:
        return options  # the closed form runs no solver: nothing to cap
    if pf.solver.lower() != "ipopt":
        raise CommandError(f"`--max-time` needs the solver ipopt; {pf.path} asks for "
                           f"`solver` {pf.solver!r}")
    options["max_wall_time"] = opts.max_time
    return options


def check_memory(pf, opts):
    """Refuse, before solving, samples or plot points beyond the memory budget."""
    from . import _budget, io
    from .problem_file import waypoint_nodes

    m, robot = pf.n_dof, pf.kwargs.get("robot")
    times = pf.kwargs.get("times")  # None: a path through waypoints, timed by the solver
    if times is None:
        n_nodes = waypoint_nodes(pf.kwargs)
    else:
        n_nodes = times.size
    try:
        if times is not None and pf.kwargs.get("time_weight") is None:
            # else the duration is the solver's: checked when it is known (write_outputs)
            io.check_samples(times[-1] - times[0], opts.rate,
                             1 + (5 if robot is not None else 4) * m, opts.fmt[1:],
                             "--rate")
        if opts.plot is not None:
            panels = (5 if robot is not None else 4) * m
            points = (20 * (n_nodes - 1) + 1) * panels
            _budget.check(points, 1, "plot point",
                          f"`--plot` of {n_nodes} nodes in {panels} panels draws "
                          f"{points} points")
    except ValueError as exc:
        raise CommandError(str(exc)) from None


def _solve(pf, options, opts):
    from . import io
    from .exceptions import JerkOCPError

    try:
        with quiet_native(not options.get("verbose")):
            return io.solve_problem(pf.kwargs, pf.solver, options)
    except JerkOCPError as exc:
        status = getattr(exc, "status", None)
        text = str(exc)
        if status and status not in text:
            text += f" (solver status: {status})"
        within = ""
        if status == _WALL_TIME and opts.max_time is not None:
            within = f" within `--max-time` {opts.max_time:g} s"
        raise CommandError(f"{pf.path}: no plan{within}: {text}") from None
    except (ValueError, TypeError) as exc:
        field = "field `solver_options`: " if options and "option" in str(exc) else ""
        raise CommandError(f"{pf.path}: {field}{exc}") from None


def write_outputs(pf, traj, sol, tmp, opts):
    from . import io

    src = sol if sol is not None else traj
    n_values = 1 + (5 if pf.kwargs.get("robot") is not None else 4) * pf.n_dof
    try:  # a free duration is known only now
        io.check_samples(traj.x[-1] - traj.x[0], opts.rate, n_values, opts.fmt[1:],
                         "--rate")
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    with open(tmp["--out"], "w", newline="", encoding="utf-8") as f:
        if opts.fmt == ".csv":
            io.to_csv(src, f, opts.rate, pf.joint_names)
        else:
            io.to_json(src, f, opts.rate, pf.joint_names)
    if opts.plot is not None:
        from . import plotting

        fig = plotting.plot_trajectory(traj, pf.kwargs.get("limits"), pf.kwargs.get("robot"),
                                       joint_names=pf.joint_names)
        try:
            fig.savefig(tmp["--plot"], format=opts.plot.suffix[1:].lower(), dpi=110)
        finally:
            import matplotlib.pyplot as plt

            plt.close(fig)


def _cmd_plan(args) -> int:
    from ._atomic import OutputSet

    if args.out_dir is not None:
        from ._plan_many import run

        return run(args)
    if args.out is None:
        raise CommandError("missing `--out` (one problem) or `--out-dir` (any number)")
    if len(args.problem) > 1:
        raise CommandError(f"`--out` takes one problem, got {len(args.problem)}: give "
                           "`--out-dir` for many")
    for option in ("format", "workers", "scheduler", "tls_ca_file", "tls_cert", "tls_key"):
        if getattr(args, option) is not None:
            raise CommandError(f"`--{option.replace('_', '-')}` needs `--out-dir`")
    args.problem = args.problem[0]
    opts = _plan_options(args)
    pf = read_problem(args.problem)
    options = solver_options(pf, opts)
    check_memory(pf, opts)
    outputs = OutputSet({"--out": opts.out, "--plot": opts.plot})
    try:
        with outputs as tmp:
            traj, sol = _solve(pf, options, opts)
            write_outputs(pf, traj, sol, tmp, opts)
    except OSError as exc:
        label = outputs.failed or "--out"
        target = exc.filename if exc.filename is not None else outputs.targets[label]
        raise CommandError(f"`{label}`: cannot write {target}: "
                           f"{exc.strerror or exc}") from None
    jc = _listify(traj.jerk_cost)
    wrote = f"{opts.out}" + (f" and {opts.plot}" if opts.plot is not None else "")
    print(f"planned {traj.x.size} nodes over {traj.duration:g} s; jerk integral {jc}; "
          f"wrote {wrote}", file=sys.stderr)
    return 0


def _listify(x):
    import numpy as np

    return float(x) if np.ndim(x) == 0 else [float(v) for v in x]


# --- the other commands --------------------------------------------------------------

def _cmd_figures(args) -> int:
    from .paper import write_figures

    try:
        paths = write_figures(args.out)
    except OSError as exc:
        raise CommandError(f"`--out`: cannot write {exc.filename or args.out}: "
                           f"{exc.strerror or exc}") from None
    for p in paths:
        print(p)
    return 0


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


# --- jerkocp compile -----------------------------------------------------------------

def _compile_targets(names):
    """``(label, model)`` of every robot named, all loaded before anything is compiled
    (so a misspelt name fails at once, with one line naming it)."""
    from . import robots

    out = []
    for name in names:
        try:
            with quiet_native():
                out.append((name, robots.load(name)))
        except (ValueError, FileNotFoundError) as exc:
            raise CommandError(str(exc)) from None
    return out


def _cmd_compile(args) -> int:
    from ._native import compile as native
    from ._native import rnea_kernels
    from .dynamics import inverse_dynamics

    targets = _compile_targets(args.robot)
    folder = None
    if args.cache_dir is not None:
        folder = Path(args.cache_dir)
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CommandError(f"`--cache-dir`: cannot make {folder}: "
                               f"{exc.strerror or exc}") from None
    if native.compiler() is None:
        raise CommandError("no C compiler found (install gcc or set CC); without one, "
                           "torque limits take the plain route")
    for label, model in targets:
        t0 = time.perf_counter()
        lib, compiled = rnea_kernels.build(inverse_dynamics(model), label, folder)
        if lib is None:
            raise CommandError(f"{label}: the dynamics kernels could not be compiled in "
                               f"{folder or native.cache_dir()} (compiler "
                               f"{native.compiler()})")
        took = f"{time.perf_counter() - t0:.1f} s"
        what = f"compiled in {took}" if compiled else f"already compiled ({took})"
        print(f"{label} ({model.nv} joints): {what}, cache {lib.parent}")
    return 0


def add_commands(sub) -> None:
    """Register ``plan`` and ``figures``."""
    p = sub.add_parser("plan", help="plan from a problem file (JSON or YAML)",
                       description="Plan from a problem file; write samples as CSV or "
                                   "JSON (and a plot). Errors: one line, exit status 2, "
                                   "nothing written.")
    p.add_argument("problem", nargs="+", help="problem file(s), .json, .yaml or .yml")
    p.add_argument("--out", default=None,
                   help="output file, .csv or .json (missing folders are created)")
    p.add_argument("--out-dir", default=None, metavar="DIR",
                   help="many problems: one output per file, DIR/<stem>.csv; the good "
                        "ones are written, failures summarised (exit status 2)")
    p.add_argument("--rate", default="100", metavar="HZ", help="samples per second (100)")
    p.add_argument("--plot", default=None, help="also write a plot (.png, .svg, .pdf)")
    p.add_argument("--max-time", default=None, metavar="SECONDS",
                   help="stop the solver after this wall time (Ipopt's max_wall_time)")
    g = p.add_argument_group("many problems (with --out-dir; see docs/distributed.md)")
    g.add_argument("--format", default=None, help="csv or json (csv)")
    g.add_argument("--workers", default=None, metavar="N",
                   help="local worker processes (default: one per core)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a Dask scheduler, tcp://host:8786 or tls://host:8786")
    g.add_argument("--tls-ca-file", default=None, metavar="PEM", help="CA for tls://")
    g.add_argument("--tls-cert", default=None, metavar="PEM", help="client certificate")
    g.add_argument("--tls-key", default=None, metavar="PEM", help="client key")
    p.set_defaults(func=_cmd_plan)
    p = sub.add_parser("figures", help="write the paper's Fig. 2 and Fig. 3")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_cmd_figures)
    add_compile_command(sub)


def add_compile_command(sub) -> None:
    """Register ``compile``."""
    p = sub.add_parser("compile", help="compile robots' dynamics kernels ahead of time",
                       description="Compile and cache the dynamics kernels that torque "
                                   "limits use, so that the first solve does not wait for "
                                   "the C compiler (a container build, a CI job). Prints "
                                   "per robot the time taken and the cached library.")
    p.add_argument("robot", nargs="+", metavar="ROBOT",
                   help="a robot name (appendix_a, ur5, ur10, panda) or a URDF path")
    p.add_argument("--cache-dir", default=None, metavar="DIR",
                   help="cache folder (default: $JERKOCP_CACHE, else "
                        "$XDG_CACHE_HOME/jerkocp or ~/.cache/jerkocp)")
    p.set_defaults(func=_cmd_compile)


def build_parser() -> argparse.ArgumentParser:
    """The ``jerkocp`` argument parser (errors raise instead of exiting)."""
    parser = _Parser(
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


def one_line(prog, kind, message):
    print(f"{prog}: {kind}: {' '.join(str(message).split())}", file=sys.stderr)


@contextlib.contextmanager
def _info_lines(prog):
    """The ``jerkocp`` logger's INFO lines (a robot's kernels being compiled) on stderr
    while a command runs, as ``jerkocp COMMAND: ...``; the library itself installs no
    handler. When stderr is file descriptor 2 the lines go to a copy of it, so that
    they get through :func:`quiet_native`."""
    stream, own = sys.stderr, None
    with contextlib.suppress(AttributeError, OSError, ValueError):
        if sys.stderr.fileno() == 2:
            sys.stderr.flush()
            own = stream = os.fdopen(os.dup(2), "w", buffering=1, encoding="utf-8",
                                     errors="replace")
    handler = logging.StreamHandler(stream)
    handler.setLevel(logging.INFO)
    handler.setFormatter(logging.Formatter(f"{prog}: %(message)s"))
    logger = logging.getLogger("jerkocp")
    level = logger.level
    logger.addHandler(handler)
    if logger.getEffectiveLevel() > logging.INFO:
        logger.setLevel(logging.INFO)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
        if own is not None:
            own.close()


def main(argv=None) -> int:
    """Run ``jerkocp`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    try:
        args = build_parser().parse_args(argv)
    except _UsageError as exc:
        one_line(exc.prog, "error", exc)
        return 2
    prog = f"jerkocp {args.command}"
    with warnings.catch_warnings(record=True) as caught, _info_lines(prog):
        try:
            status = args.func(args)
        except CommandError as exc:
            one_line(prog, "error", exc)
            return 2
        except MemoryError:
            one_line(prog, "error", "out of memory (lower `--rate` or the number of nodes, "
                                     "or the budget JERKOCP_MAX_MEMORY)")
            return 2
        except KeyboardInterrupt:
            one_line(prog, "error", "interrupted")
            return 130
    for text in dict.fromkeys(str(w.message) for w in caught):
        one_line(prog, "warning", text)
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
