# yaml-language-server: $schema=./tecvp-config.schema.json
# Held-out check of the mission gain set (issue 18): robust_mission.yaml's scenarios and perturbations on 64
# draws per scenario of seed 4000, which neither its tuning (seed 3000), its selection (3001) nor its test
# (3002) used, for
#   tecvp robustness sweeps/robust_mission/best_gains.json tuned \
#     sweeps/robust_tripod_front/best_gains.json --config configs/robust_mission_heldout.yaml \
#     --out sweeps/robust_mission_heldout
# comparison.md: per scenario, each gain set's success rate with its 95 % Wilson interval, the CVaR of its x
# and z RMS, and its delay margin; each gain set's own report.md adds the gain margins.
name: robust_mission_heldout
controller: tecvp
backend: mujoco
scenarios:
  - {name: tripod, periods: 1}
  - {name: switching}
  - {name: wheeled_slope, variant: all}
  - {name: wheeled_slope, variant: one_side}
  - {name: wheeled_slope, variant: one_side_active}
slopes_deg: [0, 4, 8, 12]
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10}
  fall_penalty: 10
  aggregate: {method: cvar, alpha: 0.25}
perturbations:
  samples: 64
  seed: 4000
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
  motor_strength_scale: {low: 0.85, high: 1.0}
  push: {force_n: 100, duration_s: 0.1, time_s: {low: 0.5, high: 2.0}}
batch_size: 125   # per scenario: 64 draws + 21 delays + 21 gain factors + 18 keys x 8 = 250 rows, 2 chunks
