# yaml-language-server: $schema=./tecvp-config.schema.json
# The paper's Table 3 gains, as printed, on the paper's three simulations (Section 5): no gain is searched,
# so the sweep evaluates the Table 3 set alone (and, as the reference row, Table 3 again).
# Expect falls in the legged scenarios: Table 3's stance gains are unstable on the 57.8 kg model
# (gains.tuned_gains explains the bound); its wheeled gains work as printed.
name: paper_gains
controller: tecvp
backend: mujoco   # C MuJoCo batch + the JAX controller: the fast path on CPUs (mjx for accelerators)
scenarios:
  - {name: tripod, periods: 1}
  - {name: switching}
  - {name: wheeled_slope, variant: all}
  - {name: wheeled_slope, variant: one_side}
slopes_deg: [0, 5, 10, 15]
gain_space:
  base: table3
  parameters: []
batch_size: 4
reference: table3
