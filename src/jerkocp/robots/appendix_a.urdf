<?xml version="1.0"?>
<!--
  The six-axis industrial robot of Lupu & Negroiu, Appendix A, in SI units.

  Frames. Every link frame is parallel to the common CATIA frame of Appendix A in the
  zero pose (all joint rpy are 0), and its origin is the joint that moves the link.
  Each <inertial> is Appendix A verbatim: mass [kg] = mass [g] / 1000, origin = the
  centre of gravity [m] minus the link frame origin, principal moments about the centre
  of gravity with the inertia axes parallel to the CATIA axes (products of inertia 0).
  The Base mass (51.325 kg) is its volume times 1 g/cm^3, not 7.85 g/cm^3 as the other
  rows; the base does not move, so joint torques do not depend on it.

  Mounting and gravity. The centres of gravity lie along -z (base -68 mm, wrist
  -2151 mm): the CATIA z axis points down. The robot stands on the floor, so the fixed
  joint "mount" turns the CATIA frame by pi about x into the world frame, whose z
  points up; standard gravity (0, 0, -9.81) m/s^2 in the world then acts along +z of
  the CATIA frame. The base does not move.

  Joint axes and origins (the paper gives none; chosen as a plausible heavy 6R arm with
  the usual kinematic structure: vertical turret axis, two parallel horizontal axes,
  a spherical-like wrist), in the CATIA frame [mm]:
    joint_1: origin (0, 0, -135), axis (0, 0, 1)
    joint_2: origin (340, 0, -600), axis (0, 1, 0)
    joint_3: origin (340, 0, -1900), axis (0, 1, 0)
    joint_4: origin (150, 0, -2151), axis (1, 0, 0)
    joint_5: origin (-13, 0, -2151), axis (0, 1, 0)
    joint_6: origin (-200, 0, -2151), axis (1, 0, 0)
  joint_1: the turret axis through the base centre, at the top of the 135 mm base.
  joint_2: the shoulder, 340 mm ahead of joint_1 (link 2 hangs at x = 340 mm) and
           600 mm up; joint_3: the elbow, 1300 mm above the shoulder (link 2, 1.3 m,
           has its centre of gravity 541 mm above the shoulder).
  joint_4: forearm roll along x at the forearm height -2151 mm (links 4 and 5 sit
           there), 150 mm behind the elbow; joint_5: wrist bend about y at x = -13 mm
           (the centre of gravity of link 5); joint_6: flange roll along x, 187 mm on.
  Limits: velocity and position limits of a 500 kg-class industrial arm. Effort limits:
  joints 2 and 3 have 14000 and 2000 N m, about twice their largest static gravity
  torque over the position range (7029 and 987 N m); joint 1 (vertical axis, no gravity
  load) and the wrist joints 4-6 (largest gravity torques 156, 17 and 9 N m) have round
  figures of the same class. See docs/robot-model.md.
-->
<robot name="appendix_a">
  <link name="world"/>
  <joint name="mount" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="3.141592653589793 0 0"/>
  </joint>
  <link name="base_link">
    <inertial>
      <origin xyz="0.000031 -0.000248 -0.067663" rpy="0 0 0"/>
      <mass value="51.324555"/>
      <!-- Appendix A gives no inertia for the fixed base: a placeholder -->
      <inertia ixx="1.0" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>
    </inertial>
  </link>
  <link name="link_1">
    <inertial>
      <origin xyz="0.035658 0.013715 -0.158941" rpy="0 0 0"/>
      <mass value="497.147552"/>
      <inertia ixx="25.209" ixy="0" ixz="0" iyy="26.758" iyz="0" izz="18.602"/>
    </inertial>
  </link>
  <link name="link_2">
    <inertial>
      <origin xyz="-0.000195 0.159114 -0.540899" rpy="0 0 0"/>
      <mass value="381.067194"/>
      <inertia ixx="94.599" ixy="0" ixz="0" iyy="95.029" iyz="0" izz="4.189"/>
    </inertial>
  </link>
  <link name="link_3">
    <inertial>
      <origin xyz="-0.055650 0.344144 -0.154813" rpy="0 0 0"/>
      <mass value="168.279110"/>
      <inertia ixx="3.605" ixy="0" ixz="0" iyy="3.273" iyz="0" izz="3.767"/>
    </inertial>
  </link>
  <link name="link_4">
    <inertial>
      <origin xyz="-0.155762 0.105893 -0.000378" rpy="0 0 0"/>
      <mass value="70.517414"/>
      <inertia ixx="1.216" ixy="0" ixz="0" iyy="1.274" iyz="0" izz="2.227"/>
    </inertial>
  </link>
  <link name="link_5">
    <inertial>
      <origin xyz="-0.000080 0.101440 -0.000970" rpy="0 0 0"/>
      <mass value="73.632426"/>
      <inertia ixx="1.268" ixy="0" ixz="0" iyy="1.326" iyz="0" izz="2.279"/>
    </inertial>
  </link>
  <link name="link_6">
    <inertial>
      <origin xyz="-0.177623 -0.251623 -0.019703" rpy="0 0 0"/>
      <mass value="3.810226"/>
      <inertia ixx="0.007" ixy="0" ixz="0" iyy="0.007" iyz="0" izz="0.008"/>
    </inertial>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0.000000 0.000000 -0.135000" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.23" upper="3.23" velocity="1.4" effort="6000"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.340000 0.000000 -0.465000" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.27" upper="0.79" velocity="1.2" effort="14000"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.000000 0.000000 -1.300000" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" velocity="1.2" effort="2000"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="-0.190000 0.000000 -0.251000" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.11" upper="6.11" velocity="1.8" effort="400"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="-0.163000 0.000000 0.000000" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.18" upper="2.18" velocity="1.8" effort="100"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="-0.187000 0.000000 0.000000" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.11" upper="6.11" velocity="2.6" effort="40"/>
  </joint>
</robot>
