"""Shared helpers of the benchmarks: timing by medians after a warm-up, memory peaks,
the machine description, and Markdown tables."""

from __future__ import annotations

import gc
import os
import platform
import statistics
import time
import tracemalloc
from importlib import metadata
from pathlib import Path

__all__ = ["timeit", "timeit_pair", "peak_memory", "machine", "md_table", "fmt_time", "fmt_ratio"]


def timeit(fn, repeat=7, number=None, budget=0.5, warmup=1):
    """Median wall time of one call of ``fn`` in seconds.

    ``warmup`` calls first; then ``repeat`` samples of ``number`` calls each (chosen so
    that one sample takes about ``budget / repeat`` seconds when not given).
    """
    for _ in range(warmup):
        fn()
    if number is None:
        t0 = time.perf_counter()
        fn()
        one = max(time.perf_counter() - t0, 1e-7)
        number = max(1, int(budget / repeat / one))
    return statistics.median(_samples([fn], repeat, number)[0])


def _samples(fns, repeat, number):
    """Per-call times of each function in ``fns``, sampled in turn ``repeat`` times
    (``number`` calls per sample), with the garbage collector off."""
    out = [[] for _ in fns]
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeat):
            for fn, acc in zip(fns, out, strict=True):
                t0 = time.perf_counter()
                for _ in range(number):
                    fn()
                acc.append((time.perf_counter() - t0) / number)
    finally:
        if gc_was:
            gc.enable()
    return out


def timeit_pair(fa, fb, repeat=15, budget=1.0):
    """Median times of ``fa`` and ``fb`` from interleaved samples (a, b, a, b, ...), so
    that both sides of a ratio see the same machine load; also the median of the
    per-pair ratios ``a / b``."""
    for f in (fa, fb, fa, fb):
        f()
    t0 = time.perf_counter()
    fa()
    fb()
    one = max(time.perf_counter() - t0, 1e-7)
    ta, tb = _samples([fa, fb], repeat, max(1, int(budget / repeat / one)))
    ratios = [a / b for a, b in zip(ta, tb, strict=True)]
    return statistics.median(ta), statistics.median(tb), statistics.median(ratios)


def peak_memory(fn):
    """Peak traced allocation (bytes) of one call of ``fn`` (numpy reports to tracemalloc)."""
    gc.collect()
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _version(name):
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def machine() -> dict:
    """The machine and library versions a benchmark ran on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    libs = ["jerkocp", "numpy", "scipy", "casadi", "pin", "ruckig", "toppra"]
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": {k: _version(k) for k in libs},
    }


def machine_md(m: dict) -> str:
    vers = ", ".join(f"{k} {v}" for k, v in m["versions"].items())
    return f"{m['cpu']}, {m['cores']} cores, Python {m['python']} ({m['platform']}); {vers}"


def md_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def fmt_time(s) -> str:
    if s is None:
        return "n/a"
    if s < 1e-3:
        return f"{s * 1e6:.2f} us"
    if s < 1.0:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.2f} s"


def fmt_ratio(x) -> str:
    return "n/a" if x is None else (f"{x:.3g}x")


def save_figure(fig, figdir, name, alt):
    """Write ``fig`` to ``figdir/name`` (100 dpi), close it, and return its Markdown
    image line with the path relative to docs/ (where docs/benchmarks.md lives)."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(figdir) / name
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return f"![{alt}]({str(path).split('docs/')[-1]})\n"
