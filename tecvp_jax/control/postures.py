"""The poses of the plans and the paths between them: the stances of the robot file (``stance_joints``,
``wheeled_joints``, ``wheeled_com_height``), the swing paths' lifts that keep feet and knee wheels out of the
ground (``clearing_lift``, ``knee_wheel_path_clearance_m``), and the poses the robot file may leave out, each
derived from the robot's own geometry.

A robot file states its stance (``posture.legged_com_height_m``, ``stance_foot_offset_m``) and its wheeled fold
(``posture.wheeled_knee_fold_rad``); the low stance and the wheeled height follow from the active wheel. The
other poses the plans use are optional keys of ``posture``; where one is left out it is derived here:

- ``retracted_foot_in_h_m``: the end legs (MF, MR) lifted clear in wheeled motion. First choice: the foot at the
  stance foot's outward x, a third of the leg (thigh + shank) below H. It is kept when it leaves every joint
  ``POSE_MARGIN_RAD`` from its stop, the foot (and a knee wheel) a knee-wheel radius above flat ground at the
  wheeled height, and clears a ``RETRACTED_MIN_SLOPE_RAD`` ramp ahead of the active wheel. Otherwise it is
  searched over the joints' ranges: among the poses that keep that clearance, the foot below H and outward of
  the hip and the leg off the torso's plates, with every joint ``COMFORT_MARGIN_RAD`` from its stop (or, without
  one, the largest smallest margin), the pose that clears the steepest ramp ahead.
- ``tripod_step_length_m`` and ``tripod_swing_height_m``: a fifth and a tenth of the leg, or the largest
  fraction of those (``STEP_FRACTIONS``) whose extreme feet (the stance foot from ``-step/2`` to ``+step/4``
  about its nominal x, the swing apex) keep ``POSE_MARGIN_RAD`` and ``MAX_POSE_REACH``.
- ``switching_knee_lift_m``: a twentieth of the leg, or the largest fraction of it (``KNEE_LIFT_FRACTIONS``, down
  to 0: the joint-space path alone) whose folding paths keep every knee wheel out of the ground (raising the
  foot of a folding leg can swing its knee down: on a short shank with a large knee wheel, a twentieth put it
  5 mm into the ground where no lift kept it clear).

The first choices are the paper robot's poses in its own lengths (0.12 m, 0.06 m, 0.03 m, [0.10, -0.20] m on
its 0.60 m leg), so a robot of the paper's shape keeps them; where the shape makes one unusable the derivation
takes over, and ``plan_checks`` walks the whole plans either way.

Every function is numpy (no JAX operation) and reads a ``model.robot.Robot``; ``PoseError`` (a ``RobotError``)
names the robot-file key to set where no pose is found.
"""

from __future__ import annotations

import functools

import numpy as np

from tecvp_jax.model import kinematics
from tecvp_jax.model.robot import END_PAIR, Robot, resolve
from tecvp_jax.model.robot_file import RobotError

POSE_MARGIN_RAD = float(np.deg2rad(5.0))  # a derived pose keeps every joint this far from its stop [rad]
RETRACTED_MIN_SLOPE_RAD = float(np.deg2rad(15.0))  # the first choice is kept if it clears a ramp this steep ahead
COMFORT_MARGIN_RAD = float(np.deg2rad(15.0))  # a searched retracted pose keeps this margin where it can [rad]
MAX_POSE_REACH = 0.95  # a derived stance foot within this fraction of thigh + shank from the hip joint
# The first choices, as thigh + shank over each (the paper robot's poses on its 0.60 m leg):
STEP_LEG_DIVISOR = 5  # the tripod step: a fifth of the leg
SWING_LEG_DIVISOR = 10  # the swing foot's lift: a tenth
KNEE_LIFT_LEG_DIVISOR = 20  # the switching sequence's knee lift: a twentieth
RETRACTED_DEPTH_LEG_DIVISOR = 3  # the retracted foot's depth below H: a third
STEP_FRACTIONS = (1.0, 0.8, 0.6, 0.4, 0.25)  # of the first choices, largest first, tried in turn
KNEE_LIFT_FRACTIONS = (*STEP_FRACTIONS, 0.0)  # of the knee lift's first choice, tried in turn
SEARCH_STEP_RAD = float(np.deg2rad(0.5))  # the retracted pose's search grid in joint space [rad]


