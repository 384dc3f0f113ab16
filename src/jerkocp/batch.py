"""Solving many problems at once: :func:`solve_many` over local processes, any
``concurrent.futures.Executor``, or a Dask cluster (``dask.distributed.Client``).

What travels to a worker is each problem's data, pickled: its grid, boundary data,
limits, weights and user constraints (CasADi's serialization of their functions),
never a built CasADi solver. A robot travels once per batch as a record, the CasADi
serialization of its inverse dynamics and the pickled ``pinocchio.Model`` (joint
names), keyed by their digest: to each local worker process when it starts, to each
Dask worker once (``Client.scatter``), with every task only through other executors.
Each worker keeps the robots it has seen and, like any process, its cache of built
solvers (:data:`jerkocp.ocp.solvers.BUILT`, keyed by structure: grid, limit kinds,
fixed values, robot, solver and options), so problems of one structure are built once
per worker and then only re-solved with their numbers; the compiled torque kernels are
cached on each machine's disk (:mod:`jerkocp._native.compile`) and compiled once per
machine. On Dask a task carries up to :data:`DASK_CHUNK` problems (a few tasks per
worker), so that Dask's own latency per task, a few milliseconds, is shared among
them. The result of a member is the same, to the bit, as ``problem.solve(...)`` in
the calling process (the workers must run the same versions of jerkocp, CasADi, numpy
and Pinocchio; a worker that does not refuses the task).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import hashlib
import multiprocessing
import os
import pickle
import socket
import sys
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Iterable, Mapping

from ._progress import Progress
from .exceptions import JerkOCPError
from .ocp.formulation import Formulation
from .ocp.problem import JerkProblem, MinDuration
from .ocp.solve import SolveSettings, split_settings
from .ocp.time_optimal import TimeOptimalProblem
from .ocp.time_problem import TimeJerkProblem

__all__ = ["solve_many", "BatchError", "process_pool", "worker_count", "PROBLEM_TYPES"]

#: the problem classes :func:`solve_many` takes
PROBLEM_TYPES = (JerkProblem, TimeJerkProblem, TimeOptimalProblem)
_ERRORS = ("raise", "return")


class BatchError(JerkOCPError):
    """The batch itself failed (not one of its problems): a worker died, the executor
    was shut down, or a worker runs other library versions.

    Attributes
    ----------
    results : list
        One slot per problem: its :class:`~jerkocp.Solution` (or, with
        ``errors="return"``, its exception) when it finished, else ``None``.
    unfinished : list of int
        The indices of the problems without a result.
    """

    def __init__(self, message, results=None, unfinished=None):
        super().__init__(message)
        self.results = list(results or [])
        self.unfinished = list(unfinished or [])


# --- what travels -------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class RobotRecord:
    """A robot as it travels: the CasADi serialization of its inverse dynamics and the
    pickled ``pinocchio.Model`` (or ``None`` when the problem was given a CasADi
    function or a callable), keyed by the digest of both."""

    key: str
    rnea: str
    model: bytes | None


def _versions():
    from importlib import metadata

    import casadi
    import numpy

    from . import __version__

    try:
        pin = metadata.version("pin")
    except metadata.PackageNotFoundError:
        pin = None
    return (("jerkocp", __version__), ("casadi", casadi.__version__),
            ("numpy", numpy.__version__), ("pin", pin))


_VERSIONS = None


def versions():
    """``((name, version), ...)`` of the libraries a result depends on."""
    global _VERSIONS
    if _VERSIONS is None:
        _VERSIONS = _versions()
    return _VERSIONS


class _Shipper:
    """Turns problems into what travels, sharing one record per robot."""

    def __init__(self):
        self.records = {}  # key -> RobotRecord
        self._by_rnea = {}  # id(rnea) -> (digest, rnea)
        self._by_model = {}  # id(model) -> (bytes, model)

    def record(self, problem, where):
        rnea = problem.inverse_dynamics
        if rnea is None:
            return None
        hit = self._by_rnea.get(id(rnea))
        if hit is None:
            try:
                text = rnea.serialize()
            except RuntimeError as exc:
                raise TypeError(f"`{where}`: its `robot` cannot travel to a worker (CasADi "
                                f"cannot serialize its inverse dynamics: {exc})") from None
            hit = self._by_rnea[id(rnea)] = (text, rnea)
        text = hit[0]
        model = problem.robot_model
        blob = None
        if model is not None:
            got = self._by_model.get(id(model))
            if got is None:
                got = self._by_model[id(model)] = (pickle.dumps(model, protocol=5), model)
            blob = got[0]
        digest = hashlib.sha256(text.encode())
        problem.dynamics_digest()  # what the worker's cache keys on, computed once here
        if blob is not None:
            digest.update(b"|model|" + blob)
        key = digest.hexdigest()
        if key not in self.records:
            self.records[key] = RobotRecord(key, text, blob)
        return key

    def payload(self, problem, where):
        """``(pickled problem without its robot, robot key or None)``."""
        key = self.record(problem, where)
        clone = problem.without_robot()
        try:
            data = pickle.dumps(clone, protocol=5)
        except (pickle.PicklingError, TypeError, AttributeError) as exc:
            raise TypeError(f"`{where}` cannot travel to a worker: {exc}") from None
        return data, key


# --- the worker side ------------------------------------------------------------------

_ROBOTS = OrderedDict()  # key -> (rnea, Dynamics, model), this process's robots
_ROBOTS_LOCK = threading.Lock()
_ROBOTS_SIZE = 16


def _install(record):
    """This process's ``(rnea, Dynamics, model)`` for a robot record (deserialized once)."""
    import casadi as ca

    from .dynamics import Dynamics

    with _ROBOTS_LOCK:
        hit = _ROBOTS.get(record.key)
        if hit is not None:
            _ROBOTS.move_to_end(record.key)
            return hit
    rnea = ca.Function.deserialize(record.rnea)
    model = None if record.model is None else pickle.loads(record.model)
    entry = (rnea, Dynamics(rnea), model)
    with _ROBOTS_LOCK:
        entry = _ROBOTS.setdefault(record.key, entry)
        while len(_ROBOTS) > _ROBOTS_SIZE:
            _ROBOTS.popitem(last=False)
    return entry


