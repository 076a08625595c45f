"""What a robot designer checks, from a robot file's numbers alone (no model compiled): the total mass and
CoM, the standing heights, each leg's reach and margin to its joint limits in the stance postures, the hip and
knee torques that hold the tripod stance, and the refusals of a robot the gaits cannot use.

Postures (the planners' own, ``control/planners.py``, computed here from the file's numbers):
  legged:     every foot on flat ground under a level torso at ``posture.legged_com_height_m``, the foot
              ``posture.stance_foot_offset_m`` outward along x (ahead of front hips, behind rear hips);
  low stance: the same feet with the torso lowered until the active wheel touches the ground (the switching
              sequence stands there before the legs fold);
  wheeled:    each knee wheel on the ground at that height, the shank folded ``posture.wheeled_knee_fold_rad``.
The tripod holds: the three feet of one group (A = MF, LR, RR or B = MR, LF, RF) carry the whole weight, split
so that the forces' moments balance about the robot's CoM (three vertical forces, statically determinate); the
joint torque is J^T [0, F] (eq. 11's Jacobian, ``kinematics.foot_jacobian``). The legs' own weight is left out
of the torques (a few N m on the paper's robot).

``first_refusal(robot)`` is what ``robot_file`` runs after the keys' own checks: ``(key path, message)`` of the
first thing that makes the robot unusable, or None. ``design_report(robot)`` is the table of ``tecvp robot``.
"""

from __future__ import annotations

import numpy as np

from tecvp_jax.model import kinematics
from tecvp_jax.model.layout import GRAVITY

LEG_NAMES = ("LF", "MF", "RF", "LR", "MR", "RR")
TRIPODS = {"A": (1, 3, 5), "B": (4, 0, 2)}  # (MF, LR, RR) and (MR, LF, RF), as robot.GROUP_A / GROUP_B
LEFT, RIGHT, FRONT, REAR = (0, 3), (2, 5), (0, 1, 2), (3, 4, 5)
SIDE_WHEEL_LEGS = ("LF", "RF", "LR", "RR")  # the wheeled mode rolls on these knee wheels (switching_plan)
MIN_TRIPOD_MARGIN_M = 0.01  # the CoM at least this far inside each tripod's support triangle [m]


def leg_lengths(r) -> tuple:
    """(l0, l1, l2) [m] of a robot file, as ``kinematics`` takes them."""
    return (r.legs.l0_m, r.legs.thigh_m, r.legs.shank_m)


def leg_mask(names) -> np.ndarray:
    """(6,) bool: which of LF .. RR are in ``names``."""
    return np.array([n in names for n in LEG_NAMES])


def outward_sign(r) -> np.ndarray:
    """(6,) +1.0 for hips ahead of C's origin (foot placed ahead), -1.0 otherwise (``planners.outward_sign``)."""
    return np.where(r.hips.xy_in_c_m.as_array()[:, 0] > 0, 1.0, -1.0)


def h_height(r, com_height_m: float) -> float:
    """Height of frame H above flat ground for a level torso.

    Args:
      r: the robot file (``robot_file.RobotFile``).
      com_height_m: the torso CoM's height above flat ground [m].

    Returns:
      The height of every hip's frame H [m].
    """
    return com_height_m + r.hips.z_in_c_m - r.torso.com_in_c_m[2]


def wheeled_com_height(r) -> float:
    """Torso CoM height at which the active wheel just touches flat ground [m]."""
    return -r.active_wheel.z_in_c_m + r.active_wheel.radius_m + r.torso.com_in_c_m[2]


def stance_feet(r, com_height_m: float) -> np.ndarray:
    """Stance foot centres in each leg's frame H under a level torso, every foot on flat ground.

    Args:
      r: the robot file (``robot_file.RobotFile``).
      com_height_m: the torso CoM's height above flat ground [m].

    Returns:
      (6, 2) foot centres [x, z] in H [m], ``posture.stance_foot_offset_m`` outward along x.
    """
    z = r.legs.foot_radius_m - h_height(r, com_height_m)
    return np.stack([outward_sign(r) * r.posture.stance_foot_offset_m, np.full(6, z)], -1)


