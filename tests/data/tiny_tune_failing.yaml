# yaml-language-server: $schema=../../configs/tecvp-config.schema.json
# Test config: a tune that cannot succeed, for the verdict's dominant failures (issue 44): the nominal sweep's
# fragile optimum (K = 5000, sweeps/tripod_grid) searched only in K near it, under 2-3 ms of control delay, on
# 0.3 s of the tripod on C MuJoCo. Every test draw falls; the verdict names the fall, its time and the replay.
name: tiny_tune_failing
backend: mujoco
scenarios:
  - {name: tripod, periods: 1, duration_s: 0.3}
gain_space:
  base: ../../sweeps/tripod_grid/best_gains.json
  parameters:
    - {gain: K, low: 4000, high: 6000}
batch_size: 8
perturbations:
  samples: 1
  seed: 0
  latency_steps: {low: 2, high: 3}
tune:
  method: es
  iterations: 1
  start: {file: ../../sweeps/tripod_grid/best_gains.json, factor: 1}
  es: {population: 2, sigma: 0.1}
  validation: {samples: 1, seed: 1, candidates: 1}
  test: {samples: 2, seed: 2}
  constraints: {min_success_rate: 0.5}
