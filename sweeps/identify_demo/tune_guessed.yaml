# yaml-language-server: $schema=../../configs/tecvp-config.schema.json
# The robust tune on a guessed wide set: tecvp robustness's default perturbations (tuning/defaults.py), the
# same budget, scenario, gain space and seed as tune_identified.yaml (sweeps/identify_demo/run.sh, docs/identify.md).
name: tune_guessed
controller: tecvp
backend: mujoco
scenarios:
  - {name: tripod, periods: 1}
gain_space:
  base: tuned
  parameters:
    - {gain: K, low: 5.0, high: 500.0, scale: log}
    - {gain: Kd, low: 100.0, high: 5000.0, scale: log}
    - {gain: Kk, low: 500.0, high: 100000.0, scale: log}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10}
  fall_penalty: 10
  aggregate: {method: cvar, alpha: 0.25}
  min_success_rate: 1.0
perturbations:
  samples: 8
  seed: 3000
  latency_steps: {low: 0, high: 2}
  encoder_resolution_rad: 1.0e-4
  joint_angle_noise_rad: 5.0e-5
  joint_rate_noise_rad_s: 0.02
  imu_attitude_noise_rad: 1.0e-3
  imu_rate_noise_rad_s: 5.0e-3
  torso_position_noise_m: 5.0e-4
  torso_velocity_noise_m_s: 5.0e-3
  payload_kg: {low: 0, high: 15}
  payload_offset_m: {low: 0, high: 0.1}
  friction: {low: 0.4, high: 1.0}
  push: {force_n: 100, duration_s: 0.1, time_s: {low: 0.5, high: 2.0}}
batch_size: 72
reference: tuned
tune:
  method: cmaes
  iterations: 8
  seed: 0
  start: {gain_set: tuned}
  es: {population: 8, sigma: 0.5}
