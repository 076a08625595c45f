# yaml-language-server: $schema=./tecvp-config.schema.json
# Antithetic ES + adam in log-gain space over the stance gains K, Kd, Kk (each vector tied), started from
# every gain at 0.1 x Table 3 (the swing and wheeled gains stay there), on the same scenario and objective
# as tripod_grid.yaml; CMA-ES runs the same budget from the same start.
name: tune_tripod_es
controller: tecvp
backend: mujoco   # C MuJoCo batch + the JAX controller: the fast path on CPUs (mjx for accelerators)
scenarios:
  - {name: tripod, periods: 1, duration_s: 1.5}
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
batch_size: 25
reference: table3
tune:
  method: es
  iterations: 60
  seed: 0
  start: {gain_set: table3, factor: 0.1}
  optimizer: {name: adam, learning_rate: 0.4, decay_to: 0.5}
  es: {population: 24, sigma: 0.3, sigma_decay_to: 0.5, fitness_shaping: centered_ranks, backtrack: true}
  compare_cmaes: true
  compare_sweep: ../sweeps/tripod_grid/summary.json
