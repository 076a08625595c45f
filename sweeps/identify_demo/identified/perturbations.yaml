# written by tecvp identify: each identified key's range is value +- widen x (95 % half-width)
# widen = 2; a robust config can also say perturbations: {from: identified.json, widen: 2}
perturbations:
  samples: 16
  seed: 0
  friction: {low: 0.5810527361706681, high: 0.6188019919102639}
  joint_damping_scale: {low: 1.4883610420890934, high: 1.517376502052906}
  latency_steps: {low: 1, high: 3}
  motor_strength_scale: {low: 0.8994294802233654, high: 0.9006594228173134}
  payload_kg: {low: 7.786454140037167, high: 8.220366230613331}
