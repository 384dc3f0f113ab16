"""A small progress bar on stderr: count, rate and time left (no dependency).

On a terminal the line is redrawn in place (at most ten times a second); into a file
or a pipe a line is written at most every ``log_interval`` seconds and once at the end,
so logs stay short.
"""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


def _duration(seconds):
    if seconds != seconds or seconds == float("inf"):
        return "?"
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


class Progress:
    """``Progress(total, label)``; :meth:`update` after each item, :meth:`close` at the end.

    Parameters
    ----------
    total : int
        The number of items.
    label : str
        Printed before the bar.
    file : file-like, optional
        Where to write (default ``sys.stderr``, looked up when writing).
    enabled : bool
        False: do nothing at all.
    """

    width = 24

    def __init__(self, total, label="", file=None, enabled=True, log_interval=5.0):
        self.total = int(total)
        self.label = label
        self.file = file
        self.enabled = bool(enabled)
        self.log_interval = float(log_interval)
        self.done = 0
        self.failed = 0
        self._start = time.monotonic()
        self._last = -float("inf")
        self._shown = 0
        self._written = None
        self._closed = False

    def _stream(self):
        return self.file if self.file is not None else sys.stderr

    def _tty(self):
        try:
            return bool(self._stream().isatty())
        except (AttributeError, ValueError, OSError):
            return False

    def line(self):
        """The progress line now, e.g. ``label [######....] 12/32 3.1/s, 6 s left``."""
        elapsed = max(time.monotonic() - self._start, 1e-9)
        frac = self.done / self.total if self.total else 1.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        rate = self.done / elapsed
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        parts = [f"{self.label} " if self.label else "", f"[{bar}] {self.done}/{self.total}"]
        if self.failed:
            parts.append(f" ({self.failed} failed)")
        parts.append(f" {rate:.3g}/s" if rate >= 0.01 else " -/s")
        if self.done < self.total:
            parts.append(f", {_duration(left)} left")
        else:
            parts.append(f", {_duration(elapsed)}")
        return "".join(parts)

    def update(self, n=1, failed=0):
        """Count ``n`` more items done, ``failed`` of them failed."""
        self.done += n
        self.failed += failed
        if not self.enabled or self._closed:
            return
        now = time.monotonic()
        tty = self._tty()
        if self.done < self.total and now - self._last < (0.1 if tty else self.log_interval):
            return
        self._last = now
        self._write(tty)

    def _write(self, tty):
        text = self.line()
        self._written = (self.done, self.failed)
        stream = self._stream()
        try:
            if tty:
                pad = max(0, self._shown - len(text))
                stream.write("\r" + text + " " * pad)
                self._shown = len(text)
            else:
                stream.write(text + "\n")
            stream.flush()
        except (OSError, ValueError):  # a closed or broken stream: progress is optional
            self.enabled = False

    def close(self):
        """Write the last state (when not written yet) and end the line on a terminal."""
        if self._closed:
            return
        self._closed = True
        if not self.enabled:
            return
        tty = self._tty()
        if tty or self._written != (self.done, self.failed):
            self._write(tty)
        if tty:
            try:
                self._stream().write("\n")
                self._stream().flush()
            except (OSError, ValueError):
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