class PoseError(RobotError):
    """No pose of the plans fits the robot: one line naming the robot-file key to set or change."""


def leg_length_m(robot: Robot) -> float:
    """Thigh + shank [m]."""
    return float(robot.lengths_m[1] + robot.lengths_m[2])


def wheeled_h_height_m(robot: Robot) -> float:
    """Height of frame H above flat ground in wheeled motion (the active wheel touching, pressed by the default
    ``wheel_press_m`` of a robot of this size, ``gains.default_params``) [m]."""
    from tecvp_jax.control.gains import default_params  # gains imports nothing of ours but jax

    return h_height_above_ground(wheeled_com_height(default_params(robot).wheel_press_m, robot), robot)


def joint_margins_rad(robot: Robot, joints) -> np.ndarray:
    """(..., 2) margins of ``joints`` (..., 2) [hip, knee] to their stops [rad] (negative: past the stop)."""
    return np.array([robot.hip_range_rad, robot.knee_range_rad]) - np.abs(np.asarray(joints))


def _lifted_clearance_m(robot: Robot, joints, leg: int) -> np.ndarray:
    """Clearance above flat ground at the wheeled height of leg ``leg``'s foot (and its knee wheel, if any) [m]."""
    h = wheeled_h_height_m(robot)
    foot = kinematics.foot_position(joints, robot.lengths_m)
    clearance = h + foot[..., 1] - robot.foot_radius_m
    if robot.has_knee_wheel[leg]:
        knee = kinematics.knee_position(np.asarray(joints)[..., 0], robot.lengths_m)
        clearance = np.minimum(clearance, h + knee[..., 1] - robot.knee_wheel_radius_m)
    return clearance


# ------------------------------------------------------------------ the stances and the paths between poses

def h_height_above_ground(com_height, robot: Robot | None = None):
    """Height [m] of frame H above flat ground for a level torso with its CoM at ``com_height`` [m] (``robot``:
    default the paper's).
    """
    robot = resolve(robot)
    return com_height + robot.hip_z_in_c_m - robot.torso_com_in_c_m[2]


def outward_sign(robot: Robot | None = None):
    """(6,) +1.0 for legs whose foot is placed ahead of the hip (front plate vertices), -1.0 behind (``robot``:
    default the paper's).
    """
    return np.where(resolve(robot).hip_xy_in_c_m[:, 0] > 0, 1.0, -1.0)


def stance_joints(com_height, foot_offset_x=None, robot: Robot | None = None):
    """Joint angles with every foot on flat ground under a level torso.

    Args:
      com_height: the torso CoM's height [m].
      foot_offset_x: (6,) each foot's x in H [m] (default: ``Robot.stance_foot_offset_m`` outward).
      robot: the robot (default: the paper's).

    Returns:
      (6, 2) [hip, knee] [rad].

    Raises:
      ValueError: a foot is out of its leg's reach (``kinematics.leg_inverse_kinematics``).
    """
    robot = resolve(robot)
    offset = (outward_sign(robot) * robot.stance_foot_offset_m if foot_offset_x is None
              else np.asarray(foot_offset_x))
    z = robot.foot_radius_m - h_height_above_ground(com_height, robot)
    feet = np.stack([offset, np.full(6, z)], -1)
    return kinematics.leg_inverse_kinematics(feet, robot.knee_forward, robot.lengths_m)


