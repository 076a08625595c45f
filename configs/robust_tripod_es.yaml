# yaml-language-server: $schema=./tecvp-config.schema.json
# Robust tuning of the stance gains K, Kd, Kk (each vector tied): antithetic ES + adam in log-gain space,
# started from the `tuned` set, with CMA-ES on the same budget from the same start. Every gain set is scored
# over a whole tripod period on the same 12 draws of a realistic robot (the set of `tecvp robustness`: 0-2 ms of bus latency, a 16-bit
# encoder with a little noise, filtered joint rates, a MEMS IMU behind an attitude estimator, odometry
# noise, up to 15 kg of payload within 10 cm of the centre, friction 0.4-1.0, a 100 N shove for 0.1 s),
# by the CVaR of the worst quarter of its draws, and ranked after survival (every draw must end ok).
# Held out: configs/robust_heldout.yaml (32 other draws), results in sweeps/robust_heldout/.
name: robust_tripod_es
controller: tecvp
backend: mujoco
scenarios:
  - {name: tripod, periods: 1}
slopes_deg: [0]
gain_space:
  base: tuned
  parameters:
    - {gain: K, low: 1.0, high: 5000.0}
    - {gain: Kd, low: 0.1, high: 20000.0}
    - {gain: Kk, low: 1.0, high: 200000.0}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10}
  fall_penalty: 10
  aggregate: {method: cvar, alpha: 0.25}
  min_success_rate: 1.0
perturbations:
  samples: 12
  seed: 0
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
batch_size: 204   # (16 + 1) gain sets x 12 draws: one chunk per ES iteration
reference: table3
tune:
  method: es
  iterations: 16
  seed: 0
  start: {gain_set: tuned, factor: 1.0}
  optimizer: {name: adam, learning_rate: 0.15, decay_to: 0.5}
  es: {population: 16, sigma: 0.25, sigma_decay_to: 0.5, fitness_shaping: centered_ranks, backtrack: true}
  compare_cmaes: true
