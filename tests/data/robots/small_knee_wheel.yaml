# yaml-language-server: $schema=../../../configs/tecvp-robot.schema.json
# A robot of the design space: tecvp_jax.testing.design_robot(Design(...)) (docs/testing.md), made by
# `PYTHONPATH=. python tests/data/robots/make_robots.py`.
# Do not edit: change its Design there and regenerate.
# Knee wheels of 0.15 of a long shank, l0 at its 1 mm floor, a light torso, strong motors.
# Design parameters:
#   name: 'small_knee_wheel'  (the robot file's name)
#   leg_m: 0.45  (thigh + shank [m])
#   total_mass_kg: 25.0  (the whole robot [kg])
#   shank_over_thigh: 1.3  (shank / thigh)
#   l0_over_leg: 0.0  (hip strut l0 / (thigh + shank), at least robot_file.MIN_LENGTH_M)
#   end_hip_x_over_leg: 0.55  (MF's x (MR's -x) / (thigh + shank))
#   side_hip_y_over_leg: 0.35  (the side hips' half-width (LF's y) / (thigh + shank))
#   side_hip_x_over_end: 0.45  (the side hips' x (LF's, LR's -x) / MF's x)
#   torso_mass_fraction: 0.45  (torso mass / total mass)
#   torso_com_x_over_length: 0.0  (torso CoM x / body length (2 x MF's x))
#   torso_com_y_over_length: 0.0  (torso CoM y / body length)
#   knee_wheel_over_shank: 0.15  (knee-wheel radius / shank)
#   motor_over_tripod_torque: 5.0  (hip and knee torque limits / the worst static tripod torque)
#   stance_reach: 0.62  (legged stance: hip joint to foot / (thigh + shank))
#   control_period_s: 0.001  (control period [s])
schema: tecvp-robot/1
name: small_knee_wheel
torso:
  mass_kg: 11.25
  inertia_kg_m2: [0.0938672, 0.230555, 0.322734]
  com_in_c_m: [0.0, 0.0, -0.0225]
hips:
  z_in_c_m: -0.03
  xy_in_c_m:
    LF: [0.111375, 0.1575]
    MF: [0.2475, 0.0]
    RF: [0.111375, -0.1575]
    LR: [-0.111375, 0.1575]
    MR: [-0.2475, 0.0]
    RR: [-0.111375, -0.1575]
legs:
  l0_m: 0.001
  thigh_m: 0.195652
  shank_m: 0.254348
  thigh_mass_kg: 1.02041
  thigh_inertia_kg_m2: [0.00325509, 0.00325509, 0.000114796]
  shank_mass_kg: 0.756276
  shank_inertia_kg_m2: [0.00407713, 0.00407713, 8.5081e-05]
  foot_radius_m: 0.015
  knee_wheel_radius_m: 0.0381522
  knee_wheel_mass_kg: 0.386236
  knee_wheels: [LF, RF, LR, RR]
  knee_forward: [LF, MF, RF]
active_wheel:
  radius_m: 0.09
  z_in_c_m: -0.0927567
  mass_kg: 1.54494
joints:
  hip_range_rad: 2.6179938779914944
  knee_range_rad: 2.8797932657906435
  leg_armature_kg_m2: 0.0486592
  leg_damping_nm_s_per_rad: 0.243296
  wheel_armature_kg_m2: 0.000243296
  wheel_damping_nm_s_per_rad: 0.00486592
motors:
  hip_torque_nm: 52.1004
  knee_torque_nm: 52.1004
  wheel_torque_nm: 19.4637
posture:
  legged_com_height_m: 0.29223
  stance_foot_offset_m: 0.075
  wheeled_knee_fold_rad: 2.792526803190927
control:
  period_s: 0.001