def wheeled_joints(com_height, robot: Robot | None = None):
    """Joint angles of one-joint support: knee wheel on flat ground, shank folded up (Fig. 3, wheeled).

    Args:
      com_height: the torso CoM's height [m].
      robot: the robot (default: the paper's).

    Returns:
      (6, 2) [hip, knee] [rad] (the hip's cosine clipped to [-1, 1] where the knee wheel cannot reach the ground).
    """
    robot = resolve(robot)
    l0, l1, _ = robot.lengths_m
    knee_z = robot.knee_wheel_radius_m - h_height_above_ground(com_height, robot)
    cos_hip = np.clip((-knee_z - l0) / l1, -1.0, 1.0)
    hip = np.where(robot.knee_forward, -1.0, 1.0) * np.arccos(cos_hip)  # knee ahead of front hips, behind rear
    knee = np.where(robot.knee_forward, 1.0, -1.0) * robot.wheeled_knee_fold_rad
    return np.stack([hip, knee], -1)


def wheeled_com_height(press_m=0.0, robot: Robot | None = None):
    """The torso CoM's height in wheeled motion [m]: where the active wheel just touches flat ground, less
    ``press_m`` [m] (``robot``: default the paper's).
    """
    return resolve(robot).wheel_contact_com_height_m - press_m


PATH_SAMPLES = 1000  # points of a swing path at which clearing_lift checks the foot
PATH_TOLERANCE_M = 1e-3  # a swing foot this close to the ground mid-path is clear of it [m]
PATH_CLEARANCE_M = 5e-3  # a raised lift puts the foot at least this far above the ground [m]


def _path_samples():
    """(s, bump), each (PATH_SAMPLES - 1, 1): ``quintic``'s s and ``lift_bump``'s b at a swing segment's interior
    sample points (numpy)."""
    tau = (np.arange(1, PATH_SAMPLES) / PATH_SAMPLES)[:, None]
    return tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2), 64.0 * tau ** 3 * (1.0 - tau) ** 3


def knee_wheel_path_clearance_m(robot: Robot, leg: int, q0, q1, z0: float, z1: float, lift: float) -> float:
    """The lowest clearance above flat ground of leg ``leg``'s knee wheel on a swing segment's path.

    The plan's foot reference is the joint-space path from ``q0`` to ``q1`` raised by ``lift`` x the bump; the
    knee sits where the leg puts that foot (its own knee branch), under a level torso going from CoM height
    ``z0`` to ``z1`` (quintic), as ``reference_at`` and ideal tracking have it.

    Args:
      robot: the robot.
      leg: the leg's index (``LEG_NAMES`` order).
      q0, q1: (2,) [hip, knee] at the segment's start and end [rad].
      z0, z1: the torso CoM's height at its start and end [m].
      lift: the foot's lift at mid-path [m].

    Returns:
      The lowest clearance [m] (negative: into the ground); ``-inf`` where the raised foot is out of reach.
    """
    s, bump = _path_samples()
    q = np.asarray(q0) + (np.asarray(q1) - np.asarray(q0)) * s
    foot = kinematics.foot_position(q, robot.lengths_m) + np.concatenate([np.zeros_like(bump), lift * bump], -1)
    try:
        joints = kinematics.leg_inverse_kinematics(foot, robot.knee_forward[leg], robot.lengths_m)
    except ValueError:
        return float("-inf")
    h = h_height_above_ground(z0 + (z1 - z0) * s[:, 0], robot)
    knee = kinematics.knee_position(joints[:, 0], robot.lengths_m)
    return float(np.min(h + knee[:, 1] - robot.knee_wheel_radius_m))


def clearing_lift(robot: Robot, legs, q0, q1, z0, z1, base):
    """(6,) lift bumps of a swing segment: ``base`` for ``legs`` (0 elsewhere), raised where the joint-space path
    from ``q0`` to ``q1`` (6, 2) under a level torso going from CoM height ``z0`` to ``z1`` (quintic) would put
    the foot more than ``PATH_TOLERANCE_M`` into flat ground; the raised lift keeps it ``PATH_CLEARANCE_M`` times the
    bump (1 at mid-path) above."""
    s, bump = _path_samples()
    out = np.zeros(6)
    for leg in legs:
        q = q0[leg] + (q1[leg] - q0[leg]) * s  # (N, 2)
        h = h_height_above_ground(z0 + (z1 - z0) * s[:, 0], robot)
        clearance = h + kinematics.foot_position(q, robot.lengths_m)[:, 1] - robot.foot_radius_m
        # the raised foot clears by PATH_CLEARANCE_M at mid-path, tapering with the bump to touch down at the ends
        need = PATH_CLEARANCE_M - np.min(clearance / bump[:, 0]) if clearance.min() < -PATH_TOLERANCE_M else 0.0
        out[leg] = max(base, need)
    return out



