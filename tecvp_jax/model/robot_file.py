"""The robot file (``schema: tecvp-robot/1``, YAML) as typed pydantic models: every number of the robot, with
its unit in its key's name (``_m``, ``_kg``, ``_kg_m2``, ``_nm``, ``_rad``, ``_s``, ``_nm_s_per_rad``).

Frames and conventions are those of ``docs/engineering.md`` ("Facts the code relies on") and ``kinematics``:
torso frame C (origin on the plates' axis at the upper surface, x forward, y left, z up), leg frame H at the
hip strut's top, the hip joint l0 below H, joint angles 0 with the link pointing straight down and positive
about +y. ``docs/robot.md`` says what each key means and how to describe another robot;
``configs/robots/paper_hexapod.yaml`` is the paper's robot, number for number.

``load_robot(path)`` reads a file safely (``yaml.safe_load``), checks every key's type, size and unit bounds,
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

from pydantic import BeforeValidator, Field, ValidationError, WithJsonSchema, model_validator

from tecvp_jax._fields import Number, Section, one_line, read_yaml_file, refuse

SCHEMA = "tecvp-robot/1"
SCHEMA_ID = "tecvp-robot.schema.json"
LEG_NAMES = ("LF", "MF", "RF", "LR", "MR", "RR")  # the order of every per-leg array of the package
MAX_FILE_BYTES = 1_000_000


class RobotError(ValueError):
    """A robot file error: one line naming the key (``robot.legs.thigh_m: must be > 0, got 0.0``)."""


# ---------------------------------------------------------------- field types

Length = Number(0.0, low_open=True)  # a positive length [m]
Mass = Number(0.0, low_open=True)  # a positive mass [kg]
Positive = Number(0.0, low_open=True)


def Vector(size: int, low=None, low_open=False, high=None, description=""):  # noqa: N802  (a type)
    """A list of ``size`` finite numbers within bounds (each element checked, its index named); a tuple."""
    return Annotated[tuple[Number(low, high, low_open), ...], Field(min_length=size, max_length=size,
                                                                    description=description or None)]


def _leg_list(value):
    if not isinstance(value, list):
        raise refuse(f"must be a list of leg names ({', '.join(LEG_NAMES)}), got {value!r}")
    for i, name in enumerate(value):
        if name not in LEG_NAMES:
            raise refuse(f"unknown leg {name!r}; allowed: {', '.join(LEG_NAMES)}", i)
    if len(set(value)) != len(value):
        raise refuse(f"lists a leg twice: {value}")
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
    inertia_kg_m2: Vector(3, 0.0, low_open=True, description="principal moments about the torso CoM, along "
                          "C's axes [kg m^2]")
    com_in_c_m: Vector(3, -10.0, high=10.0, description="torso CoM in frame C [m]")


class HipLayout(Section):
    LF: Vector(2, -10.0, high=10.0, description="left front hip (frame H) [x, y] in C [m]")
    MF: Vector(2, -10.0, high=10.0, description="middle front hip [x, y] in C [m]")
    RF: Vector(2, -10.0, high=10.0, description="right front hip [x, y] in C [m]")
    LR: Vector(2, -10.0, high=10.0, description="left rear hip [x, y] in C [m]")
    MR: Vector(2, -10.0, high=10.0, description="middle rear hip [x, y] in C [m]")
    RR: Vector(2, -10.0, high=10.0, description="right rear hip [x, y] in C [m]")

    def as_array(self):
        import numpy as np

        return np.array([getattr(self, name) for name in LEG_NAMES], dtype=np.float64)


class Hips(Section):
    z_in_c_m: Number(-10.0, 0.0) = Field(description="height of every frame H in C (the plates' underside; "
                                                      "<= 0: below C's origin) [m]")
    xy_in_c_m: HipLayout = Field(description="the six hip positions in C, one per leg")


class Legs(Section):
    l0_m: Length = Field(description="frame H to the hip joint, straight down (the hip strut) [m]")
    thigh_m: Length = Field(description="hip joint to knee joint (l1) [m]")
    shank_m: Length = Field(description="knee joint to the foot's centre (l2) [m]")
    thigh_mass_kg: Mass = Field(description="thigh link, CoM at its midpoint [kg]")
    thigh_inertia_kg_m2: Vector(3, 0.0, low_open=True, description="thigh principal moments about its CoM [kg m^2]")
    shank_mass_kg: Mass = Field(description="shank link, CoM at its midpoint [kg]")
    shank_inertia_kg_m2: Vector(3, 0.0, low_open=True, description="shank principal moments about its CoM [kg m^2]")
    foot_radius_m: Length = Field(description="the foot's contact sphere [m]")
    knee_wheel_radius_m: Length = Field(description="passive knee wheel, a sphere centred on the knee joint [m]")
    knee_wheel_mass_kg: Mass = Field(description="passive knee wheel [kg]")
    knee_wheels: LegList = Field(description="legs that carry a knee wheel")
    knee_forward: LegList = Field(description="legs whose knee points forward (the other knees point backward)")

    @model_validator(mode="after")
    def _shank_reaches_past_the_foot(self):
        if self.foot_radius_m >= self.shank_m:
            raise refuse(f"must be below shank_m ({self.shank_m:g} m), got {self.foot_radius_m!r}",
                         "foot_radius_m")
        return self


class ActiveWheel(Section):
    radius_m: Length = Field(description="the active wheel under the torso, a sphere [m]")
    z_in_c_m: Number(-10.0, 0.0) = Field(description="its centre's height in C (<= 0: below C's origin) [m]")
    mass_kg: Mass = Field(description="[kg]")


class Joints(Section):
    hip_range_rad: Number(0.0, math.pi, low_open=True) = _angle_limit("hip joint range")
    knee_range_rad: Number(0.0, math.pi, low_open=True) = _angle_limit("knee joint range")
    leg_armature_kg_m2: Positive = Field(description="reflected rotor inertia of the hip and knee motors "
                                         "(rotor inertia x gear ratio^2) [kg m^2]")
    leg_damping_nm_s_per_rad: Number(0.0) = Field(description="viscous friction of the hip and knee gearboxes "
                                                  "[N m s/rad]")
    wheel_armature_kg_m2: Positive = Field(description="rotor inertia of the wheels' joints [kg m^2]")
    wheel_damping_nm_s_per_rad: Number(0.0) = Field(description="viscous friction of the wheels' axles "
                                                    "[N m s/rad]")


class Motors(Section):
    hip_torque_nm: Positive = Field(description="hip motor torque limit, +- [N m]")
    knee_torque_nm: Positive = Field(description="knee motor torque limit, +- [N m]")
    wheel_torque_nm: Positive = Field(description="active wheel motor torque limit, +- [N m]")


class Posture(Section):
    legged_com_height_m: Length = Field(description="torso CoM height above flat ground when standing on the "
                                        "feet [m]")
    stance_foot_offset_m: Number(0.0) = Field(description="stance foot ahead of (front hips) or behind (rear "
                                              "hips) the point under its hip, along x [m]")
    wheeled_knee_fold_rad: Number(0.0, math.pi, low_open=True) = Field(
        description="wheeled configuration: the shank folded this far past the thigh, knee wheel on the "
                    "ground [rad]")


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
        from tecvp_jax.model import checks

        refusal = checks.first_refusal(self)
        if refusal is not None:
            where, message = refusal
            raise refuse(message, *where)
        return self

    def to_dict(self) -> dict:
        """The file's content as plain JSON values (lists, not tuples), ``schema`` first."""
        return {"schema": SCHEMA, **json.loads(self.model_dump_json())}

    @property
    def digest(self) -> str:
        """sha256 of the canonical JSON of the robot's numbers (not of the file's bytes: comments don't count)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _name(value):
    if not isinstance(value, str) or not value or not all(c.isalnum() or c in "_-" for c in value):
        raise refuse(f"must be a non-empty name of letters, digits, _ and -, got {value!r}")
    return value


def validate_robot(raw, where: str = "robot") -> RobotFile:
    """``raw`` (parsed YAML) as a ``RobotFile``, or ``RobotError`` with one line ``robot.<key>: why``."""
    if not isinstance(raw, dict) or not raw:
        raise RobotError(f"{where}: must be a mapping that starts with schema: {SCHEMA}, got "
                         f"{type(raw).__name__ if raw is not None else 'an empty file'}")
    if "schema" not in raw:
        raise RobotError(f"{where}.schema: is missing (a robot file starts with schema: {SCHEMA})")
    if raw["schema"] != SCHEMA:
        raise RobotError(f"{where}.schema: must be {SCHEMA}, got {raw['schema']!r}")
    try:
        return RobotFile.model_validate({k: v for k, v in raw.items() if k != "schema"})
    except ValidationError as error:
        line = one_line(error, RobotFile)
        if line.startswith("the config: "):
            raise RobotError(f"{where}: {line[len('the config: '):]}") from None
        raise RobotError(f"{where}.{line}") from None


def read_robot_file(path: str):
    """(parsed YAML, sha256 of the file's bytes); a file that cannot be read or parsed is one ``RobotError``."""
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
