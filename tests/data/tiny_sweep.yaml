# yaml-language-server: $schema=../../configs/tecvp-config.schema.json
# Test config: 0.3 s of the tripod's settle phase, a 3 x 3 grid whose corners include gain sets that fall.
name: tiny_sweep
scenarios:
  - {name: tripod, periods: 1, duration_s: 0.3}
gain_space:
  base: tuned
  parameters:
    - {gain: Kd, low: 1, high: 1.0e+6}
    - {gain: K, low: 5, high: 1.0e+4}
sampler: {type: grid, points: 3}
batch_size: 4
