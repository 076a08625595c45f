# yaml-language-server: $schema=./tecvp-config.schema.json
# The mission recipe (configs/mission.yaml) as it was before it tuned at its delay bound: the wheeled gains
# screened before the legged ones, no tuning draw at the bound, the margins of 2 finalists of 3 candidates
# (docs/tune.md, "Six robots"). It held every scenario of the paper and the large robot at >= 95 % of their
# test draws with a 3 ms delay margin, where the recipe meets 4 ms and loses switching draws; run it when a
# mission tune's verdict names the switching sequence:
#   tecvp tune --robot ROBOT.yaml configs/mission_success_first.yaml --out DIR
extends: mission
tune:
  stages:
    - {name: wheeled, gains: [Ks, Kds, Kks], scenarios: [wheeled_slope, switching], count: 31, first_samples: 1}
    - {name: legged, gains: [K, Kd, Kk, Kdf, Kkf], scenarios: [tripod, switching], count: 31, first_samples: 1}
  at_delay_bound: false
  validation: {candidates: 3, finalists: 2}
