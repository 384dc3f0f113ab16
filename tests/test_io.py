import json
import os
import stat
from types import SimpleNamespace

import numpy as np
import pytest

import jerkocp as jk
from jerkocp import io


@pytest.fixture
def traj():
    return jk.minimize_jerk(np.linspace(0.0, 1.3, 27), [0.0, 1.0], [1.0, -1.0], [0.2, 0.0])


def fake_solution(traj, names=None, robot=True):
    """A Solution-shaped object: ``trajectory``, ``torque(t)`` (or none), names."""
    def torque(t):
        if not robot:
            raise ValueError("this problem has no `robot`: torques are not defined.")
        t = np.atleast_1d(t)
        return np.column_stack([10 * t, -t ** 2])

    return SimpleNamespace(trajectory=traj, torque=torque, joint_names=names,
                           status="Solve_Succeeded", iterations=7, solve_time=0.25,
                           jerk_cost=traj.jerk_cost)


@pytest.fixture(scope="module")
def robot_solution():
    model = jk.robots.appendix_a()
    prob = jk.JerkProblem(np.linspace(0.0, 2.0, 11), [0, -0.3, 0.4, 0, 0.3, 0],
                          [0.5, -0.5, 0.6, 0.4, 0.0, 0.5], robot=model)
    return prob.solve()


def test_sample_includes_both_ends_and_equals_the_trajectory(traj):
    s = io.sample(traj, 10.0)  # 1.3 s at 10 Hz: 14 samples
    assert s["t"][0] == 0.0 and s["t"][-1] == pytest.approx(1.3)
    assert s["t"].size == 14
    s = io.sample(traj, 7.0)  # 1.3 s is not a whole number of periods: end appended
    assert s["t"][-1] == pytest.approx(1.3) and np.all(np.diff(s["t"]) > 0)
    for key, nu in zip("qvaj", range(4), strict=True):
        np.testing.assert_array_equal(s[key], traj(s["t"], nu))
    assert "tau" not in s
    with pytest.raises(ValueError, match="`rate`"):
        io.sample(traj, 0.0)


def test_sample_of_a_solution_carries_its_torques(traj):
    s = io.sample(fake_solution(traj), 10.0)
    np.testing.assert_array_equal(s["tau"], np.column_stack([10 * s["t"], -s["t"] ** 2]))
    assert "tau" not in io.sample(fake_solution(traj, robot=False), 10.0)


def test_csv_round_trip(traj, tmp_path):
    path = tmp_path / "out.csv"
    s = io.to_csv(traj, path, 50.0)
    lines = path.read_text().splitlines()
    assert lines[0] == "t,q_1,q_2,v_1,v_2,a_1,a_2,j_1,j_2"
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (s["t"].size, 9)
    np.testing.assert_array_equal(data[:, 0], s["t"])
    np.testing.assert_array_equal(data[:, 1:3], traj(s["t"]))
    np.testing.assert_array_equal(data[:, 7:9], traj(s["t"], 3))
    back = io.read_csv(path)
    assert back["joint_names"] is None and set(back) == {"t", "q", "v", "a", "j",
                                                         "joint_names"}
    for key in "tqvaj":
        np.testing.assert_array_equal(back[key], s[key])
    io.to_csv(traj, tmp_path / "again.csv", 50.0, back["joint_names"])
    assert (tmp_path / "again.csv").read_bytes() == path.read_bytes()


def test_csv_with_names_and_torques_round_trips(traj, tmp_path):
    path = tmp_path / "out.csv"
    sol = fake_solution(traj, names=["shoulder, left", 'wrist "2"'])
    s = io.to_csv(sol, path, 20.0)
    header = path.read_text().splitlines()[0]
    assert header == ('t,"q_shoulder, left","q_wrist ""2""","v_shoulder, left",'
                      '"v_wrist ""2""","a_shoulder, left","a_wrist ""2""","j_shoulder, left",'
                      '"j_wrist ""2""","tau_shoulder, left","tau_wrist ""2"""')
    back = io.read_csv(path)
    assert back["joint_names"] == ["shoulder, left", 'wrist "2"']
    for key in ("t", "q", "v", "a", "j", "tau"):
        np.testing.assert_array_equal(back[key], s[key])
    io.to_csv(traj, tmp_path / "b.csv", 20.0, joint_names=["x", "y"])  # names given win
    assert io.read_csv(tmp_path / "b.csv")["joint_names"] == ["x", "y"]


def test_four_joints_with_torques_and_five_without_are_told_apart(tmp_path):
    t = np.linspace(0, 1, 5)
    s5 = jk.minimize_jerk(t, np.zeros(5), np.ones(5))  # 1 + 4 * 5 = 21 columns
    s4 = jk.minimize_jerk(t, np.zeros(4), np.ones(4))  # 1 + 5 * 4 = 21 columns
    sol4 = SimpleNamespace(trajectory=s4, torque=lambda t: np.ones((np.size(t), 4)))
    io.to_csv(s5, tmp_path / "a.csv", 10.0)
    io.to_csv(sol4, tmp_path / "b.csv", 10.0)
    a, b = io.read_csv(tmp_path / "a.csv"), io.read_csv(tmp_path / "b.csv")
    assert a["q"].shape == (11, 5) and "tau" not in a
    assert b["q"].shape == (11, 4) and b["tau"].shape == (11, 4)


