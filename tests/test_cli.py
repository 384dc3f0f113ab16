import json
import os
import subprocess
import sys

import pytest

ENV = dict(os.environ, MPLBACKEND="Agg")


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "jerkocp.cli", *args], capture_output=True,
                          text=True, env=ENV, cwd=cwd, timeout=600)


def test_help():
    r = run("--help")
    assert r.returncode == 0
    for cmd in ("table1", "demo"):
        assert cmd in r.stdout


def test_no_command_is_an_error():
    r = run()
    assert r.returncode == 2 and "required" in r.stderr


def test_table1_json():
    r = run("table1", "--json")
    assert r.returncode == 0, r.stderr
    tab = json.loads(r.stdout)
    assert set(tab) == {"steps", "rows"}
    assert len(tab["rows"]) == 7 and all(len(row["values"]) == 4 for row in tab["rows"])
    assert round(tab["rows"][4]["values"][2], 4) == 1.3505


def test_table1_text():
    r = run("table1")
    assert r.returncode == 0 and "Original optimization" in r.stdout and "1.3613" in r.stdout


@pytest.mark.slow
def test_demo(tmp_path):
    r = run("demo", "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    assert "Table 1" in r.stdout and "1.3501" in r.stdout
