"""One BLAS thread for the small dense optimisations of the first guesses.

scipy's L-BFGS-B and SLSQP call BLAS on vectors and matrices of a few dozen entries.
With OpenBLAS's default thread pool every call wakes its threads, which on a loaded
two-core machine made a 26-iteration L-BFGS-B on 10 variables take 190 ms instead of
2 ms (and ``TimeJerkProblem`` through 11 waypoints 274 ms instead of 119 ms). The limit
is scoped to those calls and restored when they return (``threadpoolctl``); without
``threadpoolctl`` nothing is limited.
"""

from __future__ import annotations

import contextlib
import threading

__all__ = ["single_blas_thread"]

_CONTROLLER = []
_LOCK = threading.Lock()


def _controller():
    """The process's ``ThreadpoolController`` (finding the BLAS libraries takes ~2 ms,
    so once), or ``None`` without threadpoolctl."""
    with _LOCK:
        if not _CONTROLLER:
            try:
                from threadpoolctl import ThreadpoolController
            except ImportError:
                _CONTROLLER.append(None)
            else:
                _CONTROLLER.append(ThreadpoolController())
        return _CONTROLLER[0]


def single_blas_thread():
    """A context in which BLAS runs on one thread."""
    controller = _controller()
    if controller is None:
        return contextlib.nullcontext()
    return controller.limit(limits=1, user_api="blas")
