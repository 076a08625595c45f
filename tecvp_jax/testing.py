"""What a unit test of a controller function needs: builders of observations, torso states, references and
controller states, and hypothesis strategies that draw them over the robot's physical ranges.

Install with the ``[testing]`` extra (``pip install "tecvp-jax[testing]"``: hypothesis and chex); the builders
need neither, the strategies need hypothesis. ``docs/testing.md`` shows a pytest example on eq. 8.

Builders (plain functions, SI units, float32 like the closed loop; every argument has a default that is the
robot standing in its legged posture):

    torso_state(position_m, roll_rad, pitch_rad, yaw_rad, linear_velocity_m_s, angular_velocity_rad_s)
    observation(torso, joint_angles_rad, joint_rates_rad_s, active_wheel_rate_rad_s)
    reference(scenario, time_s)              # the planner's reference of a scenario's plan at a time
    controller_state(torso, reference, stance_kk)
    sensed(observation, noise, step, seed)   # the observation as the perturbed robot's sensors read it

Strategies (``hypothesis.strategies`` objects; ``from tecvp_jax.testing import strategies as ts`` is not
needed, they live here):

    rotations()             any attitude (a uniformly random unit quaternion: fallen and upside down included)
    torso_states()          any attitude, |v| <= 20 m/s, |w| <= 100 rad/s, the CoM anywhere within 10 m
    joint_angles()          every joint anywhere in its range (6, 2)
    observations()          all of the above, joint rates up to 50 rad/s, the active wheel up to 200 rad/s
    references()            any scenario's reference at any time of its plan, every leg mode included
    sensor_noise()          noise stds up to 10x the robustness defaults, as ``sensed``'s ``noise`` argument
    gain_sets()             positive gains of every TeCVP family, log-uniform over 1e-2..1e6
    designs(name)           robot designs (``Design``) over ``DESIGN_RANGES`` and ``CONTROL_PERIODS_S``
    robot_designs(name)     their robot files (dicts), as ``design_robot`` builds them

The design space (robots of this kind with other proportions; ``docs/testing.md``, "Robots of other shapes"):

    Design(...)              the design parameters: leg size, mass, proportions, knee wheels, motors, period
    paper_design()           the paper robot's Design
    design_robot(design)     the robot file (a dict) of a Design, the rules in its docstring
    design_file_text(design, made_by, purpose, schema_path)   that file as YAML, its parameters in a header
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from tecvp_jax.control import controllers as ctl
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.control import planners, postures
from tecvp_jax.model import checks, kinematics, robot, robot_file
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.sim import scenarios

MAX_SPEED_M_S = 20.0
MAX_BODY_RATE_RAD_S = 100.0
MAX_JOINT_RATE_RAD_S = 50.0
MAX_WHEEL_RATE_RAD_S = 200.0
MAX_POSITION_M = 10.0
NOISE_KEYS = pert.NOISE_KEYS
MAX_NOISE = {"joint_angle_noise_rad": 1e-2, "joint_rate_noise_rad_s": 1.0, "imu_attitude_noise_rad": 2e-2,
             "imu_rate_noise_rad_s": 0.5, "torso_position_noise_m": 0.05, "torso_velocity_noise_m_s": 0.2}


# ------------------------------------------------------------------------------------------------ builders

def rotation_from_euler(roll_rad=0.0, pitch_rad=0.0, yaw_rad=0.0) -> np.ndarray:
    """R_WC = Rz(yaw) Ry(pitch) Rx(roll) (the Z-Y-X convention of ``kinematics.roll_pitch_from_rotation``)."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll_rad), np.sin(roll_rad), np.cos(pitch_rad), np.sin(pitch_rad),
                              np.cos(yaw_rad), np.sin(yaw_rad))
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def torso_state(position_m=(0.0, 0.0, robot.paper_robot().legged_com_height_m), roll_rad=0.0, pitch_rad=0.0, yaw_rad=0.0,
                linear_velocity_m_s=(0.0, 0.0, 0.0), angular_velocity_rad_s=(0.0, 0.0, 0.0),
                rotation=None) -> ctl.TorsoState:
    """A measured torso state (world frame, SI); ``rotation`` (3, 3), if given, replaces the Euler angles."""
    rotation = rotation_from_euler(roll_rad, pitch_rad, yaw_rad) if rotation is None else np.asarray(rotation)
    rotation = jnp.asarray(rotation, jnp.float32)
    return ctl.TorsoState(com_position=jnp.asarray(position_m, jnp.float32), rotation=rotation,
                          roll_pitch=kinematics.roll_pitch_from_rotation(rotation),
                          linear_velocity=jnp.asarray(linear_velocity_m_s, jnp.float32),
                          angular_velocity=jnp.asarray(angular_velocity_rad_s, jnp.float32))


