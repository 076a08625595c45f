"""The robot file (``schema: tecvp-robot/1``, YAML) as typed pydantic models: every number of the robot, with
its unit in its key's name (``_m``, ``_kg``, ``_kg_m2``, ``_nm``, ``_rad``, ``_s``, ``_nm_s_per_rad``).

Frames and conventions are those of ``docs/engineering.md`` ("Facts the code relies on") and ``kinematics``:
torso frame C (origin on the plates' axis at the upper surface, x forward, y left, z up), leg frame H at the
hip strut's top, the hip joint l0 below H, joint angles 0 with the link pointing straight down and positive
about +y. ``docs/robot.md`` says what each key means and how to describe another robot;
``configs/robots/paper_hexapod.yaml`` is the paper's robot, number for number.

``load_robot(path)`` reads a file safely (a regular file of at most ``MAX_FILE_BYTES``, parsed by
``_fields.read_yaml_file``: SafeLoader tags only, no duplicate keys or aliases), checks every key's type, size
and physical bounds (``MIN_LENGTH_M`` to ``MAX_LENGTH_M``, ``MIN_MASS_KG`` to ``MAX_MASS_KG``, ...),
then the robot as a whole (``checks.first_refusal``: the standing postures within each leg's reach and joint
limits, the motors strong enough to hold the tripod stance, a hip layout the gaits can use), and raises
``RobotError`` with one line naming the key and why. ``robot_schema_text()`` is the JSON Schema
(``tecvp schema --robot``, committed as ``configs/tecvp-robot.schema.json``).

The module reads numbers only; ``build`` turns a ``RobotFile`` into an ``mujoco.MjSpec``.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Annotated

import numpy as np
from pydantic import BeforeValidator, Field, ValidationError, WithJsonSchema, model_validator

from tecvp_jax._errors import TecvpError
from tecvp_jax._fields import Number, Section, one_line, read_yaml_file, refuse, value_text
from tecvp_jax._files import short_list
from tecvp_jax.model import checks

SCHEMA = "tecvp-robot/1"
SCHEMA_ID = "tecvp-robot.schema.json"
LEG_NAMES = ("LF", "MF", "RF", "LR", "MR", "RR")  # the order of every per-leg array of the package
MAX_FILE_BYTES = 1_000_000
MAX_NAME_CHARS = 64  # the robot's name

# The physical bounds of the robot's numbers, each declared here once (the JSON Schema carries them too).
MIN_LENGTH_M, MAX_LENGTH_M = 1e-3, 10.0  # a length, radius, height or offset [m]: 1 mm to 10 m
MIN_MASS_KG, MAX_MASS_KG = 1e-3, 1e4  # a body's mass [kg]: 1 g to 10 t
MIN_INERTIA_KG_M2, MAX_INERTIA_KG_M2 = 1e-9, 1e6  # a principal moment or armature [kg m^2]: 1 g at 1 mm to 10 t at 10 m
MAX_TORQUE_NM = 1e5  # a motor's torque limit [N m]
MAX_DAMPING_NM_S_PER_RAD = 1e5  # a joint's viscous friction [N m s/rad]


class RobotError(TecvpError, ValueError):
    """A robot file error: one line naming the key (``robot.legs.thigh_m: must be > 0, got 0.0``)."""


# ---------------------------------------------------------------- field types

Length = Number(MIN_LENGTH_M, MAX_LENGTH_M)  # a length or radius [m]
Offset = Number(0.0, MAX_LENGTH_M)  # a distance that may be 0 [m]
Mass = Number(MIN_MASS_KG, MAX_MASS_KG)  # [kg]
Inertia = Number(MIN_INERTIA_KG_M2, MAX_INERTIA_KG_M2)  # [kg m^2]
Torque = Number(0.0, MAX_TORQUE_NM, low_open=True)  # [N m]
Damping = Number(0.0, MAX_DAMPING_NM_S_PER_RAD)  # [N m s/rad]


def Vector(size: int, low=None, low_open=False, high=None, description=""):  # noqa: N802  (a type)
    """A list of ``size`` finite numbers within bounds (each element checked, its index named); a tuple."""
    return Annotated[tuple[Number(low, high, low_open), ...], Field(min_length=size, max_length=size,
                                                                    description=description or None)]


def _leg_list(value):
    if not isinstance(value, list):
        raise refuse(f"must be a list of leg names ({', '.join(LEG_NAMES)}), got {value_text(value)}")
    for i, name in enumerate(value):
        if not isinstance(name, str) or name not in LEG_NAMES:
            raise refuse(f"unknown leg {value_text(name)}; allowed: {', '.join(LEG_NAMES)}", i)
    if len(set(value)) != len(value):
        raise refuse(f"lists a leg twice: {short_list(value)}")
    return tuple(value)


LegList = Annotated[tuple[str, ...], BeforeValidator(_leg_list),
                    WithJsonSchema({"type": "array", "uniqueItems": True,
                                    "items": {"enum": list(LEG_NAMES)}})]


def _angle_limit(description: str):
    return Field(description=description + " [rad], symmetric: the joint moves in [-value, value]; "
                 "0 < value <= pi")


# ---------------------------------------------------------------- sections

class Torso(Section):
    mass_kg: Mass = Field(description="torso body: plates, batteries, electronics, the active wheel's drive [kg]")
    inertia_kg_m2: Vector(3, MIN_INERTIA_KG_M2, high=MAX_INERTIA_KG_M2, description="principal moments about the "
                          "torso CoM, along C's axes [kg m^2]")
    com_in_c_m: Vector(3, -MAX_LENGTH_M, high=MAX_LENGTH_M, description="torso CoM in frame C [m]")


class HipLayout(Section):
    LF: Vector(2, -MAX_LENGTH_M, high=MAX_LENGTH_M, description="left front hip (frame H) [x, y] in C [m]")
    MF: Vector(2, -MAX_LENGTH_M, high=MAX_LENGTH_M, description="middle front hip [x, y] in C [m]")
    RF: Vector(2, -MAX_LENGTH_M, high=MAX_LENGTH_M, description="right front hip [x, y] in C [m]")
    LR: Vector(2, -MAX_LENGTH_M, high=MAX_LENGTH_M, description="left rear hip [x, y] in C [m]")
    MR: Vector(2, -MAX_LENGTH_M, high=MAX_LENGTH_M, description="middle rear hip [x, y] in C [m]")
    RR: Vector(2, -MAX_LENGTH_M, high=MAX_LENGTH_M, description="right rear hip [x, y] in C [m]")

    def as_array(self):
        return np.array([getattr(self, name) for name in LEG_NAMES], dtype=np.float64)


class Hips(Section):
    z_in_c_m: Number(-MAX_LENGTH_M, 0.0) = Field(description="height of every frame H in C (the plates' underside; "
                                                      "<= 0: below C's origin) [m]")
    xy_in_c_m: HipLayout = Field(description="the six hip positions in C, one per leg")


class Legs(Section):
    l0_m: Length = Field(description="frame H to the hip joint, straight down (the hip strut) [m]")
    thigh_m: Length = Field(description="hip joint to knee joint (l1) [m]")
    shank_m: Length = Field(description="knee joint to the foot's centre (l2) [m]")
    thigh_mass_kg: Mass = Field(description="thigh link, CoM at its midpoint [kg]")
    thigh_inertia_kg_m2: Vector(3, MIN_INERTIA_KG_M2, high=MAX_INERTIA_KG_M2,
                                description="thigh principal moments about its CoM [kg m^2]")
    shank_mass_kg: Mass = Field(description="shank link, CoM at its midpoint [kg]")
    shank_inertia_kg_m2: Vector(3, MIN_INERTIA_KG_M2, high=MAX_INERTIA_KG_M2,
                                description="shank principal moments about its CoM [kg m^2]")
    foot_radius_m: Length = Field(description="the foot's contact sphere [m]")
    knee_wheel_radius_m: Length = Field(description="passive knee wheel, a sphere centred on the knee joint [m]")
    knee_wheel_mass_kg: Mass = Field(description="passive knee wheel [kg]")
    knee_wheels: LegList = Field(description="legs that carry a knee wheel")
    knee_forward: LegList = Field(description="legs whose knee points forward (the other knees point backward)")

    @model_validator(mode="after")
    def _shank_reaches_past_the_foot(self):
        if self.foot_radius_m >= self.shank_m:
            raise refuse(f"must be below shank_m ({self.shank_m:g} m), got {value_text(self.foot_radius_m)}",
                         "foot_radius_m")
        return self


class ActiveWheel(Section):
    radius_m: Length = Field(description="the active wheel under the torso, a sphere [m]")
    z_in_c_m: Number(-MAX_LENGTH_M, 0.0) = Field(description="its centre's height in C (<= 0: below C's origin) [m]")
    mass_kg: Mass = Field(description="[kg]")


class Joints(Section):
    hip_range_rad: Number(0.0, math.pi, low_open=True) = _angle_limit("hip joint range")
    knee_range_rad: Number(0.0, math.pi, low_open=True) = _angle_limit("knee joint range")
    leg_armature_kg_m2: Inertia = Field(description="reflected rotor inertia of the hip and knee motors "
                                         "(rotor inertia x gear ratio^2) [kg m^2]")
    leg_damping_nm_s_per_rad: Damping = Field(description="viscous friction of the hip and knee gearboxes "
                                                  "[N m s/rad]")
    wheel_armature_kg_m2: Inertia = Field(description="rotor inertia of the wheels' joints [kg m^2]")
    wheel_damping_nm_s_per_rad: Damping = Field(description="viscous friction of the wheels' axles "
                                                    "[N m s/rad]")


class Motors(Section):
    hip_torque_nm: Torque = Field(description="hip motor torque limit, +- [N m]")
    knee_torque_nm: Torque = Field(description="knee motor torque limit, +- [N m]")
    wheel_torque_nm: Torque = Field(description="active wheel motor torque limit, +- [N m]")


class Posture(Section):
    legged_com_height_m: Length = Field(description="torso CoM height above flat ground when standing on the "
                                        "feet [m]")
    stance_foot_offset_m: Offset = Field(description="stance foot ahead of (front hips) or behind (rear "
                                              "hips) the point under its hip, along x [m]")
    wheeled_knee_fold_rad: Number(0.0, math.pi, low_open=True) = Field(
        description="wheeled configuration: the shank folded this far past the thigh, knee wheel on the "
                    "ground [rad]")
    # The plans' poses below are optional: left out, each is derived from the robot's own geometry
    # (``control/postures.py``, docs/robot.md "Poses").
    retracted_foot_in_h_m: Vector(2, -MAX_LENGTH_M, high=MAX_LENGTH_M, description="end legs (MF, MR) lifted "
                                  "clear in wheeled motion: the foot [outward x, z] in frame H [m]; default "
                                  "derived from the leg") | None = None
    tripod_step_length_m: Number(MIN_LENGTH_M, MAX_LENGTH_M) | None = Field(
        None, description="tripod gait: the torso advances half of it per phase [m]; default derived from the leg")
    tripod_swing_height_m: Number(MIN_LENGTH_M, MAX_LENGTH_M) | None = Field(
        None, description="tripod gait: a swing foot's lift at mid-swing [m]; default derived from the leg")
    switching_knee_lift_m: Number(0.0, MAX_LENGTH_M) | None = Field(
        None, description="switching sequence: a folding leg's lift at mid-swing [m]; default derived from the leg")


class Control(Section):
    period_s: Number(1e-5, 0.1) = Field(description="controller period, also the physics step [s]")


class RobotFile(Section):
    """A robot file but its ``schema`` line, checked key by key (``Section``) and then as a whole
    (``checks.first_refusal``)."""

    name: Annotated[str, BeforeValidator(lambda v: _name(v))] = Field(
        description="the robot's name (letters, digits, _ and -)")
    torso: Torso
    hips: Hips
    legs: Legs
    active_wheel: ActiveWheel
    joints: Joints
    motors: Motors
    posture: Posture
    control: Control

    @model_validator(mode="after")
    def _whole_robot(self):
        refusal = checks.first_refusal(self)
        if refusal is not None:
            where, message = refusal
            raise refuse(message, *where)
        return self

    def to_dict(self) -> dict:
        """The file's content as plain JSON values (lists, not tuples), ``schema`` first; optional keys the file
        leaves out are left out (so they do not change ``digest``)."""
        return {"schema": SCHEMA, **json.loads(self.model_dump_json(exclude_none=True))}

    @property
    def digest(self) -> str:
        """sha256 of the canonical JSON of the robot's numbers (not of the file's bytes: comments don't count)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _name(value):
    if (not isinstance(value, str) or not value or len(value) > MAX_NAME_CHARS
            or not all(c.isalnum() or c in "_-" for c in value)):
        raise refuse(f"must be a non-empty name of letters, digits, _ and - (at most {MAX_NAME_CHARS}), "
                     f"got {value_text(value)}")
    return value


