# yaml-language-server: $schema=../../configs/tecvp-config.schema.json
# Test config: CMA-ES (and ES for comparison) on 0.3 s of the tripod on C MuJoCo, fresh draws every
# iteration, candidates chosen on 2 validation draws under constraints, the choice tested on 2 more.
name: tiny_tune_cmaes
backend: mujoco
scenarios:
  - {name: tripod, periods: 1, duration_s: 0.3}
gain_space:
  base: tuned
  parameters:
    - {gain: Kd, low: 0.1, high: 3000}
    - {gain: K, low: 5, high: 1.0e+4}
batch_size: 10
objective: {aggregate: {method: cvar, alpha: 0.5}}
perturbations:
  samples: 2
  seed: 0
  latency_steps: {low: 0, high: 1}
  payload_kg: {low: 0, high: 10}
  joint_angle_noise_rad: 5.0e-5
tune:
  method: cmaes
  compare_es: true
  iterations: 3
  start: {gain_set: table3, factor: 0.1}
  optimizer: {name: adam, learning_rate: 0.3}
  es: {population: 4, sigma: 0.3}
  resample: every_iteration
  validation: {samples: 2, seed: 1, candidates: 2}
  test: {samples: 2, seed: 2}
  constraints: {min_success_rate: 0.5, min_routh_margin: 0.01}
