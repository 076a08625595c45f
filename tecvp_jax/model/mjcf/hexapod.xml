<!--
  Hexapod wheel-legged robot of Sun et al., "TeCVP", Sensors 2023, 23, 4051 (Section 2), for MuJoCo / MJX.

  Geometry (from the paper; docs/engineering.md, "Facts the code relies on"): two identical triangular plates
  (L1 = 0.460 m centre to front vertex, L2 = 0.250 m centre to rear-vertex line, L3 = 0.490 m between
  the rear vertices), mirrored front/back, so the six hips form a hexagon; legs l0 = 0.12 (H to hip joint
  L1), l1 = 0.31 (thigh), l2 = 0.29 (shank). Torso frame C: origin on the plates' axis at the upper
  surface, x forward, y left, z up. Leg frame H: at the plate's underside (0.04 m below C) above the hip.

  Leg model: a serial hip-pitch + knee-pitch chain with the motor torques applied at the joints. The real
  knee is driven from the hip through a parallelogram; since the parallelogram only remaps which motor
  produces which joint torque (a fixed linear map), the serial chain with joint torques is equivalent for
  control and is what the controllers' Jacobians describe. Joint angles: 0 = link pointing straight down,
  positive = rotation about +y (the link swings backward, towards -x).

  Choices that are ours (the paper gives none), made once here and mirrored in tecvp_jax/model/robot.py:
  - Masses: torso 40 kg (two aluminium plates, batteries, electronics, the active-wheel drive), thigh
    1.5 kg, shank 0.8 kg, knee wheel 0.5 kg, active wheel 2 kg: 57.8 kg in all, in the 50-80 kg range
    that a Mars-analogue hexapod of this size plausibly weighs.
  - Joint armature 0.2 kg m^2 (reflected rotor inertia of a geared motor: ~2e-5 kg m^2 rotor x 100^2 ratio;
    it also keeps the stiff foot-velocity damping of the stance impedance stable at the 1 ms step) and viscous damping
    1 N m s/rad (gearbox friction); torque limits 150 N m at hip and knee (a tripod carries ~190 N per
    foot at up to 0.3 m lever: ~60 N m static, margin for dynamics), 60 N m at the active wheel.
  - Wheels and feet are spheres (MJX's sphere-plane contact is cheap and rolls correctly on a hinge):
    knee wheels r = 0.08 m, active wheel r = 0.12 m at 0.30 m under C, feet r = 0.02 m.
    The active wheel touches flat ground when C is 0.42 m up (torso CoM 0.39 m).
  - Friction 1.0 (rubber on rock), condim 3, default soft-contact parameters.
  - Only feet and wheels collide, and only with the terrain (contype/conaffinity below).

  Terrain: the flat ground plus three ramp planes, one seen by each lateral group of contact geoms:
  left (LF, LR), centre (MF, MR, active wheel), right (RF, RR). A plane is a half-space, so ground and a
  tilted plane through (x0, ., 0) make an exact flat-to-uphill ramp. A ramp that only the left group sees is
  a ramp under the left side only (the groups never cross y = +-0.1 m since the torso's y barely moves).
  The ramps' slope and start are set per rollout through geom_pos / geom_quat of the batched mjx.Model
  (tecvp_jax/terrain.py); a ramp parked at z = -10 m is disabled. Collision bits:
    contype: left 1|2, centre 1|4, right 1|8;  conaffinity: ground 1, ramp_left 2, ramp_center 4, ramp_right 8.
-->
<mujoco model="tecvp_hexapod">
  <compiler angle="degree" autolimits="true"/>
  <!-- Solver effort, as low as the physics tests allow (tests/test_physics.py, measured with MJX):
       iterations 1 lets the active wheel lose contact for one step on a 10 deg ramp; 2 makes a rear foot's
       contact chatter (one-step zero force) at the end of the switching sequence; 3 with 4 line-search
       iterations passes every test and runs the tripod at 9.0k env-steps/s at batch 256 (4 and 8: 7.4k). -->
  <option timestep="0.001" solver="Newton" iterations="3" ls_iterations="4" integrator="Euler">
    <!-- midphase off: the world-body BVH would cull the ramp planes by their drawn size (C MuJoCo) -->
    <flag eulerdamp="disable" midphase="disable"/>
  </option>

  <default>
    <geom friction="1.0 0.005 0.0001" condim="3" contype="0" conaffinity="0"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" rgba="0.55 0.6 0.68 1" mass="0"/>
    </default>
    <default class="touch_left"><geom contype="3" conaffinity="0" rgba="0.15 0.15 0.15 1"/></default>
    <default class="touch_center"><geom contype="5" conaffinity="0" rgba="0.15 0.15 0.15 1"/></default>
    <default class="touch_right"><geom contype="9" conaffinity="0" rgba="0.15 0.15 0.15 1"/></default>
    <default class="leg_joint"><joint type="hinge" axis="0 1 0" armature="0.2" damping="1.0" limited="true"/></default>
    <default class="wheel_joint"><joint type="hinge" axis="0 1 0" armature="0.001" damping="0.02"/></default>
    <default class="leg_motor"><motor ctrlrange="-150 150" gear="1"/></default>
    <site type="sphere" rgba="1 0.3 0.3 0.2" group="4"/>
  </default>

  <visual>
    <global offwidth="960" offheight="540"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512" rgb1="0.72 0.62 0.5" rgb2="0.66 0.56 0.45"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.05"/>
    <material name="ramp" rgba="0.62 0.45 0.35 1"/>
  </asset>

  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="plane" size="0 0 0.05" material="grid" conaffinity="1"/>
    <geom name="ramp_left" type="plane" pos="0 0.55 -10" size="6 0.45 0.05" material="ramp" conaffinity="2"/>
    <geom name="ramp_center" type="plane" pos="0 0 -10" size="6 0.1 0.05" material="ramp" conaffinity="4"/>
    <geom name="ramp_right" type="plane" pos="0 -0.55 -10" size="6 0.45 0.05" material="ramp" conaffinity="8"/>

    <body name="torso" pos="0 0 0.58">
      <camera name="side" pos="0.3 -2.6 0.35" xyaxes="1 0 0 0 0.2 1" mode="trackcom"/>
      <freejoint name="root"/>
      <inertial pos="0 0 -0.03" mass="40" diaginertia="1.3 1.9 3.0"/>
      <site name="torso_com" pos="0 0 -0.03" size="0.02"/>
      <!-- plate A (MF, LR, RR) and plate B (MR, LF, RF), drawn by their edges -->
      <geom class="visual" type="capsule" fromto="0.46 0 -0.01 -0.25 0.245 -0.01" size="0.015"/>
      <geom class="visual" type="capsule" fromto="-0.25 0.245 -0.01 -0.25 -0.245 -0.01" size="0.015"/>
      <geom class="visual" type="capsule" fromto="-0.25 -0.245 -0.01 0.46 0 -0.01" size="0.015"/>
      <geom class="visual" type="capsule" fromto="-0.46 0 -0.03 0.25 0.245 -0.03" size="0.015" rgba="0.4 0.45 0.55 1"/>
      <geom class="visual" type="capsule" fromto="0.25 0.245 -0.03 0.25 -0.245 -0.03" size="0.015" rgba="0.4 0.45 0.55 1"/>
      <geom class="visual" type="capsule" fromto="0.25 -0.245 -0.03 -0.46 0 -0.03" size="0.015" rgba="0.4 0.45 0.55 1"/>
      <geom class="visual" type="cylinder" pos="0 0 -0.02" size="0.2 0.02" rgba="0.3 0.32 0.36 1"/>
      <geom class="visual" type="capsule" fromto="0 0 -0.04 0 0 -0.30" size="0.03"/>
      <body name="active_wheel" pos="0 0 -0.30">
        <joint name="active_wheel" class="wheel_joint"/>
        <geom name="active_wheel" class="touch_center" type="sphere" size="0.12" mass="2.0"/>
        <site name="active_wheel" size="0.126"/>
      </body>
    <!-- leg LF: frame H at the plate's underside, hip joint L1 = H - l0 z -->
    <geom class="visual" type="capsule" fromto="0.25 0.245 -0.04 0.25 0.245 -0.16" size="0.03"/>
    <body name="LF_thigh" pos="0.25 0.245 -0.16">
      <joint name="LF_hip" class="leg_joint" range="-150 150"/>
      <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
      <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.31" size="0.025"/>
      <body name="LF_shank" pos="0 0 -0.31">
        <joint name="LF_knee" class="leg_joint" range="-165 165"/>
        <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.018"/>
        <geom name="LF_foot" class="touch_left" type="sphere" pos="0 0 -0.29" size="0.02" mass="0"/>
        <site name="LF_foot" pos="0 0 -0.29" size="0.026"/>
      </body>
      <body name="LF_wheel" pos="0 0 -0.31">
        <joint name="LF_wheel" class="wheel_joint"/>
        <geom name="LF_wheel" class="touch_left" type="sphere" size="0.08" mass="0.5"/>
        <site name="LF_wheel" size="0.086"/>
      </body>
    </body>
    <!-- leg MF: frame H at the plate's underside, hip joint L1 = H - l0 z -->
    <geom class="visual" type="capsule" fromto="0.46 0.0 -0.04 0.46 0.0 -0.16" size="0.03"/>
    <body name="MF_thigh" pos="0.46 0.0 -0.16">
      <joint name="MF_hip" class="leg_joint" range="-150 150"/>
      <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
      <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.31" size="0.025"/>
      <body name="MF_shank" pos="0 0 -0.31">
        <joint name="MF_knee" class="leg_joint" range="-165 165"/>
        <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.018"/>
        <geom name="MF_foot" class="touch_center" type="sphere" pos="0 0 -0.29" size="0.02" mass="0"/>
        <site name="MF_foot" pos="0 0 -0.29" size="0.026"/>
      </body>
    </body>
    <!-- leg RF: frame H at the plate's underside, hip joint L1 = H - l0 z -->
    <geom class="visual" type="capsule" fromto="0.25 -0.245 -0.04 0.25 -0.245 -0.16" size="0.03"/>
    <body name="RF_thigh" pos="0.25 -0.245 -0.16">
      <joint name="RF_hip" class="leg_joint" range="-150 150"/>
      <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
      <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.31" size="0.025"/>
      <body name="RF_shank" pos="0 0 -0.31">
        <joint name="RF_knee" class="leg_joint" range="-165 165"/>
        <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.018"/>
        <geom name="RF_foot" class="touch_right" type="sphere" pos="0 0 -0.29" size="0.02" mass="0"/>
        <site name="RF_foot" pos="0 0 -0.29" size="0.026"/>
      </body>
      <body name="RF_wheel" pos="0 0 -0.31">
        <joint name="RF_wheel" class="wheel_joint"/>
        <geom name="RF_wheel" class="touch_right" type="sphere" size="0.08" mass="0.5"/>
        <site name="RF_wheel" size="0.086"/>
      </body>
    </body>
    <!-- leg LR: frame H at the plate's underside, hip joint L1 = H - l0 z -->
    <geom class="visual" type="capsule" fromto="-0.25 0.245 -0.04 -0.25 0.245 -0.16" size="0.03"/>
    <body name="LR_thigh" pos="-0.25 0.245 -0.16">
      <joint name="LR_hip" class="leg_joint" range="-150 150"/>
      <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
      <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.31" size="0.025"/>
      <body name="LR_shank" pos="0 0 -0.31">
        <joint name="LR_knee" class="leg_joint" range="-165 165"/>
        <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.018"/>
        <geom name="LR_foot" class="touch_left" type="sphere" pos="0 0 -0.29" size="0.02" mass="0"/>
        <site name="LR_foot" pos="0 0 -0.29" size="0.026"/>
      </body>
      <body name="LR_wheel" pos="0 0 -0.31">
        <joint name="LR_wheel" class="wheel_joint"/>
        <geom name="LR_wheel" class="touch_left" type="sphere" size="0.08" mass="0.5"/>
        <site name="LR_wheel" size="0.086"/>
      </body>
    </body>
    <!-- leg MR: frame H at the plate's underside, hip joint L1 = H - l0 z -->
    <geom class="visual" type="capsule" fromto="-0.46 0.0 -0.04 -0.46 0.0 -0.16" size="0.03"/>
    <body name="MR_thigh" pos="-0.46 0.0 -0.16">
      <joint name="MR_hip" class="leg_joint" range="-150 150"/>
      <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
      <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.31" size="0.025"/>
      <body name="MR_shank" pos="0 0 -0.31">
        <joint name="MR_knee" class="leg_joint" range="-165 165"/>
        <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.018"/>
        <geom name="MR_foot" class="touch_center" type="sphere" pos="0 0 -0.29" size="0.02" mass="0"/>
        <site name="MR_foot" pos="0 0 -0.29" size="0.026"/>
      </body>
    </body>
    <!-- leg RR: frame H at the plate's underside, hip joint L1 = H - l0 z -->
    <geom class="visual" type="capsule" fromto="-0.25 -0.245 -0.04 -0.25 -0.245 -0.16" size="0.03"/>
    <body name="RR_thigh" pos="-0.25 -0.245 -0.16">
      <joint name="RR_hip" class="leg_joint" range="-150 150"/>
      <inertial pos="0 0 -0.155" mass="1.5" diaginertia="0.0125 0.0125 0.0006"/>
      <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.31" size="0.025"/>
      <body name="RR_shank" pos="0 0 -0.31">
        <joint name="RR_knee" class="leg_joint" range="-165 165"/>
        <inertial pos="0 0 -0.145" mass="0.8" diaginertia="0.0058 0.0058 0.0002"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.018"/>
        <geom name="RR_foot" class="touch_right" type="sphere" pos="0 0 -0.29" size="0.02" mass="0"/>
        <site name="RR_foot" pos="0 0 -0.29" size="0.026"/>
      </body>
      <body name="RR_wheel" pos="0 0 -0.31">
        <joint name="RR_wheel" class="wheel_joint"/>
        <geom name="RR_wheel" class="touch_right" type="sphere" size="0.08" mass="0.5"/>
        <site name="RR_wheel" size="0.086"/>
      </body>
    </body>


    </body>
  </worldbody>

  <actuator>
    <motor name="LF_hip" joint="LF_hip" class="leg_motor"/>
    <motor name="LF_knee" joint="LF_knee" class="leg_motor"/>
    <motor name="MF_hip" joint="MF_hip" class="leg_motor"/>
    <motor name="MF_knee" joint="MF_knee" class="leg_motor"/>
    <motor name="RF_hip" joint="RF_hip" class="leg_motor"/>
    <motor name="RF_knee" joint="RF_knee" class="leg_motor"/>
    <motor name="LR_hip" joint="LR_hip" class="leg_motor"/>
    <motor name="LR_knee" joint="LR_knee" class="leg_motor"/>
    <motor name="MR_hip" joint="MR_hip" class="leg_motor"/>
    <motor name="MR_knee" joint="MR_knee" class="leg_motor"/>
    <motor name="RR_hip" joint="RR_hip" class="leg_motor"/>
    <motor name="RR_knee" joint="RR_knee" class="leg_motor"/>
    <motor name="active_wheel" joint="active_wheel" ctrlrange="-60 60" gear="1"/>
  </actuator>

  <sensor>
    <touch name="LF_foot" site="LF_foot"/>
    <touch name="MF_foot" site="MF_foot"/>
    <touch name="RF_foot" site="RF_foot"/>
    <touch name="LR_foot" site="LR_foot"/>
    <touch name="MR_foot" site="MR_foot"/>
    <touch name="RR_foot" site="RR_foot"/>
    <touch name="LF_wheel" site="LF_wheel"/>
    <touch name="RF_wheel" site="RF_wheel"/>
    <touch name="LR_wheel" site="LR_wheel"/>
    <touch name="RR_wheel" site="RR_wheel"/>
    <touch name="active_wheel" site="active_wheel"/>
  </sensor>
</mujoco>
