"""The robot as one value: ``Robot``, every number of the robot that the layers read, derived from a robot file
(``schema: tecvp-robot/1``; ``robot_file``, ``docs/robot.md``) and built into its MuJoCo model with MjSpec
(``build``). ``paper_robot()`` is the robot of Sun et al. (Sensors 2023, Section 2), the default of every
command: ``robots/paper_hexapod.yaml`` beside this module (``configs/robots/paper_hexapod.yaml`` links to it).
``mjcf/hexapod.xml`` is that robot's MJCF, generated from the file (for MuJoCo's viewer and for reading; the code
builds its models from the file).

A ``Robot`` is static: planners build their tables from it in numpy and the controllers read its numbers as
constants of the traced program, so it is hashed and compared by its file's digest (``sha256``), which also keys
the compiled programs and the program cache. What stays here as module constants is the same for every robot the
gaits can use: the legs' names and order, the tripod groups and the pairs that switch together, gravity, and the
names of the terrain geoms.

Numbers of the plans and of the objective that the paper's robot was tuned with (a tripod step of 0.12 m, knee
wheels pressed with 90 and 120 N, ...) scale with a robot's size and weight: ``Robot.size_scale`` (its thigh +
shank over the paper robot's) and ``Robot.weight_scale`` (its mass over the paper robot's), both exactly 1.0 for
the paper's robot. ``docs/robot.md`` lists every such number.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import os
from typing import NamedTuple

import numpy as np

from tecvp_jax.model import build, checks, robot_file
from tecvp_jax.model.layout import (  # noqa: F401  (re-exported: the names every layer reads from here)
    END_PAIR,
    FRONT_PAIR,
    GRAVITY,
    GROUP_A,
    GROUP_B,
    HFIELD_BASE_M,
    HFIELD_GEOM_NAME,
    HFIELD_NAME,
    LEG_NAMES,
    LF,
    LR,
    MF,
    MR,
    NUM_LEGS,
    RAMP_GEOM_NAMES,
    REAR_PAIR,
    RF,
    RR,
)

MJCF_PATH = os.path.join(os.path.dirname(__file__), "mjcf", "hexapod.xml")
PAPER_ROBOT_PATH = os.path.join(os.path.dirname(__file__), "robots", "paper_hexapod.yaml")

# The paper robot's knee-wheel x from the torso CoM in the wheeled configuration [m] (front +, rear -), as the
# wheeled scenario places its ramp and samples the ground under the knee wheels; another robot's is this times
# the ratio of its knee-wheel axle's x to the paper robot's (``Robot.knee_wheel_x_m``).
PAPER_KNEE_WHEEL_X_M = 0.504


def _knee_axle_x_m(r) -> float:
    """x of the front-left knee axle from the torso CoM in the wheeled configuration (knee wheel on flat ground,
    active wheel touching) [m], from robot file ``r``'s numbers (``checks``' heights)."""
    knee_z = r.legs.knee_wheel_radius_m - checks.h_height(r, checks.wheeled_com_height(r))
    cos_hip = min(max((-knee_z - r.legs.l0_m) / r.legs.thigh_m, -1.0), 1.0)
    return float(r.hips.xy_in_c_m.LF[0] - r.torso.com_in_c_m[0] + r.legs.thigh_m * np.sqrt(1.0 - cos_hip**2))


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Robot:
    """Every number of one robot that planners, controllers, metrics, terrain and perturbations read (SI).

    Build one with ``from_file`` / ``load`` (or ``paper_robot()``); ``file`` is its checked robot file.
    Equal robots have equal digests; inside jit a Robot is static (its arrays are constants of the program).
    """

    name: str
    sha256: str  # digest of the robot file's numbers (``RobotFile.digest``: comments do not count)
    file: object  # the robot_file.RobotFile it came from
    hip_xy_in_c_m: np.ndarray  # (6, 2) frame H origins [x, y] in torso frame C
    hip_z_in_c_m: float  # height of every frame H in C (the plates' underside)
    lengths_m: tuple  # (l0, l1, l2): H to hip joint, thigh, shank
    torso_com_in_c_m: np.ndarray  # (3,) torso body CoM in C
    foot_radius_m: float
    knee_wheel_radius_m: float
    active_wheel_radius_m: float
    active_wheel_z_in_c_m: float
    has_knee_wheel: np.ndarray  # (6,) bool
    knee_forward: np.ndarray  # (6,) bool: the knee points forward on these legs
    legged_com_height_m: float  # torso CoM above flat ground when standing
    stance_foot_offset_m: float  # stance foot outward of the point under its hip, along x
    wheeled_knee_fold_rad: float  # wheeled configuration: shank folded this far past the thigh
    hip_range_rad: float  # +- hip joint range
    knee_range_rad: float
    hip_torque_nm: float  # +- torque limits
    knee_torque_nm: float
    wheel_torque_nm: float
    control_dt_s: float  # controller period, also the physics step
    mass_kg: float  # the whole robot's mass from the file (the compiled model's sum is ModelIndex.total_mass)
    size_scale: float  # (thigh + shank) / the paper robot's: 1.0 for it
    weight_scale: float  # mass_kg / the paper robot's: 1.0 for it
    height_scale: float  # the torso CoM height with the active wheel touching / the paper robot's: 1.0 for it
    knee_wheel_x_m: float  # knee wheels' x from the torso CoM in the wheeled configuration (front +, rear -)

    @classmethod
    def from_file(cls, robot_file, reference=None) -> "Robot":
        """The Robot of a checked robot file.

        Args:
          robot_file: a ``robot_file.RobotFile`` (already checked by ``robot_file.validate_robot``).
          reference: the robot file whose ``size_scale``, ``weight_scale`` and ``height_scale`` are 1.0
            (default: the paper's).

        Returns:
          The Robot; its arrays are read-only.
        """
        r = robot_file
        ref = _paper_file() if reference is None else reference
        legs = r.legs
        size = (legs.thigh_m + legs.shank_m) / (ref.legs.thigh_m + ref.legs.shank_m)
        mass = checks.total_mass_kg(r)
        return cls(
            name=r.name, sha256=r.digest, file=r,
            hip_xy_in_c_m=_frozen(r.hips.xy_in_c_m.as_array()), hip_z_in_c_m=float(r.hips.z_in_c_m),
            lengths_m=(float(legs.l0_m), float(legs.thigh_m), float(legs.shank_m)),
            torso_com_in_c_m=_frozen(np.array(r.torso.com_in_c_m, dtype=np.float64)),
            foot_radius_m=float(legs.foot_radius_m), knee_wheel_radius_m=float(legs.knee_wheel_radius_m),
            active_wheel_radius_m=float(r.active_wheel.radius_m), active_wheel_z_in_c_m=float(r.active_wheel.z_in_c_m),
            has_knee_wheel=_frozen(checks.leg_mask(legs.knee_wheels)), knee_forward=_frozen(checks.leg_mask(legs.knee_forward)),
            legged_com_height_m=float(r.posture.legged_com_height_m),
            stance_foot_offset_m=float(r.posture.stance_foot_offset_m),
            wheeled_knee_fold_rad=float(r.posture.wheeled_knee_fold_rad),
            hip_range_rad=float(r.joints.hip_range_rad), knee_range_rad=float(r.joints.knee_range_rad),
            hip_torque_nm=float(r.motors.hip_torque_nm), knee_torque_nm=float(r.motors.knee_torque_nm),
            wheel_torque_nm=float(r.motors.wheel_torque_nm), control_dt_s=float(r.control.period_s),
            mass_kg=mass, size_scale=size, weight_scale=mass / checks.total_mass_kg(ref),
            height_scale=checks.wheeled_com_height(r) / checks.wheeled_com_height(ref),
            knee_wheel_x_m=PAPER_KNEE_WHEEL_X_M * (_knee_axle_x_m(r) / _knee_axle_x_m(ref)),
        )

    @classmethod
    def load(cls, path: str) -> "Robot":
        """The Robot of the robot file at ``path`` (``robot_file.load_robot``).

        Raises:
          robot_file.RobotError: the file is refused (one line naming the key and why).
        """
        return cls.from_file(robot_file.load_robot(path))

    def __hash__(self):
        return hash(self.sha256)

    def __eq__(self, other):
        return isinstance(other, Robot) and other.sha256 == self.sha256

    def __repr__(self):
        return f"Robot({self.name!r}, sha256={self.sha256[:12]})"

    @property
    def record(self) -> dict:
        """What results record of the robot: ``{"name", "sha256"}``."""
        return {"name": self.name, "sha256": self.sha256}

    @property
    def hip_in_com_m(self) -> np.ndarray:
        """(6, 3) hip (frame H origin) positions in C [m], the vector P_ch of eq. 2: x and y as the file gives
        them (from C's origin), z from the torso CoM (``hip_z_in_c_m - torso_com_in_c_m[2]``)."""
        return np.column_stack([self.hip_xy_in_c_m[:, 0], self.hip_xy_in_c_m[:, 1],
                                np.full(NUM_LEGS, self.hip_z_in_c_m - self.torso_com_in_c_m[2])])

    @property
    def wheel_contact_com_height_m(self) -> float:
        """Torso CoM height at which the active wheel just touches flat ground [m]."""
        return -self.active_wheel_z_in_c_m + self.active_wheel_radius_m + self.torso_com_in_c_m[2]

    @property
    def wheel_drop_m(self) -> float:
        """The active wheel's axle below the torso CoM, along the torso's z axis [m]."""
        return self.torso_com_in_c_m[2] - self.active_wheel_z_in_c_m

    @property
    def active_wheel_inertia_kg_m2(self) -> float:
        """The active wheel's rotational inertia about its axle [kg m^2]: its solid sphere's 2/5 m r^2 (the geom
        ``build.py`` gives it) plus the wheel joint's armature (0.01252 for the paper robot)."""
        aw = self.file.active_wheel
        return 0.4 * float(aw.mass_kg) * float(aw.radius_m) ** 2 + float(self.file.joints.wheel_armature_kg_m2)

    @property
    def leg_joint_range_rad(self) -> np.ndarray:
        """(6, 2) joint ranges +- [hip, knee], in the controllers' order."""
        return np.tile([self.hip_range_rad, self.knee_range_rad], (NUM_LEGS, 1))

    @property
    def torque_limits_nm(self) -> np.ndarray:
        """(13,) actuator torque limits +-: [hip, knee] per leg, then the active wheel."""
        return np.concatenate([np.tile([self.hip_torque_nm, self.knee_torque_nm], NUM_LEGS), [self.wheel_torque_nm]])

    def mj_model(self, heightfield: dict | None = None):
        """The robot's compiled MjModel (MjSpec, ``build.compile_model``), ramps movable.

        Args:
          heightfield: the rough ground, or None for none: the keyword arguments of ``heightfield_xml`` but ``xml``.

        Returns:
          A new ``mujoco.MjModel`` on every call.
        """
        return build.compile_model(self.file, heightfield)


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@functools.lru_cache(maxsize=1)
def _paper_file():
    return robot_file.load_robot(PAPER_ROBOT_PATH)


def robot_option(path: str | None, flag: str = "--robot"):
    """The ``Robot`` a command's robot-file option names.

    Args:
      path: the option's value (a robot file), or None when the option was not given.
      flag: the option's name, for the message.

    Returns:
      The Robot; None without a path, and None for the paper's robot (the default every layer resolves alike).

    Raises:
      robot_file.RobotError: the file is refused: ``{flag}: {path}: why``, in one line.
    """
    if path is None:
        return None
    try:
        value = Robot.load(path)
    except robot_file.RobotError as error:
        text = str(error)
        raise robot_file.RobotError(f"{flag}: {text if text.startswith(path) else f'{path}: {text}'}") from None
    return None if value == paper_robot() else value


@functools.lru_cache(maxsize=1)
def paper_robot() -> Robot:
    """The robot of the paper (``robots/paper_hexapod.yaml``): the default of every command."""
    return Robot.from_file(_paper_file())


def resolve(robot: "Robot | None") -> Robot:
    """``robot``, or the paper's robot for None."""
    return paper_robot() if robot is None else robot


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
    """The static addresses of a model this package built (``build``), found by element name.

    Args:
      mj_model: a compiled ``mujoco.MjModel`` with the builder's names (legs in ``LEG_NAMES`` order).

    Returns:
      Its ``ModelIndex``; ``total_mass`` is the sum of ``body_mass`` [kg].
    """
    import mujoco  # lazy: on tecvp's parser path: MuJoCo after MUJOCO_GL is set (cli.main), --help fast

    def jnt(name):
        return mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def has_sensor(name):
        return mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SENSOR, name) >= 0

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
            [sensor_adr(f"{n}_wheel") if has_sensor(f"{n}_wheel") else -1 for n in LEG_NAMES]
        ),
        active_wheel_touch=sensor_adr("active_wheel"),
        ramp_geoms=np.array(
            [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in RAMP_GEOM_NAMES]
        ),
        total_mass=float(np.sum(mj_model.body_mass)),
    )


