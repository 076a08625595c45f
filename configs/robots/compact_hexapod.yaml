# yaml-language-server: $schema=../tecvp-robot.schema.json
# A compact hexapod wheel-legged robot, designed for tecvp-jax (not a built robot): the paper's layout at 0.6 of
# its size and 21.3 kg, with motors sized for it. Every length is the paper robot's x 0.6; masses and the
# numbers that follow from them are chosen as a robot of this size plausibly has them (reasons beside each).
# What each key means: docs/robot.md. Check it: `tecvp robot configs/robots/compact_hexapod.yaml`.
schema: tecvp-robot/1
name: compact_hexapod

torso:
  mass_kg: 14.0                       # plates, a 24 V pack, electronics and the active wheel's drive
  inertia_kg_m2: [0.164, 0.239, 0.378]  # the paper's x (14 / 40) x 0.6^2: the same shape of body, scaled
  com_in_c_m: [0.0, 0.0, -0.018]

hips:
  z_in_c_m: -0.024
  xy_in_c_m:                          # the paper's plate vertices x 0.6 (L1 0.276, L2 0.15, L3 0.294)
    LF: [0.15, 0.147]
    MF: [0.276, 0.0]
    RF: [0.15, -0.147]
    LR: [-0.15, 0.147]
    MR: [-0.276, 0.0]
    RR: [-0.15, -0.147]

legs:
  l0_m: 0.072
  thigh_m: 0.186
  shank_m: 0.174
  thigh_mass_kg: 0.6                  # carbon tube and the knee motor's housing
  thigh_inertia_kg_m2: [0.00173, 0.00173, 0.000086]  # m l^2 / 12 about the link's CoM; axial as the paper's, scaled
  shank_mass_kg: 0.35
  shank_inertia_kg_m2: [0.00088, 0.00088, 0.000032]
  foot_radius_m: 0.012
  knee_wheel_radius_m: 0.048
  knee_wheel_mass_kg: 0.2
  knee_wheels: [LF, RF, LR, RR]
  knee_forward: [LF, MF, RF]

active_wheel:
  radius_m: 0.072
  z_in_c_m: -0.18
  mass_kg: 0.8

joints:
  hip_range_rad: 2.6179938779914944   # +-150 deg, as the paper robot's
  knee_range_rad: 2.8797932657906435  # +-165 deg
  leg_armature_kg_m2: 0.027           # the paper's 0.2 x weight x size^2 (0.37 x 0.36): the same joint dynamics
                                      # relative to the (scaled) stance impedance, stable at the 1 ms step
  leg_damping_nm_s_per_rad: 0.13      # the paper's 1.0 x weight x size^2
  wheel_armature_kg_m2: 0.00013
  wheel_damping_nm_s_per_rad: 0.0027

motors:
  hip_torque_nm: 40.0                 # the paper's 150 x weight x size is 33: a 40 N m joint module
  knee_torque_nm: 40.0
  wheel_torque_nm: 15.0               # the paper's 60 x weight x size is 13

posture:
  legged_com_height_m: 0.33           # the paper's 0.55 x 0.6
  stance_foot_offset_m: 0.06
  wheeled_knee_fold_rad: 2.792526803190927  # 160 deg, as the paper robot's

control:
  period_s: 0.001                     # 1 kHz, as the paper's
