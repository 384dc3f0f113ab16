import numpy as np
import pinocchio as pin
import pytest

import jerkocp as jk

# Appendix A of the paper: mass [g], centre of gravity [mm], principal inertia [kg m^2]
APPENDIX_A = [
    (497147.552, (35.658, 13.715, -293.941), (25.209, 26.758, 18.602)),
    (381067.194, (339.805, 159.114, -1140.899), (94.599, 95.029, 4.189)),
    (168279.110, (284.350, 344.144, -2054.813), (3.605, 3.273, 3.767)),
    (70517.414, (-5.762, 105.893, -2151.378), (1.216, 1.274, 2.227)),
    (73632.426, (-13.08, 101.44, -2151.97), (1.268, 1.326, 2.279)),
    (3810.226, (-377.623, -251.623, -2170.703), (0.007, 0.007, 0.008)),
]


def test_appendix_a_data_reproduced():
    model = jk.robots.appendix_a()
    data = model.createData()
    assert model.nq == model.nv == 6
    pin.forwardKinematics(model, data, np.zeros(6))
    mount = pin.SE3(pin.utils.rotate("x", np.pi), np.zeros(3))  # CATIA -> world
    for j, (mass, cog, inertia) in enumerate(APPENDIX_A, start=1):
        Y = model.inertias[j]
        assert Y.mass == pytest.approx(mass / 1000.0, rel=1e-12)
        # centre of gravity after forward kinematics at zero, back in the CATIA frame
        world = data.oMi[j].act(Y.lever)
        catia = mount.actInv(world) * 1000.0
        np.testing.assert_allclose(catia, cog, atol=1e-9)
        np.testing.assert_allclose(np.diag(Y.inertia), inertia, rtol=1e-12)
        assert np.count_nonzero(Y.inertia - np.diag(np.diag(Y.inertia))) == 0
        # frames parallel to the CATIA frame at zero: rotation = the mount's
        np.testing.assert_allclose(data.oMi[j].rotation, mount.rotation, atol=1e-12)
    assert model.gravity.linear.tolist() == [0.0, 0.0, -9.81]
    # the arm stands upright: the wrist is 2.151 m above the floor
    assert data.oMi[6].translation[2] == pytest.approx(2.151)


def test_load_names_and_paths(tmp_path):
    ur5 = jk.robots.load("ur5")
    assert ur5.nq == 6 and ur5.effortLimit.tolist() == [150, 150, 150, 28, 28, 28]
    assert jk.robots.load("ur10").nq == 6
    panda = jk.robots.load("panda")
    assert panda.nq == 7 and "panda_finger_joint1" not in list(panda.names)
    path = jk.robots.urdf_path("ur5")
    assert jk.robots.load(path).nq == 6
    assert jk.robots.load(str(jk.robots.urdf_path("appendix_a"))).nq == 6
    with pytest.raises(ValueError, match="unknown robot 'kuka'"):
        jk.robots.load("kuka")
    with pytest.raises(FileNotFoundError):
        jk.robots.load(tmp_path / "missing.urdf")
    with pytest.raises(TypeError):
        jk.robots.load(5)
    bad = tmp_path / "planar.urdf"
    bad.write_text(
        '<robot name="r"><link name="a"/><link name="b">'
        '<inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" '
        'izz="1"/></inertial></link><joint name="j" type="planar"><parent link="a"/>'
        '<child link="b"/><axis xyz="0 0 1"/></joint></robot>')
    with pytest.raises(ValueError, match="revolute, continuous and prismatic joints only; "
                                         "unsupported: \\[\\('j', 'JointModelPlanar'\\)\\]"):
        jk.robots.load(bad)


def test_limits_from_model():
    lim = jk.Limits.from_model(jk.robots.load("ur5"), max_jerk=40.0, max_torque=None)
    assert lim.max_velocity.tolist() == [3.15, 3.15, 3.15, 3.2, 3.2, 3.2]
    assert lim.max_torque is None and float(lim.max_jerk) == 40.0
    assert lim.min_position[2] == pytest.approx(-np.pi)
    a = jk.Limits.from_model(jk.robots.appendix_a())
    assert a.max_torque.tolist() == [6000, 14000, 2000, 400, 100, 40]
    with pytest.raises(TypeError, match="pinocchio.Model"):
        jk.Limits.from_model("ur5")
    with pytest.raises(TypeError, match="unknown"):
        jk.Limits.from_model(jk.robots.load("ur5"), max_speed=1.0)
