# written by tecvp identify: each identified key's range is value +- widen x (95 % half-width)
# widen = 2; a robust config can also say perturbations: {from: identified.json, widen: 2}
perturbations:
  samples: 16
  seed: 0
  friction: {low: 0.5809159849309133, high: 0.6184810482540013}
  joint_armature_scale: {low: 0.998977455146364, high: 1.0029215620759184}
  joint_damping_scale: {low: 1.5005801310741413, high: 1.5074105787738221}
  latency_steps: {low: 1, high: 3}
  motor_strength_scale: {low: 0.8994886565882142, high: 0.9017455219996399}
  payload_kg: {low: 7.763146024366264, high: 8.314222292502283}
  payload_offset_x_m: {low: -0.0008043723990268838, high: 0.0008043723990268838}
  payload_offset_y_m: {low: -0.0007575523279753234, high: 0.0007575523279753234}
  shank_length_error_m: {low: -2.3228488092508642e-05, high: 2.3228488092508642e-05}
  thigh_length_error_m: {low: -2.8063829009752575e-05, high: 2.8063829009752575e-05}
