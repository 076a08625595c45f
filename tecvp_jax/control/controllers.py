"""TeCVP (Section 3, eq. 5-22) and the VMC baseline (Section 4, eq. 23-25) as pure functions.

Every function maps (measured state, reference, gains) to joint torques [N m], with no hidden state and no
Python control flow on traced values; a controller's memory (the integral of the velocity error) is passed
in and returned. Frames: W world, C torso (x forward, y left, z up), H leg frame (axes of C, origin above the
hip). A "force" F in H is the force the leg exerts on the ground at its contact point, so the ground pushes
the robot with -F and the joint torques are tau = J^T F (eq. 11, 14, 22).

Sign conventions of eq. 8-9 are loose in the paper; ours, derived from eq. 4 with a fixed contact point:
  V_fd = -R^T (v + w x r_cf)    (the hip moves with the torso, so the foot moves the other way relative to it)
  dV   = V_fd - V_f             (F along dV pushes the foot where the plan wants it)
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg

from tecvp_jax.control.gains import ControlParams, StanceGains, SwingGains, VmcGains, WheeledGains
from tecvp_jax.model import kinematics
from tecvp_jax.model.robot import Robot, resolve


class TorsoState(NamedTuple):
    """Measured torso state (world frame W, SI)."""

    com_position: jnp.ndarray  # (3,) torso CoM [m]
    rotation: jnp.ndarray  # (3, 3) R_WC
    roll_pitch: jnp.ndarray  # (2,) [rad]
    linear_velocity: jnp.ndarray  # (3,) CoM velocity [m/s]
    angular_velocity: jnp.ndarray  # (3,) [rad/s]


def torso_pose(torso: TorsoState):
    """P = [x, z, roll, pitch] (eq. 5).

    Args:
      torso: the measured ``TorsoState``.

    Returns:
      (4,): the CoM's x and z [m], roll and pitch [rad].
    """
    return jnp.stack([torso.com_position[0], torso.com_position[2], torso.roll_pitch[0], torso.roll_pitch[1]])


def torso_pose_rate(torso: TorsoState):
    """dP/dt = [v_x, v_z, w_x, w_y] (small-angle Euler rates).

    Args:
      torso: the measured ``TorsoState``.

    Returns:
      (4,): the CoM's x and z velocities [m/s], the angular velocity's x and y components in W [rad/s].
    """
    return jnp.stack(
        [torso.linear_velocity[0], torso.linear_velocity[2], torso.angular_velocity[0], torso.angular_velocity[1]]
    )


def torso_pose_error(reference_pose, torso: TorsoState):
    """dP = P_d - P (eq. 6).

    Args:
      reference_pose: (4,) P_d = [x, z] [m], [roll, pitch] [rad].
      torso: the measured ``TorsoState``.

    Returns:
      (4,) dP, in the units of P.
    """
    return reference_pose - torso_pose(torso)


def desired_torso_twist(pose_error, K):
    """V = K (.) dP (eq. 7).

    Args:
      pose_error: (4,) dP = [x, z] [m], [roll, pitch] [rad].
      K: (4,) sliding-surface coefficients [1/s].

    Returns:
      (linear velocity [v_x, 0, v_z] (3,) [m/s], angular velocity [w_x, w_y, 0] (3,) [rad/s]), in W.
    """
    twist = K * pose_error
    zero = jnp.zeros_like(twist[0])
    return jnp.stack([twist[0], zero, twist[1]]), jnp.stack([twist[2], twist[3], zero])


def contact_point_from_com(torso: TorsoState, hip_in_com, point_in_h):
    """World vector from the torso CoM to a leg point given in H (P_cf in eq. 8).

    Args:
      torso: the measured ``TorsoState`` (its rotation R_WC).
      hip_in_com: (3,) the leg's hip (frame H origin) from the torso CoM, in C [m] (``Robot.hip_in_com_m``).
      point_in_h: (2,) the point [x, z] in H [m].

    Returns:
      (3,) the vector in W [m].
    """
    point_c = hip_in_com + jnp.stack([point_in_h[0], jnp.zeros_like(point_in_h[0]), point_in_h[1]])
    return torso.rotation @ point_c


def desired_foot_velocity(linear_velocity, angular_velocity, rotation, point_from_com):
    """Velocity in H of a contact point fixed in the world while the torso moves with (v, w).

    Eq. 8 (foot, stance) and eq. 18 (knee, wheeled): V_fd = -R^T (v + w x r_cf).

    Args:
      linear_velocity: (3,) v in W [m/s].
      angular_velocity: (3,) w in W [rad/s].
      rotation: (3, 3) R_WC.
      point_from_com: (3,) r_cf in W [m] (``contact_point_from_com``).

    Returns:
      (2,) [x, z] in H [m/s].
    """
    velocity_w = linear_velocity + jnp.cross(angular_velocity, point_from_com)
    velocity_h = -rotation.T @ velocity_w
    return jnp.stack([velocity_h[0], velocity_h[2]])


def impedance_force(velocity_error, velocity_error_integral, damping, stiffness):
    """F = Kd (.) dV + Kk (.) integral(dV) (eq. 10, 20), elementwise.

    Args:
      velocity_error: dV [m/s].
      velocity_error_integral: integral(dV) [m].
      damping: Kd [N s/m].
      stiffness: Kk [N/m].

    Returns:
      F [N], the broadcast shape of the arguments ((2,) in stance, () for the wheeled vertical component).
    """
    return damping * velocity_error + stiffness * velocity_error_integral


def joint_torques(jacobian, force):
    """tau = J^T F (eq. 11, 14, 22).

    Args:
      jacobian: (2, 2) J of the contact point w.r.t. [hip, knee] [m/rad].
      force: (2,) F [x, z] in H [N].

    Returns:
      (2,) [hip, knee] torques [N m].
    """
    return jacobian.T @ force


def _leg_lengths(lengths_m):
    """(l0, l1, l2) [m]: ``lengths_m``, or the paper robot's for None."""
    return resolve(None).lengths_m if lengths_m is None else lengths_m


