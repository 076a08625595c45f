<!--
  Generated from configs/robots/paper_hexapod.yaml by
    tecvp robot configs/robots/paper_hexapod.yaml --mjcf tecvp_jax/model/mjcf/hexapod.xml
  (tecvp_jax/model/build.py): do not edit; edit the robot file and regenerate.
  Every number is the one the MjSpec builder holds, written exactly (the shortest decimal that reads back as the
  same double) in the notation the builder gave it (joint ranges in degrees, MJCF's default unit; capsules by
  fromto), so this file compiles to the builder's model bit for bit. What each number is and why: the robot
  file's comments and docs/robot.md ("Why the paper robot's numbers", "What the builder adds").
-->
<mujoco model="tecvp_hexapod">
  <option timestep="0.001" iterations="3" ls_iterations="4">
    <flag midphase="disable" eulerdamp="disable"/>
  </option>

  <visual>
    <global offwidth="960" offheight="540"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0"/>
    <site group="4" rgba="1 0.3 0.3 0.2"/>
    <default class="visual">
      <geom group="1" rgba="0.55 0.6 0.68 1" mass="0"/>
    </default>
    <default class="touch_left">
      <geom contype="3" rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="touch_center">
      <geom contype="5" rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="touch_right">
      <geom contype="9" rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="leg_joint">
      <joint armature="0.2" damping="1" axis="0 1 0" limited="true"/>
    </default>
    <default class="wheel_joint">
      <joint armature="0.001" damping="0.02" axis="0 1 0"/>
    </default>
    <default class="leg_motor">
      <general ctrlrange="-150 150"/>
    </default>
  </default>

  <asset>
    <texture type="2d" name="grid" builtin="checker" rgb1="0.72 0.62 0.5" rgb2="0.66 0.56 0.45" width="512" height="512"/>
    <material name="grid" texture="grid" texuniform="true" reflectance="0.05"/>
    <material name="ramp" rgba="0.62 0.45 0.35 1"/>
  </asset>

  <worldbody>
    <geom name="ground" size="0 0 0.05" type="plane" conaffinity="1" material="grid"/>
    <geom name="ramp_left" size="6 0.45 0.05" pos="0 0.55 -10" type="plane" conaffinity="2" material="ramp"/>
    <geom name="ramp_center" size="6 0.1 0.05" pos="0 0 -10" type="plane" conaffinity="4" material="ramp"/>
    <geom name="ramp_right" size="6 0.45 0.05" pos="0 -0.55 -10" type="plane" conaffinity="8" material="ramp"/>
    <light pos="0 0 4" type="directional"/>
    <body name="torso" pos="0 0 0.58">
      <inertial pos="0 0 -0.03" mass="40" diaginertia="1.3 1.9 3"/>
      <freejoint name="root"/>
      <geom class="visual" size="0.015" fromto="0.46 0 -0.01 -0.25 0.245 -0.01" type="capsule"/>
      <geom class="visual" size="0.015" fromto="-0.25 0.245 -0.01 -0.25 -0.245 -0.01" type="capsule"/>
      <geom class="visual" size="0.015" fromto="-0.25 -0.245 -0.01 0.46 0 -0.01" type="capsule"/>
      <geom class="visual" size="0.015" fromto="-0.46 0 -0.03 0.25 0.245 -0.03" type="capsule" rgba="0.4 0.45 0.55 1"/>
      <geom class="visual" size="0.015" fromto="0.25 0.245 -0.03 0.25 -0.245 -0.03" type="capsule" rgba="0.4 0.45 0.55 1"/>
      <geom class="visual" size="0.015" fromto="0.25 -0.245 -0.03 -0.46 0 -0.03" type="capsule" rgba="0.4 0.45 0.55 1"/>
      <geom class="visual" size="0.2 0.02" pos="0 0 -0.02" type="cylinder" rgba="0.3 0.32 0.36 1"/>
      <geom class="visual" size="0.03" fromto="0 0 -0.04 0 0 -0.3" type="capsule"/>
      <geom class="visual" size="0.03" fromto="0.25 0.245 -0.04 0.25 0.245 -0.16" type="capsule"/>
      <geom class="visual" size="0.03" fromto="0.46 0 -0.04 0.46 0 -0.16" type="capsule"/>
      <geom class="visual" size="0.03" fromto="0.25 -0.245 -0.04 0.25 -0.245 -0.16" type="capsule"/>
      <geom class="visual" size="0.03" fromto="-0.25 0.245 -0.04 -0.25 0.245 -0.16" type="capsule"/>
      <geom class="visual" size="0.03" fromto="-0.46 0 -0.04 -0.46 0 -0.16" type="capsule"/>
      <geom class="visual" size="0.03" fromto="-0.25 -0.245 -0.04 -0.25 -0.245 -0.16" type="capsule"/>
      <site name="torso_com" size="0.02" pos="0 0 -0.03"/>
      <camera name="side" xyaxes="1 0 0 0 0.2 1" pos="0.3 -2.6 0.35" mode="trackcom"/>
      <body name="active_wheel" pos="0 0 -0.3">
        <joint name="active_wheel" class="wheel_joint"/>
        <geom name="active_wheel" class="touch_center" size="0.12" mass="2"/>
        <site name="active_wheel" size="0.126"/>
      </body>
      <body name="LF_thigh" pos="0.25 0.245 -0.16">
        <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
        <joint name="LF_hip" class="leg_joint" range="-150 150"/>
        <geom class="visual" size="0.025" fromto="0 0 0 0 0 -0.31" type="capsule"/>
        <body name="LF_shank" pos="0 0 -0.31">
          <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
          <joint name="LF_knee" class="leg_joint" range="-165 165"/>
          <geom class="visual" size="0.018" fromto="0 0 0 0 0 -0.27" type="capsule"/>
          <geom name="LF_foot" class="touch_left" size="0.02" pos="0 0 -0.29" mass="0"/>
          <site name="LF_foot" size="0.026" pos="0 0 -0.29"/>
        </body>
        <body name="LF_wheel" pos="0 0 -0.31">
          <joint name="LF_wheel" class="wheel_joint"/>
          <geom name="LF_wheel" class="touch_left" size="0.08" mass="0.5"/>
          <site name="LF_wheel" size="0.086"/>
        </body>
      </body>
      <body name="MF_thigh" pos="0.46 0 -0.16">
        <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
        <joint name="MF_hip" class="leg_joint" range="-150 150"/>
        <geom class="visual" size="0.025" fromto="0 0 0 0 0 -0.31" type="capsule"/>
        <body name="MF_shank" pos="0 0 -0.31">
          <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
          <joint name="MF_knee" class="leg_joint" range="-165 165"/>
          <geom class="visual" size="0.018" fromto="0 0 0 0 0 -0.27" type="capsule"/>
          <geom name="MF_foot" class="touch_center" size="0.02" pos="0 0 -0.29" mass="0"/>
          <site name="MF_foot" size="0.026" pos="0 0 -0.29"/>
        </body>
      </body>
      <body name="RF_thigh" pos="0.25 -0.245 -0.16">
        <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
        <joint name="RF_hip" class="leg_joint" range="-150 150"/>
        <geom class="visual" size="0.025" fromto="0 0 0 0 0 -0.31" type="capsule"/>
        <body name="RF_shank" pos="0 0 -0.31">
          <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
          <joint name="RF_knee" class="leg_joint" range="-165 165"/>
          <geom class="visual" size="0.018" fromto="0 0 0 0 0 -0.27" type="capsule"/>
          <geom name="RF_foot" class="touch_right" size="0.02" pos="0 0 -0.29" mass="0"/>
          <site name="RF_foot" size="0.026" pos="0 0 -0.29"/>
        </body>
        <body name="RF_wheel" pos="0 0 -0.31">
          <joint name="RF_wheel" class="wheel_joint"/>
          <geom name="RF_wheel" class="touch_right" size="0.08" mass="0.5"/>
          <site name="RF_wheel" size="0.086"/>
        </body>
      </body>
      <body name="LR_thigh" pos="-0.25 0.245 -0.16">
        <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
        <joint name="LR_hip" class="leg_joint" range="-150 150"/>
        <geom class="visual" size="0.025" fromto="0 0 0 0 0 -0.31" type="capsule"/>
        <body name="LR_shank" pos="0 0 -0.31">
          <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
          <joint name="LR_knee" class="leg_joint" range="-165 165"/>
          <geom class="visual" size="0.018" fromto="0 0 0 0 0 -0.27" type="capsule"/>
          <geom name="LR_foot" class="touch_left" size="0.02" pos="0 0 -0.29" mass="0"/>
          <site name="LR_foot" size="0.026" pos="0 0 -0.29"/>
        </body>
        <body name="LR_wheel" pos="0 0 -0.31">
          <joint name="LR_wheel" class="wheel_joint"/>
          <geom name="LR_wheel" class="touch_left" size="0.08" mass="0.5"/>
          <site name="LR_wheel" size="0.086"/>
        </body>
      </body>
      <body name="MR_thigh" pos="-0.46 0 -0.16">
        <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
        <joint name="MR_hip" class="leg_joint" range="-150 150"/>
        <geom class="visual" size="0.025" fromto="0 0 0 0 0 -0.31" type="capsule"/>
        <body name="MR_shank" pos="0 0 -0.31">
          <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
          <joint name="MR_knee" class="leg_joint" range="-165 165"/>
          <geom class="visual" size="0.018" fromto="0 0 0 0 0 -0.27" type="capsule"/>
          <geom name="MR_foot" class="touch_center" size="0.02" pos="0 0 -0.29" mass="0"/>
          <site name="MR_foot" size="0.026" pos="0 0 -0.29"/>
        </body>
      </body>
      <body name="RR_thigh" pos="-0.25 -0.245 -0.16">
        <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
        <joint name="RR_hip" class="leg_joint" range="-150 150"/>
        <geom class="visual" size="0.025" fromto="0 0 0 0 0 -0.31" type="capsule"/>
        <body name="RR_shank" pos="0 0 -0.31">
          <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
          <joint name="RR_knee" class="leg_joint" range="-165 165"/>
          <geom class="visual" size="0.018" fromto="0 0 0 0 0 -0.27" type="capsule"/>
          <geom name="RR_foot" class="touch_right" size="0.02" pos="0 0 -0.29" mass="0"/>
          <site name="RR_foot" size="0.026" pos="0 0 -0.29"/>
        </body>
        <body name="RR_wheel" pos="0 0 -0.31">
          <joint name="RR_wheel" class="wheel_joint"/>
          <geom name="RR_wheel" class="touch_right" size="0.08" mass="0.5"/>
          <site name="RR_wheel" size="0.086"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="LF_hip" class="leg_motor" joint="LF_hip"/>
    <general name="LF_knee" class="leg_motor" joint="LF_knee"/>
    <general name="MF_hip" class="leg_motor" joint="MF_hip"/>
    <general name="MF_knee" class="leg_motor" joint="MF_knee"/>
    <general name="RF_hip" class="leg_motor" joint="RF_hip"/>
    <general name="RF_knee" class="leg_motor" joint="RF_knee"/>
    <general name="LR_hip" class="leg_motor" joint="LR_hip"/>
    <general name="LR_knee" class="leg_motor" joint="LR_knee"/>
    <general name="MR_hip" class="leg_motor" joint="MR_hip"/>
    <general name="MR_knee" class="leg_motor" joint="MR_knee"/>
    <general name="RR_hip" class="leg_motor" joint="RR_hip"/>
    <general name="RR_knee" class="leg_motor" joint="RR_knee"/>
    <general name="active_wheel" joint="active_wheel" ctrlrange="-60 60"/>
  </actuator>

  <sensor>
    <touch site="LF_foot" name="LF_foot"/>
    <touch site="MF_foot" name="MF_foot"/>
    <touch site="RF_foot" name="RF_foot"/>
    <touch site="LR_foot" name="LR_foot"/>
    <touch site="MR_foot" name="MR_foot"/>
    <touch site="RR_foot" name="RR_foot"/>
    <touch site="LF_wheel" name="LF_wheel"/>
    <touch site="RF_wheel" name="RF_wheel"/>
    <touch site="LR_wheel" name="LR_wheel"/>
    <touch site="RR_wheel" name="RR_wheel"/>
    <touch site="active_wheel" name="active_wheel"/>
  </sensor>
</mujoco>