@functools.lru_cache(maxsize=32)
def retracted_joints(robot: Robot | None = None) -> np.ndarray:
    """Joint angles of the end legs lifted clear in wheeled motion (the module's rule, or the file's
    ``posture.retracted_foot_in_h_m``).

    Args:
      robot: the robot (default: the paper's).

    Returns:
      (6, 2) [hip, knee] [rad], read-only; the plans use the end legs' rows (every leg's row is the same pose,
      each on its own knee branch).

    Raises:
      PoseError: the file's foot is out of reach, or no pose keeps the clearance and the margins.
    """
    robot = resolve(robot)
    stated = robot.file.posture.retracted_foot_in_h_m
    sign = outward_sign(robot)
    if stated is not None:
        feet = np.stack([sign * stated[0], np.full(6, stated[1])], -1)
        try:
            joints = kinematics.leg_inverse_kinematics(feet, robot.knee_forward, robot.lengths_m)
        except ValueError:
            raise PoseError(f"robot.posture.retracted_foot_in_h_m: {list(stated)} m is out of the end legs' reach "
                            f"(l0 {robot.lengths_m[0]:g} m above thigh + shank {leg_length_m(robot):g} m)") from None
        return _frozen(joints)
    first = np.array([robot.stance_foot_offset_m, -leg_length_m(robot) / RETRACTED_DEPTH_LEG_DIVISOR])
    feet = np.stack([sign * first[0], np.full(6, first[1])], -1)
    try:
        joints = kinematics.leg_inverse_kinematics(feet, robot.knee_forward, robot.lengths_m)
        usable = all(joint_margins_rad(robot, joints[leg]).min() >= POSE_MARGIN_RAD
                     and _lifted_clearance_m(robot, joints[leg], leg) >= robot.knee_wheel_radius_m
                     and _slope_cleared_rad(robot, joints[leg][None], leg)[0] >= RETRACTED_MIN_SLOPE_RAD
                     for leg in END_PAIR)
    except ValueError:
        usable = False
    if usable:
        return _frozen(joints)
    out = np.empty((6, 2))
    for leg in range(6):
        out[leg] = _searched_retraction(robot, leg)
    return _frozen(out)