def stance_torques(joint_angles, joint_rates, velocity_error_integral, torso, reference_pose, hip_in_com,
                   gains: StanceGains, dt, pose_error_mask=1.0, lengths_m=None):
    """TeCVP stance leg (eq. 5-11).

    Args:
      joint_angles: (2,) [hip, knee] [rad].
      joint_rates: (2,) [rad/s].
      velocity_error_integral: (2,) integral of dV before the step [m].
      torso: the measured ``TorsoState``.
      reference_pose: (4,) P_d = [x, z] [m], [roll, pitch] [rad].
      hip_in_com: (3,) the hip from the torso CoM, in C [m].
      gains: ``StanceGains``.
      dt: the integrator's step [s].
      pose_error_mask: (4,) or a scalar: zeroes pose-error components that this phase does not regulate (for
        example z while the active wheel carries the torso during switching); 1.0 regulates all four as in the
        paper.
      lengths_m: the leg's (l0, l1, l2) [m] (``Robot.lengths_m``; None: the paper robot's).

    Returns:
      (torques (2,) [N m], the new integral of dV (2,) [m]).
    """
    lengths_m = _leg_lengths(lengths_m)
    error = torso_pose_error(reference_pose, torso) * pose_error_mask  # eq. 6
    v, w = desired_torso_twist(error, gains.K)  # eq. 7
    foot = kinematics.foot_position(joint_angles, lengths_m)
    jac = kinematics.foot_jacobian(joint_angles, lengths_m)
    target = desired_foot_velocity(v, w, torso.rotation, contact_point_from_com(torso, hip_in_com, foot))  # eq. 8
    velocity_error = target - jac @ joint_rates  # eq. 9
    integral = velocity_error_integral + velocity_error * dt
    force = impedance_force(velocity_error, integral, gains.Kd, gains.Kk)  # eq. 10
    return joint_torques(jac, force), integral  # eq. 11


