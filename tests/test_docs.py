"""The documentation stays true to the code."""

import re
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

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


#: ``print(a, b)  # -> 0.5 [0.4] Solve_Succeeded (a note)``: what the line prints
_PRINTED = re.compile(r"^(\s*)print\((.*)\)\s+# -> ([^(]*?)\s*(\(.*)?$")


def _flat(values):
    out = []
    for v in values:
        if isinstance(v, str):
            out.append(v)
        else:
            out.extend(float(x) for x in np.ravel(np.asarray(v, dtype=float)))
    return out


def _expect(want, *values):
    """Compare what a documented ``print`` prints with the numbers and words of its
    comment: a number matches to half a unit of its last printed digit (``1.3501...``:
    the digits shown are a prefix of the value's), a word exactly."""
    tokens = [t for t in re.split(r"[\s,\[\]]+", want) if t]
    got = _flat(values)
    assert len(tokens) == len(got), f"documented {want!r}, printed {values!r}"
    for tok, g in zip(tokens, got, strict=True):
        if not re.fullmatch(r"[-+]?\d[\d.]*(e[-+]?\d+)?(\.\.\.)?", tok):
            assert tok == g, f"documented {want!r}, printed {values!r}"
            continue
        prefix = tok.endswith("...")
        mant, _, exp = tok.rstrip(".").partition("e")
        decimals = len(mant.partition(".")[2])
        unit = 10.0 ** (int(exp or 0) - decimals)
        w = float(tok.rstrip("."))
        err = (g - w) * np.sign(w) if prefix else abs(g - w)
        ok = 0 <= err < unit if prefix else err <= 0.5 * unit * (1 + 1e-9)
        assert ok, f"documented {want!r}, printed {values!r}: {tok} vs {g!r}"


def _checked(block):
    lines = []
    for line in block.splitlines():
        m = _PRINTED.match(line)
        lines.append(f"{m[1]}_expect({m[3]!r}, {m[2]})" if m else line)
    return "\n".join(lines)


def test_readme_and_tutorial_code_runs_and_prints_what_they_say():
    documented = 0
    for name in ("README.md", "docs/tutorial.md"):
        ns = {"_expect": _expect}
        for block in _python_blocks(ROOT / name):
            documented += sum(bool(_PRINTED.match(x)) for x in block.splitlines())
            exec(compile(_checked(block), name, "exec"), ns)  # noqa: S102 - our own docs
    assert documented >= 6


def test_the_printed_value_check_can_fail():
    _expect("0.5 [0.4] Solve_Succeeded 1.35...", 0.52, np.array([0.4]), "Solve_Succeeded",
            1.359)
    for want, got in (("0.5", 0.56), ("1.35...", 1.36), ("1.35...", 1.349), ("ok", "no"),
                      ("1 2", 1.0)):
        with pytest.raises(AssertionError):
            _expect(want, got)


def test_readme_commands():
    text = (ROOT / "README.md").read_text()
    assert "make demo" in text and "make test" in text
    assert "make test" in (ROOT / ".ci" / "run").read_text()
