# yaml-language-server: $schema=./tecvp-config.schema.json
# The wheeled-motion gains (eq. 17 and 20: Ks for z and pitch, Kds, Kks) over a scrambled Sobol sample, on the
# flat-to-slope drive (Fig. 14) at 0, 5, 10 and 15 degrees, each gain set on the same 4 draws of a real
# machine: up to 15 kg of payload, friction 0.5-1.0, motors at 85-100 % of their strength, joint damping
# 0.5-2x, thigh and shank lengths off by up to 3 mm, 1 ms of latency or none, IMU and encoder noise.
# Ranked by the mean over the draws, after survival.
name: robust_wheeled_sobol
controller: tecvp
backend: mujoco
scenarios:
  - {name: wheeled_slope, variant: all}
slopes_deg: [0, 5, 10, 15]
held_out_slopes_deg: [2.5, 7.5, 12.5]
gain_space:
  base: tuned
  parameters:
    - {gain: Ks, elements: [0, 1], tied: false, low: 50.0, high: 5000.0, scale: log}
    - {gain: Kds, low: 1.0, high: 200.0, scale: log}
    - {gain: Kks, low: 10.0, high: 5000.0, scale: log}
sampler: {type: sobol, count: 64, seed: 0}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10,
            active_wheel_force_deficit: 1, active_wheel_contact_loss: 1, passive_wheel_band: 1}
  active_wheel_min_force_n: 60
  passive_wheel_band_n: [20, 300]
  fall_penalty: 10
  aggregate: {method: mean}
  min_success_rate: 1.0
perturbations:
  samples: 4
  seed: 0
  payload_kg: {low: 0, high: 15}
  friction: {low: 0.5, high: 1.0}
  motor_strength_scale: {low: 0.85, high: 1.0}
  joint_damping_scale: {low: 0.5, high: 2.0}
  link_length_error_m: {low: -0.003, high: 0.003}
  latency_steps: {low: 0, high: 1}
  imu_attitude_noise_rad: 1.0e-3
  imu_rate_noise_rad_s: 5.0e-3
  encoder_resolution_rad: 1.0e-4
batch_size: 260   # (64 + 1) gain sets x 4 slopes x 4 draws = 1040 rollouts: 4 chunks
top_k: 10
reference: table3