def stance_joint_angles() -> np.ndarray:
    """(6, 2) [hip, knee] of the legged standing posture [rad]."""
    return np.asarray(planners.stance_joints(robot.paper_robot().legged_com_height_m), np.float64)


def observation(torso: ctl.TorsoState | None = None, joint_angles_rad=None, joint_rates_rad_s=None,
                active_wheel_rate_rad_s=0.0) -> ctl.Observation:
    """What the controller measures (``controllers.Observation``): by default the robot standing still."""
    torso = torso_state() if torso is None else torso
    q = stance_joint_angles() if joint_angles_rad is None else joint_angles_rad
    qd = np.zeros((6, 2)) if joint_rates_rad_s is None else joint_rates_rad_s
    return ctl.Observation(torso=torso, joint_angles=jnp.asarray(q, jnp.float32).reshape(6, 2),
                           joint_rates=jnp.asarray(qd, jnp.float32).reshape(6, 2),
                           active_wheel_rate=jnp.asarray(active_wheel_rate_rad_s, jnp.float32))


@functools.lru_cache(maxsize=None)
def scenario_plan(name: str) -> planners.Plan:
    """The plan of one of the paper's scenarios (``tripod``: one period) for the nominal robot."""
    return scenarios.make_scenario(name, periods=1).setup.plan


def reference(scenario: str = "tripod", time_s: float = 0.0) -> ctl.Reference:
    """The planner's reference (``controllers.Reference``) of ``scenario``'s plan at ``time_s`` [s]."""
    return planners.reference_at(scenario_plan(scenario), jnp.float32(time_s))


def controller_state(torso: ctl.TorsoState | None = None, ref: ctl.Reference | None = None,
                     stance_kk=None) -> ctl.ControllerState:
    """TeCVP's memory at the start of a run: each stance leg already carries its planned load."""
    torso = torso_state() if torso is None else torso
    ref = reference() if ref is None else ref
    kk = gains_lib.tuned_gains().stance.Kk if stance_kk is None else jnp.asarray(stance_kk, jnp.float32)
    return ctl.initial_controller_state(torso, ref, kk)


def sensed(obs: ctl.Observation, noise: dict | None = None, step: int = 0, seed: int = 0) -> ctl.Observation:
    """``obs`` as the perturbed robot's sensors read it at control ``step``: white Gaussian noise of the stds in
    ``noise`` ({perturbation key: std}, keys of ``NOISE_KEYS``) from draw 0 of a spec seeded ``seed``."""
    noise = {} if noise is None else noise
    unknown = sorted(set(noise) - set(NOISE_KEYS))
    if unknown:
        raise ValueError(f"noise: unknown keys {unknown}; allowed: {', '.join(NOISE_KEYS)}")
    spec = pert.make_spec(1, seed, {k: float(v) for k, v in noise.items()})
    draw = pert.draw(spec, 0)
    draw = type(draw)(*[jnp.asarray(x) for x in draw])
    return pert.sensed_observation(obs, draw, jnp.int32(step), spec) if spec.sensing_on else obs


def tecvp_gains(stance=(25.0, 2000.0, 2.0e4), swing=(100.0, 3000.0), wheeled=(1000.0, 10.0, 200.0)):
    """A TeCVP gain pytree with every element of a family equal: stance (K, Kd, Kk), swing (Kdf, Kkf),
    wheeled (Ks, Kds, Kks); the defaults are the ``tuned`` set's stance with Table 3's swing and wheeled."""
    given = {"stance": iter(stance), "swing": iter(swing), "wheeled": iter(wheeled)}  # in each family's field order
    return gains_lib.gains_from_leaves("tecvp", [jnp.full((f.length,), next(given[f.section]), jnp.float32)
                                                 for f in gains_lib.gain_fields("tecvp")])


# ---------------------------------------------------------------------------------------------- strategies

def _st():
    try:
        from hypothesis import strategies  # lazy: optional dependency hypothesis (extra [testing])
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError("tecvp_jax.testing's strategies need hypothesis: pip install \"tecvp-jax[testing]\"") from None
    return strategies


