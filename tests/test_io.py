import json

import numpy as np
import pytest

import jerkocp as jk
from jerkocp import io


@pytest.fixture
def traj():
    return jk.minimize_jerk(np.linspace(0.0, 1.3, 27), [0.0, 1.0], [1.0, -1.0], [0.2, 0.0])


def test_sample_includes_both_ends_and_equals_the_trajectory(traj):
    s = io.sample(traj, 10.0)  # 1.3 s at 10 Hz: 14 samples
    assert s["t"][0] == 0.0 and s["t"][-1] == pytest.approx(1.3)
    assert s["t"].size == 14
    s = io.sample(traj, 7.0)  # 1.3 s is not a whole number of periods: end appended
    assert s["t"][-1] == pytest.approx(1.3) and np.all(np.diff(s["t"]) > 0)
    for key, nu in zip("qvaj", range(4), strict=True):
        np.testing.assert_array_equal(s[key], traj(s["t"], nu))
    with pytest.raises(ValueError, match="`rate`"):
        io.sample(traj, 0.0)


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


def test_json_and_joint_trajectory_round_trip(traj, tmp_path):
    doc = io.to_json(traj, tmp_path / "out.json", 20.0, ["a", "b"])
    back = json.loads((tmp_path / "out.json").read_text())
    assert back["joint_names"] == ["a", "b"]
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
    assert msg["points"][-1]["time_from_start"] == {"sec": 1, "nanosec": 300000000}
    with pytest.raises(ValueError, match="`joint_names`"):
        io.to_joint_trajectory(traj, 10.0, ["only one"])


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


def test_write_atomic_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "x.csv"
    with pytest.raises(TypeError):
        io.write_atomic(target, 123)  # not text
    assert list(tmp_path.iterdir()) == []