def swing_torques(joint_angles, joint_rates, foot_reference, foot_reference_velocity, gains: SwingGains,
                  lengths_m=None):
    """Swing leg as a virtual spring-damper on the foot (eq. 12-14).

    Args:
      joint_angles: (2,) [hip, knee] [rad].
      joint_rates: (2,) [rad/s].
      foot_reference: (2,) the foot's reference [x, z] in H [m].
      foot_reference_velocity: (2,) its velocity [m/s].
      gains: ``SwingGains``.
      lengths_m: the leg's (l0, l1, l2) [m] (None: the paper robot's).

    Returns:
      (2,) torques [N m].
    """
    lengths_m = _leg_lengths(lengths_m)
    jac = kinematics.foot_jacobian(joint_angles, lengths_m)
    position_error = foot_reference - kinematics.foot_position(joint_angles, lengths_m)  # eq. 12
    velocity_error = foot_reference_velocity - jac @ joint_rates  # d/dt of eq. 12
    force = gains.Kkf * position_error + gains.Kdf * velocity_error  # eq. 13
    return joint_torques(jac, force)  # eq. 14


def wheeled_pose_error(reference_pose, torso: TorsoState):
    """dP_s = [z_d - z, pitch_d - pitch] (eq. 15-16).

    Args:
      reference_pose: (4,) the full pose reference [x, z] [m], [roll, pitch] [rad].
      torso: the measured ``TorsoState``.

    Returns:
      (2,) [height error [m], pitch error [rad]].
    """
    return jnp.stack([reference_pose[1] - torso.com_position[2], reference_pose[3] - torso.roll_pitch[1]])


def contact_force_feedforward(desired_contact_force, hip_angle, thigh_m=None):
    """Hip torque that presses the knee wheel on the ground with F_c (eq. 21).

    The paper writes tau_f = F_c cos(alpha) with alpha the thigh's elevation; the lever arm of a vertical
    force at the knee about the hip is l1 cos(alpha) = l1 |sin(q_hip)| with our joint convention, and the
    sign makes the knee push down: tau_f = -l1 sin(q_hip) F_c.

    Args:
      desired_contact_force: F_c [N].
      hip_angle: q_hip [rad].
      thigh_m: l1 [m] (None: the paper robot's).

    Returns:
      tau_f [N m], the broadcast shape of the arguments.
    """
    l1 = resolve(None).lengths_m[1] if thigh_m is None else thigh_m
    return -l1 * jnp.sin(hip_angle) * desired_contact_force


