# written by tecvp identify: each identified key's range is value +- widen x (95 % half-width)
# widen = 2; a robust config can also say perturbations: {from: identified.json, widen: 2}
perturbations:
  samples: 16
  seed: 0
  friction: {low: 0.570652675821704, high: 0.629202052259228}
  joint_damping_scale: {low: 1.4795690464454947, high: 1.5261684976965046}
  latency_steps: {low: 1, high: 3}
  motor_strength_scale: {low: 0.8958722711461482, high: 0.9042166318945306}
  payload_kg: {low: 7.532413851712526, high: 8.474406518937972}
