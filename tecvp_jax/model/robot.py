"""Constants of the robot, in one place (SI units). The MJCF is ``mjcf/hexapod.xml`` beside this module.

Geometry is the paper's (Section 2; ``docs/engineering.md``, "Facts the code relies on"); masses, wheel
radii, heights and limits are our choices, justified number by number in ``configs/robots/paper_hexapod.yaml``
(the robot file, from which ``build`` generates the MJCF; ``robot_file``, ``docs/robot.md``).
``tests/test_kinematics.py`` checks that these constants and the XML agree (forward kinematics against MuJoCo's
foot sites); ``tests/test_robot_file.py`` that the robot file restates them and builds the same model.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

MJCF_PATH = os.path.join(os.path.dirname(__file__), "mjcf", "hexapod.xml")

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

# Hip (frame H origin) positions in the torso frame C [m]: plate geometry L1 = 0.46, L2 = 0.25, L3 = 0.49.
HIP_XY_IN_C = np.array(
    [[0.25, 0.245], [0.46, 0.0], [0.25, -0.245], [-0.25, 0.245], [-0.46, 0.0], [-0.25, -0.245]]
)
H_Z_IN_C = -0.04  # frame H sits at the plates' underside
HAS_KNEE_WHEEL = np.array([True, False, True, True, False, True])
FRONT_LEG = np.array([True, True, True, False, False, False])  # knee points forward on these legs

L0 = 0.12  # H to hip joint L1 [m]
L1 = 0.31  # thigh [m]
L2 = 0.29  # shank [m]

TORSO_COM_IN_C = np.array([0.0, 0.0, -0.03])  # torso body CoM in frame C (MJCF inertial pos)
# Hip positions relative to the torso CoM, in C (the vector P_ch of eq. 2).
HIP_IN_COM = np.column_stack(
    [HIP_XY_IN_C[:, 0], HIP_XY_IN_C[:, 1], np.full(NUM_LEGS, H_Z_IN_C - TORSO_COM_IN_C[2])]
)

FOOT_RADIUS = 0.02
KNEE_WHEEL_RADIUS = 0.08
ACTIVE_WHEEL_RADIUS = 0.12
ACTIVE_WHEEL_Z_IN_C = -0.30

# Torso CoM heights [m]. Legged: hips 0.42 m up. Wheeled: the active wheel just touches flat ground.
COM_HEIGHT_LEGGED = 0.55
COM_HEIGHT_WHEEL_CONTACT = -ACTIVE_WHEEL_Z_IN_C + ACTIVE_WHEEL_RADIUS + TORSO_COM_IN_C[2]  # 0.39
# Nominal stance foot offset from the point under the hip, along x, outward [m].
STANCE_FOOT_OFFSET_X = 0.10
# Wheeled configuration: knee wheel on the ground, shank folded this far past the thigh [rad].
WHEELED_KNEE_FOLD = np.deg2rad(160.0)

HIP_RANGE_RAD = np.deg2rad(150.0)  # hip joint range +-150 deg (MJCF)
KNEE_RANGE_RAD = np.deg2rad(165.0)  # knee joint range +-165 deg (MJCF)
HIP_TORQUE_LIMIT = 150.0  # N m
KNEE_TORQUE_LIMIT = 150.0  # N m
ACTIVE_WHEEL_TORQUE_LIMIT = 60.0  # N m
GRAVITY = 9.81

CONTROL_DT = 0.001  # 1 kHz (Section 5)
# (6, 2) joint ranges and (13,) actuator torque limits, in the order of the controllers' arrays
LEG_JOINT_RANGE_RAD = np.tile([HIP_RANGE_RAD, KNEE_RANGE_RAD], (NUM_LEGS, 1))
TORQUE_LIMITS = np.concatenate([np.tile([HIP_TORQUE_LIMIT, KNEE_TORQUE_LIMIT], NUM_LEGS), [ACTIVE_WHEEL_TORQUE_LIMIT]])


class ModelIndex(NamedTuple):
    """Static addresses into MuJoCo's state and sensor arrays (numpy ints, usable inside jit)."""

    torso_body: int
    leg_qpos: np.ndarray  # (6, 2) qpos address of [hip, knee]
    leg_qvel: np.ndarray  # (6, 2)
    active_wheel_qvel: int
    foot_touch: np.ndarray  # (6,) sensordata address
    knee_wheel_touch: np.ndarray  # (6,) address, -1 where the leg has no knee wheel
    active_wheel_touch: int
    ramp_geoms: np.ndarray  # (3,) geom ids of ramp_left, ramp_center, ramp_right
    total_mass: float


