#!/usr/bin/env bash
# The identification demo (docs/identify.md): record the hidden robot's logs (about 10 s of tripod, switching and
# the wheeled slope), identify it, robust-tune on the identified ranges and on tecvp robustness's guessed wide
# set at the same budget, compare both on 64 draws around the hidden robot. Run from the repository root:
#   bash sweeps/identify_demo/run.sh            (the logs go to out/identify_demo/, the results here)
set -euo pipefail
HIDDEN="payload_kg=8,friction=0.6,joint_damping_scale=1.5,motor_strength_scale=0.9,latency_steps=2,joint_angle_noise_rad=5e-5"
LOGS=out/identify_demo
DEMO=sweeps/identify_demo
mkdir -p "$LOGS"
stage="${1:-all}"
if [[ "$stage" == all || "$stage" == record ]]; then
  tecvp record tripod --perturb "$HIDDEN" --duration 4 --seed 1 --out "$LOGS/tripod.npz" --overwrite
  tecvp record switching --perturb "$HIDDEN" --duration 3 --seed 2 --out "$LOGS/switching.npz" --overwrite
  tecvp record wheeled_slope --perturb "$HIDDEN" --duration 3 --seed 3 --out "$LOGS/wheeled_slope.npz" --overwrite
fi
if [[ "$stage" == all || "$stage" == identify ]]; then
  tecvp identify "$LOGS/tripod.npz" "$LOGS/switching.npz" "$LOGS/wheeled_slope.npz" \
    --params payload_kg,friction,joint_damping_scale,motor_strength_scale,latency_steps --out "$DEMO/identified" --overwrite
fi
if [[ "$stage" == all || "$stage" == identify_all ]]; then
  tecvp identify "$LOGS/tripod.npz" "$LOGS/switching.npz" "$LOGS/wheeled_slope.npz" \
    --params payload_kg,payload_offset_xy_m,friction,joint_damping_scale,joint_armature_scale,motor_strength_scale,latency_steps,link_length_error_m \
    --out "$DEMO/identified_all_keys" --overwrite
fi
if [[ "$stage" == all || "$stage" == tune ]]; then
  # a new run, not a --resume of the last one: --overwrite replaces the folders (tecvp's own, nothing else)
  tecvp tune "$DEMO/tune_identified.yaml" --out "$DEMO/tune_identified" --overwrite --quiet
  tecvp tune "$DEMO/tune_guessed.yaml" --out "$DEMO/tune_guessed" --overwrite --quiet
fi
if [[ "$stage" == all || "$stage" == compare ]]; then
  tecvp robustness "$DEMO/tune_identified/best_gains.json" "$DEMO/tune_guessed/best_gains.json" tuned \
    --config "$DEMO/hidden_robot.yaml" --out "$DEMO/compare" --overwrite
fi