def wheeled_leg_torques(joint_angles, joint_rates, velocity_error_integral, torso, reference_pose, hip_in_com,
                        knee_hold_angle, desired_contact_force, gains: WheeledGains, params: ControlParams, dt,
                        lengths_m=None):
    """One-joint support of a leg on its knee wheel in wheeled motion (eq. 15-22).

    Only the vertical component of the knee velocity is planned and impeded (the wheel rolls freely along x,
    and Table 3 gives Kds, Kks one element each). The knee joint is held at ``knee_hold_angle`` by a PD. The
    integral is bounded to +-``params.wheeled_integral_force_limit_n`` / Kks (anti-windup).

    Extension (``params.wheeled_roll_gain``): eq. 15 regulates z and pitch only, so with every knee wheel pressed
    by the same feedforward force the torso's roll is neutrally stable, and a slope under one side can tip it
    over. A roll rate w_x = k_roll (roll_d - roll) joins the planned twist of eq. 18; ``wheeled_roll_gain = 0``
    is the paper's formulation.

    Args:
      joint_angles: (2,) [hip, knee] [rad].
      joint_rates: (2,) [rad/s].
      velocity_error_integral: () integral of the vertical knee velocity error before the step [m].
      torso: the measured ``TorsoState``.
      reference_pose: (4,) [x, z] [m], [roll, pitch] [rad].
      hip_in_com: (3,) the hip from the torso CoM, in C [m].
      knee_hold_angle: the knee angle held [rad].
      desired_contact_force: F_c of eq. 21 [N].
      gains: ``WheeledGains``.
      params: ``ControlParams``.
      dt: the integrator's step [s].
      lengths_m: the leg's (l0, l1, l2) [m] (None: the paper robot's).

    Returns:
      (torques (2,) [N m], the new integral () [m]).
    """
    lengths_m = _leg_lengths(lengths_m)
    error = wheeled_pose_error(reference_pose, torso)  # eq. 16
    twist = gains.Ks * error  # eq. 17
    zero = jnp.zeros_like(twist[0])
    roll_rate = params.wheeled_roll_gain * (reference_pose[2] - torso.roll_pitch[0])  # extension, see docstring
    v = jnp.stack([zero, zero, twist[0]])
    w = jnp.stack([roll_rate, twist[1], zero])
    knee = kinematics.knee_position(joint_angles[0], lengths_m)
    jac = kinematics.knee_jacobian(joint_angles, lengths_m)
    target = desired_foot_velocity(v, w, torso.rotation, contact_point_from_com(torso, hip_in_com, knee))  # eq. 18
    velocity_error = target[1] - (jac @ joint_rates)[1]  # eq. 19, vertical component
    limit = params.wheeled_integral_force_limit_n / gains.Kks[0]
    integral = jnp.clip(velocity_error_integral + velocity_error * dt, -limit, limit)
    force_z = impedance_force(velocity_error, integral, gains.Kds[0], gains.Kks[0])  # eq. 20
    tau = joint_torques(jac, jnp.stack([zero, force_z]))  # eq. 22, J^T F_s
    feedforward = contact_force_feedforward(desired_contact_force, joint_angles[0], lengths_m[1])  # eq. 21
    knee_hold = knee_hold_torque(knee_hold_angle, joint_angles[1], joint_rates[1], params)
    return tau + jnp.stack([feedforward, knee_hold]), integral


def knee_hold_torque(knee_hold_angle, knee_angle, knee_rate, params: ControlParams):
    """PD that keeps the shank folded while the leg stands on its knee wheel.

    Args:
      knee_hold_angle: the knee angle held [rad].
      knee_angle: the knee angle [rad].
      knee_rate: the knee rate [rad/s].
      params: ``ControlParams`` (``knee_hold_stiffness`` [N m/rad], ``knee_hold_damping`` [N m s/rad]).

    Returns:
      The knee torque [N m], the broadcast shape of the angles.
    """
    return params.knee_hold_stiffness * (knee_hold_angle - knee_angle) - params.knee_hold_damping * knee_rate


# ----------------------------------------------------------------------------------------------- VMC


def vmc_torso_wrench(pose_error, pose_error_rate, gains: VmcGains, weight_n):
    """F_vmc = Kvmck (.) dP + Kvmcd (.) d(dP)/dt (eq. 23), plus the robot's weight on the z force.

    Eq. 23 has no weight term; without it the torso would sag by m g / Kvmck_z (5.7 cm with Table 4), so we
    feed the weight forward as VMC implementations do.

    Args:
      pose_error: (4,) dP = [x, z] [m], [roll, pitch] [rad].
      pose_error_rate: (4,) its rate [m/s, rad/s].
      gains: ``VmcGains``.
      weight_n: the robot's weight m g [N].

    Returns:
      (4,) [F_x, F_z] [N], [M_x, M_y] [N m], in W.
    """
    wrench = gains.Kvmck * pose_error + gains.Kvmcd * pose_error_rate
    return wrench + jnp.array([0.0, 1.0, 0.0, 0.0]) * weight_n


