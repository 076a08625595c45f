# yaml-language-server: $schema=../../../configs/tecvp-robot.schema.json
# A robot of the design space: tecvp_jax.testing.design_robot(Design(...)) (docs/testing.md), made by
# `PYTHONPATH=. python tests/data/robots/make_robots.py`.
# Do not edit: change its Design there and regenerate.
# A hip strut of 0.29 of the leg: the end legs' retracted pose folds the foot above the hip joint.
# Design parameters:
#   name: 'large_l0'  (the robot file's name)
#   leg_m: 0.59  (thigh + shank [m])
#   total_mass_kg: 100.0  (the whole robot [kg])
#   shank_over_thigh: 1.23  (shank / thigh)
#   l0_over_leg: 0.29  (hip strut l0 / (thigh + shank), at least robot_file.MIN_LENGTH_M)
#   end_hip_x_over_leg: 0.8  (MF's x (MR's -x) / (thigh + shank))
#   side_hip_y_over_leg: 0.63  (the side hips' half-width (LF's y) / (thigh + shank))
#   side_hip_x_over_end: 0.58  (the side hips' x (LF's, LR's -x) / MF's x)
#   torso_mass_fraction: 0.74  (torso mass / total mass)
#   torso_com_x_over_length: -0.035  (torso CoM x / body length (2 x MF's x))
#   torso_com_y_over_length: -0.01  (torso CoM y / body length)
#   knee_wheel_over_shank: 0.33  (knee-wheel radius / shank)
#   motor_over_tripod_torque: 2.1  (hip and knee torque limits / the worst static tripod torque)
#   stance_reach: 0.76  (legged stance: hip joint to foot / (thigh + shank))
#   control_period_s: 0.002  (control period [s])
schema: tecvp-robot/1
name: large_l0
torso:
  mass_kg: 74.0
  inertia_kg_m2: [3.41751, 5.50488, 8.90331]
  com_in_c_m: [-0.03304, -0.00944, -0.0295]
hips:
  z_in_c_m: -0.0393333
  xy_in_c_m:
    LF: [0.27376, 0.3717]
    MF: [0.472, 0.0]
    RF: [0.27376, -0.3717]
    LR: [-0.27376, 0.3717]
    MR: [-0.472, 0.0]
    RR: [-0.27376, -0.3717]
legs:
  l0_m: 0.1711
  thigh_m: 0.264574
  shank_m: 0.325426
  thigh_mass_kg: 1.97476
  thigh_inertia_kg_m2: [0.0115194, 0.0115194, 0.000381897]
  shank_mass_kg: 1.38479
  shank_inertia_kg_m2: [0.012221, 0.012221, 0.000267802]
  foot_radius_m: 0.0196667
  knee_wheel_radius_m: 0.107391
  knee_wheel_mass_kg: 0.730337
  knee_wheels: [LF, RF, LR, RR]
  knee_forward: [LF, MF, RF]
active_wheel:
  radius_m: 0.118
  z_in_c_m: -0.353448
  mass_kg: 2.92135
joints:
  hip_range_rad: 2.6179938779914944
  knee_range_rad: 2.8797932657906435
  leg_armature_kg_m2: 0.334583
  leg_damping_nm_s_per_rad: 1.67291
  wheel_armature_kg_m2: 0.00167291
  wheel_damping_nm_s_per_rad: 0.0334583
motors:
  hip_torque_nm: 110.419
  knee_torque_nm: 110.419
  wheel_torque_nm: 102.076
posture:
  legged_com_height_m: 0.638085
  stance_foot_offset_m: 0.0983333
  wheeled_knee_fold_rad: 2.792526803190927
control:
  period_s: 0.002
