"""Whole plans walked under ideal tracking: what each plan asks of a robot's joints, reach, clearances and motors.

``walk(plan, robot, terrain)`` evaluates a plan at every control step of the robot (its ``control.period_s``) as
the controllers would if they tracked it exactly: the torso at its reference pose (the height and roll that
follow the terrain in the wheeled drive, ``planners.reference_at``), each swing leg's foot at its reference in
H, each stance foot where it was set down, each knee wheel of a leg in one-joint support on the ground with the
knee held at its reference. From those it takes every leg's joint angles (inverse kinematics, on the leg's own
knee branch), its reach, the clearance above the ground of the feet and wheels that should not touch it, and the
static torques: J^T [0, F] of a stance foot's planned load (eq. 11) and of a knee wheel's planned press F_c
(eq. 21). The legs' own weight is left out.

``check(...)`` reduces a walk to a ``PlanCheck`` (per leg and joint the worst margin to the stop and when, the
worst reach, the smallest clearances, the largest torques) and to its first refusal, one line naming the
scenario, leg, joint, time and the robot-file key to change. ``robot_plans(robot)`` walks every plan of every
scenario of a robot: the tripod, the switching sequence (both ways), the wheeled drive on each variant at each
of ``CHECK_SLOPES_DEG``.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from tecvp_jax.control import planners, postures
from tecvp_jax.control.controllers import STANCE, SWING, WHEEL
from tecvp_jax.model import kinematics
from tecvp_jax.model import terrain as terrain_lib
from tecvp_jax.model.robot import GRAVITY, LEG_NAMES, NUM_LEGS, Robot, resolve
from tecvp_jax.sim import scenarios

# A plan is refused where, under ideal tracking, it puts
MIN_JOINT_MARGIN_RAD = float(np.deg2rad(2.0))  # a joint closer than this to its stop (the controllers track
#   within a degree or two; metrics.JOINT_LIMIT_MARGIN_RAD, 0.6 deg, counts a rollout at its stop) [rad]
MAX_REACH = 0.99  # a foot farther than this fraction of thigh + shank from its hip joint (or out of reach)
MIN_CLEARANCE_M = -0.002  # a lifted foot or wheel this far into the ground (2 mm: the joint-space paths touch
#   down on a curve) [m]
CHECK_SLOPES_DEG = (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)  # the wheeled drive's slopes `tecvp robot` walks
LATERAL_GROUP = (0, 1, 2, 0, 1, 2)  # each leg's terrain group: left (LF, LR), centre (MF, MR), right (RF, RR)


class Walk(NamedTuple):
    """A plan at every control step under ideal tracking (T steps); NaN where a leg cannot take the pose."""

    time_s: np.ndarray  # (T,)
    mode: np.ndarray  # (T, 6) STANCE, SWING or WHEEL
    joints_rad: np.ndarray  # (T, 6, 2) [hip, knee]
    reach: np.ndarray  # (T, 6) hip joint to foot / (thigh + shank)
    foot_clearance_m: np.ndarray  # (T, 6) the foot sphere above the ground (vertical); NaN while it stands
    knee_wheel_clearance_m: np.ndarray  # (T, 6) a knee wheel above the ground; NaN while it rolls or where none
    active_wheel_clearance_m: np.ndarray  # (T,) NaN while it carries the torso (wheeled segments)
    torque_nm: np.ndarray  # (T, 6, 2) |static torque| [hip, knee]
    unreachable: np.ndarray  # (T, 6) bool: the foot (or, rolling, the knee wheel) cannot be placed


class PlanCheck(NamedTuple):
    """The worst of a ``Walk``, per leg (``LEG_NAMES`` order) and joint [hip, knee]."""

    scenario: str  # e.g. "tripod", "switching", "wheeled_slope all 10 deg"
    joint_margin_rad: np.ndarray  # (6, 2) smallest margin to the stop (negative: past it)
    joint_margin_time_s: np.ndarray  # (6, 2) when
    reach: np.ndarray  # (6,) largest reach fraction
    foot_clearance_m: np.ndarray  # (6,) smallest clearance of a lifted foot (NaN: never lifted)
    knee_wheel_clearance_m: np.ndarray  # (6,) smallest clearance of a knee wheel off the ground (NaN: none)
    active_wheel_clearance_m: float  # smallest clearance of the active wheel while lifted (NaN: never)
    torque_nm: np.ndarray  # (6, 2) largest static torque
    refusal: str | None  # the first reason the plan cannot be run, one line; None if it can


def _rotation(roll, pitch):
    """(T, 3, 3) R_WC = Ry(pitch) Rx(roll) (``kinematics.roll_pitch_from_rotation``'s Z-Y-X, yaw 0)."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    zero, one = np.zeros_like(roll), np.ones_like(roll)
    rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cr, -sr], -1), np.stack([zero, sr, cr], -1)], -2)
    ry = np.stack([np.stack([cp, zero, sp], -1), np.stack([zero, one, zero], -1), np.stack([-sp, zero, cp], -1)], -2)
    return ry @ rx