def reach_fraction(r, feet_xz) -> np.ndarray:
    """Hip-joint-to-foot distance over the leg's full length l1 + l2 (1 = straight leg).

    Args:
      r: the robot file (``robot_file.RobotFile``).
      feet_xz: (6, 2) foot centres [x, z] in H [m].

    Returns:
      (6,) reach fractions (dimensionless).
    """
    l0, l1, l2 = leg_lengths(r)
    return np.hypot(feet_xz[:, 0], feet_xz[:, 1] + l0) / (l1 + l2)


def stance_joints(r, com_height_m: float):
    """Joint angles of the stance at ``com_height_m`` (``stance_feet``, inverse kinematics).

    Args:
      r: the robot file (``robot_file.RobotFile``).
      com_height_m: the torso CoM's height above flat ground [m].

    Returns:
      (6, 2) joint angles [hip, knee] [rad], or None if any foot is out of its leg's reach.
    """
    try:
        return kinematics.leg_inverse_kinematics(stance_feet(r, com_height_m), leg_mask(r.legs.knee_forward),
                                                 leg_lengths(r))
    except ValueError:
        return None


def wheeled_joints(r):
    """Joint angles of the wheeled configuration (knee wheels on the ground, active wheel touching;
    ``planners.wheeled_joints``).

    Args:
      r: the robot file (``robot_file.RobotFile``).

    Returns:
      (6, 2) joint angles [hip, knee] [rad] (the knee folded ``posture.wheeled_knee_fold_rad``), or None if the
      knee cannot reach the ground.
    """
    l0, l1, _ = leg_lengths(r)
    knee_z = r.legs.knee_wheel_radius_m - h_height(r, wheeled_com_height(r))
    cos_hip = (-knee_z - l0) / l1
    if abs(cos_hip) > 1.0:
        return None
    forward = leg_mask(r.legs.knee_forward)
    hip = np.where(forward, -1.0, 1.0) * np.arccos(cos_hip)
    knee = np.where(forward, 1.0, -1.0) * r.posture.wheeled_knee_fold_rad
    return np.stack([hip, knee], -1)


def total_mass_kg(r) -> float:
    """The whole robot's mass [kg]: torso, six thighs and shanks, the knee wheels it has, the active wheel."""
    legs = 6 * (r.legs.thigh_mass_kg + r.legs.shank_mass_kg) + len(r.legs.knee_wheels) * r.legs.knee_wheel_mass_kg
    return r.torso.mass_kg + legs + r.active_wheel.mass_kg


def com_in_c(r, joints) -> np.ndarray:
    """The whole robot's CoM in torso frame C with its legs at ``joints``.

    Args:
      r: the robot file (``robot_file.RobotFile``).
      joints: (6, 2) joint angles [hip, knee] [rad], legs in ``LEG_NAMES`` order.

    Returns:
      (3,) CoM [x, y, z] in C [m] (each link's mass at its midpoint, a knee wheel's at the knee).
    """
    l0, l1, l2 = leg_lengths(r)
    hips = r.hips.xy_in_c_m.as_array()
    has_wheel = leg_mask(r.legs.knee_wheels)
    weighted = r.torso.mass_kg * np.asarray(r.torso.com_in_c_m) + r.active_wheel.mass_kg * np.array(
        [0.0, 0.0, r.active_wheel.z_in_c_m])
    for i in range(6):
        q1, q12 = joints[i, 0], joints[i, 0] + joints[i, 1]
        joint = np.array([hips[i, 0], hips[i, 1], r.hips.z_in_c_m - l0])
        down1, down2 = np.array([-np.sin(q1), 0.0, -np.cos(q1)]), np.array([-np.sin(q12), 0.0, -np.cos(q12)])
        knee = joint + l1 * down1
        weighted = weighted + r.legs.thigh_mass_kg * (joint + 0.5 * l1 * down1)
        weighted = weighted + r.legs.shank_mass_kg * (knee + 0.5 * l2 * down2)
        if has_wheel[i]:
            weighted = weighted + r.legs.knee_wheel_mass_kg * knee
    return weighted / total_mass_kg(r)


