# yaml-language-server: $schema=./tecvp-config.schema.json
# The library against the hand-written CMA-ES (issue 28): configs/tune_tripod_es.yaml with method cmaes and the
# cmaes package (tune.cmaes.implementation: cmaes, no restarts) in place of ES + the builtin CMA-ES, the same start,
# sigma, population (25 points an iteration), budget (1500 rollouts) and objective. The builtin CMA-ES of that run
# is sweeps/tune_tripod_es/cmaes_history.csv. `tecvp tune configs/tune_tripod_cmaes_library.yaml`.
name: tune_tripod_cmaes_library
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
  method: cmaes
  iterations: 60
  seed: 0
  start: {gain_set: table3, factor: 0.1}
  optimizer: {name: adam, learning_rate: 0.4, decay_to: 0.5}
  es: {population: 24, sigma: 0.3, sigma_decay_to: 0.5, fitness_shaping: centered_ranks, backtrack: true}
  cmaes: {implementation: cmaes}
