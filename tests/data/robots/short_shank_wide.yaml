# yaml-language-server: $schema=../../../configs/tecvp-robot.schema.json
# A robot of the design space: tecvp_jax.testing.design_robot(Design(...)) (docs/testing.md), made by
# `PYTHONPATH=. python tests/data/robots/make_robots.py`.
# Do not edit: change its Design there and regenerate.
# A shank shorter than the thigh on wide hips (issue 44's second robot).
# Design parameters:
#   name: 'short_shank_wide'  (the robot file's name)
#   leg_m: 0.6  (thigh + shank [m])
#   total_mass_kg: 43.0  (the whole robot [kg])
#   shank_over_thigh: 0.65  (shank / thigh)
#   l0_over_leg: 0.2  (hip strut l0 / (thigh + shank), at least robot_file.MIN_LENGTH_M)
#   end_hip_x_over_leg: 0.8  (MF's x (MR's -x) / (thigh + shank))
#   side_hip_y_over_leg: 0.85  (the side hips' half-width (LF's y) / (thigh + shank))
#   side_hip_x_over_end: 0.55  (the side hips' x (LF's, LR's -x) / MF's x)
#   torso_mass_fraction: 0.65  (torso mass / total mass)
#   torso_com_x_over_length: 0.0  (torso CoM x / body length (2 x MF's x))
#   torso_com_y_over_length: 0.0  (torso CoM y / body length)
#   knee_wheel_over_shank: 0.28  (knee-wheel radius / shank)
#   motor_over_tripod_torque: 4.5  (hip and knee torque limits / the worst static tripod torque)
#   stance_reach: 0.7  (legged stance: hip joint to foot / (thigh + shank))
#   control_period_s: 0.001  (control period [s])
schema: tecvp-robot/1
name: short_shank_wide
torso:
  mass_kg: 27.95
  inertia_kg_m2: [2.42699, 2.15029, 4.56982]
  com_in_c_m: [0.0, 0.0, -0.03]
hips:
  z_in_c_m: -0.04
  xy_in_c_m:
    LF: [0.264, 0.51]
    MF: [0.48, 0.0]
    RF: [0.264, -0.51]
    LR: [-0.264, 0.51]
    MR: [-0.48, 0.0]
    RR: [-0.264, -0.51]
legs:
  l0_m: 0.12
  thigh_m: 0.363636
  shank_m: 0.236364
  thigh_mass_kg: 1.41887
  thigh_inertia_kg_m2: [0.0156349, 0.0156349, 0.000283773]
  shank_mass_kg: 0.525796
  shank_inertia_kg_m2: [0.00244792, 0.00244792, 0.000105159]
  foot_radius_m: 0.02
  knee_wheel_radius_m: 0.0661818
  knee_wheel_mass_kg: 0.422753
  knee_wheels: [LF, RF, LR, RR]
  knee_forward: [LF, MF, RF]
active_wheel:
  radius_m: 0.12
  z_in_c_m: -0.317326
  mass_kg: 1.69101
joints:
  hip_range_rad: 2.6179938779914944
  knee_range_rad: 2.8797932657906435
  leg_armature_kg_m2: 0.148789
  leg_damping_nm_s_per_rad: 0.743945
  wheel_armature_kg_m2: 0.000743945
  wheel_damping_nm_s_per_rad: 0.0148789
motors:
  hip_torque_nm: 124.389
  knee_torque_nm: 124.389
  wheel_torque_nm: 44.6367
posture:
  legged_com_height_m: 0.557922
  stance_foot_offset_m: 0.1
  wheeled_knee_fold_rad: 2.792526803190927
control:
  period_s: 0.001
