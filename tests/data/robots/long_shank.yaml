# yaml-language-server: $schema=../../../configs/tecvp-robot.schema.json
# A robot of the design space: tecvp_jax.testing.design_robot(Design(...)) (docs/testing.md), made by
# `PYTHONPATH=. python tests/data/robots/make_robots.py`.
# Do not edit: change its Design there and regenerate.
# A shank 1.4 times the thigh on narrow hips, its thigh 65 deg from straight down in the wheeled stance (the paper's 54.7 leaves the rear knee wheels too little travel for a 12 deg one-sided slope).
# Design parameters:
#   name: 'long_shank'  (the robot file's name)
#   leg_m: 0.62  (thigh + shank [m])
#   total_mass_kg: 33.0  (the whole robot [kg])
#   shank_over_thigh: 1.4  (shank / thigh)
#   l0_over_leg: 0.15  (hip strut l0 / (thigh + shank), at least robot_file.MIN_LENGTH_M)
#   end_hip_x_over_leg: 0.75  (MF's x (MR's -x) / (thigh + shank))
#   side_hip_y_over_leg: 0.32  (the side hips' half-width (LF's y) / (thigh + shank))
#   side_hip_x_over_end: 0.55  (the side hips' x (LF's, LR's -x) / MF's x)
#   torso_mass_fraction: 0.65  (torso mass / total mass)
#   torso_com_x_over_length: 0.0  (torso CoM x / body length (2 x MF's x))
#   torso_com_y_over_length: 0.0  (torso CoM y / body length)
#   knee_wheel_over_shank: 0.25  (knee-wheel radius / shank)
#   motor_over_tripod_torque: 4.5  (hip and knee torque limits / the worst static tripod torque)
#   stance_reach: 0.7  (legged stance: hip joint to foot / (thigh + shank))
#   control_period_s: 0.001  (control period [s])
#   wheeled_thigh_deg: 65.0  (wheeled stance: the thigh's angle from straight down [deg] (None: the paper robot's, 54.7))
schema: tecvp-robot/1
name: long_shank
torso:
  mass_kg: 21.45
  inertia_kg_m2: [0.284496, 1.54906, 1.82745]
  com_in_c_m: [0.0, 0.0, -0.031]
hips:
  z_in_c_m: -0.0413333
  xy_in_c_m:
    LF: [0.25575, 0.1984]
    MF: [0.465, 0.0]
    RF: [0.25575, -0.1984]
    LR: [-0.25575, 0.1984]
    MR: [-0.465, 0.0]
    RR: [-0.25575, -0.1984]
legs:
  l0_m: 0.093
  thigh_m: 0.258333
  shank_m: 0.361667
  thigh_mass_kg: 0.829968
  thigh_inertia_kg_m2: [0.00461574, 0.00461574, 0.000177244]
  shank_mass_kg: 0.662448
  shank_inertia_kg_m2: [0.00722084, 0.00722084, 0.000141469]
  foot_radius_m: 0.0206667
  knee_wheel_radius_m: 0.0904167
  knee_wheel_mass_kg: 0.324438
  knee_wheels: [LF, RF, LR, RR]
  knee_forward: [LF, MF, RF]
active_wheel:
  radius_m: 0.124
  z_in_c_m: -0.209926
  mass_kg: 1.29775
joints:
  hip_range_rad: 2.6179938779914944
  knee_range_rad: 2.8797932657906435
  leg_armature_kg_m2: 0.121926
  leg_damping_nm_s_per_rad: 0.609631
  wheel_armature_kg_m2: 0.000609631
  wheel_damping_nm_s_per_rad: 0.0121926
motors:
  hip_torque_nm: 78.7376
  knee_torque_nm: 78.7376
  wheel_torque_nm: 35.3979
posture:
  legged_com_height_m: 0.545519
  stance_foot_offset_m: 0.103333
  wheeled_knee_fold_rad: 2.792526803190927
control:
  period_s: 0.001
