# yaml-language-server: $schema=../../../configs/tecvp-robot.schema.json
# A robot of the design space: tecvp_jax.testing.design_robot(Design(...)) (docs/testing.md), made by
# `PYTHONPATH=. python tests/data/robots/make_robots.py`.
# Do not edit: change its Design there and regenerate.
# Knee wheels of 0.35 of a short shank, no hip strut to speak of, long wide hips.
# Design parameters:
#   name: 'big_knee_wheel'  (the robot file's name)
#   leg_m: 0.75  (thigh + shank [m])
#   total_mass_kg: 43.0  (the whole robot [kg])
#   shank_over_thigh: 0.64  (shank / thigh)
#   l0_over_leg: 0.005  (hip strut l0 / (thigh + shank), at least robot_file.MIN_LENGTH_M)
#   end_hip_x_over_leg: 1.15  (MF's x (MR's -x) / (thigh + shank))
#   side_hip_y_over_leg: 0.85  (the side hips' half-width (LF's y) / (thigh + shank))
#   side_hip_x_over_end: 0.58  (the side hips' x (LF's, LR's -x) / MF's x)
#   torso_mass_fraction: 0.69  (torso mass / total mass)
#   torso_com_x_over_length: 0.0  (torso CoM x / body length (2 x MF's x))
#   torso_com_y_over_length: 0.04  (torso CoM y / body length)
#   knee_wheel_over_shank: 0.35  (knee-wheel radius / shank)
#   motor_over_tripod_torque: 2.0  (hip and knee torque limits / the worst static tripod torque)
#   stance_reach: 0.77  (legged stance: hip joint to foot / (thigh + shank))
#   control_period_s: 0.002  (control period [s])
schema: tecvp-robot/1
name: big_knee_wheel
torso:
  mass_kg: 29.67
  inertia_kg_m2: [4.02554, 7.36341, 11.3766]
  com_in_c_m: [0.0, 0.069, -0.0375]
hips:
  z_in_c_m: -0.05
  xy_in_c_m:
    LF: [0.50025, 0.6375]
    MF: [0.8625, 0.0]
    RF: [0.50025, -0.6375]
    LR: [-0.50025, 0.6375]
    MR: [-0.8625, 0.0]
    RR: [-0.50025, -0.6375]
legs:
  l0_m: 0.00375
  thigh_m: 0.457317
  shank_m: 0.292683
  thigh_mass_kg: 1.26196
  thigh_inertia_kg_m2: [0.0219937, 0.0219937, 0.000394362]
  shank_mass_kg: 0.460456
  shank_inertia_kg_m2: [0.00328701, 0.00328701, 0.000143892]
  foot_radius_m: 0.025
  knee_wheel_radius_m: 0.102439
  knee_wheel_mass_kg: 0.374438
  knee_wheels: [LF, RF, LR, RR]
  knee_forward: [LF, MF, RF]
active_wheel:
  radius_m: 0.15
  z_in_c_m: -0.271728
  mass_kg: 1.49775
joints:
  hip_range_rad: 2.6179938779914944
  knee_range_rad: 2.8797932657906435
  leg_armature_kg_m2: 0.232483
  leg_damping_nm_s_per_rad: 1.16241
  wheel_armature_kg_m2: 0.00116241
  wheel_damping_nm_s_per_rad: 0.0232483
motors:
  hip_torque_nm: 60.3595
  knee_torque_nm: 60.3595
  wheel_torque_nm: 55.7958
posture:
  legged_com_height_m: 0.60506
  stance_foot_offset_m: 0.125
  wheeled_knee_fold_rad: 2.792526803190927
control:
  period_s: 0.002
