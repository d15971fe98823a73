<mujoco model="cpg_quadruped">
  <!--
    A small robot-dog quadruped for cpg-mj, sized like a Unitree Go1 (12.0 kg, thigh and calf
    0.213 m, bent knees behind the hips, feet 0.26 m apart side to side). Primitives only. Robot only: scene.xml adds floor, lights and sky. See ../README.md for how it was
    sized and how the gains were chosen.

    Legs: LF (left front), RF, LH (left hind), RH. Per leg an abduction joint (x axis, held
    stiffly at 0), a hip joint (y axis, fore-aft swing) and a knee joint (y axis). Joint
    axes follow Go1: a positive hip angle swings the foot backward and a more negative knee
    angle folds the leg (lifts the foot).
  -->
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="quadruped">
      <joint frictionloss="0.05"/>
      <geom condim="3" friction="0.8 0.02 0.01"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.5 0.5" damping="0.1" armature="0.01"/>
        <position kp="100" kv="2.5" ctrlrange="-0.5 0.5" forcerange="-24 24"/>
      </default>
      <default class="hip">
        <joint axis="0 1 0" range="-0.3 2.1" damping="0.1" armature="0.01"/>
        <position kp="60" kv="1.5" ctrlrange="-0.3 2.1" forcerange="-24 24"/>
      </default>
      <default class="knee">
        <joint axis="0 1 0" range="-2.6 -1.0" damping="0.1" armature="0.02"/>
        <position kp="100" kv="4.0" ctrlrange="-2.6 -1.0" forcerange="-35 35"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <geom group="3" rgba="0.8 0.3 0.3 0.4"/>
        <default class="foot">
          <geom type="sphere" size="0.022" mass="0.05" friction="1.0 0.02 0.01" priority="1"/>
          <site type="sphere" size="0.026" group="4" rgba="0.2 0.9 0.2 0.3"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="shell" rgba="0.82 0.84 0.86 1" specular="0.5" shininess="0.6"/>
    <material name="dark" rgba="0.13 0.14 0.16 1" specular="0.3" shininess="0.4"/>
    <material name="accent" rgba="0.95 0.55 0.10 1" specular="0.4" shininess="0.5"/>
    <material name="rubber" rgba="0.05 0.05 0.05 1" specular="0.1" shininess="0.1"/>
    <material name="lens" rgba="0.10 0.35 0.80 1" specular="0.9" shininess="0.9"/>
  </asset>

  <worldbody>
    <body name="torso" pos="0 0 0.3" childclass="quadruped">
      <freejoint name="root"/>
      <camera name="track" mode="trackcom" pos="0.1 -1.25 0.35" xyaxes="1 0 0 0 0.3 1"/>
      <site name="imu" pos="0 0 0" size="0.01" group="4"/>
      <!-- collision and mass -->
      <geom name="torso" class="collision" type="box" size="0.19 0.095 0.055" mass="3.5"/>
      <!-- battery and head sit forward so that the centre of mass is over the middle of the
        feet; the knee motor (thigh_*_motor) sits at the hip as on Go1 -->
      <geom name="battery" class="visual" type="box" size="0.04 0.05 0.03" pos="0.15 0 -0.01"
        mass="1.5" material="dark"/>
      <!-- looks -->
      <geom name="torso_visual" class="visual" type="box" size="0.19 0.094 0.054"
        material="shell"/>
      <geom name="torso_stripe" class="visual" type="box" size="0.192 0.096 0.012"
        pos="0 0 0.02" material="dark"/>
      <geom name="torso_top" class="visual" type="box" size="0.12 0.06 0.008" pos="-0.02 0 0.056"
        material="accent"/>
      <geom name="head" class="visual" type="box" size="0.03 0.075 0.04" pos="0.2 0 0.005"
        mass="0.4" material="dark"/>
      <geom name="eye_left" class="visual" type="cylinder" size="0.014 0.004"
        pos="0.231 0.035 0.015" zaxis="1 0 0" material="lens"/>
      <geom name="eye_right" class="visual" type="cylinder" size="0.014 0.004"
        pos="0.231 -0.035 0.015" zaxis="1 0 0" material="lens"/>

      <body name="abad_LF" pos="0.1881 0.04675 0">
        <joint name="abduction_LF" class="abduction"/>
        <geom name="abad_LF" class="collision" type="cylinder" size="0.04 0.03" zaxis="0 1 0"
          pos="0 0.04 0" mass="0.55"/>
        <geom name="abad_LF_visual" class="visual" type="cylinder" size="0.04 0.03"
          zaxis="0 1 0" pos="0 0.04 0" material="dark"/>
        <body name="thigh_LF" pos="0 0.08 0">
          <joint name="hip_LF" class="hip"/>
          <geom name="thigh_LF" class="collision" type="capsule" size="0.02"
            fromto="0 0 0 0 0 -0.213" mass="0.3"/>
          <geom name="thigh_LF_visual" class="visual" type="capsule" size="0.024"
            fromto="0 0 0 0 0 -0.2" material="shell"/>
          <geom name="thigh_LF_motor" class="visual" type="cylinder" size="0.035 0.022"
            zaxis="0 1 0" mass="0.55" material="accent"/>
          <body name="calf_LF" pos="0 0 -0.213">
            <joint name="knee_LF" class="knee"/>
            <geom name="calf_LF" class="collision" type="capsule" size="0.013"
              fromto="0 0 0 0 0 -0.19" mass="0.2"/>
            <geom name="calf_LF_visual" class="visual" type="capsule" size="0.015"
              fromto="0 0 0 0 0 -0.2" material="dark"/>
            <geom name="knee_LF_visual" class="visual" type="sphere" size="0.024"
              material="shell"/>
            <geom name="foot_LF" class="foot" pos="0 0 -0.213"/>
            <geom name="foot_LF_visual" class="visual" type="sphere" size="0.022"
              pos="0 0 -0.213" material="rubber"/>
            <site name="foot_LF" class="foot" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="abad_RF" pos="0.1881 -0.04675 0">
        <joint name="abduction_RF" class="abduction"/>
        <geom name="abad_RF" class="collision" type="cylinder" size="0.04 0.03" zaxis="0 1 0"
          pos="0 -0.04 0" mass="0.55"/>
        <geom name="abad_RF_visual" class="visual" type="cylinder" size="0.04 0.03"
          zaxis="0 1 0" pos="0 -0.04 0" material="dark"/>
        <body name="thigh_RF" pos="0 -0.08 0">
          <joint name="hip_RF" class="hip"/>
          <geom name="thigh_RF" class="collision" type="capsule" size="0.02"
            fromto="0 0 0 0 0 -0.213" mass="0.3"/>
          <geom name="thigh_RF_visual" class="visual" type="capsule" size="0.024"
            fromto="0 0 0 0 0 -0.2" material="shell"/>
          <geom name="thigh_RF_motor" class="visual" type="cylinder" size="0.035 0.022"
            zaxis="0 1 0" mass="0.55" material="accent"/>
          <body name="calf_RF" pos="0 0 -0.213">
            <joint name="knee_RF" class="knee"/>
            <geom name="calf_RF" class="collision" type="capsule" size="0.013"
              fromto="0 0 0 0 0 -0.19" mass="0.2"/>
            <geom name="calf_RF_visual" class="visual" type="capsule" size="0.015"
              fromto="0 0 0 0 0 -0.2" material="dark"/>
            <geom name="knee_RF_visual" class="visual" type="sphere" size="0.024"
              material="shell"/>
            <geom name="foot_RF" class="foot" pos="0 0 -0.213"/>
            <geom name="foot_RF_visual" class="visual" type="sphere" size="0.022"
              pos="0 0 -0.213" material="rubber"/>
            <site name="foot_RF" class="foot" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="abad_LH" pos="-0.1881 0.04675 0">
        <joint name="abduction_LH" class="abduction"/>
        <geom name="abad_LH" class="collision" type="cylinder" size="0.04 0.03" zaxis="0 1 0"
          pos="0 0.04 0" mass="0.55"/>
        <geom name="abad_LH_visual" class="visual" type="cylinder" size="0.04 0.03"
          zaxis="0 1 0" pos="0 0.04 0" material="dark"/>
        <body name="thigh_LH" pos="0 0.08 0">
          <joint name="hip_LH" class="hip"/>
          <geom name="thigh_LH" class="collision" type="capsule" size="0.02"
            fromto="0 0 0 0 0 -0.213" mass="0.3"/>
          <geom name="thigh_LH_visual" class="visual" type="capsule" size="0.024"
            fromto="0 0 0 0 0 -0.2" material="shell"/>
          <geom name="thigh_LH_motor" class="visual" type="cylinder" size="0.035 0.022"
            zaxis="0 1 0" mass="0.55" material="accent"/>
          <body name="calf_LH" pos="0 0 -0.213">
            <joint name="knee_LH" class="knee"/>
            <geom name="calf_LH" class="collision" type="capsule" size="0.013"
              fromto="0 0 0 0 0 -0.19" mass="0.2"/>
            <geom name="calf_LH_visual" class="visual" type="capsule" size="0.015"
              fromto="0 0 0 0 0 -0.2" material="dark"/>
            <geom name="knee_LH_visual" class="visual" type="sphere" size="0.024"
              material="shell"/>
            <geom name="foot_LH" class="foot" pos="0 0 -0.213"/>
            <geom name="foot_LH_visual" class="visual" type="sphere" size="0.022"
              pos="0 0 -0.213" material="rubber"/>
            <site name="foot_LH" class="foot" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="abad_RH" pos="-0.1881 -0.04675 0">
        <joint name="abduction_RH" class="abduction"/>
        <geom name="abad_RH" class="collision" type="cylinder" size="0.04 0.03" zaxis="0 1 0"
          pos="0 -0.04 0" mass="0.55"/>
        <geom name="abad_RH_visual" class="visual" type="cylinder" size="0.04 0.03"
          zaxis="0 1 0" pos="0 -0.04 0" material="dark"/>
        <body name="thigh_RH" pos="0 -0.08 0">
          <joint name="hip_RH" class="hip"/>
          <geom name="thigh_RH" class="collision" type="capsule" size="0.02"
            fromto="0 0 0 0 0 -0.213" mass="0.3"/>
          <geom name="thigh_RH_visual" class="visual" type="capsule" size="0.024"
            fromto="0 0 0 0 0 -0.2" material="shell"/>
          <geom name="thigh_RH_motor" class="visual" type="cylinder" size="0.035 0.022"
            zaxis="0 1 0" mass="0.55" material="accent"/>
          <body name="calf_RH" pos="0 0 -0.213">
            <joint name="knee_RH" class="knee"/>
            <geom name="calf_RH" class="collision" type="capsule" size="0.013"
              fromto="0 0 0 0 0 -0.19" mass="0.2"/>
            <geom name="calf_RH_visual" class="visual" type="capsule" size="0.015"
              fromto="0 0 0 0 0 -0.2" material="dark"/>
            <geom name="knee_RH_visual" class="visual" type="sphere" size="0.024"
              material="shell"/>
            <geom name="foot_RH" class="foot" pos="0 0 -0.213"/>
            <geom name="foot_RH_visual" class="visual" type="sphere" size="0.022"
              pos="0 0 -0.213" material="rubber"/>
            <site name="foot_RH" class="foot" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="torso" body2="abad_LF"/>
    <exclude body1="torso" body2="thigh_LF"/>
    <exclude body1="abad_LF" body2="thigh_LF"/>
    <exclude body1="thigh_LF" body2="calf_LF"/>
    <exclude body1="torso" body2="abad_RF"/>
    <exclude body1="torso" body2="thigh_RF"/>
    <exclude body1="abad_RF" body2="thigh_RF"/>
    <exclude body1="thigh_RF" body2="calf_RF"/>
    <exclude body1="torso" body2="abad_LH"/>
    <exclude body1="torso" body2="thigh_LH"/>
    <exclude body1="abad_LH" body2="thigh_LH"/>
    <exclude body1="thigh_LH" body2="calf_LH"/>
    <exclude body1="torso" body2="abad_RH"/>
    <exclude body1="torso" body2="thigh_RH"/>
    <exclude body1="abad_RH" body2="thigh_RH"/>
    <exclude body1="thigh_RH" body2="calf_RH"/>
  </contact>

  <actuator>
    <position name="abduction_LF" class="abduction" joint="abduction_LF"/>
    <position name="hip_LF" class="hip" joint="hip_LF"/>
    <position name="knee_LF" class="knee" joint="knee_LF"/>
    <position name="abduction_RF" class="abduction" joint="abduction_RF"/>
    <position name="hip_RF" class="hip" joint="hip_RF"/>
    <position name="knee_RF" class="knee" joint="knee_RF"/>
    <position name="abduction_LH" class="abduction" joint="abduction_LH"/>
    <position name="hip_LH" class="hip" joint="hip_LH"/>
    <position name="knee_LH" class="knee" joint="knee_LH"/>
    <position name="abduction_RH" class="abduction" joint="abduction_RH"/>
    <position name="hip_RH" class="hip" joint="hip_RH"/>
    <position name="knee_RH" class="knee" joint="knee_RH"/>
  </actuator>

  <sensor>
    <touch name="touch_LF" site="foot_LF"/>
    <touch name="touch_RF" site="foot_RF"/>
    <touch name="touch_LH" site="foot_LH"/>
    <touch name="touch_RH" site="foot_RH"/>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accel" site="imu"/>
    <velocimeter name="imu_vel" site="imu"/>
  </sensor>

  <keyframe>
    <!-- Standing: ctrl is the neutral posture (hip 0.9, knee -1.8); qpos is the pose the robot
      settles to under it on flat ground (legs sag by about 0.04 rad), so it starts at rest. -->
    <key name="home"
      qpos="0 0 0.2763 1 0 0.00042 0
            0.0140 0.8887 -1.8497  -0.0140 0.8887 -1.8497
            0.0133 0.8889 -1.8482  -0.0133 0.8889 -1.8482"
      ctrl="0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"/>
  </keyframe>
</mujoco>
