import numpy as np
import pytest

from jerkocp import Limits


def test_scalars_and_per_joint_resolve():
    lim = Limits(max_velocity=1.0, max_acceleration=[1.0, 2.0, 3.0], min_position=-1.0)
    assert lim.n_dof == 3
    r = lim.resolve(3)
    assert r.max_velocity.tolist() == [1.0, 1.0, 1.0]
    assert r.max_acceleration.tolist() == [1.0, 2.0, 3.0]
    assert r.max_jerk is None and r.max_position is None
    assert r.min_position.tolist() == [-1.0] * 3
    with pytest.raises(ValueError, match="`max_acceleration` has 3 joints but the problem has 2"):
        lim.resolve(2)
    assert Limits().is_empty() and not Limits(max_jerk=1.0).is_empty()
    assert lim == Limits(max_velocity=1.0, max_acceleration=[1.0, 2.0, 3.0], min_position=-1.0)
    assert "max_velocity=1.0" in repr(lim)


def test_immutable_and_replace():
    lim = Limits(max_velocity=1.0)
    with pytest.raises(AttributeError):
        lim.max_velocity = 2.0
    lim2 = lim.replace(max_velocity=None, max_jerk=5.0)
    assert lim2.max_velocity is None and float(lim2.max_jerk) == 5.0
    with pytest.raises(TypeError, match="unknown"):
        lim.replace(max_speed=1.0)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(max_velocity=0.0), ValueError, "`max_velocity` must be positive"),
        (dict(max_velocity=-1.0), ValueError, "`max_velocity` must be positive"),
        (dict(max_acceleration=-np.inf), ValueError, "`max_acceleration` must be positive"),
        (dict(min_position=np.inf), ValueError, "`min_position` must be finite or -inf"),
        (dict(max_position=[0.0, -np.inf]), ValueError, "`max_position` must be finite or inf"),
        (dict(max_jerk=[1.0, np.nan]), ValueError, "`max_jerk`"),
        (dict(max_torque="big"), TypeError, "`max_torque`"),
        (dict(max_torque=[[1.0]]), ValueError, "`max_torque`"),
        (dict(max_torque=[]), ValueError, "`max_torque` must not be empty"),
        (dict(min_position=np.nan), ValueError, "`min_position`"),
        (dict(min_position=1.0, max_position=0.0), ValueError, "less than"),
        (dict(max_velocity=[1.0, 2.0], max_jerk=[1.0, 2.0, 3.0]), ValueError, "disagree"),
    ],
)
def test_bad_limits(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        Limits(**kwargs)
