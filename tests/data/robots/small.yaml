# yaml-language-server: $schema=../../../configs/tecvp-robot.schema.json
# A robot of the design space: tecvp_jax.testing.design_robot(Design(...)) (docs/testing.md), made by
# `PYTHONPATH=. python tests/data/robots/make_robots.py`.
# Do not edit: change its Design there and regenerate.
# The smallest and lightest: a 0.3 m leg, 15 kg.
# Design parameters:
#   name: 'small'  (the robot file's name)
#   leg_m: 0.3  (thigh + shank [m])
#   total_mass_kg: 15.0  (the whole robot [kg])
#   shank_over_thigh: 1.0  (shank / thigh)
#   l0_over_leg: 0.1  (hip strut l0 / (thigh + shank), at least robot_file.MIN_LENGTH_M)
#   end_hip_x_over_leg: 1.0  (MF's x (MR's -x) / (thigh + shank))
#   side_hip_y_over_leg: 0.6  (the side hips' half-width (LF's y) / (thigh + shank))
#   side_hip_x_over_end: 0.5  (the side hips' x (LF's, LR's -x) / MF's x)
#   torso_mass_fraction: 0.55  (torso mass / total mass)
#   torso_com_x_over_length: 0.02  (torso CoM x / body length (2 x MF's x))
#   torso_com_y_over_length: 0.0  (torso CoM y / body length)
#   knee_wheel_over_shank: 0.3  (knee-wheel radius / shank)
#   motor_over_tripod_torque: 4.0  (hip and knee torque limits / the worst static tripod torque)
#   stance_reach: 0.65  (legged stance: hip joint to foot / (thigh + shank))
#   control_period_s: 0.001  (control period [s])
schema: tecvp-robot/1
name: small
torso:
  mass_kg: 8.25
  inertia_kg_m2: [0.089375, 0.247775, 0.3366]
  com_in_c_m: [0.012, 0.0, -0.015]
hips:
  z_in_c_m: -0.02
  xy_in_c_m:
    LF: [0.15, 0.18]
    MF: [0.3, 0.0]
    RF: [0.15, -0.18]
    LR: [-0.15, 0.18]
    MR: [-0.3, 0.0]
    RR: [-0.15, -0.18]
legs:
  l0_m: 0.03
  thigh_m: 0.15
  shank_m: 0.15
  thigh_mass_kg: 0.555495
  thigh_inertia_kg_m2: [0.00104155, 0.00104155, 2.77748e-05]
  shank_mass_kg: 0.316696
  shank_inertia_kg_m2: [0.000593805, 0.000593805, 1.58348e-05]
  foot_radius_m: 0.01
  knee_wheel_radius_m: 0.045
  knee_wheel_mass_kg: 0.189607
  knee_wheels: [LF, RF, LR, RR]
  knee_forward: [LF, MF, RF]
active_wheel:
  radius_m: 0.06
  z_in_c_m: -0.122097
  mass_kg: 0.758427
joints:
  hip_range_rad: 2.6179938779914944
  knee_range_rad: 2.8797932657906435
  leg_armature_kg_m2: 0.0129758
  leg_damping_nm_s_per_rad: 0.0648789
  wheel_armature_kg_m2: 6.48789e-05
  wheel_damping_nm_s_per_rad: 0.00129758
motors:
  hip_torque_nm: 18.8331
  knee_torque_nm: 18.8331
  wheel_torque_nm: 7.78547
posture:
  legged_com_height_m: 0.233481
  stance_foot_offset_m: 0.05
  wheeled_knee_fold_rad: 2.792526803190927
control:
  period_s: 0.001
