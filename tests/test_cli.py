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


PNG = b"\x89PNG\r\n\x1a\n"


def test_figures(tmp_path):
    r = run("figures", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    for name in ("fig2", "fig3"):
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == PNG
        assert (tmp_path / f"{name}.svg").stat().st_size > 10_000


GOOD = """duration: 2.0
step: 0.05
q_start: [0.0, 0.2]
q_end: [1.0, -0.4]
via: [[0.7, [0.5, 0.0]]]
limits: {max_velocity: 1.5, max_acceleration: 4.0}
"""


@pytest.mark.parametrize("ext", ["csv", "json"])
def test_plan_outputs(tmp_path, ext):
    prob = tmp_path / "p.yaml"
    prob.write_text(GOOD)
    out = tmp_path / f"o.{ext}"
    r = run("plan", str(prob), "--out", str(out), "--rate", "40", "--plot",
            str(tmp_path / "o.png"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "o.png").read_bytes()[:8] == PNG
    if ext == "csv":
        import numpy as np

        data = np.loadtxt(out, delimiter=",", skiprows=1)
        assert data.shape == (81, 9) and data[-1, 0] == 2.0
        assert abs(data[:, 3:5]).max() <= 1.5 * (1 + 1e-6)
        assert abs(data[28, 1] - 0.5) < 1e-9  # the via point at t = 0.7 s
    else:
        doc = json.loads(out.read_text())
        assert doc["status"] == "Solve_Succeeded" and len(doc["t"]) == 81


def test_plan_closed_form_json(tmp_path):
    prob = tmp_path / "p.json"
    prob.write_text(json.dumps({"times": [0, 0.5, 1.0, 1.5, 2.0], "q_start": 0.2,
                                "q_end": 0.8}))
    r = run("plan", str(prob), "--out", str(tmp_path / "o.json"))
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "o.json").read_text())
    assert doc["positions"][0] == [0.2] and len(doc["t"]) == 201


BAD = [
    ("q_start: 0\nq_end: 1\n", "missing field `times`"),
    ("times: [0, 1, 2]\nq_start: 0\nq_end: 1\nq_edn: 2\n", "unknown field `q_edn`"),
    ("times: [0, 2, 1]\nq_start: 0\nq_end: 1\n", "`times` must be strictly increasing"),
    ("times: [0, 1, 2]\nq_start: [0, 0]\nq_end: [1, 1, 1]\n", "`q_end` has 3 joints"),
    ("times: [0, 1, 2]\nq_start: 0\nq_end: true\n", "field `q_end` must be a number"),
    ("times: [0, 1, 2]\nq_start: 0\nq_end: 1\nlimits: {max_velocity: 0.1}\n",
     "`max_velocity` 0.1 .*below the average speed"),
    ("times: [0, 0.5, 1, 1.5, 2]\nq_start: 0.2\nq_end: 0.8\n"
     "limits: {max_velocity: 0.31, max_acceleration: 0.2}\n", "no plan: the limits admit"),
]


@pytest.mark.parametrize("text, match", BAD)
def test_plan_bad_files(tmp_path, text, match):
    import re

    prob = tmp_path / "p.yaml"
    prob.write_text(text)
    out = tmp_path / "o.csv"
    r = run("plan", str(prob), "--out", str(out))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert re.search(match, lines[0]), lines[0]
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["p.yaml"]


def test_plan_bad_arguments(tmp_path):
    prob = tmp_path / "p.yaml"
    prob.write_text(GOOD)
    r = run("plan", str(prob), "--out", str(tmp_path / "o.txt"))
    assert r.returncode == 2 and "--out must end in .csv or .json" in r.stderr
    r = run("plan", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "o.csv"))
    assert r.returncode == 2 and "cannot read" in r.stderr


def test_plan_with_a_robot_urdf_next_to_the_problem(tmp_path):
    import shutil

    import jerkocp as jk

    shutil.copy(jk.robots.urdf_path("appendix_a"), tmp_path / "arm.urdf")
    prob = tmp_path / "p.yaml"
    prob.write_text("duration: 2.0\nstep: 0.1\nq_start: [0, -0.3, 0.4, 0, 0.3, 0]\n"
                    "q_end: [0.5, -0.5, 0.6, 0.4, 0.0, 0.5]\nrobot: arm.urdf\n"
                    "limits: {max_torque: [6000, 14000, 2000, 400, 100, 40]}\n")
    r = run("plan", str(prob), "--out", str(tmp_path / "o.json"))
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "o.json").read_text())
    assert doc["joint_names"][0] == "joint_1" and len(doc["positions"][0]) == 6