@functools.lru_cache(maxsize=8)
def _reference_program(robot: Robot):
    import jax

    def one(plan, t, terrain, press_m):
        x = planners.reference_at(plan, t, robot=robot).torso_pose[0]
        return planners.reference_at(plan, t, torso_x=x, terrain=terrain, press_m=press_m, robot=robot)

    return jax.jit(jax.vmap(one, in_axes=(None, 0, None, None)))


def references(plan: planners.Plan, robot: Robot, terrain, press_m: float, times: np.ndarray):
    """The plan's ``Reference`` at ``times`` (numpy leaves with a leading time axis), ideal tracking: the
    measured torso x is the reference's."""
    import jax

    program = _reference_program(robot)
    terrain = terrain_lib.make_terrain("flat", 0.0, 100.0) if terrain is None else terrain
    return jax.tree.map(np.asarray, program(plan, np.asarray(times, np.float32), terrain, np.float32(press_m)))


def _ground(x, radius, terrain, group):
    if terrain is None:
        return np.full_like(x, radius)
    return np.asarray(terrain_lib.sphere_centre_height(np.asarray(x, np.float32), radius, terrain, group), float)


def walk(plan: planners.Plan, robot: Robot | None = None, terrain=None, press_m: float = 0.0,
         follow_terrain: bool = False) -> Walk:
    """The plan at every control step of ``robot`` under ideal tracking.

    Args:
      plan: a ``planners.Plan`` of ``robot``.
      robot: the robot (default: the paper's).
      terrain: one (unbatched) ``Terrain``, or None for flat ground.
      press_m: the wheel press of the plan's scenario [m] (``ControlParams.wheel_press_m``).
      follow_terrain: the scenario follows the terrain (the wheeled drive): the height and roll references do.

    Returns:
      The ``Walk``.
    """
    robot = resolve(robot)
    dt = robot.control_dt_s
    times = np.arange(int(round(plan.total_time / dt)) + 1) * dt
    ref = references(plan, robot, terrain if follow_terrain else None, press_m, times)
    pose = ref.torso_pose.astype(float)  # (T, 4) [x, z, roll, pitch]
    rot = _rotation(pose[:, 2], pose[:, 3])
    com = np.stack([pose[:, 0], np.zeros(len(times)), pose[:, 1]], -1)
    hips_w = com[:, None, :] + np.einsum("tij,lj->tli", rot, robot.hip_in_com_m)  # (T, 6, 3)
    mode = ref.leg_mode
    l0, l1, l2 = robot.lengths_m
    n = len(times)
    joints = np.full((n, NUM_LEGS, 2), np.nan)
    unreachable = np.zeros((n, NUM_LEGS), bool)
    foot_h = ref.foot_position.astype(float)  # (T, 6, 2) the reference in H (swing legs)

    # stance feet: set down where the reference put them when the leg entered stance
    seg = np.clip(np.searchsorted(np.asarray(plan.start_time), times.astype(np.float32), side="right") - 1, 0,
                  len(plan.start_time) - 1)
    foot_world = np.einsum("tij,tlj->tli", rot, np.stack([foot_h[..., 0], np.zeros((n, NUM_LEGS)), foot_h[..., 1]],
                                                           -1)) + hips_w
    anchor = foot_world.copy()
    for k in range(1, n):
        held = (mode[k] == STANCE) & (mode[k - 1] == STANCE)
        anchor[k, held] = anchor[k - 1, held]
    rel = np.einsum("tji,tlj->tli", rot, anchor - hips_w)  # world -> H (R^T)
    stance = mode == STANCE
    foot_h = np.where(stance[..., None], rel[..., [0, 2]], foot_h)

    for leg in range(NUM_LEGS):
        rows = mode[:, leg] != WHEEL
        xz = foot_h[rows, leg]
        dist2 = xz[:, 0] ** 2 + (xz[:, 1] + l0) ** 2
        cos_knee = (dist2 - l1 ** 2 - l2 ** 2) / (2 * l1 * l2)
        ok = np.abs(cos_knee) <= 1.0
        q = np.full((len(xz), 2), np.nan)
        if ok.any():
            q[ok] = kinematics.leg_inverse_kinematics(xz[ok], robot.knee_forward[leg], robot.lengths_m)
        joints[rows, leg] = q
        unreachable[rows, leg] = ~ok

    # legs in one-joint support: the knee wheel resting on the ground, the knee at its hold angle
    knee_hold = ref.knee_hold_angle.astype(float)
    nominal = np.asarray(plan.joints_start, float)[seg]  # (T, 6, 2)
    for leg in range(NUM_LEGS):
        rows = np.flatnonzero(mode[:, leg] == WHEEL)
        if rows.size == 0:
            continue
        hip = nominal[rows, leg, 0].copy()
        r20, r22 = rot[rows, 2, 0], rot[rows, 2, 2]
        rho, phi = np.hypot(r20, r22), np.arctan2(r20, r22)
        bad = np.zeros(rows.size, bool)
        for _ in range(4):  # the contact's x moves with the hip angle: a few fixed-point passes
            knee_w = hips_w[rows, leg] + np.einsum("tij,tj->ti", rot[rows], np.stack(
                [-l1 * np.sin(hip), np.zeros(rows.size), -l0 - l1 * np.cos(hip)], -1))
            target = _ground(knee_w[:, 0], robot.knee_wheel_radius_m, terrain, LATERAL_GROUP[leg])
            c = -(target - hips_w[rows, leg, 2] + r22 * l0) / l1
            bad = np.abs(c / rho) > 1.0
            delta = np.arccos(np.clip(c / rho, -1.0, 1.0))
            options = np.stack([phi + delta, phi - delta], -1)
            hip = options[np.arange(rows.size), np.argmin(np.abs(options - hip[:, None]), -1)]
        joints[rows, leg] = np.stack([hip, knee_hold[rows, leg]], -1)
        joints[rows[bad], leg] = np.nan
        unreachable[rows, leg] = bad

    finite = np.isfinite(joints).all(-1)
    safe = np.where(finite[..., None], joints, 0.0)
    feet = kinematics.foot_position(safe, robot.lengths_m)  # (T, 6, 2) in H
    knees = kinematics.knee_position(safe[..., 0], robot.lengths_m)
    reach = np.where(finite, np.hypot(feet[..., 0], feet[..., 1] + l0) / (l1 + l2), np.nan)

    def world(points_h):
        return hips_w + np.einsum("tij,tlj->tli", rot, np.stack(
            [points_h[..., 0], np.zeros((n, NUM_LEGS)), points_h[..., 1]], -1))

    foot_w, knee_w = world(feet), world(knees)
    foot_clear = np.full((n, NUM_LEGS), np.nan)
    knee_clear = np.full((n, NUM_LEGS), np.nan)
    for leg in range(NUM_LEGS):
        group = LATERAL_GROUP[leg]
        foot_clear[:, leg] = foot_w[:, leg, 2] - _ground(foot_w[:, leg, 0], robot.foot_radius_m, terrain, group)
        if robot.has_knee_wheel[leg]:
            knee_clear[:, leg] = knee_w[:, leg, 2] - _ground(knee_w[:, leg, 0], robot.knee_wheel_radius_m, terrain,
                                                             group)
    foot_clear = np.where(finite & ~stance, foot_clear, np.nan)
    knee_clear = np.where(finite & (mode != WHEEL), knee_clear, np.nan)
    wheel_c = com + np.einsum("tij,j->ti", rot, np.array([0.0, 0.0, -robot.wheel_drop_m]))
    wheel_clear = wheel_c[:, 2] - _ground(wheel_c[:, 0], robot.active_wheel_radius_m, terrain, 1)
    carried = (mode == WHEEL).any(-1) | (np.asarray(plan.follow_terrain)[seg] > 0) | (
        np.asarray(plan.stance_pose_mask)[seg, 1] == 0)
    wheel_clear = np.where(carried, np.nan, wheel_clear)

    torque = np.zeros((n, NUM_LEGS, 2))
    jac = kinematics.foot_jacobian(safe, robot.lengths_m)
    knee_jac = kinematics.knee_jacobian(safe, robot.lengths_m)
    load = ref.support_load_n.astype(float)
    press = ref.contact_force_n.astype(float)
    stance_t = np.abs(np.einsum("tlji,tlj->tli", jac, np.stack([np.zeros_like(load), load], -1)))
    wheel_t = np.abs(np.einsum("tlji,tlj->tli", knee_jac, np.stack([np.zeros_like(press), press], -1)))
    torque = np.where(stance[..., None], stance_t, np.where((mode == WHEEL)[..., None], wheel_t, torque))
    torque = np.where(finite[..., None], torque, np.nan)
    return Walk(time_s=times, mode=mode, joints_rad=joints, reach=reach, foot_clearance_m=foot_clear,
                knee_wheel_clearance_m=knee_clear, active_wheel_clearance_m=wheel_clear, torque_nm=torque,
                unreachable=unreachable)


