# yaml-language-server: $schema=./tecvp-config.schema.json
# The held-out check of a mission tune (configs/mission.yaml): its scenarios and its realistic mix, scaled to the
# robot, on 64 draws per scenario of seed 4000, which neither tuning (3000), selection (3001) nor test (3002)
# used. For each robot (docs/tune.md, "Your robot in one command"):
#   tecvp robustness sweeps/mission_paper/best_gains.json tuned sweeps/robust_mission/best_gains.json \
#     --config configs/mission_heldout.yaml --robot configs/robots/paper_hexapod.yaml --axis-samples 0 \
#     --out sweeps/mission_paper_heldout
# comparison.md: per scenario each gain set's success rate with its 95 % Wilson interval, the CVaR of its x and z
# RMS and its delay margin (on the nominal robot); each gain set's report.md adds its gain margins.
extends: mission
perturbations: {samples: 64, seed: 4000}
batch_size: 128
gain_space: {parameters: []}   # tecvp robustness runs the gain sets it is given: nothing is searched
tune: null                     # and nothing is tuned
