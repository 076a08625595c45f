# yaml-language-server: $schema=../../../configs/tecvp-robot.schema.json
# A robot of the design space: tecvp_jax.testing.design_robot(Design(...)) (docs/testing.md), made by
# `PYTHONPATH=. python tests/data/robots/make_robots.py`.
# Do not edit: change its Design there and regenerate.
# The largest and heaviest: a 1.0 m leg, 120 kg, motors at twice the tripod's need, 2 ms.
# Design parameters:
#   name: 'large'  (the robot file's name)
#   leg_m: 1.0  (thigh + shank [m])
#   total_mass_kg: 120.0  (the whole robot [kg])
#   shank_over_thigh: 0.8  (shank / thigh)
#   l0_over_leg: 0.12  (hip strut l0 / (thigh + shank), at least robot_file.MIN_LENGTH_M)
#   end_hip_x_over_leg: 0.6  (MF's x (MR's -x) / (thigh + shank))
#   side_hip_y_over_leg: 0.4  (the side hips' half-width (LF's y) / (thigh + shank))
#   side_hip_x_over_end: 0.6  (the side hips' x (LF's, LR's -x) / MF's x)
#   torso_mass_fraction: 0.7  (torso mass / total mass)
#   torso_com_x_over_length: -0.02  (torso CoM x / body length (2 x MF's x))
#   torso_com_y_over_length: 0.01  (torso CoM y / body length)
#   knee_wheel_over_shank: 0.2  (knee-wheel radius / shank)
#   motor_over_tripod_torque: 2.0  (hip and knee torque limits / the worst static tripod torque)
#   stance_reach: 0.75  (legged stance: hip joint to foot / (thigh + shank))
#   control_period_s: 0.002  (control period [s])
schema: tecvp-robot/1
name: large
torso:
  mass_kg: 84.0
  inertia_kg_m2: [4.51111, 10.1111, 14.56]
  com_in_c_m: [-0.024, 0.012, -0.05]
hips:
  z_in_c_m: -0.0666667
  xy_in_c_m:
    LF: [0.36, 0.4]
    MF: [0.6, 0.0]
    RF: [0.36, -0.4]
    LR: [-0.36, 0.4]
    MR: [-0.6, 0.0]
    RR: [-0.36, -0.4]
legs:
  l0_m: 0.12
  thigh_m: 0.555556
  shank_m: 0.444444
  thigh_mass_kg: 3.19464
  thigh_inertia_kg_m2: [0.0821666, 0.0821666, 0.0017748]
  shank_mass_kg: 1.45705
  shank_inertia_kg_m2: [0.0239843, 0.0239843, 0.000809471]
  foot_radius_m: 0.0333333
  knee_wheel_radius_m: 0.0888889
  knee_wheel_mass_kg: 1.01124
  knee_wheels: [LF, RF, LR, RR]
  knee_forward: [LF, MF, RF]
active_wheel:
  radius_m: 0.2
  z_in_c_m: -0.398136
  mass_kg: 4.04494
joints:
  hip_range_rad: 2.6179938779914944
  knee_range_rad: 2.8797932657906435
  leg_armature_kg_m2: 1.1534
  leg_damping_nm_s_per_rad: 5.76701
  wheel_armature_kg_m2: 0.00576701
  wheel_damping_nm_s_per_rad: 0.11534
motors:
  hip_torque_nm: 249.331
  knee_torque_nm: 249.331
  wheel_torque_nm: 207.612
posture:
  legged_com_height_m: 0.901247
  stance_foot_offset_m: 0.166667
  wheeled_knee_fold_rad: 2.792526803190927
control:
  period_s: 0.002
