<!--
  A two-link arm in the vertical x-z plane, written for examples/mujoco_loop (not compiled from
  oft_control's URDF): the "real" arm of a user's loop. It differs from the model the controller
  is built for (the bundled two_link: m1 = 10 kg, m2 = 5 kg, l = 1 m) on purpose: link 1 is 5 %
  heavier with its centre of mass 2 cm further out, and each joint has its own rotor inertia
  (armature) and viscous damping, which the controller's rigid-body regressor does not model.
  Joint axes are -y (a positive angle lifts the arm), links point along +x at q = 0, gravity -z.
  Motors: gear 1, torque limits 150 and 15 N·m (the controller saturates to the same limits).
-->
<mujoco model="mujoco_loop_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0005" integrator="RK4" gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <geom type="box" size="0.1 0.1 0.1" pos="0 0 -0.1" rgba="0.35 0.35 0.38 1"/>
    <body name="link1">
      <joint name="joint1" type="hinge" axis="0 -1 0" range="-3.14159 3.14159"
             armature="0.05" damping="0.5"/>
      <inertial pos="0.52 0 0" mass="10.5" diaginertia="0.01 0.9 0.9"/>
      <geom type="capsule" fromto="0 0 0 1 0 0" size="0.05" rgba="0.10 0.35 0.85 1"/>
      <body name="link2" pos="1 0 0">
        <joint name="joint2" type="hinge" axis="0 -1 0" range="-3.14159 3.14159"
               armature="0.01" damping="0.1"/>
        <inertial pos="0.5 0 0" mass="5" diaginertia="0.005 0.4166667 0.4166667"/>
        <geom type="capsule" fromto="0 0 0 1 0 0" size="0.04" rgba="0.95 0.55 0.05 1"/>
        <site name="tip" pos="1 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor1" joint="joint1" gear="1" ctrlrange="-150 150"/>
    <motor name="motor2" joint="joint2" gear="1" ctrlrange="-15 15"/>
  </actuator>
</mujoco>
