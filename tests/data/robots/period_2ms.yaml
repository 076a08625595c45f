# yaml-language-server: $schema=../../../configs/tecvp-robot.schema.json
# A robot of the design space: tecvp_jax.testing.design_robot(Design(...)) (docs/testing.md), made by
# `PYTHONPATH=. python tests/data/robots/make_robots.py`.
# Do not edit: change its Design there and regenerate.
# A 2 ms control period on a mid-sized robot, its thigh 65 deg from straight down when wheeled.
# Design parameters:
#   name: 'period_2ms'  (the robot file's name)
#   leg_m: 0.5  (thigh + shank [m])
#   total_mass_kg: 30.0  (the whole robot [kg])
#   shank_over_thigh: 1.1  (shank / thigh)
#   l0_over_leg: 0.18  (hip strut l0 / (thigh + shank), at least robot_file.MIN_LENGTH_M)
#   end_hip_x_over_leg: 0.9  (MF's x (MR's -x) / (thigh + shank))
#   side_hip_y_over_leg: 0.5  (the side hips' half-width (LF's y) / (thigh + shank))
#   side_hip_x_over_end: 0.5  (the side hips' x (LF's, LR's -x) / MF's x)
#   torso_mass_fraction: 0.6  (torso mass / total mass)
#   torso_com_x_over_length: 0.0  (torso CoM x / body length (2 x MF's x))
#   torso_com_y_over_length: 0.0  (torso CoM y / body length)
#   knee_wheel_over_shank: 0.25  (knee-wheel radius / shank)
#   motor_over_tripod_torque: 4.5  (hip and knee torque limits / the worst static tripod torque)
#   stance_reach: 0.68  (legged stance: hip joint to foot / (thigh + shank))
#   control_period_s: 0.002  (control period [s])
#   wheeled_thigh_deg: 65.0  (wheeled stance: the thigh's angle from straight down [deg] (None: the paper robot's, 54.7))
schema: tecvp-robot/1
name: period_2ms
torso:
  mass_kg: 18.0
  inertia_kg_m2: [0.376667, 1.21667, 1.59]
  com_in_c_m: [0.0, 0.0, -0.025]
hips:
  z_in_c_m: -0.0333333
  xy_in_c_m:
    LF: [0.225, 0.25]
    MF: [0.45, 0.0]
    RF: [0.225, -0.25]
    LR: [-0.225, 0.25]
    MR: [-0.45, 0.0]
    RR: [-0.225, -0.25]
legs:
  l0_m: 0.09
  thigh_m: 0.238095
  shank_m: 0.261905
  thigh_mass_kg: 0.952945
  thigh_inertia_kg_m2: [0.00450182, 0.00450182, 0.000132353]
  shank_mass_kg: 0.597617
  shank_inertia_kg_m2: [0.00341608, 0.00341608, 8.30024e-05]
  foot_radius_m: 0.0166667
  knee_wheel_radius_m: 0.0654762
  knee_wheel_mass_kg: 0.337079
  knee_wheels: [LF, RF, LR, RR]
  knee_forward: [LF, MF, RF]
active_wheel:
  radius_m: 0.1
  z_in_c_m: -0.189433
  mass_kg: 1.34831
joints:
  hip_range_rad: 2.6179938779914944
  knee_range_rad: 2.8797932657906435
  leg_armature_kg_m2: 0.0720877
  leg_damping_nm_s_per_rad: 0.360438
  wheel_armature_kg_m2: 0.000360438
  wheel_damping_nm_s_per_rad: 0.00720877
motors:
  hip_torque_nm: 63.71
  knee_torque_nm: 63.71
  wheel_torque_nm: 25.9516
posture:
  legged_com_height_m: 0.444629
  stance_foot_offset_m: 0.0833333
  wheeled_knee_fold_rad: 2.792526803190927
control:
  period_s: 0.002
