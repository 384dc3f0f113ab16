import contextlib
import io as _io
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import jerkocp as jk
from jerkocp import cli, io

SRC = str(Path(__file__).resolve().parent.parent / "src")
ENV = dict(os.environ, MPLBACKEND="Agg",
           PYTHONPATH=os.pathsep.join([SRC] + ([os.environ["PYTHONPATH"]]
                                               if os.environ.get("PYTHONPATH") else [])))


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
    assert r.returncode == 2
    assert r.stderr == "jerkocp: error: missing `COMMAND` (see `jerkocp --help`)\n"


def test_plan_help_lists_every_option():
    r = run("plan", "--help")
    assert r.returncode == 0
    for opt in ("--out", "--rate", "--plot", "--max-time"):
        assert opt in r.stdout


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


def main_(*argv):
    """``jerkocp argv...`` in-process: (exit status, stderr)."""
    err = _io.StringIO()
    with contextlib.redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, err.getvalue()


def _plan_of(problem):
    pf = io.read_problem(problem)
    return io.solve_problem(pf.kwargs, pf.solver, pf.solver_options)


def test_plan_into_new_folders_and_read_it_back(tmp_path):
    prob = tmp_path / "p.yaml"
    prob.write_text(GOOD)
    out, png = tmp_path / "a" / "b" / "o.csv", tmp_path / "c" / "p.png"
    code, err = main_("plan", prob, "--out", out, "--plot", png, "--rate", "40")
    assert code == 0, err
    traj, sol = _plan_of(prob)
    jc = [float(x) for x in traj.jerk_cost]
    assert err == f"planned 41 nodes over 2 s; jerk integral {jc}; wrote {out} and {png}\n"
    back = io.read_csv(out)
    assert back["joint_names"] is None and back["t"].size == 81
    for key, nu in zip("qvaj", range(4), strict=True):
        np.testing.assert_array_equal(back[key], traj(back["t"], nu))
    assert png.read_bytes()[:8] == PNG
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a", "b", "c", "o.csv", "p.png",
                                                           "p.yaml"]


def test_plan_with_yaml_numbers_solver_options_and_a_time_cap(tmp_path):
    prob = tmp_path / "p.yaml"
    prob.write_text("duration: 2e0\nstep: 5e-2\nq_start: [0, 2e-1]\nq_end: [1e0, -4e-1]\n"
                    "limits: {max_velocity: 1.5e0, max_jerk: 1e3}\n"
                    "solver_options: {tol: 1e-10, max_iter: 500}\n")
    out = tmp_path / "o.json"
    code, err = main_("plan", prob, "--out", out, "--max-time", "60", "--rate", "20")
    assert code == 0, err
    doc = io.read_json(out)
    assert doc["status"] == "Solve_Succeeded" and doc["joint_names"] == ["joint_1", "joint_2"]
    ref = jk.JerkProblem(np.linspace(0, 2, 41), [0, 0.2], [1, -0.4],
                         limits=jk.Limits(max_velocity=1.5, max_jerk=1000.0)).solve(
        tol=1e-10, max_iter=500, max_wall_time=60.0)
    assert doc["jerk_cost"] == [float(x) for x in ref.jerk_cost]
    np.testing.assert_array_equal(doc["q"], ref.trajectory(doc["t"]))
    assert np.abs(doc["j"]).max() <= 1000.0 * (1 + 1e-6)


UR5 = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
       "wrist_2_joint", "wrist_3_joint"]