def validate_robot(raw, where: str = "robot") -> RobotFile:
    """``raw`` (parsed YAML) as a ``RobotFile``, or ``RobotError`` with one line ``robot.<key>: why``."""
    if not isinstance(raw, dict) or not raw:
        raise RobotError(f"{where}: must be a mapping that starts with schema: {SCHEMA}, got "
                         f"{type(raw).__name__ if raw is not None else 'an empty file'}")
    if "schema" not in raw:
        raise RobotError(f"{where}.schema: is missing (a robot file starts with schema: {SCHEMA})")
    if raw["schema"] != SCHEMA:
        raise RobotError(f"{where}.schema: must be {SCHEMA}, got {value_text(raw['schema'])}")
    try:
        return RobotFile.model_validate({k: v for k, v in raw.items() if k != "schema"})
    except ValidationError as error:
        line = one_line(error, RobotFile)
        if line.startswith("the config: "):
            raise RobotError(f"{where}: {line[len('the config: '):]}") from None
        raise RobotError(f"{where}.{line}") from None


def read_robot_file(path: str):
    """(parsed YAML, sha256 of the file's bytes) of the robot file ``path`` (a regular file of at most
    ``MAX_FILE_BYTES``, ``_fields.read_yaml_file``); a file that cannot be read or parsed is one ``RobotError``."""
    return read_yaml_file(path, "robot file", RobotError, MAX_FILE_BYTES)


def load_robot(path: str) -> RobotFile:
    """Read and check a robot file; ``RobotError`` (one line naming the key) if it is refused."""
    raw, _ = read_robot_file(path)
    return validate_robot(raw)


def robot_json_schema() -> dict:
    """The JSON Schema of a robot file (``tecvp schema --robot``)."""
    schema = RobotFile.model_json_schema()
    schema["properties"] = {"schema": {"const": SCHEMA, "description": "the file's format"}, **schema["properties"]}
    schema["required"] = ["schema", *schema.get("required", [])]
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": SCHEMA_ID, **schema}


def robot_schema_text() -> str:
    return json.dumps(robot_json_schema(), indent=2, sort_keys=True) + "\n"
