import numpy as np
import pytest

from jerkocp import paper

# Table 1 as printed in the paper (rad^2/s^5), steps 0.2, 0.1, 0.04, 0.02 s
PRINTED = {
    "Trigonometric variation": ("(44)", [1.3520, 1.3520, 1.3520, 1.3520]),
    "Cubic polynomial variation": ("(46)", [1.6200, 1.6200, 1.6200, 1.6200]),
    "MATLAB spline curve": ("(12)", [1.4140, 1.3615, 1.3528, 1.3521]),
    "Gasparetto and Zanotto spline": ("(12)", [1.3631, 1.3547, 1.3524, 1.3521]),
    "Original optimization": ("(12)", [1.3613, 1.3528, 1.3505, 1.3501]),
    "MATLAB optimization": ("(12)", [1.3629, 1.3547, 1.3524, 1.3521]),
    "Variational optimization": ("(42)", [1.3500, 1.3500, 1.3500, 1.3500]),
}


@pytest.fixture(scope="module")
def table():
    return paper.table1()


def test_every_entry_matches_the_paper(table):
    assert table["steps"] == [0.2, 0.1, 0.04, 0.02]
    assert [r["method"] for r in table["rows"]] == list(PRINTED)
    for row in table["rows"]:
        formula, printed = PRINTED[row["method"]]
        assert row["formula"] == formula
        assert [f"{v:.4f}" for v in row["values"]] == [f"{v:.4f}" for v in printed]


def test_ordering_facts(table):
    vals = {r["method"]: np.array(r["values"]) for r in table["rows"]}
    # the original optimisation beats every other numerical method on every grid
    for name in ("MATLAB spline curve", "Gasparetto and Zanotto spline", "MATLAB optimization"):
        assert np.all(vals["Original optimization"] < vals[name])
    assert np.all(vals["Original optimization"] > vals["Variational optimization"])


def test_format_has_every_row(table):
    text = paper.format_table1(table)
    assert text.count("\n") == 2 + len(PRINTED)
    assert "1.3505" in text and "1.4140" in text


def test_grid():
    assert paper.grid(0.02).size == 101 and paper.grid(0.2)[-1] == 2.0
