# yaml-language-server: $schema=../../configs/tecvp-config.schema.json
# Test config (issue 19): the mujoco backend's per-simulation models on a tiny perturbed sweep. 0.3 s of the
# flat-to-slope drive at 0 and 8 degrees (the ramps posed per simulation), 2 gain sets and Table 3, each on
# the same 2 draws of every model perturbation (payload, friction, damping, armature, motor strength, link
# lengths: mj_setConst afterwards), sensor noise, 0-2 ms of latency and a push through xfrc_applied.
# Its results before the Batch rewrite (the previous loop, with mj_setConst added) are
# tests/data/tiny_perturbed_sweep_results.csv.
name: tiny_perturbed_sweep
backend: mujoco
scenarios:
  - {name: wheeled_slope, variant: all, duration_s: 0.3}
slopes_deg: [0, 8]
gain_space:
  base: tuned
  parameters:
    - {gain: Kds, low: 1.0, high: 1.0e+5, scale: log}
sampler: {type: grid, points: 2}
perturbations:
  samples: 2
  seed: 19
  payload_kg: {low: 0, high: 15}
  payload_offset_m: 0.05
  friction: {low: 0.5, high: 1.0}
  joint_damping_scale: {low: 0.5, high: 2.0}
  joint_armature_scale: {low: 0.5, high: 2.0}
  motor_strength_scale: {low: 0.85, high: 1.0}
  link_length_error_m: {low: -0.003, high: 0.003}
  latency_steps: {low: 0, high: 2}
  imu_rate_noise_rad_s: 5.0e-3
  joint_angle_noise_rad: 2.0e-4
  push: {force_n: 150, duration_s: 0.1, time_s: {low: 0.05, high: 0.2}}
batch_size: 6
reference: table3