def _blame(scenario: str, mode: int, leg: int, what: str) -> str:
    """The robot-file key that sets the pose of leg ``leg`` in mode ``mode`` of ``scenario``'s plan."""
    end_leg = LEG_NAMES[leg] in ("MF", "MR")
    if what == "torque":
        return "motors"
    if scenario == "tripod":
        return "posture.tripod_swing_height_m" if what == "clearance" else (
            "posture.tripod_step_length_m (or stance_foot_offset_m, legged_com_height_m)")
    if mode == WHEEL:
        return "posture.wheeled_knee_fold_rad"
    if mode == SWING and end_leg and scenario.startswith("wheeled"):
        return "posture.retracted_foot_in_h_m"
    if mode == SWING:
        return ("posture.retracted_foot_in_h_m (or switching_knee_lift_m)" if end_leg
                else "posture.switching_knee_lift_m (or wheeled_knee_fold_rad)")
    return "posture.stance_foot_offset_m (or active_wheel.z_in_c_m, the low stance's height)"


def check(walked: Walk, robot: Robot | None, scenario: str) -> PlanCheck:
    """A walk's worst values and its first refusal.

    Args:
      walked: a ``walk`` of one plan.
      robot: the robot it walked (default: the paper's).
      scenario: the plan's label, for the message (``"wheeled_slope all 10 deg"``).

    Returns:
      The ``PlanCheck``; ``refusal`` is the first of: a leg out of reach, a joint within ``MIN_JOINT_MARGIN_RAD``
      of its stop, a reach above ``MAX_REACH``, a lifted foot or wheel deeper than ``MIN_CLEARANCE_M`` in the
      ground (a rolling leg's folded foot is reported, not refused), a static torque above the motor's: the
      earliest in time, ties in that order.
    """
    robot = resolve(robot)
    w = walked
    limits = np.array([robot.hip_range_rad, robot.knee_range_rad])
    margin = limits - np.abs(w.joints_rad)  # (T, 6, 2)
    filled = np.where(np.isfinite(margin), margin, np.inf)
    worst_k = np.argmin(filled, 0)  # (6, 2)
    joint_margin = np.take_along_axis(filled, worst_k[None], 0)[0]
    joint_margin = np.where(np.isinf(joint_margin), np.nan, joint_margin)
    nan_min = lambda a, axis=0: np.where(np.isfinite(a).any(axis), np.nanmin(np.where(np.isfinite(a), a, np.inf), axis), np.nan)  # noqa: E731
    nan_max = lambda a, axis=0: np.where(np.isfinite(a).any(axis), np.nanmax(np.where(np.isfinite(a), a, -np.inf), axis), np.nan)  # noqa: E731
    motors = np.array([robot.hip_torque_nm, robot.knee_torque_nm])
    at = lambda k: f"at t {w.time_s[k]:.3f} s"  # noqa: E731
    joint_names = ("hip", "knee")
    events = []  # (step, order, message): the earliest is the refusal, ties in this order

    def first(mask):
        hits = np.argwhere(mask)
        return hits[np.argmin(hits[:, 0])] if len(hits) else None

    hit = first(w.unreachable)
    if hit is not None:
        k, leg = hit
        if w.mode[k, leg] == WHEEL:
            events.append((k, 0, f"the {scenario} plan cannot keep {LEG_NAMES[leg]}'s knee wheel on the ground "
                           f"{at(k)}: the ground under it is out of the thigh's reach ({robot.lengths_m[1]:g} m "
                           f"below a hip joint {robot.lengths_m[0]:g} m under H); change legs.thigh_m or legs.l0_m"))
        else:
            events.append((k, 0, f"the {scenario} plan puts {LEG_NAMES[leg]}'s foot out of the leg's reach {at(k)} "
                           f"(l0 {robot.lengths_m[0]:g} m, thigh + shank {robot.lengths_m[1] + robot.lengths_m[2]:g} "
                           f"m); change {_blame(scenario, w.mode[k, leg], leg, 'reach')}"))
    hit = first(filled < MIN_JOINT_MARGIN_RAD)
    if hit is not None:
        k, leg, j = hit
        past = np.degrees(-margin[k, leg, j])
        where = f"{past:.1f} deg past its stop" if past > 0 else f"{-past:.1f} deg from its stop"
        key = "hip_range_rad" if j == 0 else "knee_range_rad"
        events.append((k, 1, f"the {scenario} plan puts {LEG_NAMES[leg]}'s {joint_names[j]} at "
                       f"{np.degrees(w.joints_rad[k, leg, j]):.1f} deg {at(k)}, {where} "
                       f"(+-{np.degrees(limits[j]):.1f} deg; a plan keeps {np.degrees(MIN_JOINT_MARGIN_RAD):g} deg); "
                       f"change {_blame(scenario, w.mode[k, leg], leg, 'joint')} or joints.{key}"))
    hit = first(np.where(np.isfinite(w.reach), w.reach, 0.0) > MAX_REACH)
    if hit is not None:
        k, leg = hit
        events.append((k, 2, f"the {scenario} plan stretches {LEG_NAMES[leg]} to {w.reach[k, leg]:.3f} of thigh + "
                       f"shank {at(k)} (a plan keeps below {MAX_REACH:g}: a straight leg cannot push); change "
                       f"{_blame(scenario, w.mode[k, leg], leg, 'reach')}"))
    # a rolling leg's folded foot that meets the ground is reported (PlanCheck.foot_clearance_m), not refused: the
    # leg then leans on its foot beside the knee wheel, which the closed loop rides out
    lifted_feet = np.where(w.mode == WHEEL, np.nan, w.foot_clearance_m)
    for order, (label, values) in enumerate((("foot", lifted_feet), ("knee wheel", w.knee_wheel_clearance_m))):
        hit = first(np.where(np.isfinite(values), values, np.inf) < MIN_CLEARANCE_M)
        if hit is not None:
            k, leg = hit
            depth = -1e3 * np.nanmin(values[:, leg])
            events.append((k, 3 + order, f"the {scenario} plan puts {LEG_NAMES[leg]}'s lifted {label} into the ground "
                           f"from t {w.time_s[k]:.3f} s (up to {depth:.0f} mm deep); change "
                           f"{_blame(scenario, w.mode[k, leg], leg, 'clearance')}"))
    deep = np.where(np.isfinite(w.active_wheel_clearance_m), w.active_wheel_clearance_m, np.inf) < MIN_CLEARANCE_M
    if deep.any():
        k = int(np.argmax(deep))
        depth = -1e3 * np.nanmin(w.active_wheel_clearance_m)
        events.append((k, 5, f"the {scenario} plan puts the lifted active wheel into the ground from t "
                       f"{w.time_s[k]:.3f} s (up to {depth:.0f} mm deep); change posture.legged_com_height_m (or "
                       "active_wheel.z_in_c_m)"))
    hit = first(np.where(np.isfinite(w.torque_nm), w.torque_nm, 0.0) > motors)
    if hit is not None:
        k, leg, j = hit
        key = "hip_torque_nm" if j == 0 else "knee_torque_nm"
        events.append((k, 6, f"the {scenario} plan needs {w.torque_nm[k, leg, j]:.1f} N m at {LEG_NAMES[leg]}'s "
                       f"{joint_names[j]} {at(k)} to hold its planned load, over the motor's {motors[j]:g} N m; "
                       f"change motors.{key}"))
    refusal = min(events)[2] if events else None
    return PlanCheck(
        scenario=scenario, joint_margin_rad=joint_margin,
        joint_margin_time_s=np.where(np.isfinite(joint_margin), w.time_s[worst_k], np.nan),
        reach=nan_max(w.reach), foot_clearance_m=nan_min(w.foot_clearance_m),
        knee_wheel_clearance_m=nan_min(w.knee_wheel_clearance_m),
        active_wheel_clearance_m=float(nan_min(w.active_wheel_clearance_m)), torque_nm=nan_max(w.torque_nm),
        refusal=refusal)


