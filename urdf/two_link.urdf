<?xml version="1.0"?>
<!--
  Two-link planar arm of Moreno-Valenzuela & Gonzalez (IEEE CDC 2006), moving in the vertical x-z plane.
  m1 = 10 kg, m2 = 5 kg, l1 = l2 = 1 m, lc1 = lc2 = 0.5 m, I1 = 10/12, I2 = 5/12 kg m^2 (about each
  link's centre of mass, perpendicular to the plane, i.e. about y). Links point along +x at q = 0
  (horizontal); joint axes are -y so that a positive angle lifts the arm (counter-clockwise seen from -y):
  gravity torque g(0) = (122.6, 24.5) N m. Effort limits 150 and 15 N m.
  Ixx (about the link axis) is a small positive value so that the inertia is physical (triangle inequality).
-->
<robot name="two_link">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1.0"/></material>
  <material name="link1_blue"><color rgba="0.10 0.35 0.85 1.0"/></material>
  <material name="link2_orange"><color rgba="0.95 0.55 0.05 1.0"/></material>
  <material name="tip_red"><color rgba="0.85 0.10 0.10 1.0"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><box size="0.2 0.2 0.2"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="150" velocity="10"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="10"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.8333333333333334" iyz="0" izz="0.8333333333333334"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
      <material name="link1_blue"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="15" velocity="10"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.4166666666666667" iyz="0" izz="0.4166666666666667"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="1.0"/></geometry>
      <material name="link2_orange"/>
    </visual>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tip">
    <visual>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="tip_red"/>
    </visual>
  </link>
</robot>
