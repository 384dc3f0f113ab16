"""The compiled streaming kernel behind large batches of ``JerkPlanner.nodes``.

``JerkPlanner.nodes`` is one linear map per trajectory and joint, ``out = x M``, from
the K = 4 to 6 boundary values (positions and velocities at both ends, fixed end
accelerations) to the node values of the K basis solutions, whose result (16 n bytes
per joint) dwarfs its input (8 K bytes). For a large batch the cost is writing memory:
with ordinary stores every cache line is first read, then written back
(read-for-ownership), which holds numpy's GEMM to the rate of ``ndarray.fill`` once the
output outgrows the cache. ``nodes_kernel.c`` writes whole lines with streaming stores
instead, split across the cores: 1.8-4x the GEMM's rate on a batch of 10^4 six-joint
trajectories on 101 nodes (docs/benchmarks.md).

It is compiled on first use (a fraction of a second) and cached like the torque
kernels. It needs x86-64 with AVX2 and FMA (and uses AVX-512 where the CPU has it,
for the same bits); elsewhere, or without a C compiler,
:func:`matmul_rows` returns ``False`` and the caller uses numpy, with identical results
up to rounding. The helper threads are made anew in a forked child.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .compile import cache_dir, compile_shared

__all__ = ["matmul_rows", "disabled", "STREAM_BYTES", "K_RANGE"]

#: outputs at least this large go through the kernel, split across the cores. Smaller
#: ones usually stay in the last-level cache between calls, where ordinary stores are
#: not slowed by reading lines from memory and numpy's GEMM is faster, and where a
#: caller reads them back soonest. Measured here, batch 10^4: GEMM 1.4x ahead at 10-28
#: MiB; at 38-47 MiB the kernel 2x ahead with the machine loaded, GEMM 1.2x ahead idle;
#: the kernel 1.8-4x ahead from 65 MiB.
STREAM_BYTES = 32 << 20
#: the numbers of basis columns (rows of ``mat``) the kernel is built for
K_RANGE = range(4, 7)

_SOURCE = Path(__file__).with_name("nodes_kernel.c")
_LOCK = threading.Lock()
_STATE: dict = {}


def _entry(cdll, isa):
    """The kernel of one instruction set (``"avx2"``, ``"avx512"``) of a loaded library:
    ``f(x, K, mat, C, out, r0, r1)`` writes rows ``r0 <= r < r1`` and returns 0 (-1,
    writing nothing, for a K outside :data:`K_RANGE`)."""
    func = getattr(cdll, f"jk_rows_{isa}")
    ptr, i64 = ctypes.c_void_p, ctypes.c_int64
    func.argtypes = [ptr, i64, ptr, i64, ptr, i64, i64]
    func.restype = ctypes.c_int
    return func


def _library():
    """The loaded kernel, or ``None`` when it cannot be compiled or loaded."""
    if "lib" in _STATE:
        return _STATE["lib"]
    with _LOCK:
        if "lib" in _STATE:
            return _STATE["lib"]
        func = None
        try:
            digest = hashlib.sha256(_SOURCE.read_bytes()).hexdigest()[:16]
            lib = cache_dir() / f"nodes_{digest}.so"
            if compile_shared(_SOURCE, lib, flags=("-O2",)):
                cdll = ctypes.CDLL(str(lib))
                level = cdll.jk_streaming_available()
                if level:
                    func = _entry(cdll, "avx512" if level == 2 else "avx2")
                    _STATE["cdll"], _STATE["level"] = cdll, level
        except (OSError, AttributeError):  # not loadable, or built without the kernel
            func = None
        _STATE["lib"] = func
        return func


@contextlib.contextmanager
def disabled():
    """Within this block :func:`matmul_rows` declines and callers use numpy (for tests
    and for benchmarks that time both routes in one run)."""
    before = _STATE.get("off", False)
    _STATE["off"] = True
    try:
        yield
    finally:
        _STATE["off"] = before


def _workers() -> int:
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(cores, 4))


def _after_fork_in_child():
    global _LOCK
    _LOCK = threading.Lock()  # another thread may have held it at the fork
    _STATE.pop("pool", None)  # the child has the pool object but not its threads


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _pool() -> ThreadPoolExecutor:
    with _LOCK:
        if "pool" not in _STATE:
            _STATE["pool"] = ThreadPoolExecutor(max(1, _workers() - 1),
                                                thread_name_prefix="jerkocp-nodes")
        return _STATE["pool"]


def matmul_rows(x, mat, out) -> bool:
    """Write ``out = x @ mat`` with the streaming kernel.

    ``x`` (R, K), ``mat`` (K, C) and ``out`` (R, C) are C-contiguous float64, K in
    :data:`K_RANGE`. Returns ``False``, touching nothing, when ``out`` is below
    :data:`STREAM_BYTES`, K is outside :data:`K_RANGE` or the kernel is unavailable.
    """
    if out.nbytes < STREAM_BYTES or _STATE.get("off") or x.shape[1] not in K_RANGE:
        return False
    func = _library()
    if func is None:
        return False
    rows, cols = out.shape
    args = (x.ctypes.data, x.shape[1], mat.ctypes.data, cols, out.ctypes.data)
    parts = max(1, min(_workers(), rows))
    cuts = np.linspace(0, rows, parts + 1).astype(np.int64)
    # ctypes releases the GIL: the helpers and this thread write disjoint rows at once
    jobs = [_pool().submit(func, *args, int(a), int(b))
            for a, b in zip(cuts[:-2], cuts[1:-1], strict=True)] if parts > 1 else []
    done = func(*args, int(cuts[-2]), int(cuts[-1]))
    for job in jobs:
        job.result()
    return done == 0
