import numpy as np
import pytest

from jerkocp._validation import as_joint_values, as_positions, as_times


def test_times_accepts_lists_and_ints():
    t = as_times([0, 1, 3])
    assert t.dtype == float and t.tolist() == [0.0, 1.0, 3.0]


@pytest.mark.parametrize(
    "times, exc, match",
    [
        ([0.0], ValueError, "at least two"),
        ([], ValueError, "at least two"),
        ([[0.0, 1.0]], ValueError, "one-dimensional"),
        ([0.0, np.nan, 1.0], ValueError, "finite"),
        ([0.0, np.inf], ValueError, "finite"),
        ([0.0, 1.0, 1.0], ValueError, "strictly increasing"),
        ([0.0, 2.0, 1.0], ValueError, "strictly increasing"),
        (["a", "b"], TypeError, "real numbers"),
        ([0.0, 1j], TypeError, "real numbers"),
        (None, TypeError, "None"),
        ([[0.0, 1.0], [2.0]], ValueError, "rectangular"),
        ([True, False], TypeError, "real numbers"),
    ],
)
def test_times_rejected(times, exc, match):
    with pytest.raises(exc, match=match) as info:
        as_times(times)
    assert "`times`" in str(info.value)


def test_joint_values_broadcast_and_disagree():
    jd = as_joint_values(q_start=0.0, q_end=[1.0, 2.0])
    assert jd.n_dof == 2 and not jd.scalar
    assert jd.values["q_start"].tolist() == [0.0, 0.0]
    jd = as_joint_values(q_start=0.0, q_end=1.0, a_start=None)
    assert jd.scalar and jd.values["a_start"] is None
    with pytest.raises(ValueError, match="`q_end` has 3 joints but `q_start` has 2"):
        as_joint_values(q_start=[0.0, 1.0], q_end=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="`v_end`.*finite"):
        as_joint_values(v_end=[0.0, np.nan])
    with pytest.raises(ValueError, match="`q_start`.*1-D"):
        as_joint_values(q_start=[[0.0]])
    with pytest.raises(TypeError, match="`v_start`"):
        as_joint_values(v_start="fast")


def test_positions_shape():
    with pytest.raises(ValueError, match=r"`positions` must have shape \(3,\)"):
        as_positions([0.0, 1.0], 3)
    with pytest.raises(ValueError, match="finite"):
        as_positions([0.0, np.nan, 1.0], 3)
    assert as_positions(np.zeros((3, 2)), 3).shape == (3, 2)
