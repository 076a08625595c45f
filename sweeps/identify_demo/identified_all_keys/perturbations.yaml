# written by tecvp identify: each identified key's range is value +- widen x (95 % half-width)
# widen = 2; a robust config can also say perturbations: {from: identified.json, widen: 2}
perturbations:
  samples: 16
  seed: 0
  friction: {low: 0.5729380867903153, high: 0.6264589463945993}
  joint_armature_scale: {low: 0.9962047468023233, high: 1.0056942704199592}
  joint_damping_scale: {low: 1.4828758481912587, high: 1.5251148616567047}
  latency_steps: {low: 1, high: 3}
  motor_strength_scale: {low: 0.8963268965244665, high: 0.9049072820633876}
  payload_kg: {low: 7.594896157396354, high: 8.482472159472193}
  payload_offset_x_m: {low: -0.002142266363524999, high: 0.002142266363524999}
  payload_offset_y_m: {low: -0.0007575523279753234, high: 0.0007575523279753234}
  shank_length_error_m: {low: -2.3228488092508642e-05, high: 2.3228488092508642e-05}
  thigh_length_error_m: {low: -4.0111477922501503e-05, high: 4.0111477922501503e-05}