def tripod_loads(r, joints, group) -> np.ndarray | None:
    """Vertical foot forces of a tripod holding the whole robot: they sum to its weight and their moments
    balance about its CoM.

    Args:
      r: the robot file (``robot_file.RobotFile``).
      joints: (6, 2) joint angles [hip, knee] [rad].
      group: the three stance legs' indices (``TRIPODS``' values).

    Returns:
      (3,) forces [N] in ``group``'s order, or None if the three feet are (nearly) collinear.
    """
    hips = r.hips.xy_in_c_m.as_array()
    feet = hips + np.stack([np.asarray(kinematics.foot_position(joints, leg_lengths(r)))[:, 0], np.zeros(6)], -1)
    com = com_in_c(r, joints)
    a = np.stack([np.ones(3), feet[list(group), 0], feet[list(group), 1]])
    if abs(np.linalg.det(a)) < 1e-9:
        return None
    weight = total_mass_kg(r) * GRAVITY
    return np.linalg.solve(a, weight * np.array([1.0, com[0], com[1]]))


def support_margin_m(r, joints, group) -> float:
    """How far the robot's CoM lies inside the support triangle of a tripod, in the horizontal plane of C.

    Args:
      r: the robot file (``robot_file.RobotFile``).
      joints: (6, 2) joint angles [hip, knee] [rad].
      group: the three stance legs' indices (``TRIPODS``' values).

    Returns:
      The distance to the nearest edge [m]: negative outside, ``-inf`` if two feet coincide.
    """
    hips = r.hips.xy_in_c_m.as_array()
    feet = hips + np.stack([np.asarray(kinematics.foot_position(joints, leg_lengths(r)))[:, 0], np.zeros(6)], -1)
    p = feet[list(group)]
    com = com_in_c(r, joints)[:2]
    centroid = p.mean(0)
    margins = []
    for k in range(3):
        a, b = p[k], p[(k + 1) % 3]
        edge = b - a
        length = np.hypot(*edge)
        if length < 1e-9:
            return -np.inf
        normal = np.array([-edge[1], edge[0]]) / length
        if np.dot(centroid - a, normal) < 0:
            normal = -normal
        margins.append(float(np.dot(com - a, normal)))
    return min(margins)


def tripod_torques(r, joints) -> np.ndarray:
    """Joint torques each leg needs while it stands in its tripod (J^T [0, F], ``tripod_loads``).

    Args:
      r: the robot file (``robot_file.RobotFile``).
      joints: (6, 2) joint angles [hip, knee] [rad].

    Returns:
      (6, 2) |hip|, |knee| torques [N m]; zero for the legs of a tripod whose feet are collinear.
    """
    torques = np.zeros((6, 2))
    jac = np.asarray(kinematics.foot_jacobian(joints, leg_lengths(r)))
    for group in TRIPODS.values():
        loads = tripod_loads(r, joints, group)
        if loads is None:
            continue
        for leg, force in zip(group, loads):
            torques[leg] = np.abs(jac[leg].T @ np.array([0.0, force]))
    return torques


def postures(r) -> dict:
    """``{name: (6, 2) joints or None}`` of the legged, low-stance and wheeled postures."""
    return {"legged": stance_joints(r, r.posture.legged_com_height_m),
            "low stance": stance_joints(r, wheeled_com_height(r)),
            "wheeled": wheeled_joints(r)}


def _range_refusal(r, name, joints, legs):
    limits = (("hip", r.joints.hip_range_rad, "hip_range_rad"), ("knee", r.joints.knee_range_rad, "knee_range_rad"))
    for col, (joint, limit, key) in enumerate(limits):
        for i in legs:
            if abs(joints[i, col]) > limit:
                return (("joints", key), f"the {name} posture puts {LEG_NAMES[i]}'s {joint} at "
                        f"{np.degrees(joints[i, col]):.1f} deg, past the joint's +-{np.degrees(limit):.1f} deg")
    return None