def force_distribution_matrix(points_from_com):
    """T of eq. 24 for planar contact forces: rows [F_x, F_z, M_x, M_y, M_z], columns (f_x, f_z) per leg.

    With f = (f_x, 0, f_z): r x f = (r_y f_z, r_z f_x - r_x f_z, -r_y f_x).

    Args:
      points_from_com: (n, 3) world vectors from the CoM to the contact points [m].

    Returns:
      (5, 2 n), columns ordered (leg 0 f_x, leg 0 f_z, leg 1 f_x, ...).
    """
    rx, ry, rz = points_from_com[:, 0], points_from_com[:, 1], points_from_com[:, 2]
    one, zero = jnp.ones_like(rx), jnp.zeros_like(rx)
    rows_fx = jnp.stack([one, zero, zero, rz, -ry])  # (5, n) contributions of f_x
    rows_fz = jnp.stack([zero, one, ry, -rx, zero])  # (5, n) contributions of f_z
    return jnp.stack([rows_fx, rows_fz], axis=-1).reshape(5, -1)  # columns ordered (leg0 fx, leg0 fz, ...)


def distribute_forces(distribution_matrix, wrench, column_mask):
    """Minimum-norm contact forces with T f = wrench over the supporting columns (eq. 25).

    Solved as f = W T^T (T W T^T)^-1 wrench (W = diag(column_mask)), the inverse through an LU factorisation
    (jax.scipy.linalg.lu_factor / lu_solve) of T W T^T + 1e-9 I. For a tripod stance W T^T has 6 columns: the
    paper's 6x6 force distribution with the yaw moment and the minimum-norm condition closing the system.

    Args:
      distribution_matrix: (5, 2 n) T (``force_distribution_matrix``).
      wrench: (5,) [F_x, F_z] [N], [M_x, M_y, M_z] [N m], in W.
      column_mask: (2 n,) 1.0 for the force components the supporting legs take, 0.0 for the others.

    Returns:
      (2 n,) forces on the robot in W [N], zero in the masked-out columns.
    """
    weighted = distribution_matrix * column_mask[None, :]
    gram = weighted @ distribution_matrix.T + 1e-9 * jnp.eye(5)
    multipliers = jax.scipy.linalg.lu_solve(jax.scipy.linalg.lu_factor(gram), wrench)
    return weighted.T @ multipliers


def vmc_support_torques(joint_angles, torso: TorsoState, reference_pose, reference_velocity, leg_mode,
                        gains: VmcGains, weight_n, robot: Robot | None = None):
    """VMC for all supporting legs at once (eq. 23-25).

    Stance feet take planar forces (f_x, f_z); knee wheels in one-joint support take f_z only; swing legs
    take none. The contact forces on the robot are f; each leg pushes the ground with -f: tau = J^T (-f_H).

    Args:
      joint_angles: (6, 2) [hip, knee] per leg [rad].
      torso: the measured ``TorsoState``.
      reference_pose: (4,) [x, z] [m], [roll, pitch] [rad].
      reference_velocity: (4,) its rate [m/s, rad/s].
      leg_mode: (6,) ``STANCE``, ``SWING`` or ``WHEEL``.
      gains: ``VmcGains``.
      weight_n: the robot's weight [N].
      robot: the robot (default: the paper's).

    Returns:
      (6, 2) torques [N m], zero for swing legs.
    """
    error = torso_pose_error(reference_pose, torso)
    error_rate = reference_velocity - torso_pose_rate(torso)
    wrench4 = vmc_torso_wrench(error, error_rate, gains, weight_n)
    wrench = jnp.concatenate([wrench4, jnp.zeros(1)])  # yaw moment 0
    stance = leg_mode == STANCE
    wheel = leg_mode == WHEEL
    robot = resolve(robot)
    feet = kinematics.foot_position(joint_angles, robot.lengths_m)
    knees = kinematics.knee_position(joint_angles[:, 0], robot.lengths_m)
    points_h = jnp.where(wheel[:, None], knees, feet)
    hip_in_com = jnp.asarray(robot.hip_in_com_m, dtype=points_h.dtype)
    points = jax.vmap(lambda hip, p: contact_point_from_com(torso, hip, p))(hip_in_com, points_h)
    column_mask = jnp.stack([stance, stance | wheel], axis=-1).reshape(-1).astype(points.dtype)
    forces_w = distribute_forces(force_distribution_matrix(points), wrench, column_mask).reshape(6, 2)
    forces_w3 = jnp.stack([forces_w[:, 0], jnp.zeros(6), forces_w[:, 1]], axis=-1)
    forces_h = (torso.rotation.T @ forces_w3.T).T[:, (0, 2)]
    jac = jnp.where(wheel[:, None, None], kinematics.knee_jacobian(joint_angles, robot.lengths_m),
                    kinematics.foot_jacobian(joint_angles, robot.lengths_m))
    return jax.vmap(joint_torques)(jac, -forces_h)


