# yaml-language-server: $schema=../../configs/tecvp-config.schema.json
# Test config (issue 19): a rough-ground draw changes hfield_data, so the mujoco backend runs each simulation
# on a model of its own (Batch.set_models). 0.3 s of the tripod, 2 gain sets (one falls) and Table 3 on 2 draws of rough
# ground, payload and friction. Its results before the Batch rewrite (the previous loop, with mj_setConst
# added) are tests/data/tiny_rough_sweep_results.csv.
name: tiny_rough_sweep
backend: mujoco
scenarios:
  - {name: tripod, periods: 1, duration_s: 0.3}
gain_space:
  base: tuned
  parameters:
    - {gain: Kd, low: 1.0, high: 1.0e+6, scale: log}
sampler: {type: grid, points: 2}
perturbations:
  samples: 2
  seed: 7
  terrain_roughness_m: 0.01
  payload_kg: {low: 0, high: 10}
  friction: {low: 0.6, high: 1.0}
batch_size: 4
reference: table3
