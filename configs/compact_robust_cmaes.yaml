# yaml-language-server: $schema=tecvp-config.schema.json
# A robust CMA-ES tune of the compact robot (configs/robots/compact_hexapod.yaml) on the whole mission: a tripod
# period, the switching sequence and the wheeled drive onto an 8 deg slope, under mission_cmaes's realistic mix
# carried over to it: masses and forces x its weight scale 0.369 (payload 0-5.5 kg at up to 0.06 m, pushes of
# 37 N), lengths x its size scale 0.6, sensor noise, timing, friction and motor strength as they are
# (tuning/defaults.py PERTURBATION_SCALING). Gain bounds: compact_sweep's, K down to 3, Kdf up to 300 and Kkf up to
# 10000 (a first run inside compact_sweep's ended on K's and Kkf's bounds; bounds about 10x around `tuned` each
# way did worse at this budget: 10.6 and a success rate of 0.83 after 10 iterations, CMA-ES's step being a
# fraction of the box). `tecvp tune configs/compact_robust_cmaes.yaml`.
name: compact_robust_cmaes
robot: robots/compact_hexapod.yaml
controller: tecvp
backend: mujoco
scenarios:
  - {name: tripod, periods: 1}
  - {name: switching}
  - {name: wheeled_slope, variant: all}
slopes_deg: [8]
gain_space:
  base: tuned
  parameters:
    - {gain: K, low: 3.0, high: 100.0, scale: log}
    - {gain: Kd, low: 300.0, high: 1500.0, scale: log}
    - {gain: Kk, low: 2000.0, high: 15000.0, scale: log}
    - {gain: Kdf, low: 10.0, high: 300.0, scale: log}
    - {gain: Kkf, low: 300.0, high: 10000.0, scale: log}
    - {gain: Ks, low: 300.0, high: 3000.0, scale: log}
    - {gain: Kds, low: 1.5, high: 10.0, scale: log}
    - {gain: Kks, low: 30.0, high: 300.0, scale: log}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10}
  fall_penalty: 10
  aggregate: {method: cvar, alpha: 0.25}
  min_success_rate: 0.95
perturbations:
  samples: 4
  seed: 5000
  latency_steps: {low: 0, high: 2}
  encoder_resolution_rad: 1.0e-4
  joint_angle_noise_rad: 5.0e-5
  joint_rate_noise_rad_s: 0.02
  imu_attitude_noise_rad: 1.0e-3
  imu_rate_noise_rad_s: 5.0e-3
  torso_position_noise_m: 5.0e-4
  torso_velocity_noise_m_s: 5.0e-3
  payload_kg: {low: 0, high: 5.5}
  payload_offset_m: {low: 0, high: 0.06}
  friction: {low: 0.4, high: 1.0}
  motor_strength_scale: {low: 0.85, high: 1.0}
  push: {force_n: 37, duration_s: 0.1, time_s: {low: 0.5, high: 2.0}}
batch_size: 36   # 9 points x 4 draws: one chunk per scenario and iteration
tune:
  method: cmaes
  iterations: 10
  seed: 0
  start: {gain_set: tuned}
  es: {population: 8, sigma: 0.6}   # CMA-ES asks population + 1 = 9 points
