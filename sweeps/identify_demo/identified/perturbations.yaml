# written by tecvp identify: each identified key's range is value +- widen x (95 % half-width)
# widen = 2; a robust config can also say perturbations: {from: identified.json, widen: 2}
perturbations:
  samples: 16
  seed: 0
  friction: {low: 0.5840362756586726, high: 0.6150202370686872}
  joint_damping_scale: {low: 1.4773137624865624, high: 1.5283752893307447}
  latency_steps: {low: 1, high: 3}
  motor_strength_scale: {low: 0.8952914425785616, high: 0.9048534757170306}
  payload_kg: {low: 7.641321284880074, high: 8.37427186819826}
