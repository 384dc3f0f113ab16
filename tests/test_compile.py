"""The on-disk cache of compiled kernels: the user's folder, else a private temporary
one, never a folder someone else can write to (its libraries are loaded); compiling
logs one line, runs the compiler processes in parallel and never leaves half a library;
``jerkocp compile`` fills the cache ahead of time."""

import ctypes
import logging
import os
import re
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import jerkocp as jk
from jerkocp import robots
from jerkocp._native import compile as _compile
from jerkocp._native import rnea_kernels
from jerkocp.ocp.solvers import BUILT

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


# --- compiling: the log line, parallel compiler processes, the lock, atomic writes -----

needs_cc = pytest.mark.skipif(_compile.compiler() is None, reason="no C compiler")
SRC = str(Path(__file__).resolve().parent.parent / "src")
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(
    [SRC] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
LINE = "compiling dynamics kernels for"


def _pendulum():
    """example-robot-data's two-joint pendulum: kernels that compile in about a second."""
    return robots.load(robots.example_robot_data_dir() / "double_pendulum_description" /
                       "urdf" / "double_pendulum.urdf")


def _solve(model, n=21):
    m = model.nv
    q1 = np.linspace(0.3, -0.2, m)
    lim = jk.Limits(max_torque=np.where(model.effortLimit > 0, model.effortLimit, 50.0))
    return jk.JerkProblem(np.linspace(0.0, 1.0, n), np.zeros(m), q1, limits=lim,
                          robot=model).solve()


@pytest.fixture
def fresh(monkeypatch):
    """No kernels or solvers of earlier tests in this process."""
    monkeypatch.setattr(rnea_kernels, "_KERNELS", {})
    BUILT.clear()
    yield
    BUILT.clear()


def _lines(caplog):
    return [r.getMessage() for r in caplog.records if LINE in r.getMessage()]


@needs_cc
def test_one_log_line_on_a_cold_cache_none_on_a_warm_one(tmp_path, monkeypatch, caplog,
                                                         fresh):
    cache = tmp_path / "cache"
    monkeypatch.setenv("JERKOCP_CACHE", str(cache))
    model = _pendulum()
    caplog.set_level(logging.INFO, logger="jerkocp")
    assert _solve(model).success
    assert _lines(caplog) == [f"{LINE} {model.name} (first use, cached in {cache})"]
    assert len(list(cache.glob("rnea_*.so"))) == 1 and not list(cache.glob("*.tmp"))
    assert next(iter(rnea_kernels._KERNELS.values())) is not None  # the compiled route
    caplog.clear()
    rnea_kernels._KERNELS.clear()
    BUILT.clear()
    assert _solve(model).success  # a new process would see the same: loaded, not built
    assert _lines(caplog) == []


@needs_cc
def test_compiler_processes_run_in_parallel(tmp_path, monkeypatch):
    log = tmp_path / "cc.log"
    cc = tmp_path / "slowcc"
    cc.write_text(f'#!/bin/sh\necho "start $(date +%s.%N)" >> {log}\nsleep 0.5\n'
                  f'{_compile.compiler()} "$@"; s=$?\necho "end $(date +%s.%N)" >> {log}\n'
                  'exit $s\n')
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setattr(_compile, "jobs", lambda: 2)
    sources = []
    for k in range(2):
        sources.append(tmp_path / f"f{k}.c")
        sources[-1].write_text(f"int f{k}(void) {{ return {k + 40}; }}\n")
    lib = tmp_path / "out" / "lib.so"
    lib.parent.mkdir()
    pairs = zip(sources, [("-O1",), ("-O0",)], strict=True)  # an iterator: in order
    assert _compile.compile_objects(pairs, lib)
    stamps = [line.split() for line in log.read_text().splitlines()]
    # two compiles then the link: the second compile starts before the first one ends
    assert [s[0] for s in stamps[:2]] == ["start", "start"], stamps
    assert ctypes.CDLL(str(lib)).f1() == 41
    assert sorted(p.name for p in lib.parent.iterdir()) == ["lib.so"]


_RACE = """
import sys, time
from pathlib import Path
from jerkocp._native.compile import compile_objects
go = Path(sys.argv[3])
while not go.exists():
    time.sleep(0.005)
sys.exit(0 if compile_objects([Path(sys.argv[1])], Path(sys.argv[2])) else 1)
"""


@needs_cc
def test_two_processes_writing_one_library_leave_a_valid_one(tmp_path):
    """No lock here (that is :func:`rnea_kernels.build`'s): both compile, both rename
    into place, and the library is whole whichever wins."""
    src = tmp_path / "big.c"
    src.write_text("".join(f"double g{k}(double x) {{ return x * {k} + {k}.5; }}\n"
                           for k in range(800)) + "int answer(void) { return 42; }\n")
    lib, go = tmp_path / "cache" / "big.so", tmp_path / "go"
    lib.parent.mkdir()
    procs = [subprocess.Popen([sys.executable, "-c", _RACE, str(src), str(lib), str(go)],
                              env=ENV) for _ in range(2)]
    time.sleep(0.5)
    go.touch()
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    assert ctypes.CDLL(str(lib)).answer() == 42
    assert sorted(p.name for p in lib.parent.iterdir()) == ["big.so"]  # no partial files


@needs_cc
def test_compile_command_from_two_processes_then_a_solve_uses_the_cache(
        tmp_path, monkeypatch, caplog, fresh):
    cache = tmp_path / "cache"
    cmd = [sys.executable, "-m", "jerkocp.cli", "compile", "ur5", "--cache-dir", str(cache)]
    procs = [subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    stdout = sorted(o[0] for o in outs)
    tail = f", cache {re.escape(str(cache))}\n"
    assert re.fullmatch(r"ur5 \(6 joints\): already compiled \([\d.]+ s\)" + tail, stdout[0])
    assert re.fullmatch(r"ur5 \(6 joints\): compiled in [\d.]+ s" + tail, stdout[1])
    assert sorted(o[1] for o in outs) == [
        "", f"jerkocp compile: {LINE} ur5 (first use, cached in {cache})\n"]
    assert len(list(cache.glob("rnea_*.so"))) == 1 and not list(cache.glob("*.tmp"))
    monkeypatch.setenv("JERKOCP_CACHE", str(cache))
    caplog.set_level(logging.INFO, logger="jerkocp")
    assert _solve(robots.load("ur5"), n=11).success
    assert _lines(caplog) == []
    assert next(iter(rnea_kernels._KERNELS.values())) is not None


def test_compile_command_unknown_robot():
    r = subprocess.run([sys.executable, "-m", "jerkocp.cli", "compile", "ur5", "kuka"],
                       env=ENV, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("jerkocp compile: error: unknown robot 'kuka'; known: ")
    assert len(r.stderr.splitlines()) == 1


def test_the_cache_key_changes_with_the_flags(monkeypatch):
    rnea = jk.inverse_dynamics(robots.appendix_a())
    before = rnea_kernels.library_path(rnea).name
    monkeypatch.setitem(rnea_kernels.KERNEL_FLAGS, "jk_hes", ("-O2",))
    assert rnea_kernels.library_path(rnea).name != before
    monkeypatch.setattr(rnea_kernels.ca, "__version__", "0.0.0")
    assert len({before, rnea_kernels.library_path(rnea).name}) == 2