def _init_worker(records):
    """Initializer of the local worker processes: install the batch's robots; Ctrl-C is
    the caller's to handle (it cancels the batch and terminates the workers), so an idle
    worker ignores it."""
    import signal

    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread
        pass
    for record in records:
        _install(record)


def _robot(robot):
    if robot is None:
        return None
    if isinstance(robot, RobotRecord):
        return _install(robot)
    with _ROBOTS_LOCK:
        hit = _ROBOTS.get(robot)
    if hit is None:
        raise RuntimeError(f"robot {robot[:12]} was not installed in this worker")
    return hit


def _portable(exc):
    """``exc`` if it survives pickling with its type, else a ``JerkOCPError`` saying what
    it was (the caller must get something it can unpickle)."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001 - any failure to travel
        return JerkOCPError(f"{type(exc).__name__}: {exc}")


def _where():
    return f"{socket.gethostname()}:{os.getpid()}"


def run_task(data, robot, options, caller_versions):
    """Solve one shipped problem (in a worker): ``(ok, solution or exception, seconds,
    worker)``. The solution travels without its dynamics (the caller has them); an
    exception of the solve is returned, not raised, so that it is told apart from a
    failure of the worker itself."""
    mine = versions()
    if tuple(caller_versions) != mine:
        diff = ", ".join(f"{n} {b} here, {a} in the caller" for (n, a), (_, b) in
                         zip(caller_versions, mine, strict=True) if a != b)
        raise RuntimeError(f"worker {_where()} runs other library versions ({diff}): its "
                           "results would differ; install the caller's versions")
    t0 = time.perf_counter()
    problem = pickle.loads(data)
    entry = _robot(robot)
    if entry is not None:
        problem.attach_robot(*entry)
    try:
        sol = problem.solve(**options)
    except Exception as exc:  # noqa: BLE001 - the member's failure, reported to the caller
        return False, _portable(exc), time.perf_counter() - t0, _where()
    sol = dataclasses.replace(sol, dynamics=None)
    return True, sol, time.perf_counter() - t0, _where()


def run_tasks(tasks):
    """:func:`run_task` on each of ``tasks`` (argument tuples) in turn: one executor task
    for several problems, where an executor's own latency per task would cost more than
    the problems' pickling (Dask)."""
    return [run_task(*args) for args in tasks]


