# yaml-language-server: $schema=./tecvp-config.schema.json
# Held-out check of the robust results: the realistic perturbation set of robust_tripod_es.yaml and
# robust_tripod_front.yaml on 32 draws neither of them saw (seed 1000), over a whole tripod period, for
#   tecvp robustness sweeps/robust_tripod_front/best_gains.json sweeps/robust_tripod_es/best_gains.json \
#     sweeps/tune_tripod_es/best_gains.json tuned table3 --config configs/robust_heldout.yaml \
#     --out sweeps/robust_heldout
name: robust_heldout
controller: tecvp
backend: mujoco
scenarios:
  - {name: tripod, periods: 1}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10}
  fall_penalty: 10
  aggregate: {method: cvar, alpha: 0.25}
perturbations:
  samples: 32
  seed: 1000
  latency_steps: {low: 0, high: 2}
  encoder_resolution_rad: 1.0e-4
  joint_angle_noise_rad: 5.0e-5
  joint_rate_noise_rad_s: 0.02
  imu_attitude_noise_rad: 1.0e-3
  imu_rate_noise_rad_s: 5.0e-3
  torso_position_noise_m: 5.0e-4
  torso_velocity_noise_m_s: 5.0e-3
  payload_kg: {low: 0, high: 15}
  payload_offset_m: {low: 0, high: 0.1}
  friction: {low: 0.4, high: 1.0}
  push: {force_n: 100, duration_s: 0.1, time_s: {low: 0.5, high: 2.0}}
batch_size: 64