def _floats(low, high):
    """float32 values in [low, high] (the bounds rounded inward to float32)."""
    lo, hi = np.float32(low), np.float32(high)
    lo = np.nextafter(lo, np.float32(np.inf)) if lo < low else lo
    hi = np.nextafter(hi, np.float32(-np.inf)) if hi > high else hi
    return _st().floats(float(lo), float(hi), allow_nan=False, allow_infinity=False, width=32)


def _vectors(n, bound):
    return _st().lists(_floats(-bound, bound), min_size=n, max_size=n).map(lambda v: np.asarray(v, np.float32))


def rotations():
    """Any attitude: a unit quaternion from 4 normals (uniform on the rotation group), as R_WC (3, 3)."""
    st = _st()

    def to_rotation(q):
        q = np.asarray(q, np.float64)
        q = q / np.linalg.norm(q) if np.linalg.norm(q) > 1e-6 else np.array([1.0, 0.0, 0.0, 0.0])
        return np.asarray(kinematics.rotation_matrix_from_quat(jnp.asarray(q, jnp.float32)))
    return st.lists(_floats(-1.0, 1.0), min_size=4, max_size=4).map(to_rotation)


def torso_states(max_speed_m_s=MAX_SPEED_M_S, max_rate_rad_s=MAX_BODY_RATE_RAD_S, max_position_m=MAX_POSITION_M):
    """Torso states of any attitude (upside down included), speeds and body rates within the bounds."""
    st = _st()
    return st.builds(lambda p, r, v, w: torso_state(position_m=p, rotation=r, linear_velocity_m_s=v,
                                                     angular_velocity_rad_s=w),
                     _vectors(3, max_position_m), rotations(), _vectors(3, max_speed_m_s), _vectors(3, max_rate_rad_s))


def joint_angles():
    """(6, 2) joint angles [rad], each anywhere in its range (``robot.paper_robot().leg_joint_range_rad``)."""
    st = _st()
    bound = np.asarray(robot.paper_robot().leg_joint_range_rad, np.float64).reshape(-1)
    return st.tuples(*[_floats(-float(b), float(b)) for b in bound]).map(
        lambda v: np.asarray(v, np.float32).reshape(6, 2))


def observations(max_joint_rate_rad_s=MAX_JOINT_RATE_RAD_S, max_wheel_rate_rad_s=MAX_WHEEL_RATE_RAD_S):
    """Observations over the physical ranges: any torso state, joints anywhere in range, fast joint rates."""
    st = _st()
    return st.builds(lambda t, q, qd, w: observation(t, q, qd.reshape(6, 2), w), torso_states(), joint_angles(),
                     _vectors(12, max_joint_rate_rad_s), _floats(-max_wheel_rate_rad_s, max_wheel_rate_rad_s))


def references():
    """The reference of any scenario (tripod, switching, wheeled_slope) at any time of its plan (and past
    its end), so every leg mode and every plan segment is drawn."""
    st = _st()
    lengths = {name: float(scenario_plan(name).total_time) for name in scenarios.SCENARIOS}
    return st.sampled_from(scenarios.SCENARIOS).flatmap(
        lambda name: _floats(0.0, lengths[name] + 1.0).map(lambda t: reference(name, t)))


def sensor_noise():
    """Noise stds ({key: std}) from 0 up to ``MAX_NOISE`` (10x the robustness defaults or more)."""
    st = _st()
    return st.fixed_dictionaries({k: _floats(0.0, MAX_NOISE[k]) for k in NOISE_KEYS})


def gain_sets(low=1e-2, high=1e6):
    """TeCVP gain pytrees, every element log-uniform in [low, high] (positive, as the gain space requires)."""
    st = _st()
    log = _floats(float(np.log10(low)), float(np.log10(high))).map(lambda e: float(10.0 ** e))
    return st.builds(lambda k, kd, kk, kdf, kkf, ks, kds, kks: tecvp_gains((k, kd, kk), (kdf, kkf), (ks, kds, kks)),
                     *([log] * 8))


# ------------------------------------------------------------------------------------------- design space
#
# Robots of this kind (six two-joint legs on a hexagon of hips, knee wheels on the side legs, an active wheel
# under the torso) drawn over the ranges a designer would draw from (issue 44). ``Design`` holds the drawn
# numbers; ``design_robot`` builds the robot file from them by the rules of its docstring; ``designs()`` draws
# ``Design``s and ``robot_designs()`` their files. Every number a rule carries over comes from the paper's file.