@functools.lru_cache(maxsize=256)
def scenario_check(name: str, robot: Robot | None = None, variant: str | None = None,
                   slope_deg: float | None = None, periods: int | None = None, params=None) -> PlanCheck:
    """The ``PlanCheck`` of one scenario's plan on the nominal robot (``scenarios.scenario_plan``).

    Args:
      name: one of ``scenarios.SCENARIOS``.
      robot: the robot (default: the paper's).
      variant, slope_deg, periods, params: the scenario's options (``None``: its defaults).

    Returns:
      The ``PlanCheck``; a pose that does not fit at all (``postures.PoseError``) is its ``refusal``.
    """
    robot = resolve(robot)
    defaults = scenarios.default_config(name, robot)
    params = defaults.params if params is None else params
    label = name if name != "wheeled_slope" else (
        f"wheeled_slope {defaults.variant if variant is None else variant} "
        f"{defaults.slope_deg if slope_deg is None else slope_deg:g} deg")
    if name == "tripod" and periods is not None and not isinstance(periods, bool) and periods > 2:
        periods = 2  # every later period repeats the second
    try:
        plan, terrain, follow = scenarios.scenario_plan(name, robot.mass_kg * GRAVITY, variant, slope_deg, periods,
                                                        params, robot)
    except postures.PoseError as error:
        nan = np.full((NUM_LEGS, 2), np.nan)
        return PlanCheck(label, nan, nan, nan[:, 0], nan[:, 0], nan[:, 0], float("nan"), nan,
                         f"the {label} plan has no pose: {error}")
    return check(walk(plan, robot, terrain, params.wheel_press_m, follow), robot, label)


