# yaml-language-server: $schema=../../configs/tecvp-config.schema.json
# 64 draws around the hidden robot of the demo (payload 8 kg, friction 0.6, damping x1.5, strength x0.9, 2 ms of
# latency; each +- 3 %), with the sensing noise and the push of both tunes: tecvp robustness --config this.
name: hidden_robot
controller: tecvp
backend: mujoco
scenarios:
  - {name: tripod, periods: 1}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10}
  fall_penalty: 10
  aggregate: {method: cvar, alpha: 0.25}
perturbations:
  samples: 64
  seed: 4000
  payload_kg: {low: 7.76, high: 8.24}
  friction: {low: 0.582, high: 0.618}
  joint_damping_scale: {low: 1.455, high: 1.545}
  motor_strength_scale: {low: 0.873, high: 0.927}
  latency_steps: 2
  encoder_resolution_rad: 1.0e-4
  joint_angle_noise_rad: 5.0e-5
  joint_rate_noise_rad_s: 0.02
  imu_attitude_noise_rad: 1.0e-3
  imu_rate_noise_rad_s: 5.0e-3
  torso_position_noise_m: 5.0e-4
  torso_velocity_noise_m_s: 5.0e-3
  push: {force_n: 100, duration_s: 0.1, time_s: {low: 0.5, high: 2.0}}
batch_size: 64