# What each design parameter is (a ``Design``'s fields; units in the names, the rest dimensionless).
DESIGN_NOTES = {
    "name": "the robot file's name",
    "leg_m": "thigh + shank [m]",
    "total_mass_kg": "the whole robot [kg]",
    "shank_over_thigh": "shank / thigh",
    "l0_over_leg": "hip strut l0 / (thigh + shank), at least robot_file.MIN_LENGTH_M",
    "end_hip_x_over_leg": "MF's x (MR's -x) / (thigh + shank)",
    "side_hip_y_over_leg": "the side hips' half-width (LF's y) / (thigh + shank)",
    "side_hip_x_over_end": "the side hips' x (LF's, LR's -x) / MF's x",
    "torso_mass_fraction": "torso mass / total mass",
    "torso_com_x_over_length": "torso CoM x / body length (2 x MF's x)",
    "torso_com_y_over_length": "torso CoM y / body length",
    "knee_wheel_over_shank": "knee-wheel radius / shank",
    "motor_over_tripod_torque": "hip and knee torque limits / the worst static tripod torque",
    "stance_reach": "legged stance: hip joint to foot / (thigh + shank)",
    "control_period_s": "control period [s]",
    "wheeled_thigh_deg": "wheeled stance: the thigh's angle from straight down [deg] (None: the paper robot's, 54.7)",
}
# The ranges a designer draws from, (low, high) per float parameter (issue 44; side_hip_x_over_end is our rule:
# around the paper's 0.54).
DESIGN_RANGES = {
    "leg_m": (0.3, 1.0),
    "total_mass_kg": (15.0, 120.0),
    "shank_over_thigh": (0.6, 1.6),
    "l0_over_leg": (0.0, 0.3),
    "end_hip_x_over_leg": (0.5, 1.3),
    "side_hip_y_over_leg": (0.3, 0.9),
    "side_hip_x_over_end": (0.4, 0.7),
    "torso_mass_fraction": (0.4, 0.8),
    "torso_com_x_over_length": (-0.05, 0.05),
    "torso_com_y_over_length": (-0.05, 0.05),
    "knee_wheel_over_shank": (0.15, 0.35),
    "motor_over_tripod_torque": (2.0, 5.0),
    "stance_reach": (0.6, 0.8),
}
CONTROL_PERIODS_S = (0.001, 0.002)  # the drawn control periods [s]


class Design(NamedTuple):
    """The design parameters of a robot of this kind, what ``design_robot`` builds a robot file from (each
    field's meaning: ``DESIGN_NOTES``; the drawn ranges: ``DESIGN_RANGES``, ``CONTROL_PERIODS_S``).
    ``paper_design()`` is the paper robot's."""

    name: str
    leg_m: float
    total_mass_kg: float
    shank_over_thigh: float
    l0_over_leg: float
    end_hip_x_over_leg: float
    side_hip_y_over_leg: float
    side_hip_x_over_end: float
    torso_mass_fraction: float
    torso_com_x_over_length: float
    torso_com_y_over_length: float
    knee_wheel_over_shank: float
    motor_over_tripod_torque: float
    stance_reach: float
    control_period_s: float
    wheeled_thigh_deg: float | None = None  # None: the paper robot's (not drawn: the designs keep it)


def paper_design() -> Design:
    """The paper robot's ``Design``: its file's numbers as design parameters (``design_robot`` of it builds the
    paper's file, inertias and the motors' rounding aside)."""
    p = robot.paper_robot().file
    leg = p.legs.thigh_m + p.legs.shank_m
    hips = p.hips.xy_in_c_m
    length = 2 * hips.MF[0]
    legged = checks.stance_feet(p, p.posture.legged_com_height_m)
    worst = float(checks.tripod_torques(p, checks.stance_joints(p, p.posture.legged_com_height_m)).max())
    return Design(name=p.name, leg_m=leg, total_mass_kg=checks.total_mass_kg(p),
                  shank_over_thigh=p.legs.shank_m / p.legs.thigh_m, l0_over_leg=p.legs.l0_m / leg,
                  end_hip_x_over_leg=hips.MF[0] / leg, side_hip_y_over_leg=hips.LF[1] / leg,
                  side_hip_x_over_end=hips.LF[0] / hips.MF[0],
                  torso_mass_fraction=p.torso.mass_kg / checks.total_mass_kg(p),
                  torso_com_x_over_length=p.torso.com_in_c_m[0] / length,
                  torso_com_y_over_length=p.torso.com_in_c_m[1] / length,
                  knee_wheel_over_shank=p.legs.knee_wheel_radius_m / p.legs.shank_m,
                  motor_over_tripod_torque=max(p.motors.hip_torque_nm, p.motors.knee_torque_nm) / worst,
                  stance_reach=float(checks.reach_fraction(p, legged)[0]), control_period_s=p.control.period_s)


