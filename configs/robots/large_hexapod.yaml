# yaml-language-server: $schema=../tecvp-robot.schema.json
# A large hexapod wheel-legged robot, designed for tecvp-jax (not a built robot): the paper's layout at 1.3 of
# its size and twice its weight (115.6 kg), with motors sized for it. Every length is the paper robot's x 1.3;
# every mass x 2; inertias x 2 x 1.3^2; joint armature and damping x weight x size^2 (the paper robot's joint
# dynamics relative to the carried-over stance impedance); torques x weight x size. The third robot of the
# mission recipe (docs/tune.md, "Your robot in one command"). Check it: `tecvp robot configs/robots/large_hexapod.yaml`.
schema: tecvp-robot/1
name: large_hexapod

torso:
  mass_kg: 80.0
  inertia_kg_m2: [4.394, 6.422, 10.14]
  com_in_c_m: [0.0, 0.0, -0.039]

hips:
  z_in_c_m: -0.052
  xy_in_c_m:                          # the paper's plate vertices x 1.3 (L1 0.598, L2 0.325, L3 0.637)
    LF: [0.325, 0.3185]
    MF: [0.598, 0.0]
    RF: [0.325, -0.3185]
    LR: [-0.325, 0.3185]
    MR: [-0.598, 0.0]
    RR: [-0.325, -0.3185]

legs:
  l0_m: 0.156
  thigh_m: 0.403
  shank_m: 0.377
  thigh_mass_kg: 3.0
  thigh_inertia_kg_m2: [0.04225, 0.04225, 0.002028]
  shank_mass_kg: 1.6
  shank_inertia_kg_m2: [0.0196, 0.0196, 0.000676]
  foot_radius_m: 0.026
  knee_wheel_radius_m: 0.104
  knee_wheel_mass_kg: 1.0
  knee_wheels: [LF, RF, LR, RR]
  knee_forward: [LF, MF, RF]

active_wheel:
  radius_m: 0.156
  z_in_c_m: -0.39
  mass_kg: 4.0

joints:
  hip_range_rad: 2.6179938779914944   # +-150 deg, as the paper robot's
  knee_range_rad: 2.8797932657906435  # +-165 deg
  leg_armature_kg_m2: 0.676           # the paper's 0.2 x 2 x 1.3^2
  leg_damping_nm_s_per_rad: 3.38      # the paper's 1.0 x 2 x 1.3^2
  wheel_armature_kg_m2: 0.00338
  wheel_damping_nm_s_per_rad: 0.0676

motors:
  hip_torque_nm: 390.0                # the paper's 150 x 2 x 1.3
  knee_torque_nm: 390.0
  wheel_torque_nm: 156.0              # the paper's 60 x 2 x 1.3

posture:
  legged_com_height_m: 0.715          # the paper's 0.55 x 1.3
  stance_foot_offset_m: 0.13
  wheeled_knee_fold_rad: 2.792526803190927  # 160 deg, as the paper robot's

control:
  period_s: 0.001                     # 1 kHz, as the paper's
