# yaml-language-server: $schema=./tecvp-config.schema.json
# configs/mission_cmaes.yaml with another start: the robust tripod's stance gains and the wheeled Kks of
# 2e4 (configs/robust_mission_start.json, close to the middle of the box in log space), the same 8
# dimensions, scenarios, objective, 4 draws (seed 5000) and budget (14 iterations of 9 points = 1,512
# rollouts, less than the Sobol sweep's 1,536). Run `tecvp sweep configs/mission_sobol.yaml` first.
name: mission_cmaes_start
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
    - {gain: K, low: 20.0, high: 500.0, scale: log}
    - {gain: Kd, low: 100.0, high: 3000.0, scale: log}
    - {gain: Kk, low: 300.0, high: 30000.0, scale: log}
    - {gain: Kdf, low: 20.0, high: 500.0, scale: log}
    - {gain: Kkf, low: 500.0, high: 20000.0, scale: log}
    - {gain: Ks, low: 100.0, high: 10000.0, scale: log}
    - {gain: Kds, low: 1.0, high: 60.0, scale: log}
    - {gain: Kks, low: 2000.0, high: 100000.0, scale: log}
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
  payload_kg: {low: 0, high: 15}
  payload_offset_m: {low: 0, high: 0.1}
  friction: {low: 0.4, high: 1.0}
  motor_strength_scale: {low: 0.85, high: 1.0}
  push: {force_n: 100, duration_s: 0.1, time_s: {low: 0.5, high: 2.0}}
batch_size: 36   # 9 points x 4 draws: one chunk per scenario and iteration
tune:
  method: cmaes
  iterations: 14
  seed: 0
  start: {file: robust_mission_start.json}
  es: {population: 8, sigma: 0.6}   # CMA-ES asks population + 1 = 9 points
  compare_sweep: ../sweeps/mission_sobol/summary.json
