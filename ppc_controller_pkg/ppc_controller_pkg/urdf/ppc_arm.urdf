<?xml version="1.0"?>
<!--
  The 3-DOF spatial arm of the paper's Section IV.

  m1 = m2 = m3 = 1 kg, l2 = l3 = 0.5 m,
  Iz1 = Ix2 = Ix3 = 4.15e-4 kg m^2, Iy2 = Iz2 = 0.021 kg m^2, Iy3 = Iz3 = 0.0039 kg m^2.

  Conventions (documented in ppc_msgs_notes/robot.md):
  - base_link: z up, gravity 9.81 m/s^2 along -z; the shoulder is at its origin.
  - joint_1 about the vertical z axis of base_link.
  - joint_2 and joint_3 about horizontal axes (-y of their link frames): positive angles raise the link.
  - The x axis of link_2 and link_3 runs along the link; the centres of mass sit at the link mid-points.
  - link_1 has no length (the paper gives none): its mass sits on the joint_1 axis; only Iz1 acts
    on the dynamics, Ixx and Iyy of link_1 are set equal to Iz1 and have no effect.
  - ee_link is a frame at the tip of link_3.
-->
<robot name="ppc_arm">
  <link name="base_link"/>

  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="100" velocity="100"/>
  </joint>

  <link name="link_1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="4.15e-4" ixy="0" ixz="0" iyy="4.15e-4" iyz="0" izz="4.15e-4"/>
    </inertial>
  </link>

  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="100" velocity="100"/>
  </joint>

  <link name="link_2">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="4.15e-4" ixy="0" ixz="0" iyy="0.021" iyz="0" izz="0.021"/>
    </inertial>
  </link>

  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="100" velocity="100"/>
  </joint>

  <link name="link_3">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="4.15e-4" ixy="0" ixz="0" iyy="0.0039" iyz="0" izz="0.0039"/>
    </inertial>
  </link>

  <joint name="ee_joint" type="fixed">
    <parent link="link_3"/>
    <child link="ee_link"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>

  <link name="ee_link"/>
</robot>
