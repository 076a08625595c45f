# Antithetic ES + adam in log-gain space over the tripod-relevant TeCVP gains, started from every gain at
# 0.1 x Table 3, on the same scenario and objective as tripod_grid.yaml; CMA-ES runs the same budget.
name: tune_tripod_es
controller: tecvp
scenarios:
  - {name: tripod, periods: 1, duration_s: 1.5}
slopes_deg: [0]
gain_space:
  base: tuned
  parameters:
    - {gain: K, low: 1.0, high: 5000.0}
    - {gain: Kd, low: 0.1, high: 20000.0}
    - {gain: Kk, low: 1.0, high: 200000.0}
    - {gain: Kdf, low: 1.0, high: 10000.0}
    - {gain: Kkf, low: 30.0, high: 100000.0}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10}
  fall_penalty: 10
batch_size: 33
reference: table3
tune:
  method: es
  iterations: 30
  seed: 0
  start: {gain_set: table3, factor: 0.1}
  optimizer: {name: adam, learning_rate: 0.3, decay_to: 0.1}
  es: {population: 32, sigma: 0.4, sigma_decay_to: 0.25, fitness_shaping: centered_ranks}
  compare_cmaes: true