def first_refusal(r):
    """The first reason the gaits cannot use a robot, checked in a fixed order (the hip layout, the knee
    wheels, the standing heights, the postures' reach and joint ranges, the tripods' support margins, the
    motors' torques).

    Args:
      r: the robot file (``robot_file.RobotFile``).

    Returns:
      ``(key path, message)``: the tuple of robot-file keys to blame (``("motors", "hip_torque_nm")``) and one
      line saying why; None if the robot is usable.
    """
    hips = r.hips.xy_in_c_m.as_array()
    layout = ("hips", "xy_in_c_m")
    for legs, sign, what in ((FRONT, 1, "ahead of"), (REAR, -1, "behind")):
        for i in legs:
            if sign * hips[i, 0] <= 0:
                return (layout + (LEG_NAMES[i],), f"must be {what} C's origin (x {'>' if sign > 0 else '<'} 0): the "
                        "gaits place front feet ahead of their hips and rear feet behind")
    for legs, sign, what in ((LEFT, 1, "left"), (RIGHT, -1, "right")):
        for i in legs:
            if sign * hips[i, 1] <= 0:
                return (layout + (LEG_NAMES[i],), f"must be on the {what} (y {'>' if sign > 0 else '<'} 0): the "
                        "terrain groups and the roll reference need LF, LR left and RF, RR right")
    for a, b in ((0, 2), (3, 5)):
        if not (hips[a, 0] == hips[b, 0] and hips[a, 1] == -hips[b, 1]):
            return (layout + (LEG_NAMES[b],), f"must mirror {LEG_NAMES[a]} across C's x axis ([{hips[a, 0]:g}, "
                    f"{-hips[a, 1]:g}]): the switching sequence moves the pair together and the roll reference "
                    "reads their half-width")
    missing = [n for n in SIDE_WHEEL_LEGS if n not in r.legs.knee_wheels]
    if missing:
        return (("legs", "knee_wheels"), f"must include {', '.join(SIDE_WHEEL_LEGS)} (the wheeled mode rolls on "
                f"those four and the active wheel); missing {', '.join(missing)}")
    z_wheel = wheeled_com_height(r)
    if z_wheel <= 0:
        return (("active_wheel", "z_in_c_m"), f"puts the torso CoM {z_wheel:.3f} m up when the active wheel touches "
                "the ground; it must be above the ground")
    if r.posture.legged_com_height_m <= z_wheel:
        return (("posture", "legged_com_height_m"), f"must be above {z_wheel:.3f} m, where the active wheel touches "
                "flat ground (the legged stance carries it clear)")
    for name, joints in postures(r).items():
        key = ("posture", "wheeled_knee_fold_rad" if name == "wheeled" else "legged_com_height_m")
        if joints is None:
            what = "a knee wheel" if name == "wheeled" else "a foot"
            return (key, f"the {name} posture puts {what} out of the leg's reach (l0 + thigh + shank "
                    f"= {sum(leg_lengths(r)):.3f} m)")
        legs = [i for i in range(6) if name != "wheeled" or LEG_NAMES[i] in r.legs.knee_wheels]
        refusal = _range_refusal(r, name, joints, legs)
        if refusal is not None:
            return refusal
    legged = postures(r)["legged"]
    for label, group in TRIPODS.items():
        margin = support_margin_m(r, legged, group)
        if margin < MIN_TRIPOD_MARGIN_M:
            names = ", ".join(LEG_NAMES[i] for i in group)
            return (layout, f"tripod {label} ({names}) must surround the robot's CoM by {MIN_TRIPOD_MARGIN_M:g} m "
                    f"in the legged stance (the gaits stand on three legs at a time); its margin is {margin:.3f} m")
    torques = tripod_torques(r, legged)
    for col, (joint, limit, key) in enumerate((("hip", r.motors.hip_torque_nm, "hip_torque_nm"),
                                               ("knee", r.motors.knee_torque_nm, "knee_torque_nm"))):
        worst = int(np.argmax(torques[:, col]))
        if torques[worst, col] > limit:
            return (("motors", key), f"{limit:g} N m cannot hold the tripod stance: {LEG_NAMES[worst]}'s {joint} "
                    f"needs {torques[worst, col]:.1f} N m")
    return None