def _significant(value: float, digits: int = 6) -> float:
    """``value`` rounded to ``digits`` significant digits (a file a designer reads)."""
    return float(f"{value:.{digits}g}")


def _unchecked_file(raw: dict):
    """``raw`` as a ``robot_file.RobotFile`` without its checks (to compute what a check would need)."""
    rf = robot_file
    sections = {"torso": rf.Torso, "active_wheel": rf.ActiveWheel, "joints": rf.Joints, "motors": rf.Motors,
                "posture": rf.Posture, "control": rf.Control}
    built = {key: cls.model_construct(**raw[key]) for key, cls in sections.items()}
    built["legs"] = rf.Legs.model_construct(**raw["legs"])
    built["hips"] = rf.Hips.model_construct(z_in_c_m=raw["hips"]["z_in_c_m"],
                                            xy_in_c_m=rf.HipLayout.model_construct(**raw["hips"]["xy_in_c_m"]))
    return rf.RobotFile.model_construct(name=raw["name"], **built)


def design_robot(design: Design) -> dict:
    """The robot file (a dict, as ``yaml.safe_load`` reads one) of a ``Design``.

    The drawn numbers set the leg (thigh + shank ``leg_m`` split by ``shank_over_thigh``, l0 ``l0_over_leg`` of
    the leg but at least ``robot_file.MIN_LENGTH_M``), the hips (MF at ``end_hip_x_over_leg`` of the leg ahead of
    C, MR as far behind; LF, RF, LR, RR at ``side_hip_x_over_end`` of that x and ``side_hip_y_over_leg`` of the
    leg to each side), the masses (the torso ``torso_mass_fraction`` of ``total_mass_kg``, its CoM off centre by
    the two ``torso_com_*_over_length`` of the body length, 2 x MF's x), the knee wheels' radius, the motors
    and the period. The rules for the rest:

    - in the paper robot's proportions to the leg: the hips' depth below C, the torso CoM's depth, the foot's and
      the active wheel's radius, the stance foot offset; its joint ranges, knee-wheel legs and knee directions;
    - masses: the rest of the total split as the paper's (thighs and shanks, knee wheels, active wheel), a
      thigh's and a shank's share by the paper's mass per metre of each; inertias of slender rods (m l^2 / 12
      across, m r^2 / 2 along with r the foot radius) and of a uniform slab over the hips (2 x MF's x long, 2 x
      the half-width wide, as thick as the hips' depth); armatures and damping the paper's x weight x size^2,
      the active wheel's torque the paper's x weight x size (``docs/robot.md``, "What scales");
    - posture: the legged stance with the hip joint to foot ``stance_reach`` of the leg; the wheeled fold the
      knee's range less ``control.postures.POSE_MARGIN_RAD``; the wheeled height with the thigh at the paper
      robot's wheeled angle from vertical (knee wheel on the ground), the active wheel's centre where it touches
      there. The optional poses (retracted foot, tripod step and lift, knee lift) are left out, so
      ``control.postures`` derives them;
    - motors: hip and knee limits ``motor_over_tripod_torque`` x the worst static tripod torque
      (``checks.tripod_torques`` in the legged stance) of either joint, one joint module for both.

    Args:
      design: the ``Design``.

    Returns:
      The robot file as plain values (``schema`` first), lengths in m, masses in kg, inertias in kg m^2, torques
      in N m, numbers to 6 significant digits (angles exact). It may be a robot ``robot_file.validate_robot``
      refuses: the builder draws, the checks judge.
    """
    d = design
    paper = robot.paper_robot().file
    p_leg = paper.legs.thigh_m + paper.legs.shank_m
    s = _significant
    leg = d.leg_m
    thigh = leg / (1.0 + d.shank_over_thigh)
    shank = leg - thigh
    l0 = max(robot_file.MIN_LENGTH_M, d.l0_over_leg * leg)
    end_x = d.end_hip_x_over_leg * leg
    side_x, side_y = d.side_hip_x_over_end * end_x, d.side_hip_y_over_leg * leg
    hip_z = paper.hips.z_in_c_m / p_leg * leg
    length = 2 * end_x

    # masses: the torso's share, the rest as the paper's
    torso_mass = d.torso_mass_fraction * d.total_mass_kg
    p_rest = checks.total_mass_kg(paper) - paper.torso.mass_kg
    rest = d.total_mass_kg - torso_mass
    link_pair = rest * (paper.legs.thigh_mass_kg + paper.legs.shank_mass_kg) / p_rest
    thigh_density, shank_density = paper.legs.thigh_mass_kg / paper.legs.thigh_m, paper.legs.shank_mass_kg / paper.legs.shank_m
    thigh_mass = link_pair * thigh_density * thigh / (thigh_density * thigh + shank_density * shank)
    shank_mass = link_pair - thigh_mass
    knee_wheel_mass = rest * paper.legs.knee_wheel_mass_kg / p_rest
    active_mass = rest * paper.active_wheel.mass_kg / p_rest
    foot_radius = paper.legs.foot_radius_m / p_leg * leg

    def rod(mass, length_m):
        across = mass * length_m ** 2 / 12.0
        return [s(across), s(across), s(mass * foot_radius ** 2 / 2.0)]

    slab = (length, 2 * side_y, abs(hip_z))
    torso_inertia = [torso_mass * (slab[1] ** 2 + slab[2] ** 2) / 12.0, torso_mass * (slab[0] ** 2 + slab[2] ** 2) / 12.0,
                     torso_mass * (slab[0] ** 2 + slab[1] ** 2) / 12.0]
    com = [d.torso_com_x_over_length * length, d.torso_com_y_over_length * length,
           paper.torso.com_in_c_m[2] / p_leg * leg]
    weight_scale, size_scale = d.total_mass_kg / checks.total_mass_kg(paper), leg / p_leg
    dynamics = weight_scale * size_scale ** 2

    # posture: the legged stance at the drawn reach; the wheeled height at the paper's thigh angle
    knee_wheel = d.knee_wheel_over_shank * shank
    offset = paper.posture.stance_foot_offset_m / p_leg * leg
    legged_h = l0 + foot_radius + np.sqrt(max((d.stance_reach * leg) ** 2 - offset ** 2, 0.0))
    paper_wheeled_h = checks.h_height(paper, checks.wheeled_com_height(paper))
    cos_thigh = ((paper_wheeled_h - paper.legs.l0_m - paper.legs.knee_wheel_radius_m) / paper.legs.thigh_m
                 if d.wheeled_thigh_deg is None else float(np.cos(np.deg2rad(d.wheeled_thigh_deg))))
    wheeled_h = l0 + knee_wheel + thigh * cos_thigh
    active_radius = paper.active_wheel.radius_m / p_leg * leg
    # the active wheel touches the ground with H at wheeled_h: its centre active_radius up, H wheeled_h up
    active_z = hip_z + active_radius - wheeled_h

    raw = {
        "schema": robot_file.SCHEMA, "name": d.name,
        "torso": {"mass_kg": s(torso_mass), "inertia_kg_m2": [s(v) for v in torso_inertia],
                  "com_in_c_m": [s(v) for v in com]},
        "hips": {"z_in_c_m": s(hip_z), "xy_in_c_m": {
            "LF": [s(side_x), s(side_y)], "MF": [s(end_x), 0.0], "RF": [s(side_x), -s(side_y)],
            "LR": [-s(side_x), s(side_y)], "MR": [-s(end_x), 0.0], "RR": [-s(side_x), -s(side_y)]}},
        "legs": {"l0_m": s(l0), "thigh_m": s(thigh), "shank_m": s(shank),
                 "thigh_mass_kg": s(thigh_mass), "thigh_inertia_kg_m2": rod(thigh_mass, thigh),
                 "shank_mass_kg": s(shank_mass), "shank_inertia_kg_m2": rod(shank_mass, shank),
                 "foot_radius_m": s(foot_radius), "knee_wheel_radius_m": s(knee_wheel),
                 "knee_wheel_mass_kg": s(knee_wheel_mass), "knee_wheels": list(paper.legs.knee_wheels),
                 "knee_forward": list(paper.legs.knee_forward)},
        "active_wheel": {"radius_m": s(active_radius), "z_in_c_m": s(active_z), "mass_kg": s(active_mass)},
        "joints": {"hip_range_rad": paper.joints.hip_range_rad, "knee_range_rad": paper.joints.knee_range_rad,
                   "leg_armature_kg_m2": s(paper.joints.leg_armature_kg_m2 * dynamics),
                   "leg_damping_nm_s_per_rad": s(paper.joints.leg_damping_nm_s_per_rad * dynamics),
                   "wheel_armature_kg_m2": s(paper.joints.wheel_armature_kg_m2 * dynamics),
                   "wheel_damping_nm_s_per_rad": s(paper.joints.wheel_damping_nm_s_per_rad * dynamics)},
        "motors": {},
        "posture": {"legged_com_height_m": s(legged_h - hip_z + com[2]), "stance_foot_offset_m": s(offset),
                    "wheeled_knee_fold_rad": paper.joints.knee_range_rad - postures.POSE_MARGIN_RAD},
        "control": {"period_s": d.control_period_s},
    }
    # the motors: a multiple of the static tripod torque of the robot as built so far
    wheel_torque = s(paper.motors.wheel_torque_nm * weight_scale * size_scale)
    raw["motors"] = {"hip_torque_nm": robot_file.MAX_TORQUE_NM, "knee_torque_nm": robot_file.MAX_TORQUE_NM,
                     "wheel_torque_nm": wheel_torque}
    unchecked = _unchecked_file(raw)
    joints = checks.stance_joints(unchecked, unchecked.posture.legged_com_height_m)
    if joints is None:
        raise ValueError(f"design.stance_reach: {d.stance_reach:g} of the leg puts the legged stance's feet out of "
                         f"reach (shank over thigh {d.shank_over_thigh:g})")
    worst = float(checks.tripod_torques(unchecked, joints).max())
    module = s(d.motor_over_tripod_torque * worst)
    raw["motors"] = {"hip_torque_nm": module, "knee_torque_nm": module, "wheel_torque_nm": wheel_torque}
    return raw