#: the most problems one Dask task carries (progress and cancellation stay fine-grained)
DASK_CHUNK = 8


# --- executors ------------------------------------------------------------------------

def worker_count():
    """The cores this process may run on (one local worker each)."""
    if hasattr(os, "process_cpu_count"):
        n = os.process_cpu_count()
    elif hasattr(os, "sched_getaffinity"):
        n = len(os.sched_getaffinity(0))
    else:
        n = os.cpu_count()
    return max(1, n or 1)


def _context():
    """``forkserver`` where there is one (workers forked from a clean server process
    that has imported jerkocp, never from a caller holding CasADi or solver threads),
    else ``spawn``."""
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" in methods and sys.platform != "win32":
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["jerkocp"])
        return ctx
    return multiprocessing.get_context("spawn")


def process_pool(workers=None, robots=()):
    """A ``ProcessPoolExecutor`` of ``workers`` local processes (default: one per core)
    started safely for CasADi (``forkserver``, else ``spawn``). Keep one and pass it as
    ``executor`` to let its workers' caches of built solvers serve several batches.
    ``robots``: :class:`RobotRecord` objects to install in each worker when it starts."""
    n = worker_count() if workers is None else _as_workers(workers, "workers")
    return cf.ProcessPoolExecutor(n, mp_context=_context(), initializer=_init_worker,
                                  initargs=(tuple(robots),))


def _as_workers(n, name):
    if isinstance(n, bool) or not isinstance(n, int):
        raise TypeError(f"`{name}` must be a positive integer, got {n!r}.")
    if n < 1:
        raise ValueError(f"`{name}` must be at least 1, got {n}.")
    return n


def is_dask_client(obj):
    """Whether ``obj`` looks like a ``dask.distributed.Client`` (duck-typed: ``submit``,
    ``scatter``, ``cancel`` and ``gather``; dask itself is not imported)."""
    return all(callable(getattr(obj, a, None)) for a in ("submit", "scatter", "cancel",
                                                          "gather"))


class _FuturesBackend:
    """An executor with the ``concurrent.futures`` interface."""

    def __init__(self, executor, own, records):
        self.executor = executor
        self.own = own
        self.records = records

    def robot_arg(self, key):
        if key is None or self.own:
            return key  # our own workers installed every record when they started
        return self.records[key]

    def chunk_size(self, n):
        return 1

    def submit(self, indices, tasks):
        return self.executor.submit(run_tasks, tasks)

    def as_completed(self, futures):
        return cf.as_completed(futures)

    def cancel(self, futures):
        for f in futures:
            f.cancel()
        if self.own:
            _abort(self.executor)

    def close(self):
        if self.own:
            self.executor.shutdown(wait=True)