def _searched_retraction(robot: Robot, leg: int) -> np.ndarray:
    """The retracted pose of leg ``leg`` found over its joint ranges (its knee branch).

    A pose is kept when it lifts the foot (and a knee wheel) ``knee_wheel_radius_m`` above flat ground at the
    wheeled height, keeps the foot below H and outward of the hip (clear of the body and the other wheels), the
    knee outward of the hip wherever it rises above the hip joint (over the torso's plates otherwise) and the
    reach within ``MAX_POSE_REACH``. Of those with every joint ``COMFORT_MARGIN_RAD``
    from its stop (or, without one, of those with the largest smallest margin), the pose that clears the
    steepest slope wins: the largest angle, seen from the active wheel's contact, under the foot's (and knee
    wheel's) lowest point, since on a ramp ahead the torso rises with the active wheel.
    """
    outward = outward_sign(robot)[leg]
    # searched on a grid symmetric about 0, so that mirrored legs (front and rear) get mirrored poses
    hips = SEARCH_STEP_RAD * np.arange(-np.floor(robot.hip_range_rad / SEARCH_STEP_RAD),
                                       np.floor(robot.hip_range_rad / SEARCH_STEP_RAD) + 1)
    knee_sign = 1.0 if robot.knee_forward[leg] else -1.0
    knees = knee_sign * SEARCH_STEP_RAD * np.arange(np.floor(robot.knee_range_rad / SEARCH_STEP_RAD) + 1)
    if outward < 0:  # the rear legs' grid, ordered as the front legs' mirrored: ties broken alike
        hips = -hips
    grid = np.stack(np.meshgrid(hips, knees, indexing="ij"), -1).reshape(-1, 2)
    foot = kinematics.foot_position(grid, robot.lengths_m)
    knee = kinematics.knee_position(grid[:, 0], robot.lengths_m)
    below_joint = -robot.lengths_m[0]
    reach = np.hypot(foot[:, 0], foot[:, 1] + robot.lengths_m[0]) / leg_length_m(robot)
    keep = ((_lifted_clearance_m(robot, grid, leg) >= robot.knee_wheel_radius_m) & (foot[:, 1] <= 0.0)
            & (outward * foot[:, 0] >= 0.0) & (reach <= MAX_POSE_REACH)
            & ((outward * knee[:, 0] >= 0.0) | (knee[:, 1] <= below_joint)))
    if not keep.any():
        raise PoseError(f"robot.posture.retracted_foot_in_h_m: no pose lifts {_leg_name(leg)}'s foot "
                        f"{robot.knee_wheel_radius_m:g} m (a knee-wheel radius) above the ground in wheeled motion "
                        "within its joints' ranges; state the foot [x, z] in H there, or widen "
                        "joints.hip_range_rad / knee_range_rad")
    grid = grid[keep]
    margins = joint_margins_rad(robot, grid).min(-1)
    best = margins >= COMFORT_MARGIN_RAD
    if not best.any():
        best = margins >= margins.max() - SEARCH_STEP_RAD
    return grid[best][int(np.argmax(_slope_cleared_rad(robot, grid[best], leg)))]


def _slope_cleared_rad(robot: Robot, joints, leg: int) -> np.ndarray:
    """The steepest ramp ahead of the active wheel that leg ``leg``'s foot (and knee wheel) clears with the torso
    level at the wheeled height [rad]: atan of each point's height above the ground over its distance ahead of
    the active wheel's contact."""
    h = wheeled_h_height_m(robot)
    hip_x = abs(robot.hip_xy_in_c_m[leg, 0] - robot.torso_com_in_c_m[0])
    outward = outward_sign(robot)[leg]
    foot = kinematics.foot_position(joints, robot.lengths_m)
    angle = np.arctan2(h + foot[:, 1] - robot.foot_radius_m, hip_x + outward * foot[:, 0])
    if robot.has_knee_wheel[leg]:
        knee = kinematics.knee_position(np.asarray(joints)[:, 0], robot.lengths_m)
        angle = np.minimum(angle, np.arctan2(h + knee[:, 1] - robot.knee_wheel_radius_m, hip_x + outward * knee[:, 0]))
    return angle


def _leg_name(leg: int) -> str:
    from tecvp_jax.model.robot import LEG_NAMES

    return LEG_NAMES[leg]


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _stance_feet_usable(robot: Robot, step: float, swing: float) -> bool:
    """Whether every foot of the tripod gait at step ``step`` and lift ``swing`` [m] keeps the margins and reach."""
    h = robot.legged_com_height_m + robot.hip_z_in_c_m - robot.torso_com_in_c_m[2]
    z = robot.foot_radius_m - h
    sign = outward_sign(robot)
    nominal = robot.stance_foot_offset_m
    l0, l1, l2 = robot.lengths_m
    for dx, dz in ((-step / 2, 0.0), (step / 4, 0.0), (-step / 8, swing)):
        feet = np.stack([sign * (nominal + dx), np.full(6, z + dz)], -1)
        if np.any(np.hypot(feet[:, 0], feet[:, 1] + l0) > MAX_POSE_REACH * (l1 + l2)):
            return False
        try:
            joints = kinematics.leg_inverse_kinematics(feet, robot.knee_forward, robot.lengths_m)
        except ValueError:
            return False
        if joint_margins_rad(robot, joints).min() < POSE_MARGIN_RAD:
            return False
    return True