def test_json_and_joint_trajectory_round_trip(traj, tmp_path):
    doc = io.to_json(traj, tmp_path / "out.json", 20.0, ["a", "b"])
    back = json.loads((tmp_path / "out.json").read_text())
    assert back == doc
    assert back["joint_names"] == ["a", "b"] and back["jerk_cost"] == list(traj.jerk_cost)
    np.testing.assert_array_equal(np.array(back["positions"]), traj(np.array(doc["t"])))
    msg = io.to_joint_trajectory(traj, 100.0, ["a", "b"])
    msg = json.loads(json.dumps(msg))
    t, q, v, a = io.from_joint_trajectory(msg)
    s = io.sample(traj, 100.0)
    np.testing.assert_allclose(t, s["t"], atol=1e-9)
    np.testing.assert_array_equal(q, s["q"])
    np.testing.assert_array_equal(v, s["v"])
    np.testing.assert_array_equal(a, s["a"])
    assert set(msg["points"][3]) >= {"positions", "velocities", "accelerations",
                                     "time_from_start"}
    assert msg["points"][3]["effort"] == []
    assert msg["points"][-1]["time_from_start"] == {"sec": 1, "nanosec": 300000000}
    with pytest.raises(ValueError, match="`joint_names`"):
        io.to_joint_trajectory(traj, 10.0, ["only one"])


def test_json_of_a_solution_carries_torques_status_and_names(traj, tmp_path):
    sol = fake_solution(traj, names=["hip", "knee"])
    doc = io.to_json(sol, tmp_path / "o.json", 10.0, extra={"note": "hello"})
    back = io.read_json(tmp_path / "o.json")
    assert back["joint_names"] == ["hip", "knee"] == doc["joint_names"]
    assert (back["status"], back["iterations"], back["solve_time"]) == (
        "Solve_Succeeded", 7, 0.25)
    assert back["note"] == "hello" and back["rate"] == 10.0
    s = io.sample(sol, 10.0)
    for key in ("t", "q", "v", "a", "j", "tau"):
        np.testing.assert_array_equal(back[key], s[key])
    assert json.loads((tmp_path / "o.json").read_text())["torques"] == s["tau"].tolist()


def test_a_real_robot_solution_gives_efforts_everywhere(robot_solution, tmp_path):
    sol = robot_solution
    msg = io.to_joint_trajectory(sol, 10.0)
    t = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
                  for p in msg["points"]])
    np.testing.assert_allclose(np.array([p["effort"] for p in msg["points"]]),
                               sol.torque(t), rtol=1e-12, atol=1e-9)
    names = getattr(sol, "joint_names", None) or [f"joint_{i + 1}" for i in range(6)]
    assert msg["joint_names"] == list(names)
    s = io.to_csv(sol, tmp_path / "o.csv", 10.0)
    np.testing.assert_array_equal(io.read_csv(tmp_path / "o.csv")["tau"], s["tau"])
    np.testing.assert_array_equal(s["tau"], sol.torque(s["t"]))
    # a Solution without a robot: no torques, no `tau` columns
    plain = jk.JerkProblem(np.linspace(0, 1, 6), 0.0, 1.0,
                           limits=jk.Limits(max_velocity=2.0)).solve()
    io.to_csv(plain, tmp_path / "p.csv", 10.0)
    assert "tau" not in io.read_csv(tmp_path / "p.csv")
    assert io.to_joint_trajectory(plain, 10.0)["points"][0]["effort"] == []


def test_writers_take_an_open_text_file(traj, tmp_path):
    with open(tmp_path / "o.csv", "w", newline="") as f:
        io.to_csv(traj, f, 10.0)
    assert io.read_csv(tmp_path / "o.csv")["q"].shape == (14, 2)
    with open(tmp_path / "o.json", "w") as f:
        io.to_json(traj, f, 10.0)
    with open(tmp_path / "o.json") as f:
        assert io.read_json(f)["joint_names"] == ["joint_1", "joint_2"]


def test_write_atomic_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "x.csv"
    with pytest.raises(TypeError, match="`text`"):
        io.write_atomic(target, 123)  # not text
    assert list(tmp_path.iterdir()) == []


def test_missing_folders_are_created(traj, tmp_path):
    io.to_csv(traj, tmp_path / "a" / "b" / "o.csv", 10.0)
    assert io.read_csv(tmp_path / "a" / "b" / "o.csv")["t"].size == 14


@pytest.fixture
def umask_027():
    old = os.umask(0o027)
    yield
    os.umask(old)


