<?xml version="1.0"?>
<!--
  The paper's 2-DOF planar case (section III-C): the suspended platform and its load
  restricted to the y-z plane of the world. One actuated swing joint q1 (about the world x;
  cable 1 and the platform swing together, the platform's inertia about the swing axis
  included) and one passive load joint q2 (about the platform's x). Same lengths and masses
  as urdf/suspended_platform.urdf; the platform's yaw and the second swing plane are absent.

  `wrench_frame` is the yaw-free cable frame C: at the platform's centre, x_C along +y of
  cable 1 (where a positive q1 swings the platform). The only wrench component is the
  horizontal force Fx along x_C.
-->
<robot name="planar_double_pendulum" xmlns:drake="http://drake.mit.edu">
  <material name="crane_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="cable_black"><color rgba="0.08 0.08 0.08 1"/></material>
  <material name="frame_blue"><color rgba="0.15 0.35 0.75 1"/></material>
  <material name="load_brown"><color rgba="0.6 0.42 0.25 1"/></material>

  <link name="crane">
    <visual>
      <origin xyz="0 0 0.06"/>
      <geometry><box size="0.12 0.6 0.12"/></geometry>
      <material name="crane_grey"/>
    </visual>
  </link>
  <joint name="crane_weld" type="fixed">
    <parent link="world"/>
    <child link="crane"/>
  </joint>

  <link name="cable1">
    <inertial>
      <origin xyz="0 0 -0.75"/>
      <mass value="0.15"/>
      <inertia ixx="0.028125" iyy="0.028125" izz="0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.75"/>
      <geometry><cylinder radius="0.006" length="1.5"/></geometry>
      <material name="cable_black"/>
    </visual>
  </link>
  <joint name="q1" type="continuous">
    <parent link="crane"/>
    <child link="cable1"/>
    <axis xyz="1 0 0"/>
  </joint>
  <frame name="wrench_frame" link="cable1" xyz="0 0 -1.5" rpy="0 0 1.5707963267948966"/>

  <link name="platform">
    <inertial>
      <mass value="4.06"/>
      <inertia ixx="0.0646" iyy="0.0646" izz="0.0682" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.12" length="0.06"/></geometry>
      <material name="frame_blue"/>
    </visual>
    <visual>
      <geometry><box size="0.04 0.85 0.03"/></geometry>
      <material name="frame_blue"/>
    </visual>
  </link>
  <joint name="platform_weld" type="fixed">
    <parent link="cable1"/>
    <child link="platform"/>
    <origin xyz="0 0 -1.5"/>
  </joint>

  <link name="cable2">
    <inertial>
      <origin xyz="0 0 -0.375"/>
      <mass value="0.1"/>
      <inertia ixx="0.0046875" iyy="0.0046875" izz="0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.375"/>
      <geometry><cylinder radius="0.004" length="0.75"/></geometry>
      <material name="cable_black"/>
    </visual>
  </link>
  <joint name="q2" type="continuous">
    <parent link="platform"/>
    <child link="cable2"/>
    <axis xyz="1 0 0"/>
  </joint>

  <link name="load">
    <inertial>
      <mass value="1.4"/>
      <inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <geometry><box size="0.16 0.16 0.16"/></geometry>
      <material name="load_brown"/>
    </visual>
  </link>
  <joint name="load_weld" type="fixed">
    <parent link="cable2"/>
    <child link="load"/>
    <origin xyz="0 0 -0.75"/>
  </joint>
</robot>