@pytest.mark.parametrize("joints", [True, False])
def test_plan_with_a_robot_writes_efforts_and_joint_names(tmp_path, joints):
    prob = tmp_path / "p.yaml"
    prob.write_text("duration: 1.0\nstep: 0.1\nq_start: [0, -1.5, 1.2, 0, 0.3, 0]\n"
                    "q_end: [0.5, -1.2, 1.0, 0.4, 0.0, 0.5]\nrobot: ur5\n"
                    "limits: {max_velocity: 3.0}\n"
                    + (f"joints: {json.dumps(UR5)}\n" if joints else ""))
    code, err = main_("plan", prob, "--out", tmp_path / "o.csv", "--rate", "20")
    assert code == 0, err
    code, err = main_("plan", prob, "--out", tmp_path / "o.json", "--rate", "20")
    assert code == 0, err
    header = (tmp_path / "o.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "q_shoulder_pan_joint", "q_shoulder_lift_joint"]
    assert header[-1] == "tau_wrist_3_joint" and len(header) == 31
    c, j = io.read_csv(tmp_path / "o.csv"), io.read_json(tmp_path / "o.json")
    assert c["joint_names"] == j["joint_names"] == UR5
    traj, sol = _plan_of(prob)
    np.testing.assert_allclose(c["tau"], sol.torque(c["t"]), rtol=1e-12, atol=1e-9)
    for key in ("t", "q", "v", "a", "j", "tau"):
        np.testing.assert_array_equal(c[key], j[key])
    msg = io.to_joint_trajectory(sol, 20.0, c["joint_names"])
    np.testing.assert_array_equal([p["effort"] for p in msg["points"]], c["tau"])


@pytest.fixture
def umask_027():
    old = os.umask(0o027)
    yield
    os.umask(old)


def test_plan_honours_the_umask_old_modes_and_symlinks(tmp_path, umask_027):
    prob = tmp_path / "p.json"
    prob.write_text(json.dumps({"times": [0, 1, 2], "q_start": 0, "q_end": 1}))
    assert main_("plan", prob, "--out", tmp_path / "new.csv")[0] == 0
    assert stat.S_IMODE((tmp_path / "new.csv").stat().st_mode) == 0o640
    old = tmp_path / "old.csv"
    old.write_text("old\n")
    old.chmod(0o644)
    assert main_("plan", prob, "--out", old)[0] == 0
    assert stat.S_IMODE(old.stat().st_mode) == 0o644 and old.read_text() != "old\n"
    (tmp_path / "link.json").symlink_to("target.json")
    assert main_("plan", prob, "--out", tmp_path / "link.json")[0] == 0
    assert os.readlink(tmp_path / "link.json") == "target.json"
    assert io.read_json(tmp_path / "target.json")["t"].size == 201


def test_plan_with_a_free_duration_samples_the_solved_duration(tmp_path):
    prob = tmp_path / "p.yaml"
    prob.write_text("times: [0, 0.5, 1, 1.5, 2]\nq_start: 0\nq_end: 1\ntime_weight: 0.5\n")
    code, err = main_("plan", prob, "--out", tmp_path / "o.csv", "--rate", "50")
    assert code == 0, err
    back = io.read_csv(tmp_path / "o.csv")
    traj, sol = _plan_of(prob)
    assert back["t"][-1] == traj.x[-1] != 2.0
    np.testing.assert_array_equal(back["q"][:, 0], traj(back["t"]))


def test_plan_through_waypoints_as_fast_as_the_limits_allow(tmp_path):
    """`waypoints:` without a duration: time_optimal, written and read back; the
    waypoints are passed at the solution's waypoint_times, the limits hold."""
    prob = tmp_path / "p.yaml"
    prob.write_text("waypoints: [[0, 0], [0.5, 0.3], [1.2, -0.2], [1.0, 0.5]]\n"
                    "limits: {max_velocity: 1.0, max_acceleration: 5.0, max_jerk: 50.0}\n"
                    "subdivisions: 3\n")
    code, err = main_("plan", prob, "--out", tmp_path / "o.csv", "--rate", "200")
    assert code == 0, err
    traj, sol = _plan_of(prob)
    fastest = jk.time_optimal([[0, 0], [0.5, 0.3], [1.2, -0.2], [1.0, 0.5]],
                              limits=jk.Limits(max_velocity=1.0, max_acceleration=5.0,
                                               max_jerk=50.0), subdivisions=3)
    assert sol.duration == fastest.duration and traj.x.size == 10
    back = io.read_csv(tmp_path / "o.csv")
    np.testing.assert_array_equal(back["q"], traj(back["t"]))
    assert back["t"][-1] == pytest.approx(sol.duration)
    np.testing.assert_allclose(traj(sol.waypoint_times),
                               [[0, 0], [0.5, 0.3], [1.2, -0.2], [1.0, 0.5]], atol=1e-8)
    assert np.abs(traj(np.linspace(0, sol.duration, 4001), 2)).max() <= 5.0 * (1 + 1e-6)
    # slack: slower by at most that fraction, smoother
    prob.write_text(prob.read_text() + "slack: 0.05\n")
    code, err = main_("plan", prob, "--out", tmp_path / "s.csv")
    assert code == 0, err
    _, slow = _plan_of(prob)
    assert sol.duration < slow.duration <= sol.duration * 1.05 * (1 + 1e-6)  # RTOL
    assert slow.jerk_cost.sum() < sol.jerk_cost.sum()
    # the smoothing on finer intervals: the same cap, smoother still, 6 per segment
    prob.write_text(prob.read_text() + "smooth_subdivisions: 6\n")
    code, err = main_("plan", prob, "--out", tmp_path / "f.csv")
    assert code == 0, err
    traj, fine = _plan_of(prob)
    assert traj.x.size == 3 * 6 + 1
    assert fine.duration <= sol.duration * 1.05 * (1 + 1e-6)
    assert fine.jerk_cost.sum() < slow.jerk_cost.sum()


def test_waypoint_files_name_their_joints(tmp_path):
    """`joints:` with waypoints of two joints (the joint count comes from the waypoints'
    columns: it had been taken as 1 without a vector end state, and the names refused)."""
    prob = tmp_path / "p.yaml"
    body = ("waypoints: [[0, 0], [0.5, 0.3], [1.2, -0.2]]\n"
            "limits: {max_velocity: 1.0, max_acceleration: 5.0, max_jerk: 50.0}\n")
    prob.write_text(body + "joints: [hip, knee]\n")
    code, err = main_("plan", prob, "--out", tmp_path / "o.csv")
    assert code == 0, err
    back = io.read_csv(tmp_path / "o.csv")
    assert list(back["joint_names"]) == ["hip", "knee"] and back["q"].shape[1] == 2
    prob.write_text(body + "joints: [hip, knee, ankle]\n")
    code, err = main_("plan", prob, "--out", tmp_path / "x.csv")
    assert code == 2 and "`joints` has 3 names for 2 joints" in err


def test_plan_through_waypoints_with_a_time_weight(tmp_path):
    prob = tmp_path / "p.yaml"
    prob.write_text("waypoints: [0, 0.5, 1.2, 1.0]\ntime_weight: 2.0\n"
                    "limits: {max_velocity: 0.5}\n")
    code, err = main_("plan", prob, "--out", tmp_path / "o.json")
    assert code == 0, err
    _, sol = _plan_of(prob)
    ref = jk.TimeJerkProblem([0, 0.5, 1.2, 1.0], time_weight=2.0,
                             limits=jk.Limits(max_velocity=0.5)).solve()
    np.testing.assert_array_equal(sol.times, ref.times)
    # on subdivisions, equal intervals between two waypoints unless the file frees them
    for extra, equal in (("subdivisions: 3\n", True),
                         ("subdivisions: 3\nequal_intervals: false\n", False)):
        prob.write_text("waypoints: [0, 0.5, 1.2, 1.0]\ntime_weight: 2.0\n"
                        "limits: {max_velocity: 0.5}\n" + extra)
        code, err = main_("plan", prob, "--out", tmp_path / "o.json")
        assert code == 0, err
        _, sol = _plan_of(prob)
        ref = jk.TimeJerkProblem([0, 0.5, 1.2, 1.0], time_weight=2.0, subdivisions=3,
                                 limits=jk.Limits(max_velocity=0.5),
                                 equal_intervals=equal).solve()
        np.testing.assert_array_equal(sol.times, ref.times)
        spread = np.ptp(np.diff(sol.times).reshape(3, 3), axis=1).max()
        assert (spread < 1e-9 * sol.duration) == equal