# ----------------------------------------------------------------------------- whole-robot control step

STANCE, SWING, WHEEL = 0, 1, 2


class Observation(NamedTuple):
    """What the controller measures each step (SI)."""

    torso: TorsoState
    joint_angles: jnp.ndarray  # (6, 2) [hip, knee]
    joint_rates: jnp.ndarray  # (6, 2)
    active_wheel_rate: jnp.ndarray  # () [rad/s]


class Reference(NamedTuple):
    """What the planner asks for at one control step (SI; see ``planners``)."""

    torso_pose: jnp.ndarray  # (4,) [x, z, roll, pitch]
    torso_velocity: jnp.ndarray  # (4,)
    leg_mode: jnp.ndarray  # (6,) int32: STANCE, SWING or WHEEL
    foot_position: jnp.ndarray  # (6, 2) swing-foot reference in H
    foot_velocity: jnp.ndarray  # (6, 2)
    knee_hold_angle: jnp.ndarray  # (6,) knee angle held in one-joint support
    support_load_n: jnp.ndarray  # (6,) vertical load a leg takes over when it enters stance
    contact_force_n: jnp.ndarray  # (6,) desired knee-wheel contact force F_c of eq. 21 [N]
    stance_pose_mask: jnp.ndarray  # (4,) pose components the stance legs regulate (1 or 0)
    drive_speed: jnp.ndarray  # () desired torso speed along x in wheeled motion [m/s]


class ControllerState(NamedTuple):
    """The controller's memory between steps.

    Attributes:
      velocity_error_integral: (6, 2) per-leg integral of dV [m]; wheeled legs use [:, 1].
      previous_mode: (6,) int32 leg modes of the last step (a leg whose mode changes restarts its integral: at
        ``stance_entry_integral`` in stance, else at 0).
    """
    velocity_error_integral: jnp.ndarray  # (6, 2) per-leg integral of dV [m]; wheeled legs use [:, 1]
    previous_mode: jnp.ndarray  # (6,) int32


def initial_controller_state(torso: TorsoState, reference: Reference, gains_stance_kk):
    """Integral state at t = 0: every stance leg already carries its planned share of the weight.

    Args:
      torso: the measured ``TorsoState`` at t = 0.
      reference: the ``Reference`` at t = 0.
      gains_stance_kk: (2,) the stance stiffness Kk [N/m].

    Returns:
      ``ControllerState``: the stance legs' ``stance_entry_integral``, 0 for the others; ``previous_mode`` the
      reference's leg modes.
    """
    integral = stance_entry_integral(torso, reference.support_load_n, gains_stance_kk)
    integral = jnp.where((reference.leg_mode == STANCE)[:, None], integral, 0.0)
    return ControllerState(velocity_error_integral=integral, previous_mode=reference.leg_mode)


def stance_entry_integral(torso: TorsoState, support_load_n, Kk):
    """Integral of dV that makes the impedance push with the planned load when a leg enters stance.

    At touch-down the velocity error is ~0, so F = Kk (.) integral; starting the integral at F_load / Kk with
    F_load = R^T [0, 0, -load] (the leg pushes down) hands the leg its share at once instead of letting the
    torso drop while the integral builds up.

    Args:
      torso: the measured ``TorsoState`` (its rotation R_WC).
      support_load_n: (6,) each leg's planned vertical load [N].
      Kk: (2,) the stance stiffness [N/m].

    Returns:
      (6, 2) the integral [x, z] in H per leg [m].
    """
    push_w = jnp.stack([jnp.zeros_like(support_load_n), jnp.zeros_like(support_load_n), -support_load_n], -1)
    push_h = push_w @ torso.rotation  # rows: R^T f
    return push_h[:, (0, 2)] / Kk


