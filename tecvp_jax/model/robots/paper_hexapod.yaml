# yaml-language-server: $schema=../tecvp-robot.schema.json
# The hexapod wheel-legged robot of Sun et al., "TeCVP", Sensors 2023, 23, 4051 (Section 2): the robot that the
# package simulates by default (tecvp_jax/model/robot.py: paper_robot()) and from which
# tecvp_jax/model/mjcf/hexapod.xml is generated (`tecvp robot configs/robots/paper_hexapod.yaml --mjcf
# tecvp_jax/model/mjcf/hexapod.xml`; tests/test_robot_file.py checks that it is current). What each key means:
# docs/robot.md. Geometry is the paper's (docs/engineering.md, "Facts the code
# relies on"); masses, wheel radii, heights and limits are our choices (the paper gives none), each with its
# reason below.
#
# Frames: torso frame C with its origin on the plates' axis at the upper surface, x forward, y left, z up. Leg
# frame H at the plates' underside above each hip. Leg model: a serial hip-pitch + knee-pitch chain with the
# motor torques applied at the joints. The real knee is driven from the hip through a parallelogram; since the
# parallelogram only remaps which motor produces which joint torque (a fixed linear map), the serial chain with
# joint torques is equivalent for control and is what the controllers' Jacobians describe. Joint angles: 0 =
# link pointing straight down, positive = rotation about +y (the link swings backward, towards -x).
schema: tecvp-robot/1
name: paper_hexapod

torso:
  # Two aluminium plates, batteries, electronics and the active wheel's drive: 40 kg, so that the whole robot
  # (57.8 kg) sits in the 50-80 kg a Mars-analogue hexapod of this size plausibly weighs.
  mass_kg: 40.0
  # About the torso CoM: a 0.9 x 0.5 x 0.1 m slab of 40 kg, rounded.
  inertia_kg_m2: [1.3, 1.9, 3.0]
  # The plates' mass sits just below C's origin (the upper surface).
  com_in_c_m: [0.0, 0.0, -0.03]

hips:
  # Frame H sits at the plates' underside, 0.04 m below C.
  z_in_c_m: -0.04
  # Two identical triangular plates (L1 = 0.460 m centre to front vertex, L2 = 0.250 m centre to the rear-vertex
  # line, L3 = 0.490 m between the rear vertices), mirrored front/back, so the six hips form a hexagon. Plate A
  # carries MF, LR, RR; plate B carries MR, LF, RF: each plate is one tripod group (Section 5.1).
  xy_in_c_m:
    LF: [0.25, 0.245]
    MF: [0.46, 0.0]
    RF: [0.25, -0.245]
    LR: [-0.25, 0.245]
    MR: [-0.46, 0.0]
    RR: [-0.25, -0.245]

legs:
  # The paper's leg: l0 = 0.12 m from H to the hip joint, thigh l1 = 0.31 m, shank l2 = 0.29 m.
  l0_m: 0.12
  thigh_m: 0.31
  shank_m: 0.29
  # Our choices: an aluminium thigh tube with the knee's drive rod, 1.5 kg; a lighter shank, 0.8 kg. The moments
  # are those of a slender rod of that length, rounded up for the joint housings.
  thigh_mass_kg: 1.5
  thigh_inertia_kg_m2: [0.0125, 0.0125, 0.0006]
  shank_mass_kg: 0.8
  shank_inertia_kg_m2: [0.0058, 0.0058, 0.0002]
  # Feet and wheels are spheres (MJX's sphere-plane contact is cheap and rolls correctly on a hinge).
  foot_radius_m: 0.02
  knee_wheel_radius_m: 0.08
  knee_wheel_mass_kg: 0.5
  # The four side legs carry a passive wheel at the knee (Fig. 3); the end legs (MF, MR) have none.
  knee_wheels: [LF, RF, LR, RR]
  # The knees of the front legs point forward, those of the rear legs backward.
  knee_forward: [LF, MF, RF]

active_wheel:
  # r = 0.12 m at 0.30 m under C: it touches flat ground when C is 0.42 m up (torso CoM 0.39 m).
  radius_m: 0.12
  z_in_c_m: -0.30
  mass_kg: 2.0

joints:
  # Hip +-150 deg, knee +-165 deg: the wheeled fold (160 deg) fits inside the knee's range.
  hip_range_rad: 2.6179938779914944
  knee_range_rad: 2.8797932657906435
  # Reflected rotor inertia of a geared motor: ~2e-5 kg m^2 rotor x 100^2 ratio. It also keeps the stiff
  # foot-velocity damping of the stance impedance stable at the 1 ms step.
  leg_armature_kg_m2: 0.2
  # Gearbox friction.
  leg_damping_nm_s_per_rad: 1.0
  # The wheels' axles: a light rotor and little friction, so the passive wheels roll freely.
  wheel_armature_kg_m2: 0.001
  wheel_damping_nm_s_per_rad: 0.02

motors:
  # A tripod carries ~190 N per foot at up to 0.3 m lever: ~60 N m static; 150 N m leaves margin for dynamics.
  hip_torque_nm: 150.0
  knee_torque_nm: 150.0
  # The active wheel drives the whole robot up a slope in the wheeled mode.
  wheel_torque_nm: 60.0

posture:
  # Legged stance: torso CoM 0.55 m up, so the hips stand 0.54 m up with the legs well bent.
  legged_com_height_m: 0.55
  # Each stance foot 0.10 m outward (ahead of front hips, behind rear hips) of the point under its hip.
  stance_foot_offset_m: 0.10
  # Wheeled configuration: the knee wheel on the ground, the shank folded 160 deg past the thigh.
  wheeled_knee_fold_rad: 2.792526803190927

control:
  # 1 kHz (Section 5); the physics steps at the same period, one step per control update.
  period_s: 0.001
