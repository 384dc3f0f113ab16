"""Problem files: YAML 1.2 numbers, solver options, joint names, and what they refuse."""

import json

import numpy as np
import pytest

import jerkocp as jk
from jerkocp import io
from jerkocp.problem_file import yaml_loader

UR5 = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
       "wrist_2_joint", "wrist_3_joint"]


def _write(tmp_path, text, name="p.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _yaml(text):
    import yaml

    return yaml.load(text, Loader=yaml_loader())  # noqa: S506 - our safe loader


def test_yaml_reads_numbers_without_a_dot_and_the_1_2_core_schema():
    doc = _yaml("a: 1e-2\nb: 1e3\nc: -2.5E+1\nd: .5\ne: 010\nf: 0x1f\ng: 0o17\n"
                "h: .inf\ni: -.Inf\nj: 3\nk: 1.\n")
    assert doc == {"a": 0.01, "b": 1000.0, "c": -25.0, "d": 0.5, "e": 10, "f": 31,
                   "g": 15, "h": float("inf"), "i": float("-inf"), "j": 3, "k": 1.0}
    assert isinstance(doc["b"], float) and isinstance(doc["j"], int)
    doc = _yaml("a: yes\nb: no\nc: on\nd: true\ne: ~\nf:\ng: 1:30\nh: '1e3'\ni: 2024-01-01\n")
    assert doc == {"a": "yes", "b": "no", "c": "on", "d": True, "e": None, "f": None,
                   "g": "1:30", "h": "1e3", "i": "2024-01-01"}
    assert np.isnan(_yaml("x: .nan")["x"])
    base = _yaml("a: &b {x: 1, y: 2}\nc: {<<: *b, y: 3}\n")  # merge keys still work
    assert base["c"] == {"x": 1, "y": 3}


def test_a_problem_with_yaml_numbers_and_solver_options(tmp_path):
    pf = io.read_problem(_write(tmp_path, """
duration: 2e0
step: 1e-1
q_start: [0, 2e-1]
q_end: [1, -4e-1]
limits: {max_velocity: 1.5e0, max_jerk: 1e3}
solver_options: {tol: 1e-10, max_iter: 300, mu_strategy: adaptive}
"""))
    assert pf.kwargs["times"].size == 21 and pf.kwargs["limits"].max_jerk == 1000.0
    assert pf.solver_options == {"tol": 1e-10, "max_iter": 300, "mu_strategy": "adaptive"}
    assert pf.needs_nlp and pf.n_dof == 2 and pf.joint_names is None
    traj, sol = io.solve_problem(pf.kwargs, pf.solver, pf.solver_options)
    assert sol.status == "Solve_Succeeded"
    ref = jk.JerkProblem(**pf.kwargs).solve(tol=1e-10, max_iter=300, mu_strategy="adaptive")
    np.testing.assert_allclose(traj.c, ref.trajectory.c, rtol=0, atol=1e-12)


def test_solver_options_reach_the_solver(tmp_path):
    pf = io.read_problem(_write(tmp_path, """
duration: 2
step: 0.05
q_start: [0.0, 0.2]
q_end: [1.0, -0.4]
limits: {max_velocity: 0.8}
solver_options: {max_iter: 1}
"""))
    with pytest.raises(jk.SolverError) as info:
        io.solve_problem(pf.kwargs, pf.solver, pf.solver_options)
    assert info.value.status == "Maximum_Iterations_Exceeded"


def test_solver_options_send_an_unlimited_problem_to_the_solver(tmp_path):
    pf = io.read_problem(_write(tmp_path, "times: [0, 1, 2]\nq_start: 0\nq_end: 1\n"
                                          "solver_options: {tol: 1e-12}\n"))
    traj, sol = io.solve_problem(pf.kwargs, pf.solver, pf.solver_options)
    assert sol is not None and sol.solver == "ipopt"
    assert traj.jerk_cost == pytest.approx(jk.minimize_jerk([0, 1, 2], 0, 1).jerk_cost)


def test_joints_name_the_columns_and_are_checked_against_the_robot(tmp_path):
    pf = io.read_problem(_write(tmp_path, "times: [0, 1]\nq_start: [0, 0]\nq_end: [1, 1]\n"
                                          "joints: [left, right]\n"))
    assert pf.joint_names == ["left", "right"]
    text = ("times: [0, 1]\nq_start: [0, 0, 0, 0, 0, 0]\nq_end: [1, 1, 1, 1, 1, 1]\n"
            "robot: ur5\n")
    pf = io.read_problem(_write(tmp_path, text))
    assert pf.joint_names == UR5  # the model's names by default
    pf = io.read_problem(_write(tmp_path, text + f"joints: {json.dumps(UR5)}\n"))
    assert pf.joint_names == UR5 and pf.n_dof == 6
    swapped = UR5[:2] + [UR5[3], UR5[2]] + UR5[4:]
    with pytest.raises(io.ProblemError) as info:
        io.read_problem(_write(tmp_path, text + f"joints: {json.dumps(swapped)}\n"))
    assert str(info.value) == (
        "field `joints` must follow the robot's joint order (" + ", ".join(UR5) + "): "
        "`joints[2]` is 'wrist_1_joint', the model's is 'elbow_joint'")


def test_json_files_take_the_same_fields(tmp_path):
    path = _write(tmp_path, json.dumps({
        "duration": 1, "step": 0.25, "q_start": [0, 1], "q_end": [1, 0],
        "joints": ["a", "b"], "solver_options": {"max_iter": 50},
        "limits": {"max_velocity": 3}}), "p.json")
    pf = io.read_problem(path)
    assert pf.kwargs["times"].tolist() == [0, 0.25, 0.5, 0.75, 1.0]
    assert pf.joint_names == ["a", "b"] and pf.solver_options == {"max_iter": 50}


def test_the_grid_is_checked_before_it_is_allocated(tmp_path, monkeypatch):
    text = "duration: 1e6\nstep: 1e-6\nq_start: 0\nq_end: 1\n"
    with pytest.raises(io.ProblemError) as info:
        io.read_problem(_write(tmp_path, text))
    assert str(info.value) == (
        "fields `duration` 1e+06 s and `step` 1e-06 s give 1000000000001 nodes of 1 "
        "joint, which would need about 87.3 TiB; the memory budget is 1 GiB (set "
        "JERKOCP_MAX_MEMORY to change it)")
    # the NLP needs far more per node than the closed form
    text = "duration: 100\nstep: 1e-3\nq_start: 0\nq_end: 1\n"
    assert io.read_problem(_write(tmp_path, text)).kwargs["times"].size == 100001
    with pytest.raises(io.ProblemError, match=r"100001 nodes of 1 joint for the NLP"):
        io.read_problem(_write(tmp_path, text + "limits: {max_velocity: 1}\n"))
    monkeypatch.setenv("JERKOCP_MAX_MEMORY", "8G")
    assert io.read_problem(_write(tmp_path, text + "limits: {max_velocity: 1}\n"))


@pytest.mark.parametrize("size, expected", [("512M", 2**29), ("4G", 2**32), ("1.5k", 1536),
                                            ("1000", 1000), ("2GiB", 2**31), ("", 2**30)])
def test_the_memory_budget_is_read_from_the_environment(monkeypatch, size, expected):
    from jerkocp import _budget

    monkeypatch.setenv("JERKOCP_MAX_MEMORY", size)
    assert _budget.budget() == expected
