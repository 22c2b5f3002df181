<!-- Baxter's left arm with a felt pen, from the URDF of baxter_common 1.2.0 (baxter_description/urdf/baxter.urdf).
     Frame of this file: the URDF torso frame (scene.xml places the torso in the thesis's world).
     Body positions and quaternions (w x y z) as in the URDF joint origins; every joint is a hinge about
     its local z with damping 0.7 and the URDF limits; masses, centres of mass and full inertia tensors
     of the URDF links; capsules of radius 0.06 m (0.05 m, 0.04 m near the wrist) as visual shapes,
     with collisions disabled (the replay is kinematic). The pen tip is 0.147012 m beyond the hand flange
     along the flange z axis (site "pen_tip"). Position actuators (ctrl = joint angle in rad) with the
     URDF effort limits; gravcomp="1" on every arm body so the servos hold poses without steady error.
     Joint names are the SDK's without the "left_" prefix, which scene.xml adds. -->
<mujoco model="baxter_left_arm">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <default>
    <default class="arm">
      <joint type="hinge" axis="0 0 1" damping="0.7" frictionloss="0" armature="0.01"/>
      <geom type="capsule" contype="0" conaffinity="0" size="0.06" rgba="0.5 0.1 0.1 1"/>
      <position kp="5000" kv="150"/>
      <default class="wrist">
        <geom size="0.05" rgba="0.15 0.15 0.15 1"/>
        <position kp="800" kv="15"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="torso" pos="0 0 0">
      <geom name="torso" type="box" pos="-0.06 0 0.2" size="0.14 0.19 0.32" contype="0" conaffinity="0"
            rgba="0.25 0.25 0.25 1"/>
      <body name="arm_mount" pos="0.024645 0.219645 0.118588" quat="0.923879181092213 0 0 0.38268428076468186">
        <body name="upper_shoulder" childclass="arm" pos="0.055695 0 0.011038" gravcomp="1">
          <joint name="s0" range="-1.70167993878 1.70167993878"/>
          <inertial pos="0.01783 0.00086 0.19127" mass="5.70044"
                    fullinertia="0.04709102262 0.03766976455 0.03595988478 0.00012787556 0.00614870039 0.00078086899"/>
          <geom name="upper_shoulder" fromto="0 0 0 0 0 0.27035"/>
          <body name="lower_shoulder" pos="0.069 0 0.27035" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
            <joint name="s1" range="-2.147 1.047"/>
            <inertial pos="0.06845 0.00269 -0.00529" mass="3.22698"
                      fullinertia="0.01175209419 0.0278859752 0.02078749298 -0.00030096398 0.00207675762 -0.00018821993"/>
            <geom name="lower_shoulder" fromto="0 0 0 0.102 0 0"/>
            <body name="upper_elbow" pos="0.102 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
              <joint name="e0" range="-3.05417993878 3.05417993878"/>
              <inertial pos="-0.00276 0.00132 0.18086" mass="4.31272"
                        fullinertia="0.02661733557 0.02844355207 0.01248008322 0.00029270634 0.00392189887 0.0010838933"/>
              <geom name="upper_elbow" fromto="0 0 0 0 0 0.26242"/>
              <body name="lower_elbow" pos="0.069 0 0.26242" quat="0.5 -0.5 -0.5 -0.5" gravcomp="1">
                <joint name="e1" range="-0.05 2.618"/>
                <inertial pos="0.02611 0.00159 -0.01117" mass="2.07206"
                          fullinertia="0.00711582686 0.01318227876 0.00926852064 0.00036036173 0.0007459496 -0.00019663418"/>
                <geom name="lower_elbow" fromto="0 0 0 0.10359 0 0"/>
                <body name="upper_forearm" childclass="wrist" pos="0.10359 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
                  <joint name="w0" range="-3.059 3.059"/>
                  <inertial pos="-0.00168 0.0046 0.13952" mass="2.24665"
                            fullinertia="0.01667742825 0.01675457264 0.0037463115 0.00018403705 0.00018657629 -0.00064732352"/>
                  <geom name="upper_forearm" fromto="0 0 0 0 0 0.2707" rgba="0.5 0.1 0.1 1"/>
                  <body name="lower_forearm" pos="0.01 0 0.2707" quat="0.5 -0.5 -0.5 -0.5" gravcomp="1">
                    <joint name="w1" range="-1.57079632679 2.094"/>
                    <inertial pos="0.06041 0.00697 0.006" mass="1.60979"
                              fullinertia="0.00387607152 0.00700537914 0.0055275524 -0.00044384784 -0.00021115038 0.00015348067"/>
                    <geom name="lower_forearm" fromto="0 0 0 0.115975 0 0" size="0.045"/>
                    <body name="wrist" pos="0.115975 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
                      <joint name="w2" range="-3.059 3.059"/>
                      <inertial pos="0.00198 0.00125 0.01855" mass="0.35093"
                                fullinertia="0.00025289155 0.0002688601 0.0003074118 0.00000575311 -0.00000159345 -0.00000519818"/>
                      <geom name="wrist" type="cylinder" fromto="0 0 0 0 0 0.09" size="0.04"/>
                      <body name="hand" pos="0 0 0.11355" gravcomp="1">
                        <inertial pos="0.01093 0.00042 -0.01532" mass="0.19125"
                                  fullinertia="0.00017588 0.00021166377 0.00023745397 0.00000147073 0.0000243633 0.00000172689"/>
                        <geom name="hand" type="cylinder" fromto="0 0 -0.0464 0 0 0" size="0.04" rgba="0.6 0.6 0.6 1"/>
                        <geom name="pen" type="cylinder" fromto="0 0 0 0 0 0.137" size="0.008" rgba="0.1 0.3 0.9 1"/>
                        <geom name="pen_nib" type="capsule" fromto="0 0 0.137 0 0 0.145012" size="0.002" rgba="0.05 0.05 0.05 1"/>
                        <site name="flange" pos="0 0 0" size="0.01"/>
                        <site name="pen_tip" pos="0 0 0.147012" size="0.003" rgba="1 0 0 1"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="s0" class="arm" joint="s0" ctrlrange="-1.70167993878 1.70167993878" forcerange="-50 50"/>
    <position name="s1" class="arm" joint="s1" ctrlrange="-2.147 1.047" forcerange="-50 50"/>
    <position name="e0" class="arm" joint="e0" ctrlrange="-3.05417993878 3.05417993878" forcerange="-50 50"/>
    <position name="e1" class="arm" joint="e1" ctrlrange="-0.05 2.618" forcerange="-50 50"/>
    <position name="w0" class="wrist" joint="w0" ctrlrange="-3.059 3.059" forcerange="-15 15"/>
    <position name="w1" class="wrist" joint="w1" ctrlrange="-1.57079632679 2.094" forcerange="-15 15"/>
    <position name="w2" class="wrist" joint="w2" ctrlrange="-3.059 3.059" forcerange="-15 15"/>
  </actuator>
</mujoco>