@functools.lru_cache(maxsize=32)
def tripod_step(robot: Robot | None = None) -> tuple:
    """The tripod gait's (step length, swing height) [m]: the file's, else the module's rule.

    Args:
      robot: the robot (default: the paper's).

    Returns:
      (step_length_m, swing_height_m).

    Raises:
      PoseError: no step of ``STEP_FRACTIONS`` fits (a stance foot out of reach or at a joint's stop).
    """
    robot = resolve(robot)
    posture = robot.file.posture
    length = leg_length_m(robot)
    if posture.tripod_step_length_m is not None and posture.tripod_swing_height_m is not None:
        return float(posture.tripod_step_length_m), float(posture.tripod_swing_height_m)
    for fraction in STEP_FRACTIONS:
        step = (posture.tripod_step_length_m if posture.tripod_step_length_m is not None
                else length / STEP_LEG_DIVISOR * fraction)
        swing = (posture.tripod_swing_height_m if posture.tripod_swing_height_m is not None
                 else length / SWING_LEG_DIVISOR * fraction)
        if _stance_feet_usable(robot, step, swing):
            return float(step), float(swing)
    raise PoseError("robot.posture.tripod_step_length_m: no tripod step of up to a fifth of the leg "
                    f"({length / STEP_LEG_DIVISOR:.3f} m) keeps the stance feet within reach and "
                    f"{np.degrees(POSE_MARGIN_RAD):g} deg from the joints' stops at legged_com_height_m "
                    f"{robot.legged_com_height_m:g} m; change posture.legged_com_height_m or stance_foot_offset_m")


def _knee_wheels_clear(robot: Robot, lift: float) -> bool:
    """Whether every knee wheel of a leg that the switching sequence folds at knee lift ``lift`` [m] stays out of
    flat ground (within ``PATH_TOLERANCE_M``) on its way (the foot's own clearance raise included)."""
    from tecvp_jax.control.gains import default_params
    from tecvp_jax.model.robot import FRONT_PAIR, REAR_PAIR

    z_leg = robot.legged_com_height_m
    z_wheel = wheeled_com_height(default_params(robot).wheel_press_m, robot)
    try:
        high = stance_joints(z_leg, robot=robot)
        low = stance_joints(z_wheel, robot=robot)
    except ValueError:
        return False
    wheel = wheeled_joints(z_wheel, robot)
    segments = [(REAR_PAIR, high, wheel, z_leg), (FRONT_PAIR, low, wheel, z_wheel)]
    if robot.has_knee_wheel[list(END_PAIR)].any():
        segments.append((END_PAIR, low, retracted_joints(robot), z_wheel))
    for legs, q0, q1, z0 in segments:
        lifts = clearing_lift(robot, legs, q0, q1, z0, z_wheel, lift)
        for leg in legs:
            if robot.has_knee_wheel[leg] and knee_wheel_path_clearance_m(
                    robot, leg, q0[leg], q1[leg], z0, z_wheel, lifts[leg]) < -PATH_TOLERANCE_M:
                return False
    return True


@functools.lru_cache(maxsize=32)
def switching_knee_lift_m(robot: Robot | None = None) -> float:
    """The switching sequence's knee lift [m]: the file's ``posture.switching_knee_lift_m``, else the largest of
    ``KNEE_LIFT_FRACTIONS`` of thigh + shank over ``KNEE_LIFT_LEG_DIVISOR`` whose folding paths keep the knee
    wheels out of the ground, else that first choice (``plan_checks`` then refuses the plan, naming this key)."""
    robot = resolve(robot)
    stated = robot.file.posture.switching_knee_lift_m
    if stated is not None:
        return float(stated)
    first = leg_length_m(robot) / KNEE_LIFT_LEG_DIVISOR
    for fraction in KNEE_LIFT_FRACTIONS:
        if _knee_wheels_clear(robot, first * fraction):
            return float(first * fraction)
    return float(first)
