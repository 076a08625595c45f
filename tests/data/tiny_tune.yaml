# yaml-language-server: $schema=../../configs/tecvp-config.schema.json
# Test config: ES on 0.3 s of the tripod's settle phase, 3 iterations, population 4, with CMA-ES.
name: tiny_tune
scenarios:
  - {name: tripod, periods: 1, duration_s: 0.3}
gain_space:
  base: tuned
  parameters:
    - {gain: Kd, low: 0.1, high: 3000}
    - {gain: K, low: 5, high: 1.0e+4}
batch_size: 4
tune:
  method: es
  iterations: 3
  start: {gain_set: table3, factor: 0.1}
  optimizer: {name: adam, learning_rate: 0.3}
  es: {population: 4, sigma: 0.3}
  compare_cmaes: true
