<?xml version="1.0"?>
<!-- my_arm with a hand mesh from the package my_arm_description and a finger joint without an
     effort limit: as a URDF written outside its package (e.g. by xacro) -->
<robot name="my_arm_gripper">
  <link name="base"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/> <child link="upper_arm"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.5" upper="2.5" effort="60" velocity="3"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.25 0 0"/> <mass value="3"/>
      <inertia ixx="0.004" iyy="0.065" izz="0.065" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/> <child link="forearm"/>
    <origin xyz="0.5 0 0"/> <axis xyz="0 -1 0"/>
    <limit lower="-2.5" upper="2.5" effort="25" velocity="3"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0.2 0 0"/> <mass value="1.5"/>
      <inertia ixx="0.002" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="wrist" type="continuous">
    <parent link="forearm"/> <child link="hand"/>
    <origin xyz="0.4 0 0"/> <axis xyz="1 0 0"/>
    <limit effort="5" velocity="5"/>
  </joint>
  <link name="hand">
    <inertial>
      <origin xyz="0.03 0 0.02"/> <mass value="0.4"/>
      <inertia ixx="0.0004" iyy="0.0005" izz="0.0005" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.03 0 0"/>
      <geometry><mesh filename="package://my_arm_description/meshes/hand.stl"/></geometry>
    </visual>
  </link>
  <joint name="finger" type="prismatic">
    <parent link="hand"/> <child link="finger_link"/>
    <origin xyz="0.06 0 0"/> <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.12" velocity="0.1"/>
  </joint>
  <link name="finger_link">
    <inertial>
      <origin xyz="0.01 0 0"/> <mass value="0.1"/>
      <inertia ixx="2e-5" iyy="2e-5" izz="2e-5" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual><geometry><box size="0.02 0.01 0.01"/></geometry></visual>
  </link>
</robot>
