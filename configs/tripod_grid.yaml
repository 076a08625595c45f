# yaml-language-server: $schema=./tecvp-config.schema.json
# A 10 x 10 log grid over the stance sliding-surface coefficient K (all four tied) and the impedance
# stiffness Kk (both tied), Kd and the swing gains at the `tuned` set's values; one tripod gait period
# cut to its first 1.5 s (0.5 s settle + the first swing phase) on flat ground. 100 gain sets + the Table 3 reference.
name: tripod_grid
controller: tecvp
backend: mujoco   # C MuJoCo batch + the JAX controller: the fast path on CPUs (mjx for accelerators)
scenarios:
  - {name: tripod, periods: 1, duration_s: 1.5}
slopes_deg: [0]
gain_space:
  base: tuned
  parameters:
    - {gain: K, low: 5.0, high: 5000.0, scale: log}
    - {gain: Kk, low: 500.0, high: 200000.0, scale: log}
sampler: {type: grid, points: 10}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10}
  fall_penalty: 10
batch_size: 101
top_k: 10
reference: table3