def drive_torque(observation: Observation, reference: Reference, params: ControlParams, enabled,
                 robot: Robot | None = None):
    """Active-wheel speed loop: omega_ref = (v_ref + k_x (x_ref - x)) / r, torque = k (omega_ref - omega).

    Only while ``enabled`` (the wheel is on the ground); otherwise the wheel runs free (0 N m). Against its own
    inertia alone (the paper robot's I = 0.0125 kg m^2: a suspended wheel, or one slipping on the ground) the
    loop is a discrete one of gain k dt / I, stable at 1 kHz only below 2: ``ControlParams.drive_gain`` = 10
    N m s/rad gives 0.8, stable with or without grip (for another robot ``gains.default_params`` scales k with
    the wheel's rotational inertia). On the ground the robot's mass adds m r^2 = 0.83 kg m^2 to I, which softens
    the speed loop; the position feedback ``drive_position_gain`` (10 1/s) keeps the torso's x tracked. See
    docs/engineering.md ("The wheeled gait and the switching sequence under the realistic mix").

    Args:
      observation: the measured ``Observation`` (torso x [m], active wheel rate omega [rad/s]).
      reference: the ``Reference`` (x_ref = ``torso_pose[0]`` [m], v_ref = ``drive_speed`` [m/s]).
      params: ``ControlParams`` (k = ``drive_gain`` [N m s/rad], k_x = ``drive_position_gain`` [1/s]).
      enabled: bool, whether the wheel is driven.
      robot: the robot (default: the paper's): r = ``Robot.active_wheel_radius_m`` [m].

    Returns:
      () the active wheel's torque [N m], unclipped.
    """
    x_error = reference.torso_pose[0] - observation.torso.com_position[0]
    speed = reference.drive_speed + params.drive_position_gain * x_error
    torque = params.drive_gain * (speed / resolve(robot).active_wheel_radius_m - observation.active_wheel_rate)
    return jnp.where(enabled, torque, 0.0)


def _assemble(leg_torques, wheel_torque):
    return jnp.concatenate([leg_torques.reshape(-1), wheel_torque[None]])


def _swing_legs(observation, reference, swing_gains, robot: Robot):
    """Swing torques (6, 2) for every leg, as if all were in swing (eq. 12-14)."""
    return jax.vmap(functools.partial(swing_torques, lengths_m=robot.lengths_m), in_axes=(0, 0, 0, 0, None))(
        observation.joint_angles, observation.joint_rates, reference.foot_position, reference.foot_velocity,
        swing_gains)


def _common_legs(observation, reference, state, swing_gains, wheeled_gains, params, dt, entry_integral,
                 robot: Robot):
    """TeCVP's swing and wheeled legs and the integral bookkeeping at mode changes."""
    q, qd = observation.joint_angles, observation.joint_rates
    mode = reference.leg_mode
    entered = mode != state.previous_mode
    integral = jnp.where(entered[:, None], jnp.where((mode == STANCE)[:, None], entry_integral, 0.0),
                         state.velocity_error_integral)
    hip_in_com = jnp.asarray(robot.hip_in_com_m, dtype=q.dtype)
    swing = _swing_legs(observation, reference, swing_gains, robot)
    wheel, wheel_integral = jax.vmap(
        functools.partial(wheeled_leg_torques, lengths_m=robot.lengths_m), in_axes=(0, 0, 0, None, None, 0, 0, 0, None, None, None))(
        q, qd, integral[:, 1], observation.torso, reference.torso_pose, hip_in_com, reference.knee_hold_angle,
        reference.contact_force_n, wheeled_gains, params, dt)
    return integral, swing, wheel, wheel_integral


