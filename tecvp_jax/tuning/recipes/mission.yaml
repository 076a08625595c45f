# yaml-language-server: $schema=./tecvp-config.schema.json
# The mission recipe: robust gains for any robot of this kind, from one command.
#   tecvp tune --robot ROBOT.yaml --out DIR                 # this recipe, as it is
#   tecvp tune --robot ROBOT.yaml my.yaml --out DIR         # my.yaml: `extends: mission` and what it changes
# Nothing here names a robot: the gain bounds are relative to the robot's carried-over `tuned` set, the
# perturbation ranges are the paper robot's and scale with the robot (masses and forces x its weight, lengths
# x its size, delays keep their ms), the objective's force targets scale with its weight (docs/robot.md,
# "What scales").
# - every gait: a tripod period, the switching sequence, wheeled_slope (all three variants) at 0, 4, 8, 12 deg;
# - the realistic mix of `tecvp robustness`, motors at 85-100 % of their strength;
# - search: the legged gains screened alone on the tripod and the switching sequence, then the wheeled gains on
#   the wheeled slopes and the switching sequence (whose wheeled phase is where Kks damps the sway after a push)
#   from the legged stage's best (Sobol points raced over draws by successive halving), then CMA-ES over every
#   gain from their best, each generation raced over fresh draws, ranked feasibility first (the worst
#   scenario's success rate, then the objective), on the mix with its latency widened to the delay bound
#   (0-4 ms), and every evaluation also on the nominal robot at the bound (tune.at_delay_bound);
# - selection on validation draws under hard constraints (>= 95 % ok on every scenario, a delay margin of the
#   nominal robot >= 4 ms as tecvp robustness measures it, Routh margin >= 1), then the exported set checked on
#   test draws that neither saw.
name: mission
controller: tecvp
backend: mujoco
scenarios:
  - {name: tripod, periods: 1, weight: 4}
  - {name: switching, weight: 4}
  - {name: wheeled_slope, variant: all}
  - {name: wheeled_slope, variant: one_side}
  - {name: wheeled_slope, variant: one_side_active}
slopes_deg: [0, 4, 8, 12]
gain_space:
  base: tuned
  parameters:
    - {gain: K, span: 30}
    - {gain: Kd, span: 30}
    - {gain: Kk, span: 100}
    - {gain: Kdf, span: 30}
    - {gain: Kkf, span: 30}
    - {gain: Ks, span: 30}
    - {gain: Kds, span: 30}
    - {gain: Kks, span: 1000}
objective:
  weights: {x_rmse_m: 100, z_rmse_m: 100, roll_max_abs_rad: 10, pitch_max_abs_rad: 10}
  fall_penalty: 10
  aggregate: {method: cvar, alpha: 0.25}
  scenario_aggregate: mean
  min_success_rate: 0.95
perturbations:
  scale_with_robot: true
  samples: 4
  seed: 3000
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
batch_size: 128
early_stop: true   # a rollout that fell stops costing physics (its status and criteria unchanged)
reference: tuned
tune:
  method: cmaes
  iterations: 6
  seed: 0
  start: {gain_set: tuned}
  es: {population: 11, sigma: 0.5}   # CMA-ES asks 12 points a generation
  cmaes: {implementation: cmaes, restarts: 2}
  ranking: feasibility_first
  tuning_perturbations: {latency_steps: {low: 0, high: 4}}   # tuned up to the delay bound, held to the mix's 0-2
  resample: every_iteration
  halving: {first_samples: 1}   # 12 points on 1 draw, the best 6 on 2, the best 3 on all 4
  stages:   # each family alone on the scenarios it acts on, 32 points on 1 draw, 16 on 2, 8 on 4
    - {name: legged, gains: [K, Kd, Kk, Kdf, Kkf], scenarios: [tripod, switching], count: 31, first_samples: 1}
    - {name: wheeled, gains: [Ks, Kds, Kks], scenarios: [wheeled_slope, switching], count: 31, first_samples: 1}
  at_delay_bound: true   # every tuning evaluation also runs the nominal robot at the 4 ms bound
  validation: {samples: 16, seed: 3001, candidates: 4, finalists: 4, max_delay_ms: 6}
  test: {samples: 32, seed: 3002}
  constraints: {min_success_rate: 0.95, min_delay_margin_ms: 4, delay_margin_on: nominal, min_routh_margin: 1.0}
