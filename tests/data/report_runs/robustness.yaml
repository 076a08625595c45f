# yaml-language-server: $schema=../../../configs/tecvp-config.schema.json
# The tiny comparison behind the browser tests (tests/test_html_report.py): 0.3 s of the tripod and of the
# 4-degree drive, 4 draws each, two gains files side by side.
name: tiny_robustness
backend: mujoco
scenarios:
  - {name: tripod, periods: 1, duration_s: 0.3}
  - {name: wheeled_slope, variant: all, duration_s: 0.3}
slopes_deg: [4]
batch_size: 8
perturbations:
  samples: 4
  seed: 5
  payload_kg: {low: 0, high: 20}
  friction: {low: 0.3, high: 1.0}
  latency_steps: {low: 0, high: 3}
  push: {force_n: 250, duration_s: 0.1, time_s: {low: 0.05, high: 0.2}}