def test_new_files_honour_the_umask_and_old_files_keep_their_mode(traj, tmp_path,
                                                                 umask_027):
    io.to_csv(traj, tmp_path / "new.csv", 10.0)
    assert stat.S_IMODE((tmp_path / "new.csv").stat().st_mode) == 0o640
    old = tmp_path / "old.csv"
    old.write_text("old")
    old.chmod(0o604)
    io.to_csv(traj, old, 10.0)
    assert stat.S_IMODE(old.stat().st_mode) == 0o604 and old.read_text() != "old"
    io.to_csv(traj, tmp_path / "made" / "o.csv", 10.0)
    assert stat.S_IMODE((tmp_path / "made").stat().st_mode) == 0o750


def test_a_symlink_stays_a_link_and_its_target_is_written(traj, tmp_path):
    (tmp_path / "real.json").write_text("{}")
    (tmp_path / "link.json").symlink_to("real.json")
    io.to_json(traj, tmp_path / "link.json", 10.0)
    assert (tmp_path / "link.json").is_symlink()
    assert os.readlink(tmp_path / "link.json") == "real.json"
    assert io.read_json(tmp_path / "real.json")["t"].size == 14
    (tmp_path / "dangling.csv").symlink_to("sub/target.csv")
    io.to_csv(traj, tmp_path / "dangling.csv", 10.0)
    assert (tmp_path / "sub" / "target.csv").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling.csv", "link.json",
                                                          "real.json", "sub"]


def test_an_impossible_target_is_an_oserror_naming_it(traj, tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(NotADirectoryError) as info:
        io.to_csv(traj, tmp_path / "file" / "sub" / "o.csv", 10.0)
    assert info.value.filename == str(tmp_path / "file" / "sub" / "o.csv")
    with pytest.raises(IsADirectoryError):
        io.to_csv(traj, tmp_path, 10.0)
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root may write any file")
def test_a_read_only_target_is_refused_not_replaced(traj, tmp_path):
    old = tmp_path / "old.csv"
    old.write_text("keep")
    old.chmod(0o444)
    with pytest.raises(PermissionError):
        io.to_csv(traj, old, 10.0)
    assert old.read_text() == "keep" and [p.name for p in tmp_path.iterdir()] == ["old.csv"]


def test_a_target_we_may_not_write_is_refused_even_as_root(traj, tmp_path, monkeypatch):
    old = tmp_path / "old.csv"
    old.write_text("keep")
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if os.fspath(p) == str(old)
                        else real_access(p, mode))
    with pytest.raises(PermissionError) as info:
        io.to_csv(traj, old, 10.0)
    assert info.value.filename == str(old)
    assert old.read_text() == "keep" and [p.name for p in tmp_path.iterdir()] == ["old.csv"]


def _write(tmp_path, text, name="p.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_load_problem_yaml_and_json(tmp_path):
    kw, solver = io.load_problem(_write(tmp_path, """
duration: 2.0
step: 0.5
q_start: [0.0, 1.0]
q_end: 1.0
via: [[0.7, [0.5, 0.8]], {time: 1.2, position: 0.9}]
limits: {max_velocity: [2.0, 3.0]}
robot: ur5
"""))
    assert kw["times"].tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert kw["limits"].max_velocity.tolist() == [2.0, 3.0]
    assert kw["robot"].nq == 6 and solver == "ipopt"
    assert kw["via"][1][0] == 1.2
    kw, _ = io.load_problem(_write(tmp_path, json.dumps(
        {"times": [0, 1, 2], "q_start": 0, "q_end": 1}), "p.json"))
    traj, sol = io.solve_problem(kw)
    assert sol is None and traj.jerk_cost == pytest.approx(
        jk.minimize_jerk([0, 1, 2], 0, 1).jerk_cost)


@pytest.mark.parametrize("text, match", [
    ("q_start: 0\nq_end: 1\n", "missing field `times`"),
    ("times: [0, 1]\nq_end: 1\n", "missing field `q_start`"),
    ("times: [0, 1]\nq_start: 0\nq_end: 1\nv_strat: 0\n", "unknown field `v_strat`.*v_start"),
    ("times: [0, 1]\nq_start: 0\nq_end: 1\nlimits: {max_vel: 1}\n",
     "unknown field `limits.max_vel`"),
    ("times: [0, 1]\nq_start: zero\nq_end: 1\n", "field `q_start` must be a number"),
    ("times: 5\nq_start: 0\nq_end: 1\n", "field `times` must be a list"),
    ("duration: 2\nq_start: 0\nq_end: 1\n", "missing field `step`"),
    ("duration: 2\nstep: 0.3\nq_start: 0\nq_end: 1\n", "whole number"),
    ("times: [0, 1]\nq_start: 0\nq_end: 1\nlimits: {max_velocity: -1}\n",
     "`max_velocity` must be positive"),
    ("times: [0, 1]\nq_start: 0\nq_end: 1\nrobot: kuka\n", "field `robot`"),
    ("times: [0, 1]\nq_start: 0\nq_end: 1\nlimits: 3\n", "field `limits` must be a mapping"),
    ("[1, 2]\n", "mapping of fields"),
    ("times: [0, 1\n", "not valid YAML"),
])
def test_bad_problem_files(tmp_path, text, match):
    with pytest.raises(io.ProblemError, match=match):
        io.load_problem(_write(tmp_path, text))
