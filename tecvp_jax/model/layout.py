"""What every robot the gaits can use has in common (no numbers of a robot): the legs' names and order, the
tripod groups and the pairs that switch together, gravity, and the names of the terrain geoms that the model
builder adds (``build``) and the terrain and perturbation layers address. ``robot`` re-exports them."""

LEG_NAMES = ("LF", "MF", "RF", "LR", "MR", "RR")
NUM_LEGS = 6
LF, MF, RF, LR, MR, RR = range(6)

# Tripod groups: the three legs on one plate move together (Section 5.1).
GROUP_A = (MF, LR, RR)
GROUP_B = (MR, LF, RF)
# Leg pairs symmetric about x_C, switched together (Fig. 7).
REAR_PAIR = (LR, RR)
FRONT_PAIR = (LF, RF)
END_PAIR = (MF, MR)
GRAVITY = 9.81  # [m/s^2]

RAMP_GEOM_NAMES = ("ramp_left", "ramp_center", "ramp_right")
# The optional rough ground: a heightfield over the flat ground, its geom right after the ramps in the model's
# order of worldbody geoms (so every other geom keeps its place relative to the others).
HFIELD_NAME = "rough_ground"
HFIELD_GEOM_NAME = "rough_ground"
HFIELD_BASE_M = 0.05  # thickness of the heightfield's solid base below the flat ground [m]
