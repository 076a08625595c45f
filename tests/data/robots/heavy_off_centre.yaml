# yaml-language-server: $schema=../../../configs/tecvp-robot.schema.json
# A robot of the design space: tecvp_jax.testing.design_robot(Design(...)) (docs/testing.md), made by
# `PYTHONPATH=. python tests/data/robots/make_robots.py`.
# Do not edit: change its Design there and regenerate.
# A heavy torso (80 % of the mass) with its CoM 5 % of the body length ahead, 4 % aside.
# Design parameters:
#   name: 'heavy_off_centre'  (the robot file's name)
#   leg_m: 0.7  (thigh + shank [m])
#   total_mass_kg: 90.0  (the whole robot [kg])
#   shank_over_thigh: 0.9  (shank / thigh)
#   l0_over_leg: 0.2  (hip strut l0 / (thigh + shank), at least robot_file.MIN_LENGTH_M)
#   end_hip_x_over_leg: 0.75  (MF's x (MR's -x) / (thigh + shank))
#   side_hip_y_over_leg: 0.45  (the side hips' half-width (LF's y) / (thigh + shank))
#   side_hip_x_over_end: 0.55  (the side hips' x (LF's, LR's -x) / MF's x)
#   torso_mass_fraction: 0.8  (torso mass / total mass)
#   torso_com_x_over_length: 0.05  (torso CoM x / body length (2 x MF's x))
#   torso_com_y_over_length: -0.04  (torso CoM y / body length)
#   knee_wheel_over_shank: 0.27  (knee-wheel radius / shank)
#   motor_over_tripod_torque: 2.5  (hip and knee torque limits / the worst static tripod torque)
#   stance_reach: 0.72  (legged stance: hip joint to foot / (thigh + shank))
#   control_period_s: 0.001  (control period [s])
schema: tecvp-robot/1
name: heavy_off_centre
torso:
  mass_kg: 72.0
  inertia_kg_m2: [2.39447, 6.62807, 8.9964]
  com_in_c_m: [0.0525, -0.042, -0.035]
hips:
  z_in_c_m: -0.0466667
  xy_in_c_m:
    LF: [0.28875, 0.315]
    MF: [0.525, 0.0]
    RF: [0.28875, -0.315]
    LR: [-0.28875, 0.315]
    MR: [-0.525, 0.0]
    RR: [-0.28875, -0.315]
legs:
  l0_m: 0.14
  thigh_m: 0.368421
  shank_m: 0.331579
  thigh_mass_kg: 1.53713
  thigh_inertia_kg_m2: [0.0173868, 0.0173868, 0.000418442]
  shank_mass_kg: 0.788709
  shank_inertia_kg_m2: [0.00722619, 0.00722619, 0.000214704]
  foot_radius_m: 0.0233333
  knee_wheel_radius_m: 0.0895263
  knee_wheel_mass_kg: 0.505618
  knee_wheels: [LF, RF, LR, RR]
  knee_forward: [LF, MF, RF]
active_wheel:
  radius_m: 0.14
  z_in_c_m: -0.350115
  mass_kg: 2.02247
joints:
  hip_range_rad: 2.6179938779914944
  knee_range_rad: 2.8797932657906435
  leg_armature_kg_m2: 0.423875
  leg_damping_nm_s_per_rad: 2.11938
  wheel_armature_kg_m2: 0.00211938
  wheel_damping_nm_s_per_rad: 0.0423875
motors:
  hip_torque_nm: 172.833
  knee_torque_nm: 172.833
  wheel_torque_nm: 108.997
posture:
  legged_com_height_m: 0.665311
  stance_foot_offset_m: 0.116667
  wheeled_knee_fold_rad: 2.792526803190927
control:
  period_s: 0.001