def _abort(pool):
    """Stop our own pool now: queued work cancelled, workers terminated."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        try:
            p.terminate()
        except (OSError, ValueError, AttributeError):
            pass
    for p in procs:
        try:
            p.join(5)
        except (OSError, ValueError, AssertionError, AttributeError):
            pass


class _DaskBackend:
    """A ``dask.distributed.Client``: robots scattered to every worker once; a few
    problems per task (:meth:`chunk_size`)."""

    def __init__(self, client, records, batch):
        self.client = client
        self.batch = batch
        self.robots = {}
        if records:
            # keys of this batch's own: a robot scattered under the key of the batch
            # before, while the scheduler was still releasing that key, cancelled the new
            # batch's tasks ("lost dependencies", once in CI on two batches in a row)
            prefix = f"jerkocp-robot-{batch}-"
            keyed = {prefix + k: r for k, r in records.items()}
            futs = client.scatter(keyed, broadcast=True)
            self.robots = {k[len(prefix):]: f for k, f in futs.items()}

    def robot_arg(self, key):
        return None if key is None else self.robots[key]

    def chunk_size(self, n):
        """Problems per task: a few tasks per worker, so that Dask's latency per task
        (a few ms: the scheduler hands a worker its next task when one finishes) is
        spread over several solves."""
        try:
            workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        except Exception:  # noqa: BLE001 - an unusual client: one problem per task
            return 1
        return max(1, min(DASK_CHUNK, n // (4 * workers)))

    def submit(self, indices, tasks):
        return self.client.submit(run_tasks, tasks, pure=False,
                                  key=f"jerkocp-solve-{self.batch}-{indices[0]}")

    def as_completed(self, futures):
        from distributed import as_completed

        return as_completed(list(futures))

    def cancel(self, futures):
        try:
            self.client.cancel(list(futures))
        except Exception:  # noqa: BLE001 - a client that is closing: nothing to cancel
            pass

    def close(self):
        pass


# --- solve_many ---------------------------------------------------------------------

def _members(problems):
    """``[(problem, own options), ...]`` from the ``problems`` argument."""
    if isinstance(problems, Formulation):
        raise TypeError("`problems` must be a sequence of problems, got a single "
                        f"{type(problems).__name__} (wrap it in a list).")
    if isinstance(problems, (str, bytes, Mapping)) or not isinstance(problems, Iterable):
        raise TypeError(f"`problems` must be a sequence of problems, got "
                        f"{type(problems).__name__}.")
    out = []
    for i, item in enumerate(problems):
        opts = {}
        if isinstance(item, tuple):
            if len(item) != 2 or not isinstance(item[1], Mapping):
                raise TypeError(f"`problems[{i}]` must be a problem or a (problem, options "
                                "dict) pair.")
            item, opts = item
            bad = [k for k in opts if not isinstance(k, str)]
            if bad:
                raise TypeError(f"`problems[{i}]`: option names must be strings, got {bad!r}.")
        if not isinstance(item, PROBLEM_TYPES) or isinstance(item, MinDuration):
            raise TypeError(f"`problems[{i}]` must be a JerkProblem, TimeJerkProblem or "
                            f"TimeOptimalProblem, got {type(item).__name__}.")
        out.append((item, dict(opts)))
    return out


def _check_settings(options, where):
    """Bad solve settings are the caller's error: raised here, before any work."""
    try:
        split_settings(SolveSettings(), dict(options))
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{where}{exc}") from None


def _note(exc, i):
    if hasattr(exc, "add_note"):
        exc.add_note(f"(raised by problems[{i}] in jerkocp.solve_many)")
    return exc


