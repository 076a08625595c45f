# yaml-language-server: $schema=../../configs/tecvp-config.schema.json
# Test config: ES on 0.3 s of the tripod on C MuJoCo, 2 perturbation draws; its history is
# tiny_tune_mujoco_es_history.csv, written by the ES before tuning/tuners.py existed (commit d1dd0f4, with
# the mj_setConst of issue 19 added to its per-draw models: the payload draws change the inverse weights).
name: tiny_tune_mujoco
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
  method: es
  iterations: 3
  start: {gain_set: table3, factor: 0.1}
  optimizer: {name: adam, learning_rate: 0.3}
  es: {population: 4, sigma: 0.3}
