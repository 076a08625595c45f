# yaml-language-server: $schema=./tecvp-config.schema.json
# jax.grad through the MJX rollout of the flat-to-slope drive (Fig. 14), truncated to the last 300 control
# steps (3.0-3.3 s: the active wheel is on the slope and the rear knee wheels reach it at 3.07 s), gradient
# clipped; adam in log-gain space over the wheeled gains, started from every gain at 0.1 x Table 3.
# Tuned on 0 and 10 degrees; 5 and 15 degrees are held out.
name: tune_wheeled_autodiff
controller: tecvp
scenarios:
  - {name: wheeled_slope, variant: all}
slopes_deg: [0, 10]
held_out_slopes_deg: [5, 15]
gain_space:
  base: tuned
  parameters:
    - {gain: Ks, elements: [0, 1], tied: false, low: 10.0, high: 10000.0}
    - {gain: Kds, low: 0.1, high: 1000.0}
    - {gain: Kks, low: 1.0, high: 10000.0}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10,
            active_wheel_force_deficit: 1, active_wheel_contact_loss: 1, passive_wheel_band: 1}
  active_wheel_min_force_n: 60
  passive_wheel_band_n: [20, 300]
  fall_penalty: 10
batch_size: 2
reference: table3
tune:
  method: autodiff
  iterations: 60
  seed: 0
  start: {gain_set: table3, factor: 0.1}
  optimizer: {name: adam, learning_rate: 0.2}
  autodiff: {horizon_steps: 300, clip_norm: 1.0}