def robot_plans(robot: Robot | None = None, slopes_deg=CHECK_SLOPES_DEG) -> list[PlanCheck]:
    """Every plan of every scenario of ``robot``: the tripod (its default periods), the switching sequence, and
    the wheeled drive on each variant at each of ``slopes_deg``.

    Returns:
      The ``PlanCheck``s, in that order.
    """
    out = [scenario_check("tripod", robot), scenario_check("switching", robot)]
    for variant in scenarios.WHEELED_VARIANTS:
        out += [scenario_check("wheeled_slope", robot, variant, slope) for slope in slopes_deg]
    return out


def steepest_slopes(checks: list[PlanCheck]) -> dict:
    """Per wheeled variant, the steepest walked slope up to which every walked slope's plan is feasible, and the
    refusal at the next one.

    Args:
      checks: ``robot_plans``' result.

    Returns:
      ``{variant: (steepest_deg or None, refusal or None)}``; None where even the flattest walked slope fails.
    """
    out = {}
    for variant in scenarios.WHEELED_VARIANTS:
        mine = [c for c in checks if c.scenario.startswith(f"wheeled_slope {variant} ")]
        steepest, refusal = None, None
        for c in mine:
            if c.refusal is not None:
                refusal = c.refusal
                break
            steepest = float(c.scenario.split()[2])
        out[variant] = (steepest, refusal)
    return out


