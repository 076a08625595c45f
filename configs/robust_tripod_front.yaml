# yaml-language-server: $schema=./tecvp-config.schema.json
# The trade-off between surviving a realistic robot and tracking well, for the stance gains: a 4 x 4 x 4 log
# grid over K, Kd, Kk around the robust optimum, each gain set on the same 16 draws (seed 2000, neither the
# tuning's nor the held-out's) of the perturbation set of robust_tripod_es.yaml, over a whole tripod period.
# survival.png plots every gain set's success rate against its tracking error, with the front.
name: robust_tripod_front
controller: tecvp
backend: mujoco
scenarios:
  - {name: tripod, periods: 1}
gain_space:
  base: tuned
  parameters:
    - {gain: K, low: 10.0, high: 300.0, scale: log}
    - {gain: Kd, low: 200.0, high: 3000.0, scale: log}
    - {gain: Kk, low: 1000.0, high: 50000.0, scale: log}
sampler: {type: grid, points: 4}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10}
  fall_penalty: 10
  aggregate: {method: cvar, alpha: 0.25}
  min_success_rate: 0.95
perturbations:
  samples: 16
  seed: 2000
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
batch_size: 260   # (64 + 1) gain sets x 16 draws = 1040 rollouts: 4 chunks
reference: table3
