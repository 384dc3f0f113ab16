"""Output files written all or nothing.

:class:`OutputSet` gives a temporary file beside each target; the caller writes them;
only when every one is complete are they renamed over their targets. On any failure
the temporaries, and any folder created for them, are removed: no output at all.

* Missing folders on the way to a target are created (and removed again on failure).
* A new file gets the mode the umask gives (``0o666 & ~umask``), like ``open(path,
  "w")``; an existing file keeps its mode (and its owner and group when allowed), and
  one we may not write is refused, as ``open(path, "w")`` would refuse it.
* A symbolic link at the target stays a link: the file it points to is replaced (a
  dangling link gets its target created). A target with several hard links is
  replaced, so the other names keep the old content.
* The renames are the last step; they are atomic one by one, not as a set: a failure
  between two renames (a full disk cannot cause one, a vanished folder can) leaves the
  files already renamed.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat

__all__ = ["OutputSet"]


def _fail(code, path):
    return OSError(code, os.strerror(code), path)


class OutputSet:
    """Temporaries for several targets, moved into place together.

    Parameters
    ----------
    targets : dict of str -> path or None
        A label (``"--out"``, ``"path"``) for each target path; None entries are
        skipped.

    Attributes
    ----------
    failed : str or None
        The label of the target whose preparation or rename failed.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with OutputSet({"out": d / "new" / "a.txt"}) as tmp:
    ...     _ = pathlib.Path(tmp["out"]).write_text("hello")
    >>> (d / "new" / "a.txt").read_text()
    'hello'
    """

    def __init__(self, targets):
        self.targets = {k: os.fspath(v) for k, v in targets.items() if v is not None}
        self.failed = None
        self._temps = {}
        self._real = {}
        self._created = []

    def __enter__(self):
        try:
            for label, path in self.targets.items():
                self.failed = label
                self._prepare(label, path)
            self.failed = None
        except BaseException:
            self._discard()
            raise
        return dict(self._temps)

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self._discard()
            return False
        try:
            self._commit()
        except BaseException:
            self._discard()
            raise
        return False

    def _prepare(self, label, path):
        if not path:
            raise _fail(errno.ENOENT, path)
        real = os.path.realpath(path)
        if os.path.islink(real):
            raise _fail(errno.ELOOP, path)
        if os.path.isdir(real):
            raise _fail(errno.EISDIR, path)
        if os.path.lexists(real):
            if not stat.S_ISREG(os.stat(real).st_mode):
                raise OSError(errno.EINVAL, "not a regular file", path)
            if not os.access(real, os.W_OK):  # a read-only file is not replaced either
                raise _fail(errno.EACCES, path)
        for other, done in self._real.items():
            if done == real:
                raise OSError(errno.EINVAL, f"the same file as {other}", path)
        folder = os.path.dirname(real)
        try:
            self._make_folders(folder)
            self._temps[label] = self._temporary(folder, os.path.basename(real))
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, path) from None
        self._real[label] = real

    def _make_folders(self, folder):
        missing = []
        while not os.path.lexists(folder):
            missing.append(folder)
            folder = os.path.dirname(folder)
        if not os.path.isdir(folder):
            raise _fail(errno.ENOTDIR, folder)
        for d in reversed(missing):
            os.mkdir(d)  # the umask applies
            self._created.append(d)

    @staticmethod
    def _temporary(folder, name):
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
        for _ in range(100):
            tmp = os.path.join(folder, f".{name}.{secrets.token_hex(4)}.tmp")
            try:
                fd = os.open(tmp, flags, 0o666)  # the umask applies, as for open(path, "w")
            except FileExistsError:
                continue
            os.close(fd)
            return tmp
        raise _fail(errno.EEXIST, os.path.join(folder, name))  # pragma: no cover

    def _commit(self):
        for label, tmp in self._temps.items():
            self.failed = label
            self._settle(tmp, self._real[label])
        for label, tmp in list(self._temps.items()):
            self.failed = label
            try:
                os.replace(tmp, self._real[label])
            except OSError as exc:
                raise OSError(exc.errno, exc.strerror, self.targets[label]) from None
            del self._temps[label]
        self.failed = None

    @staticmethod
    def _settle(tmp, real):
        """Flush ``tmp`` to disk and give it the existing target's mode and owner."""
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        try:
            st = os.stat(real)
        except FileNotFoundError:
            return
        mine = os.stat(tmp)
        if (mine.st_uid, mine.st_gid) != (st.st_uid, st.st_gid):
            with contextlib.suppress(OSError):
                os.chown(tmp, st.st_uid, st.st_gid)
        os.chmod(tmp, stat.S_IMODE(st.st_mode))  # after chown, which may clear bits

    def _discard(self):
        for tmp in self._temps.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        self._temps.clear()
        for d in reversed(self._created):
            with contextlib.suppress(OSError):
                os.rmdir(d)
        self._created.clear()
