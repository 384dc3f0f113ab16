"""The documentation stays true to the code."""

import re
import runpy
import sys
from pathlib import Path

ROOT = Path(__file__).parent.parent


def test_api_reference_is_current():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        mod = runpy.run_path(str(ROOT / "docs" / "make_api.py"))
    finally:
        sys.path.pop(0)
    assert (ROOT / "docs" / "api.md").read_text() == mod["render"](), \
        "docs/api.md is stale: run `python docs/make_api.py`"


def _python_blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def test_readme_and_tutorial_code_runs():
    for name in ("README.md", "docs/tutorial.md"):
        ns = {}
        for block in _python_blocks(ROOT / name):
            exec(compile(block, name, "exec"), ns)  # noqa: S102 - our own documentation


def test_theory_states_the_three_errata():
    text = (ROOT / "docs" / "theory.md").read_text()
    for eq in ("eq. (2)", "eq. (21)", "eqs. (39)-(40)"):
        assert "Erratum" in text and eq in text


def test_readme_commands():
    text = (ROOT / "README.md").read_text()
    assert "make demo" in text and "make test" in text
    assert "make test" in (ROOT / ".ci" / "run").read_text()
