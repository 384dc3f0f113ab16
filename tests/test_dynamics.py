import numpy as np
import pinocchio as pin
import pytest

import jerkocp as jk


@pytest.fixture(scope="module", params=["appendix_a", "ur5", "panda"])
def robot(request):
    return jk.robots.load(request.param)


def test_rnea_equals_pinocchio(robot, rng):
    rnea = jk.inverse_dynamics(robot)
    data = robot.createData()
    lo = np.maximum(robot.lowerPositionLimit, -3.0)
    hi = np.minimum(robot.upperPositionLimit, 3.0)
    for _ in range(25):
        q = rng.uniform(lo, hi)
        v = rng.normal(size=robot.nv) * 2
        a = rng.normal(size=robot.nv) * 5
        ref = pin.rnea(robot, data, q, v, a)
        got = np.asarray(rnea(q, v, a)).ravel()
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())


def test_rnea_derivatives_equal_pinocchio(robot, rng):
    import casadi as ca

    rnea = jk.inverse_dynamics(robot)
    n = robot.nv
    q, v, a = (ca.SX.sym(s, n) for s in "qva")
    tau = rnea(q, v, a)
    jac = ca.Function("j", [q, v, a], [ca.jacobian(tau, q), ca.jacobian(tau, v),
                                        ca.jacobian(tau, a)])
    data = robot.createData()
    for _ in range(5):
        qq = rng.uniform(-2, 2, n)
        vv, aa = rng.normal(size=n), rng.normal(size=n)
        dq, dv, M = pin.computeRNEADerivatives(robot, data, qq, vv, aa)
        got = [np.asarray(x) for x in jac(qq, vv, aa)]
        scale = 1 + np.abs(dq).max()
        np.testing.assert_allclose(got[0], dq, atol=1e-9 * scale)
        np.testing.assert_allclose(got[1], dv, atol=1e-9 * scale)
        np.testing.assert_allclose(got[2], np.triu(M) + np.triu(M, 1).T, atol=1e-9 * scale)


def test_rejects_non_models():
    with pytest.raises(TypeError, match="pinocchio.Model"):
        jk.inverse_dynamics("ur5")
