<?xml version="1.0"?>
<!--
  Planar 2-link arm in a vertical plane with the structure of the seed's eq. (46).
  Joints rotate about -y, links lie along x, gravity is -z: then G1 = (m1 lc1 + m2 l1) g cos q1
  + m2 lc2 g cos(q1+q2), as in eq. (46). Derivation of the numbers: docs/theory.md, "Bundled 2-link arm".
    l1 = 0.24 m, m1 = 10 kg, lc1 = 0.12 m, I1 = 0.048 kg m^2 (about the COM, rod of 0.24 m)
    m2 = 5 kg, lc2 = 0.20 m, I2 = 0.017 kg m^2
  give theta2 = m2 l1 lc2 = 0.240, theta3 = m2 lc2^2 + I2 = 0.217, theta4 = m1 lc1 + m2 l1 = 2.4,
  theta5 = m2 lc2 = 1.0 exactly (eq. 47), and theta1 = m1 lc1^2 + I1 + m2 (l1^2 + lc2^2) + I2 = 0.697
  instead of the printed 0.325, which no physical arm has (theta3 (theta1 - theta3) < theta2^2).
  Position limits are the seed's eq. (49); the velocity limit is the larger magnitude of eq. (49).
-->
<robot name="two_link">
  <link name="base">
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="0.08 0.08 0.1"/></geometry>
      <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-4.4" upper="4.1" velocity="10.2" effort="200"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.12 0 0" rpy="0 0 0"/>
      <mass value="10"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.048" iyz="0" izz="0.048"/>
    </inertial>
    <visual>
      <origin xyz="0.12 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.02" length="0.24"/></geometry>
      <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.24 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-7.1" upper="4.2" velocity="4.93" effort="200"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.017" iyz="0" izz="0.017"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.015" length="0.3"/></geometry>
      <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>
    </visual>
  </link>
  <joint name="tool" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
