"""``jerkocp plan PROBLEM... --out-dir DIR``: many problem files, one output each.

The files are read and checked here; those that need the NLP are solved by
:func:`jerkocp.solve_many` (local processes, ``--workers N``, or a Dask scheduler,
``--scheduler tcp://...`` / ``tls://...``), the others by the closed form in this
process. Every plan that succeeds is written (``DIR/<file stem>.csv`` or ``.json``,
each file all or nothing); each failure is one line on stderr, then a summary, and the
exit status is 2 when any problem failed. A bad command line (options, clashing output
names, an unreachable scheduler) fails before anything is solved or written.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["run", "scheduler_security"]

_FORMATS = ("csv", "json")
_SCHEMES = ("tcp://", "tls://")


def _cli():
    from . import cli

    return cli


def _workers(text):
    CommandError = _cli().CommandError
    try:
        n = int(text)
    except (TypeError, ValueError):
        raise CommandError(f"`--workers` must be a whole number of processes, got "
                           f"{text!r}") from None
    if n < 1:
        raise CommandError(f"`--workers` must be at least 1, got {n}")
    return n


def scheduler_security(address, ca_file=None, cert=None, key=None):
    """``None`` for a ``tcp://`` address; for ``tls://`` a
    ``distributed.security.Security`` from the certificate files (the CA is required,
    the client certificate and key go together). ``CommandError`` names what is wrong."""
    CommandError = _cli().CommandError
    if not any(address.startswith(s) for s in _SCHEMES) or len(address) <= 6:
        raise CommandError(f"`--scheduler` must be a tcp:// or tls:// address "
                           f"(tcp://host:8786), got {address!r}")
    tls_given = [o for o, v in (("--tls-ca-file", ca_file), ("--tls-cert", cert),
                                ("--tls-key", key)) if v is not None]
    if address.startswith("tcp://"):
        if tls_given:
            raise CommandError(f"`{tls_given[0]}` needs a tls:// `--scheduler` address, "
                               f"not {address!r}")
        return None
    if ca_file is None:
        raise CommandError("`--scheduler` tls:// needs `--tls-ca-file` (the certificate "
                           "authority that signed the scheduler's certificate)")
    if (cert is None) != (key is None):
        missing = "--tls-key" if key is None else "--tls-cert"
        raise CommandError(f"`{missing}` is needed too: the client certificate and its key "
                           "go together")
    for option, path in (("--tls-ca-file", ca_file), ("--tls-cert", cert),
                         ("--tls-key", key)):
        if path is not None and not Path(path).is_file():
            raise CommandError(f"`{option}`: no file at {path}")
    try:
        from distributed.security import Security
    except ImportError:
        raise CommandError("`--scheduler` needs dask.distributed (pip install "
                           "'jerkocp[distributed]')") from None
    kw = {"tls_ca_file": ca_file, "require_encryption": True}
    if cert is not None:
        kw.update(tls_client_cert=cert, tls_client_key=key)
    return Security(**kw)


def _check_args(args):
    """Everything about the command line, before any file is read."""
    cli = _cli()
    CommandError = cli.CommandError
    if args.out is not None:
        raise CommandError("`--out` and `--out-dir` exclude each other")
    if args.plot is not None:
        raise CommandError("`--plot` needs `--out` (one problem); with `--out-dir` plot "
                           "the outputs afterwards")
    fmt = (args.format or "csv").lower()
    if fmt not in _FORMATS:
        raise CommandError(f"`--format` must be csv or json, got {args.format!r}")
    rate = cli.positive(args.rate, "--rate", "samples per second")
    max_time = None if args.max_time is None else cli.positive(args.max_time, "--max-time",
                                                                "seconds")
    if args.workers is not None and args.scheduler is not None:
        raise CommandError("`--workers` and `--scheduler` exclude each other (the "
                           "scheduler's workers do the work)")
    workers = None if args.workers is None else _workers(args.workers)
    security = None
    if args.scheduler is not None:
        security = scheduler_security(args.scheduler, args.tls_ca_file, args.tls_cert,
                                      args.tls_key)
    else:
        for option, v in (("--tls-ca-file", args.tls_ca_file), ("--tls-cert", args.tls_cert),
                          ("--tls-key", args.tls_key)):
            if v is not None:
                raise CommandError(f"`{option}` needs a tls:// `--scheduler`")
    out_dir = Path(args.out_dir)
    if not args.out_dir:
        raise CommandError("`--out-dir` must name a folder")
    if out_dir.exists() and not out_dir.is_dir():
        raise CommandError(f"`--out-dir`: {out_dir} is not a folder")
    targets = {}
    for name in args.problem:
        target = out_dir / f"{Path(name).stem}.{fmt}"
        if target in targets:
            if os.path.realpath(targets[target]) == os.path.realpath(name):
                raise CommandError(f"`problem`: {name} is given twice")
            raise CommandError(f"`problem`: {targets[target]} and {name} would both be "
                               f"written to {target} (rename one)")
        targets[target] = name
    return fmt, rate, max_time, workers, security, out_dir


def _failure_text(pf, exc, max_time):
    """The one line for a problem whose solve failed, as ``jerkocp plan FILE`` says it."""
    from .exceptions import JerkOCPError

    if isinstance(exc, JerkOCPError):
        status = getattr(exc, "status", None)
        text = str(exc)
        if status and status not in text:
            text += f" (solver status: {status})"
        within = ""
        if status == _cli()._WALL_TIME and max_time is not None:
            within = f" within `--max-time` {max_time:g} s"
        return f"{pf.path}: no plan{within}: {text}"
    field = "field `solver_options`: " if pf.solver_options and "option" in str(exc) else ""
    return f"{pf.path}: {field}{exc}"


def _executor(workers, scheduler, security):
    """``(executor argument of solve_many, client to close or None)``."""
    if scheduler is None:
        return workers, None
    CommandError = _cli().CommandError
    try:
        from distributed import Client
    except ImportError:
        raise CommandError("`--scheduler` needs dask.distributed (pip install "
                           "'jerkocp[distributed]')") from None
    try:
        client = Client(scheduler, security=security, timeout="20s",
                        set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise CommandError(f"`--scheduler`: cannot connect to {scheduler}: "
                           f"{' '.join(str(exc).split()) or type(exc).__name__}") from None
    return client, client


def run(args) -> int:
    """Plan every file of ``args.problem`` into ``args.out_dir``; the exit status."""
    from . import io
    from ._atomic import OutputSet
    from .batch import BatchError, solve_many
    from .problem_file import build_problem

    cli = _cli()
    CommandError = cli.CommandError
    fmt, rate, max_time, workers, security, out_dir = _check_args(args)
    executor, client = _executor(workers, args.scheduler, security)
    failures = {}  # index -> message
    planned = {}  # index -> (pf, trajectory, solution or None)
    members, owners = [], []
    files = {}
    try:
        for i, name in enumerate(args.problem):
            target = out_dir / f"{Path(name).stem}.{fmt}"
            opts = cli.PlanOptions(target, f".{fmt}", rate, None, max_time)
            try:
                pf = cli.read_problem(name)
                options = cli.solver_options(pf, opts)
                cli.check_memory(pf, opts)
            except CommandError as exc:
                failures[i] = str(exc)
                continue
            files[i] = (pf, opts, options)
            kw = dict(pf.kwargs)
            if not pf.needs_nlp:
                try:
                    with cli.quiet_native():
                        planned[i] = (pf, *io.solve_problem(kw, pf.solver, options))
                except (ValueError, TypeError) as exc:
                    failures[i] = f"{pf.path}: {exc}"
                continue
            try:
                prob = build_problem(kw)
            except (ValueError, TypeError) as exc:
                failures[i] = f"{pf.path}: {exc}"
                continue
            members.append((prob, options if "waypoints" in kw
                            else {"solver": pf.solver, **options}))
            owners.append(i)
        results = []
        if members:
            try:
                results = solve_many(members, executor=executor, errors="return",
                                     progress=True)
            except BatchError as exc:
                results = exc.results
                why = " ".join(str(exc).split())
                for k in exc.unfinished:
                    failures[owners[k]] = f"{files[owners[k]][0].path}: no plan: {why}"
    finally:
        if client is not None:
            client.close()
    for k, res in enumerate(results):
        i = owners[k]
        if i in failures:
            continue
        pf = files[i][0]
        if isinstance(res, BaseException):
            failures[i] = _failure_text(pf, res, max_time)
        elif res is not None:
            planned[i] = (pf, res.trajectory, res)
    written = 0
    for i in sorted(planned):
        pf, traj, sol = planned[i]
        opts = files[i][1]
        outputs = OutputSet({"--out": opts.out})
        try:
            with outputs as tmp:
                cli.write_outputs(pf, traj, sol, tmp, opts)
            written += 1
        except CommandError as exc:
            failures[i] = f"{pf.path}: {exc}"
        except OSError as exc:
            target = exc.filename if exc.filename is not None else opts.out
            failures[i] = f"`--out-dir`: cannot write {target}: {exc.strerror or exc}"
    for i in sorted(failures):
        cli.one_line("jerkocp plan", "error", failures[i])
    n = len(args.problem)
    tail = f"; {len(failures)} failed" if failures else ""
    print(f"planned {written} of {n} problem{'s' if n != 1 else ''} into {out_dir}{tail}",
          file=sys.stderr)
    return 2 if failures else 0