def robot_refusal(checks: list[PlanCheck]) -> str | None:
    """The first refusal of a robot's plans on flat ground (the tripod, the switching sequence, the wheeled drive
    on each variant at 0 deg): a robot `tecvp robot` accepts can run every scenario there. Steeper slopes are
    each scenario's own: ``tuning.experiment.check_plans`` refuses a run that asks for one its plan cannot take."""
    for c in checks:
        flat = not c.scenario.startswith("wheeled_slope") or float(c.scenario.split()[2]) == 0.0
        if flat and c.refusal is not None:
            return c.refusal
    return None


def report_lines(checks: list[PlanCheck], robot: Robot | None = None) -> list[str]:
    """``robot_plans``' result as the lines ``tecvp robot`` prints (margins in degrees, per leg in ``LEG_NAMES``
    order; "-" where a value does not apply)."""
    robot = resolve(robot)

    def per_leg(values, fmt):
        return "  ".join(f"{n} {'-' if not np.isfinite(v) else fmt.format(v)}" for n, v in zip(LEG_NAMES, values))

    lines = [f"plans walked at every control step ({1e3 * robot.control_dt_s:g} ms) under ideal tracking "
             f"(a plan keeps {np.degrees(MIN_JOINT_MARGIN_RAD):g} deg from each stop, a reach below {MAX_REACH:g}, "
             f"lifted feet and wheels out of the ground, static torques within the motors'):"]
    shown = set()
    for c in checks:
        wheeled = c.scenario.startswith("wheeled_slope")
        if wheeled and (float(c.scenario.split()[2]) > 0.0 or "wheeled" in shown):
            continue  # the variants are one plan on flat ground; the slopes are summed up below (--json: each)
        shown.add("wheeled" if wheeled else c.scenario)
        label = "wheeled drive on flat ground" if wheeled else c.scenario
        if c.refusal is not None and not np.isfinite(c.joint_margin_rad).any():
            lines.append(f"{label}: {c.refusal}")
            continue
        lines.append(f"{label}: {'feasible' if c.refusal is None else 'INFEASIBLE: ' + c.refusal}")
        lines.append("  worst margin to the hip stop [deg]:  " + per_leg(np.degrees(c.joint_margin_rad[:, 0]), "{:.1f}"))
        lines.append("  worst margin to the knee stop [deg]: " + per_leg(np.degrees(c.joint_margin_rad[:, 1]), "{:.1f}"))
        lines.append("  worst reach (hip joint to foot / (thigh + shank)): " + per_leg(c.reach, "{:.3f}"))
        lines.append("  lowest lifted (or folded) foot above the ground [m]: " + per_leg(c.foot_clearance_m, "{:.3f}"))
        if np.isfinite(c.knee_wheel_clearance_m).any():
            lines.append("  lowest knee wheel off the ground [m]: " + per_leg(c.knee_wheel_clearance_m, "{:.3f}"))
        if np.isfinite(c.active_wheel_clearance_m):
            lines.append(f"  lowest lifted active wheel above the ground: {c.active_wheel_clearance_m:.3f} m")
        lines.append("  largest static torque hip / knee [N m]: " + "  ".join(
            f"{n} {'-' if not np.isfinite(h) else f'{h:.1f}'}/{'-' if not np.isfinite(k) else f'{k:.1f}'}"
            for n, h, k in zip(LEG_NAMES, c.torque_nm[:, 0], c.torque_nm[:, 1])))
    for variant, (steepest, refusal) in steepest_slopes(checks).items():
        walked = [c.scenario.split()[2] for c in checks if c.scenario.startswith(f"wheeled_slope {variant} ")]
        text = "none" if steepest is None else f"{steepest:g} deg"
        lines.append(f"wheeled_slope {variant}: feasible up to {text} (walked {', '.join(walked)} deg)"
                     + ("" if refusal is None else f"; beyond: {refusal}"))
    return lines
