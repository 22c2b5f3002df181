<!-- Chapter-3 planar 2-DOF arm (thesis section 3.2.1; the author's IJCNN2017 simulation_2DoF_Arm_physics.py): two hinges about world z in the horizontal plane,
     l1 = l2 = 0.5 m, centres of mass at 0.25 m, m1 = m2 = 1 kg, I1 = I2 = 0.03 kg m^2 about z,
     torque motors (gear 1, unlimited), no gravity, no friction, no damping, no armature.
     Joint ranges are the thesis's encoding ranges (Figure 3.3): theta1 in [-pi/6, pi], theta2 in [0, pi]. -->
<mujoco model="planar2dof">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.0005" integrator="RK4" gravity="0 0 0">
    <flag contact="disable" frictionloss="disable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 0 1" damping="0" armature="0" frictionloss="0" limited="true"/>
    <geom type="capsule" contype="0" conaffinity="0" size="0.03"/>
    <motor gear="1" ctrllimited="false"/>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.9 0.9 0.9" rgb2="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" pos="0 0 -0.05" size="1.2 1.2 0.01" material="grid"/>
    <body name="link1" pos="0 0 0">
      <joint name="theta1" range="-0.5235987755982988 3.141592653589793"/>
      <inertial pos="0.25 0 0" mass="1" diaginertia="0.001 0.03 0.03"/>
      <geom name="link1" fromto="0 0 0 0.5 0 0" rgba="0.2 0.4 0.8 1"/>
      <body name="link2" pos="0.5 0 0">
        <joint name="theta2" range="0 3.141592653589793"/>
        <inertial pos="0.25 0 0" mass="1" diaginertia="0.001 0.03 0.03"/>
        <geom name="link2" fromto="0 0 0 0.5 0 0" rgba="0.8 0.4 0.2 1"/>
        <site name="hand" pos="0.5 0 0" size="0.02"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="tau1" joint="theta1"/>
    <motor name="tau2" joint="theta2"/>
  </actuator>
</mujoco>