def model_index(mj_model) -> ModelIndex:
    import mujoco

    def jnt(name):
        return mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def sensor_adr(name):
        sid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        return int(mj_model.sensor_adr[sid])

    leg_qpos = np.array(
        [[mj_model.jnt_qposadr[jnt(f"{n}_hip")], mj_model.jnt_qposadr[jnt(f"{n}_knee")]] for n in LEG_NAMES]
    )
    leg_qvel = np.array(
        [[mj_model.jnt_dofadr[jnt(f"{n}_hip")], mj_model.jnt_dofadr[jnt(f"{n}_knee")]] for n in LEG_NAMES]
    )
    return ModelIndex(
        torso_body=mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "torso"),
        leg_qpos=leg_qpos,
        leg_qvel=leg_qvel,
        active_wheel_qvel=int(mj_model.jnt_dofadr[jnt("active_wheel")]),
        foot_touch=np.array([sensor_adr(f"{n}_foot") for n in LEG_NAMES]),
        knee_wheel_touch=np.array(
            [sensor_adr(f"{n}_wheel") if HAS_KNEE_WHEEL[i] else -1 for i, n in enumerate(LEG_NAMES)]
        ),
        active_wheel_touch=sensor_adr("active_wheel"),
        ramp_geoms=np.array(
            [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in RAMP_GEOM_NAMES]
        ),
        total_mass=float(np.sum(mj_model.body_mass)),
    )


RAMP_GEOM_NAMES = ("ramp_left", "ramp_center", "ramp_right")


def contact_model(mj_model, ramp_contacts=(True, True, True)):
    """``mj_model``, or a copy of it in which the ramp planes not in ``ramp_contacts`` collide with nothing.

    A scenario whose terrains never enable a ramp (tripod and switching run on flat ground) thus carries no
    ramp contacts: MJX allocates one constraint block per possible contact pair whether it touches or not,
    so this halves the rows its solver works on. C MuJoCo gets the same model, so both backends agree.
    """
    import copy

    import mujoco

    if all(ramp_contacts):
        return mj_model
    model = copy.copy(mj_model)
    for name, keep in zip(RAMP_GEOM_NAMES, ramp_contacts):
        if not keep:
            model.geom_conaffinity[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)] = 0
    return model


# The optional rough ground: a heightfield over the flat ground, its cells in the MJCF's order of worldbody geoms
# right after the ramps (so every other geom keeps its place relative to the others).
HFIELD_NAME = "rough_ground"
HFIELD_GEOM_NAME = "rough_ground"
HFIELD_BASE_M = 0.05  # thickness of the heightfield's solid base below the flat ground [m]


def heightfield_xml(xml: str, shape: tuple, half_size_m: tuple, centre_x_m: float, max_height_m: float) -> str:
    """The MJCF text ``xml`` with a heightfield of ``shape`` (nrow, ncol) cells over [centre_x - hx, centre_x + hx]
    x [-hy, hy], its lowest elevation at z = 0 (the flat ground) and its highest ``max_height_m`` above; it
    touches every foot and wheel (conaffinity 1, like the ground). Its elevations are data (``hfield_data``,
    fractions of ``max_height_m``), zero as compiled."""
    nrow, ncol = shape
    hx, hy = half_size_m
    asset = (f'<hfield name="{HFIELD_NAME}" nrow="{nrow}" ncol="{ncol}" '
             f'size="{hx} {hy} {max_height_m} {HFIELD_BASE_M}"/>')
    geom = (f'<geom name="{HFIELD_GEOM_NAME}" type="hfield" hfield="{HFIELD_NAME}" pos="{centre_x_m} 0 0" '
            f'material="grid" contype="0" conaffinity="1"/>')
    anchor = f'<geom name="{RAMP_GEOM_NAMES[-1]}"'
    at = xml.index(anchor)
    end = xml.index("/>", at) + 2
    xml = xml[:end] + "\n    " + geom + xml[end:]
    return xml.replace("<asset>", "<asset>\n    " + asset, 1)


def load_mj_model(path: str = MJCF_PATH, heightfield: dict | None = None):
    """The compiled MjModel, with the ramp planes marked movable; ``heightfield`` (the keyword arguments of
    ``heightfield_xml`` but ``xml``) adds the rough ground.

    C MuJoCo skips a geom's own orientation when it compiled equal to its body's (``geom_sameframe``); the
    ramps compile level and are tilted at run time, so the flag is cleared for them. (MJX ignores it.)
    """
    import mujoco

    if heightfield is None:
        model = mujoco.MjModel.from_xml_path(path)
    else:
        with open(path, encoding="utf-8") as handle:
            model = mujoco.MjModel.from_xml_string(heightfield_xml(handle.read(), **heightfield))
    for name in RAMP_GEOM_NAMES:
        model.geom_sameframe[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)] = 0
    return model
