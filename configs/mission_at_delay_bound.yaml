# yaml-language-server: $schema=./tecvp-config.schema.json
# The mission recipe (configs/mission.yaml) tuned also on the nominal robot at its 4 ms delay bound: one more
# tuning draw per scenario, the second of every race (docs/tune.md, "The delay bound as a tuning draw"). It met
# the delay margin on the compact and the large robot where the recipe missed it, and lost the paper robot's
# switching sequence; run it when a mission tune's verdict names a delay margin below the bound:
#   tecvp tune --robot ROBOT.yaml configs/mission_at_delay_bound.yaml --out DIR
extends: mission
tune:
  at_delay_bound: true
