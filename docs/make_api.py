"""Write docs/api.md from the numpydoc docstrings of the public API.

``python docs/make_api.py`` (the test suite checks that docs/api.md is current).
"""

from __future__ import annotations

import inspect
import sys
from pathlib import Path

ITEMS = [
    ("jerkocp", ["ClampedCubicSpline", "minimize_jerk", "minimize_jerk_dense", "JerkPlanner",
                 "Limits", "JerkProblem", "TimeJerkProblem", "time_optimal",
                 "TimeOptimalProblem", "Solution", "solve_many", "inverse_dynamics",
                 "JerkOCPError", "InfeasibleError", "SolverError", "BatchError"]),
    ("jerkocp.laws", ["trigonometric", "cubic", "quintic", "minimum_jerk"]),
    ("jerkocp.robots", ["appendix_a", "load", "urdf_path", "example_robot_data_dir"]),
    ("jerkocp.paper", ["table1", "format_table1", "methods", "nelder_mead", "fig2_data",
                       "fig3_data"]),
    ("jerkocp.io", ["sample", "to_csv", "to_json", "to_joint_trajectory",
                    "from_joint_trajectory", "read_csv", "read_json", "check_samples",
                    "read_problem", "load_problem", "solve_problem"]),
    ("jerkocp.plotting", ["plot_trajectory", "plot_fig2", "plot_fig3", "save"]),
]
METHODS = {"JerkPlanner": ["plan", "nodes", "empty_nodes"],
           "JerkProblem": ["solve", "set_boundary", "position", "velocity", "acceleration",
                           "jerk", "torque", "jerk_integrals", "subject_to", "add_cost"],
           "Limits": ["resolve", "replace", "from_model"],
           "TimeJerkProblem": ["solve"],
           "TimeOptimalProblem": ["solve"],
           "Solution": ["torque"]}


def _sig(obj):
    try:
        return str(inspect.signature(obj))
    except (TypeError, ValueError):
        return "(...)"


def render() -> str:
    import importlib

    out = ["# API reference", "",
           "Generated from the docstrings by `python docs/make_api.py`; the test suite "
           "fails when this page and the code disagree.", ""]
    for modname, names in ITEMS:
        mod = importlib.import_module(modname)
        out += [f"## `{modname}`", ""]
        doc = inspect.getdoc(mod)
        if doc and modname != "jerkocp":
            out += [doc.split("\n\n")[0], ""]
        for name in names:
            obj = getattr(mod, name)
            kind = "class" if inspect.isclass(obj) else "function"
            out += [f"### {kind} `{modname}.{name}{_sig(obj)}`", "", "```text",
                    inspect.getdoc(obj) or "(no docstring)", "```", ""]
            for meth in METHODS.get(name, []):
                m = getattr(obj, meth)
                out += [f"#### `{name}.{meth}{_sig(m)}`", "", "```text",
                        inspect.getdoc(m) or "(no docstring)", "```", ""]
    return "\n".join(out)


if __name__ == "__main__":
    path = Path(__file__).with_name("api.md")
    path.write_text(render())
    print(f"wrote {path}", file=sys.stderr)
