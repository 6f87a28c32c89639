<?xml version="1.0"?>
<package format="3">
  <name>my_arm_description</name>
  <version>0.1.0</version>
  <description>The meshes of examples/ros_ws/my_arm_gripper.urdf (an oft_control example).</description>
  <maintainer email="nobody@example.com">oft_control</maintainer>
  <license>BSD-3-Clause</license>
</package>
