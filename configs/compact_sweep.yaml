# yaml-language-server: $schema=tecvp-config.schema.json
# The compact robot (configs/robots/compact_hexapod.yaml, 0.6 of the paper robot's size, 21.3 kg) on all three
# scenarios, every wheeled_slope variant at 0-12 deg, the nominal robot: a Sobol sweep around `tuned` carried over
# to it (control/gains.py scaled_gains: force gains x its weight scale 0.369). The bounds are mission_sobol's x the
# same scale for the gains in N/m and N s/m; the rates (K, Ks, 1/s) keep theirs. `tecvp sweep configs/compact_sweep.yaml`.
name: compact_sweep
robot: robots/compact_hexapod.yaml
controller: tecvp
backend: mujoco
scenarios:
  - {name: tripod, periods: 1}
  - {name: switching}
  - {name: wheeled_slope, variant: all}
  - {name: wheeled_slope, variant: one_side}
  - {name: wheeled_slope, variant: one_side_active}
slopes_deg: [0, 4, 8, 12]
gain_space:
  base: tuned
  parameters:
    - {gain: K, low: 10.0, high: 100.0, scale: log}
    - {gain: Kd, low: 300.0, high: 1500.0, scale: log}
    - {gain: Kk, low: 2000.0, high: 15000.0, scale: log}
    - {gain: Kdf, low: 10.0, high: 100.0, scale: log}
    - {gain: Kkf, low: 300.0, high: 3000.0, scale: log}
    - {gain: Ks, low: 300.0, high: 3000.0, scale: log}
    - {gain: Kds, low: 1.5, high: 10.0, scale: log}
    - {gain: Kks, low: 30.0, high: 300.0, scale: log}
sampler: {type: sobol, count: 31, seed: 0}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10}
  fall_penalty: 10
batch_size: 32   # the 31 gain sets + the reference: one chunk per scenario and slope
