# yaml-language-server: $schema=./tecvp-config.schema.json
# One gain set for the whole robot (issue 18): every gain the gaits use (stance K, Kd, Kk; swing Kdf, Kkf;
# wheeled Ks, Kds, Kks; each tied over its elements: 8 dimensions), tuned by CMA-ES on the tripod, the
# switching sequence and wheeled_slope (all three variants, 0, 4, 8 and 12 deg) under the realistic mix of
# `tecvp robustness` (its default set) plus motors at 85-100 % of their strength.
# - resample: every iteration draws its own 6 draws per scenario (seed 3000, draws 6(i-1) .. 6i-1), the same
#   for the whole population of that iteration, so the tuner cannot fit a fixed set of draws;
# - validation: the candidates (each tuner's best points and final centre) are re-evaluated on 16 draws of
#   seed 3001 and the best that meets the hard constraints is exported;
# - test: the exported set, the start and the reference on 32 draws of seed 3002, seen by neither;
# - constraints: >= 95 % ok on every scenario, a delay margin >= 4 ms (measured on the validation draws),
#   a Routh margin >= 1 (the tripod's height loop stable).
# Each entry weighs 4 scenarios: the tripod and switching 4 each, each wheeled variant 1 on each of its 4 slopes.
# The held-out comparison (>= 64 draws per scenario, seed 4000): configs/robust_mission_heldout.yaml.
name: robust_mission
controller: tecvp
backend: mujoco
scenarios:
  - {name: tripod, periods: 1, weight: 4}
  - {name: switching, weight: 4}
  - {name: wheeled_slope, variant: all}
  - {name: wheeled_slope, variant: one_side}
  - {name: wheeled_slope, variant: one_side_active}
slopes_deg: [0, 4, 8, 12]
gain_space:
  base: robust_mission_start.json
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
  scenario_aggregate: mean
  min_success_rate: 0.95
perturbations:
  samples: 6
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
  motor_strength_scale: {low: 0.85, high: 1.0}
  push: {force_n: 100, duration_s: 0.1, time_s: {low: 0.5, high: 2.0}}
batch_size: 66   # (10 + 1) points x 6 draws: one chunk per flat scenario, 4 per wheeled entry
reference: tuned
tune:
  method: cmaes
  iterations: 14
  seed: 0
  start: {file: robust_mission_start.json}
  es: {population: 10, sigma: 0.4}
  resample: every_iteration
  validation: {samples: 16, seed: 3001, candidates: 4, finalists: 2}
  test: {samples: 32, seed: 3002}
  constraints: {min_success_rate: 0.95, min_delay_margin_ms: 4, min_routh_margin: 1.0}
