<!-- Baxter's left arm in the thesis's V-REP world (frame fitted to the author's forward kinematics,
     IJCNN2017-2 ForwardKinematicsWithoutVREP.ipynb; see lsmarm/robots/baxter.py): the URDF torso frame at world
     (0, -0.2003, 0.9244) m, rotated +90 degrees about world z, joint angles used as they are; the robot
     faces +y. A table whose top is at the pen height of the thesis (Z original 739.93 mm), a floor and
     lights. Names from baxter_left_arm.xml get the prefix "left_" (joints left_s0 ... left_w2, site
     left_pen_tip). Keyframes: the SDK's untuck pose, the square/triangle start and the circle start
     (E0 = W0 = W2 = 0), as in lsmarm/robots/baxter.py. -->
<mujoco model="baxter_left_arm_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <model name="arm" file="baxter_left_arm.xml"/>
    <texture name="floor" type="2d" builtin="checker" width="512" height="512" rgb1="0.75 0.75 0.72" rgb2="0.65 0.65 0.62"/>
    <material name="floor" texture="floor" texrepeat="6 6"/>
    <material name="table" rgba="0.93 0.93 0.9 1"/>
    <material name="wood" rgba="0.45 0.3 0.2 1"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.5 -1.0 3.0" dir="-0.2 0.4 -1" diffuse="0.7 0.7 0.7" castshadow="true"/>
    <light name="fill" pos="-1.5 1.5 2.5" dir="0.5 -0.5 -1" diffuse="0.3 0.3 0.3" castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.1" material="floor"/>
    <!-- table top at z = 0.73993 m, under the shapes' workspace in front of the left arm -->
    <body name="table" pos="-0.3 0.35 0">
      <geom name="table_top" type="box" pos="0 0 0.72993" size="0.45 0.35 0.01" material="table"/>
      <geom name="leg1" type="box" pos="0.4 0.3 0.36" size="0.025 0.025 0.36" material="wood"/>
      <geom name="leg2" type="box" pos="-0.4 0.3 0.36" size="0.025 0.025 0.36" material="wood"/>
      <geom name="leg3" type="box" pos="0.4 -0.3 0.36" size="0.025 0.025 0.36" material="wood"/>
      <geom name="leg4" type="box" pos="-0.4 -0.3 0.36" size="0.025 0.025 0.36" material="wood"/>
    </body>
    <geom name="pedestal" type="cylinder" pos="0 -0.2003 0.3" size="0.2 0.3" contype="0" conaffinity="0"
          rgba="0.2 0.2 0.2 1"/>
    <frame name="torso_frame" pos="0 -0.2003 0.9244" quat="0.7071067811865476 0 0 0.7071067811865476">
      <attach model="arm" body="torso" prefix="left_"/>
    </frame>
  </worldbody>
  <keyframe>
    <key name="untuck" qpos="-0.08 -1.0 -1.19 1.94 0.67 1.03 -0.50" ctrl="-0.08 -1.0 -1.19 1.94 0.67 1.03 -0.50"/>
    <key name="square_start" qpos="-0.59881723 -0.64028174 0 2.04201794 0 0.20936458 0"
         ctrl="-0.59881723 -0.64028174 0 2.04201794 0 0.20936458 0"/>
    <key name="circle_start" qpos="-0.94075072 -0.58277339 0 1.7745688 0 0.41333145 0"
         ctrl="-0.94075072 -0.58277339 0 1.7745688 0 0.41333145 0"/>
  </keyframe>
</mujoco>