def contact_model(mj_model, ramp_contacts=(True, True, True)):
    """``mj_model``, or a copy of it in which the ramp planes not in ``ramp_contacts`` collide with nothing.

    Args:
      mj_model: a compiled ``mujoco.MjModel`` of this package (not changed).
      ramp_contacts: three booleans, for ramp_left, ramp_center, ramp_right: keep that ramp's contacts.

    Returns:
      ``mj_model`` itself when every ramp is kept, else a shallow copy with ``geom_conaffinity`` 0 on the
      others.

    A scenario whose terrains never enable a ramp (tripod and switching run on flat ground) thus carries no
    ramp contacts: MJX allocates one constraint block per possible contact pair whether it touches or not,
    so this halves the rows its solver works on. C MuJoCo gets the same model, so both backends agree.
    """
    import mujoco  # lazy: on tecvp's parser path: MuJoCo after MUJOCO_GL is set (cli.main), --help fast

    if all(ramp_contacts):
        return mj_model
    model = copy.copy(mj_model)
    for name, keep in zip(RAMP_GEOM_NAMES, ramp_contacts):
        if not keep:
            model.geom_conaffinity[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)] = 0
    return model


def heightfield_xml(xml: str, shape: tuple, half_size_m: tuple, centre_x_m: float, max_height_m: float) -> str:
    """The MJCF text ``xml`` with the rough ground added: a heightfield that touches every foot and wheel
    (conaffinity 1, like the ground).

    Its elevations are data (``hfield_data``, fractions of ``max_height_m``), zero as compiled.

    Args:
      xml: an MJCF of this package (it must hold an ``<asset>`` element and the ``ramp_right`` geom, after
        which the heightfield's geom is placed).
      shape: (nrow, ncol) cells of the grid.
      half_size_m: (hx, hy) [m]: the field covers [centre_x - hx, centre_x + hx] x [-hy, hy].
      centre_x_m: world x of the field's centre [m].
      max_height_m: the highest elevation above the flat ground [m]; the lowest is at z = 0.

    Returns:
      The MJCF text.
    """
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


def load_mj_model(robot: Robot | None = None, heightfield: dict | None = None):
    """The compiled MjModel of a robot, ramps movable.

    Ramps movable: ``build.movable_ramps``. C MuJoCo skips a geom's own orientation when it compiled equal to its
    body's; the ramps compile level and are tilted at run time.

    Args:
      robot: the robot (default: the paper's).
      heightfield: the rough ground, or None for none: the keyword arguments of ``heightfield_xml`` but ``xml``.

    Returns:
      A new ``mujoco.MjModel`` (``Robot.mj_model``).
    """
    return resolve(robot).mj_model(heightfield)