def design_file_text(design: Design, made_by: str, purpose: str = "", schema_path: str | None = None) -> str:
    """The robot file of ``design`` as YAML text, with a header comment that states every design parameter.

    Args:
      design: the ``Design``.
      made_by: how the file was made, for the header (the command that regenerates it).
      purpose: a line on why this design is there (optional).
      schema_path: the robot file schema's path from the file, for the editor's ``$schema`` line (optional).

    Returns:
      The text: ``design_robot(design)`` in the key order of a robot file, lists inline.
    """
    import yaml

    lines = [] if schema_path is None else [f"# yaml-language-server: $schema={schema_path}"]
    lines += ["# A robot of the design space: tecvp_jax.testing.design_robot(Design(...)) (docs/testing.md), made by",
              f"# {made_by}.", "# Do not edit: change its Design there and regenerate."]
    if purpose:
        lines.append(f"# {purpose}")
    lines.append("# Design parameters:")
    for field in Design._fields:
        value = getattr(design, field)
        if value is not None:  # an optional parameter left at its default is not written
            lines.append(f"#   {field}: {value!r}  ({DESIGN_NOTES[field]})")

    class Dumper(yaml.SafeDumper):  # sections as blocks, lists inline (as the shipped robot files)
        pass

    Dumper.add_representer(list, lambda dumper, value: dumper.represent_sequence("tag:yaml.org,2002:seq", value,
                                                                                 flow_style=True))
    body = yaml.dump(design_robot(design), Dumper=Dumper, sort_keys=False, default_flow_style=False, width=120)
    return "\n".join(lines) + "\n" + body


def designs(name: str = "drawn"):
    """``Design``s drawn over ``DESIGN_RANGES`` (each float uniform-ish in its range, as hypothesis draws) and
    ``CONTROL_PERIODS_S``; ``name`` is every drawn robot's name."""
    st = _st()
    fields = {key: st.floats(low, high, allow_nan=False, allow_infinity=False)
              for key, (low, high) in DESIGN_RANGES.items()}
    return st.builds(Design, name=st.just(name), control_period_s=st.sampled_from(CONTROL_PERIODS_S), **fields)


def robot_designs(name: str = "drawn"):
    """Robot files (dicts, as ``design_robot`` builds them) of ``designs(name)``: robots of this kind over the
    ranges a designer draws from; ``robot_file.validate_robot`` accepts or refuses each."""
    return designs(name).map(design_robot)
