# yaml-language-server: $schema=./tecvp-config.schema.json
# Scrambled Sobol over the wheeled-motion gains (eq. 17 and 20): Ks (z and pitch separately), Kds and Kks,
# 256 gain sets on the flat-to-slope drive (Fig. 14) at slopes 0, 5, 10 and 15 degrees: 1028 rollouts of 3.3 s.
name: wheeled_slopes_sobol
controller: tecvp
backend: mujoco   # C MuJoCo batch + the JAX controller: the fast path on CPUs (mjx for accelerators)
scenarios:
  - {name: wheeled_slope, variant: all}
slopes_deg: [0, 5, 10, 15]
held_out_slopes_deg: [2.5, 7.5, 12.5]   # recorded in best_gains.json: `tecvp compare` re-simulates on them
gain_space:
  base: tuned
  parameters:
    - {gain: Ks, elements: [0, 1], tied: false, low: 50.0, high: 5000.0, scale: log}
    - {gain: Kds, low: 1.0, high: 200.0, scale: log}
    - {gain: Kks, low: 10.0, high: 5000.0, scale: log}
sampler: {type: sobol, count: 256, seed: 0}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10,
            active_wheel_force_deficit: 1, active_wheel_contact_loss: 1, passive_wheel_band: 1}
  active_wheel_min_force_n: 60
  passive_wheel_band_n: [20, 300]
  fall_penalty: 10
batch_size: 257   # 1028 rollouts = 4 full chunks
top_k: 10
reference: table3