def solve_many(problems, *, executor=None, errors="raise", progress=False, **solve_options):
    """Solve many problems in parallel; their solutions in input order.

    Parameters
    ----------
    problems : iterable
        :class:`~jerkocp.JerkProblem`, :class:`~jerkocp.TimeJerkProblem` and
        :class:`~jerkocp.TimeOptimalProblem` instances (``time_optimal(waypoints, ...)``
        is ``TimeOptimalProblem(waypoints, ...).solve()``), or ``(problem, options)``
        pairs whose options add to (and override) ``solve_options`` for that problem.
    executor : None, int, concurrent.futures.Executor or dask.distributed.Client
        ``None``: local worker processes, one per core (started with ``forkserver``,
        else ``spawn``: a script that calls this needs the ``if __name__ ==
        "__main__":`` guard), closed at the end; an int: that many local processes;
        any ``concurrent.futures.Executor`` (it is not shut down); a Dask client: its
        cluster's workers (see docs/distributed.md).
    errors : {"raise", "return"}
        ``"raise"``: the first failure observed is raised once the rest of the batch is
        cancelled. ``"return"``: a failed problem's slot holds the exception its solve
        raised (``InfeasibleError``, ``SolverError``, with their fields; or the
        ``ValueError`` for options it refused).
    progress : bool
        Draw a progress bar (count, rate, time left) on stderr.
    **solve_options
        Keyword arguments of every problem's ``solve`` (solve settings and solver
        options, as for :meth:`JerkProblem.solve`).

    Returns
    -------
    list
        ``Solution`` (or, with ``errors="return"``, exception) per problem, in the order
        given; each the same to the bit as ``problem.solve(**solve_options)`` in this
        process (except with ``solver="qpoases"``, which hot-starts from the last QP its
        built solver solved, so that its last bits depend on what ran before, in one
        process as in a batch).

    Raises
    ------
    InfeasibleError, SolverError
        With ``errors="raise"``, the first member that failed (with a note naming it).
    BatchError
        The batch itself failed: a worker died, or runs other library versions
        (``results`` holds what finished).
    KeyboardInterrupt
        Propagated after the batch is cancelled (local workers are terminated).

    Examples
    --------
    >>> import numpy as np
    >>> import jerkocp as jk
    >>> from concurrent.futures import ThreadPoolExecutor
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> probs = [jk.JerkProblem(t, 0.0, q, limits=jk.Limits(max_velocity=2.0))
    ...          for q in (0.5, 1.0, 5.0)]
    >>> with ThreadPoolExecutor(2) as pool:
    ...     sols = jk.solve_many(probs, executor=pool, errors="return")
    >>> [type(s).__name__ for s in sols]
    ['Solution', 'Solution', 'InfeasibleError']
    >>> sols[0].jerk_cost == probs[0].solve().jerk_cost
    True
    """
    if errors not in _ERRORS:
        raise ValueError(f"`errors` must be 'raise' or 'return', got {errors!r}.")
    if not isinstance(progress, bool):
        raise TypeError(f"`progress` must be True or False, got {progress!r}.")
    own_workers = None
    if executor is None:
        own_workers = worker_count()
    elif isinstance(executor, int) and not isinstance(executor, bool):
        own_workers = _as_workers(executor, "executor")
    elif not (isinstance(executor, cf.Executor) or is_dask_client(executor)):
        raise TypeError("`executor` must be None, a number of local processes, a "
                        "concurrent.futures.Executor or a dask.distributed.Client, got "
                        f"{type(executor).__name__}.")
    members = _members(problems)
    _check_settings(solve_options, "")
    for i, (_, opts) in enumerate(members):
        if opts:
            _check_settings({**solve_options, **opts}, f"`problems[{i}]`: ")
    if not members:
        return []
    shipper = _Shipper()
    shipped = [shipper.payload(p, f"problems[{i}]") for i, (p, _) in enumerate(members)]
    caller = versions()
    if own_workers is not None:
        pool = process_pool(min(own_workers, len(members)), shipper.records.values())
        backend = _FuturesBackend(pool, True, shipper.records)
    elif is_dask_client(executor) and not isinstance(executor, cf.Executor):
        backend = _DaskBackend(executor, shipper.records, uuid.uuid4().hex[:12])
    else:
        backend = _FuturesBackend(executor, False, shipper.records)
    bar = Progress(len(members), "solve_many", enabled=progress)
    results = [None] * len(members)
    index = {}
    pending = set()
    try:
        jobs = [(i, (data, backend.robot_arg(key), {**solve_options, **opts}, caller))
                for i, ((data, key), (_, opts)) in enumerate(zip(shipped, members,
                                                                  strict=True))]
        size = backend.chunk_size(len(jobs))
        for start in range(0, len(jobs), size):
            group = jobs[start:start + size]
            fut = backend.submit([i for i, _ in group], [args for _, args in group])
            index[fut] = [i for i, _ in group]
            pending.add(fut)
        for fut in backend.as_completed(list(index)):
            pending.discard(fut)
            done = index[fut]
            try:
                outs = fut.result()
            except Exception as exc:  # run_task returns the members' own failures
                unfinished = sorted([j for f in pending for j in index[f]] + done)
                raise BatchError(_infrastructure_message(exc, done[0], unfinished,
                                                         len(members)),
                                 results, unfinished) from exc
            for i, (ok, value, _, _) in zip(done, outs, strict=True):
                bar.update(failed=0 if ok else 1)
                if not ok and errors == "raise":
                    raise _note(value, i)
                problem = members[i][0]
                if ok and problem.dynamics is not None:
                    value = dataclasses.replace(value, dynamics=problem.dynamics)
                results[i] = value
    except BaseException:
        backend.cancel(pending)
        raise
    finally:
        bar.close()
    backend.close()
    return results


def _infrastructure_message(exc, i, unfinished, total):
    what = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    if isinstance(exc, cf.BrokenExecutor) or type(exc).__name__ == "KilledWorker":
        why = ("a worker process died (killed, out of memory or crashed; or it could not "
               "start: a script that starts worker processes needs its top-level code "
               "under `if __name__ == '__main__':`) while solving")
    else:
        why = "the batch failed on the worker side at"
    return (f"{why} problems[{i}] ({what}); {total - len(unfinished)} of {total} problems "
            f"finished (their results are in `results`, unfinished: {unfinished[:10]}"
            f"{' ...' if len(unfinished) > 10 else ''})")

