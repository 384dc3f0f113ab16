"""The on-disk cache of compiled kernels: the user's folder, else a private temporary
one, never a folder someone else can write to (its libraries are loaded)."""

import os
import stat

import pytest

from jerkocp._native import compile as _compile

posix = pytest.mark.skipif(not hasattr(os, "getuid"), reason="owners and modes are POSIX's")


def test_cache_dir_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("JERKOCP_CACHE", str(tmp_path / "c"))
    assert _compile.cache_dir() == tmp_path / "c" and (tmp_path / "c").is_dir()
    monkeypatch.delenv("JERKOCP_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert _compile.cache_dir() == tmp_path / "x" / "jerkocp"


@posix
def test_unusable_cache_falls_back_to_a_private_temp_dir(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("JERKOCP_CACHE", str(blocker / "c"))  # cannot be made, even by root
    monkeypatch.setattr(_compile.tempfile, "gettempdir", lambda: str(tmp_path))
    path = _compile.cache_dir()
    assert path == tmp_path / f"jerkocp-cache-{os.getuid()}"
    assert stat.S_IMODE(path.stat().st_mode) & 0o077 == 0
    assert _compile.cache_dir() == path  # and it is reused


@posix
def test_a_temp_dir_others_can_write_is_not_used(tmp_path, monkeypatch):
    monkeypatch.setattr(_compile.tempfile, "gettempdir", lambda: str(tmp_path))
    shared = tmp_path / f"jerkocp-cache-{os.getuid()}"
    shared.mkdir()
    shared.chmod(0o777)  # e.g. planted by someone else
    path = _compile._private_temp_dir()
    assert path != shared and path.parent == tmp_path
    assert stat.S_IMODE(path.stat().st_mode) & 0o077 == 0
    assert _compile._private_temp_dir() != shared