def design_report(r) -> dict:
    """The numbers ``tecvp robot`` prints, as JSON-ready values (SI units; per-leg lists in ``LEG_NAMES`` order).

    Args:
      r: a robot file that ``first_refusal`` accepts (every posture reachable).

    Returns:
      ``{name, total_mass_kg, weight_n, legged_com_height_m, wheeled_com_height_m, com_in_c_legged_m,
      postures: {posture: {joints_rad, hip_margin_rad, knee_margin_rad, reach_fraction or legs}}, tripod:
      {A|B: {legs, foot_loads_n, support_margin_m}}, tripod_torque_nm: {hip, knee}, torque_limit_nm: {hip,
      knee, wheel}}``.
    """
    legged = postures(r)
    report = {"name": r.name, "total_mass_kg": total_mass_kg(r), "weight_n": total_mass_kg(r) * GRAVITY,
              "legged_com_height_m": r.posture.legged_com_height_m, "wheeled_com_height_m": wheeled_com_height(r),
              "com_in_c_legged_m": com_in_c(r, legged["legged"]).tolist(), "postures": {}}
    feet = {"legged": stance_feet(r, r.posture.legged_com_height_m), "low stance": stance_feet(r, wheeled_com_height(r))}
    for name, joints in legged.items():
        entry = {"joints_rad": joints.tolist(),
                 "hip_margin_rad": (r.joints.hip_range_rad - np.abs(joints[:, 0])).tolist(),
                 "knee_margin_rad": (r.joints.knee_range_rad - np.abs(joints[:, 1])).tolist()}
        if name in feet:
            entry["reach_fraction"] = reach_fraction(r, feet[name]).tolist()
        else:
            entry["legs"] = [n for n in LEG_NAMES if n in r.legs.knee_wheels]
        report["postures"][name] = entry
    torques = tripod_torques(r, legged["legged"])
    report["tripod"] = {label: {"legs": [LEG_NAMES[i] for i in group],
                                "foot_loads_n": tripod_loads(r, legged["legged"], group).tolist(),
                                "support_margin_m": support_margin_m(r, legged["legged"], group)}
                        for label, group in TRIPODS.items()}
    report["tripod_torque_nm"] = {"hip": torques[:, 0].tolist(), "knee": torques[:, 1].tolist()}
    report["torque_limit_nm"] = {"hip": r.motors.hip_torque_nm, "knee": r.motors.knee_torque_nm,
                                 "wheel": r.motors.wheel_torque_nm}
    return report


def report_lines(report: dict) -> list[str]:
    """``design_report`` as the lines ``tecvp robot`` prints.

    Args:
      report: a ``design_report`` result.

    Returns:
      The lines, without line endings (margins in degrees, per leg in ``LEG_NAMES`` order).
    """
    def per_leg(values, fmt):
        return "  ".join(f"{n} {fmt.format(v)}" for n, v in zip(LEG_NAMES, values))

    lines = [f"robot {report['name']}: total mass {report['total_mass_kg']:.3f} kg (weight {report['weight_n']:.1f} N)",
             f"standing heights (torso CoM above flat ground): legged {report['legged_com_height_m']:.3f} m, "
             f"wheeled {report['wheeled_com_height_m']:.3f} m (the active wheel touches)",
             "whole-robot CoM in C, legged stance [m]: " + " ".join(f"{v:+.4f}" for v in report["com_in_c_legged_m"])]
    for name, entry in report["postures"].items():
        legs = entry.get("legs", LEG_NAMES)
        keep = [LEG_NAMES.index(n) for n in legs]
        lines.append(f"{name} posture" + (f" ({', '.join(legs)})" if "legs" in entry else "") + ":")
        if "reach_fraction" in entry:
            lines.append("  reach (hip joint to foot / (thigh + shank)): " + per_leg(entry["reach_fraction"], "{:.3f}"))
        hip = [np.degrees(entry["hip_margin_rad"][i]) for i in keep]
        knee = [np.degrees(entry["knee_margin_rad"][i]) for i in keep]
        lines.append("  margin to the hip limit [deg]:  " + "  ".join(f"{LEG_NAMES[i]} {v:.1f}" for i, v in zip(keep, hip)))
        lines.append("  margin to the knee limit [deg]: " + "  ".join(f"{LEG_NAMES[i]} {v:.1f}" for i, v in zip(keep, knee)))
    for label, entry in report["tripod"].items():
        lines.append(f"tripod {label} ({', '.join(entry['legs'])}): foot loads "
                     + " ".join(f"{v:.1f}" for v in entry["foot_loads_n"])
                     + f" N, CoM {entry['support_margin_m']:.3f} m inside its support triangle")
    limits = report["torque_limit_nm"]
    for joint in ("hip", "knee"):
        torques = report["tripod_torque_nm"][joint]
        lines.append(f"tripod stance {joint} torque [N m] (limit {limits[joint]:g}, worst "
                     f"{100 * max(torques) / limits[joint]:.0f}%): " + per_leg(torques, "{:.1f}"))
    lines.append(f"active wheel torque limit: {limits['wheel']:g} N m")
    return lines
