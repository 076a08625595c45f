# written by tecvp identify: each identified key's range is value +- widen x (95 % half-width)
# widen = 2; a robust config can also say perturbations: {from: identified.json, widen: 2}
perturbations:
  samples: 16
  seed: 0
  friction: {low: 0.5813219704525662, high: 0.6173439954888579}
  joint_armature_scale: {low: 0.9959303967162302, high: 1.0035424678239522}
  joint_damping_scale: {low: 1.482394927404486, high: 1.5232416750330267}
  latency_steps: {low: 1, high: 3}
  motor_strength_scale: {low: 0.8984871903010963, high: 0.9013247204035568}
  payload_kg: {low: 7.687160760592444, high: 8.31126598361289}
  payload_offset_x_m: {low: -0.004692207345146357, high: 0.004216313362939186}
  payload_offset_y_m: {low: -0.002017473122575428, high: 0.0019063536533000173}
  shank_length_error_m: {low: -6.524247190915888e-05, high: 6.141581494713397e-05}
  thigh_length_error_m: {low: -3.3391661624523004e-05, high: 3.728234443325314e-05}