def tecvp_control(observation: Observation, reference: Reference, state: ControllerState, gains, params: ControlParams,
                  dt=None, robot: Robot | None = None):
    """One TeCVP control step for ``robot`` (default: the paper's): stance legs by eq. 5-11, swing legs by eq.
    12-14, legs on their knee wheels by eq. 15-22, the active wheel by ``drive_torque``.

    Args:
      observation: what the controller reads (``Observation``).
      reference: the planner's ``Reference`` of the step.
      state: the ``ControllerState`` before the step.
      gains: ``TecvpGains``.
      params: ``ControlParams``.
      dt: the integrators' step [s] (default: the robot's control period).
      robot: the robot (default: the paper's).

    Returns:
      (actuator torques (13,) [N m]: [hip, knee] of each leg in ``model.robot.LEG_NAMES`` order, then the active
      wheel; the new ``ControllerState``).
    """
    robot = resolve(robot)
    dt = robot.control_dt_s if dt is None else dt
    q, qd = observation.joint_angles, observation.joint_rates
    mode = reference.leg_mode
    entry = stance_entry_integral(observation.torso, reference.support_load_n, gains.stance.Kk)
    integral, swing, wheel, wheel_integral = _common_legs(
        observation, reference, state, gains.swing, gains.wheeled, params, dt, entry, robot)
    hip_in_com = jnp.asarray(robot.hip_in_com_m, dtype=q.dtype)
    stance, stance_integral = jax.vmap(
        functools.partial(stance_torques, lengths_m=robot.lengths_m), in_axes=(0, 0, 0, None, None, 0, None, None, None))(
        q, qd, integral, observation.torso, reference.torso_pose, hip_in_com, gains.stance, dt,
        reference.stance_pose_mask)
    m = mode[:, None]
    torques = jnp.where(m == STANCE, stance, jnp.where(m == WHEEL, wheel, swing))
    new_integral = jnp.where(m == STANCE, stance_integral,
                             jnp.where(m == WHEEL, jnp.stack([jnp.zeros(6), wheel_integral], -1), 0.0))
    wheeled = jnp.any(mode == WHEEL)
    tau_wheel = drive_torque(observation, reference, params, wheeled, robot)
    return _assemble(torques, tau_wheel), ControllerState(new_integral, mode)


def vmc_control(observation: Observation, reference: Reference, state: ControllerState, gains: VmcGains,
                params: ControlParams, weight_n, robot: Robot | None = None):
    """One VMC control step for ``robot`` (default: the paper's): support legs by eq. 23-25, swing legs by
    eq. 12-14 (as the paper's VMC does).

    VMC keeps no memory; ``state`` is passed and returned only to share TeCVP's interface.

    Args:
      observation: what the controller reads (``Observation``).
      reference: the planner's ``Reference`` of the step.
      state: the ``ControllerState`` (unused).
      gains: ``VmcGains``.
      params: ``ControlParams`` (the knee hold and the active wheel's drive).
      weight_n: the robot's weight [N], fed forward (``vmc_torso_wrench``).
      robot: the robot (default: the paper's).

    Returns:
      (actuator torques (13,) [N m], laid out as ``tecvp_control``'s; a ``ControllerState`` of a zero integral
      and the reference's leg modes).
    """
    robot = resolve(robot)
    q = observation.joint_angles
    mode = reference.leg_mode
    swing = _swing_legs(observation, reference, gains.swing, robot)
    support = vmc_support_torques(q, observation.torso, reference.torso_pose, reference.torso_velocity, mode,
                                  gains, weight_n, robot)
    knee_hold = knee_hold_torque(reference.knee_hold_angle, q[:, 1], observation.joint_rates[:, 1], params)
    support = support.at[:, 1].add(jnp.where(mode == WHEEL, knee_hold, 0.0))
    torques = jnp.where((mode == SWING)[:, None], swing, support)
    tau_wheel = drive_torque(observation, reference, params, jnp.any(mode == WHEEL), robot)
    return _assemble(torques, tau_wheel), ControllerState(jnp.zeros((6, 2), q.dtype), mode)
