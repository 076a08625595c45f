"""Leg kinematics in frame H and torso orientation helpers.

A leg is a planar 2-link chain in the x-z plane of H (x forward, z up): the hip joint L1 sits l0 below H,
the thigh (l1) ends at the knee L2, the shank (l2) at the foot F. Joint angles are 0 with the link pointing
straight down; a positive angle swings the link backward (rotation about +y). All lengths in m, angles in rad.

Every function takes the leg's lengths ``lengths_m = (l0, l1, l2)``: a robot's ``Robot.lengths_m`` (the paper
robot's: ``robot.paper_robot().lengths_m``). The module knows no robot.

The leg functions compute with numpy (float64) where their angles are numpy arrays or Python numbers (the
robot file's checks, the planners) and with ``jax.numpy`` where they are JAX arrays or tracers (the control
step), so that checking a robot file runs no JAX operation: each distinct eager one compiles a program (0.4 s
for the paper robot's checks at start-up).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def _namespace(*values):
    """``jax.numpy`` when one of ``values`` is a JAX array or tracer, else ``numpy``."""
    return jnp if any(isinstance(v, jax.Array) for v in values) else np


def _lengths(lengths_m):
    if lengths_m is None:
        raise TypeError("kinematics: lengths_m (l0, l1, l2) is required (a robot's Robot.lengths_m)")
    return tuple(lengths_m)


def knee_position(hip_angle, lengths_m):
    """Knee (passive-wheel centre) position [x, z] in frame H.

    Args:
      hip_angle: hip joint angle [rad], any shape (...).
      lengths_m: the leg's (l0, l1, l2) [m] (``Robot.lengths_m``); None raises ``TypeError``.

    Returns:
      (..., 2) knee position [x, z] in H [m].
    """
    l0, l1, _ = _lengths(lengths_m)
    xp = _namespace(hip_angle)
    return xp.stack([-l1 * xp.sin(hip_angle), -l0 - l1 * xp.cos(hip_angle)], axis=-1)


def foot_position(joint_angles, lengths_m):
    """Foot position P_Hf = [x, z] in frame H from the joint angles (forward kinematics).

    Args:
      joint_angles: (..., 2) joint angles [hip, knee] [rad].
      lengths_m: the leg's (l0, l1, l2) [m] (``Robot.lengths_m``); None raises ``TypeError``.

    Returns:
      (..., 2) foot centre [x, z] in H [m].
    """
    l0, l1, l2 = _lengths(lengths_m)
    xp = _namespace(joint_angles)
    joint_angles = xp.asarray(joint_angles)
    q1, q2 = joint_angles[..., 0], joint_angles[..., 1]
    x = -l1 * xp.sin(q1) - l2 * xp.sin(q1 + q2)
    z = -l0 - l1 * xp.cos(q1) - l2 * xp.cos(q1 + q2)
    return xp.stack([x, z], axis=-1)


def foot_jacobian(joint_angles, lengths_m):
    """Jacobian J = d P_Hf / d q of the foot; J^T maps a foot force to joint torques (eq. 11, 14).

    Args:
      joint_angles: (..., 2) joint angles [hip, knee] [rad].
      lengths_m: the leg's (l0, l1, l2) [m] (``Robot.lengths_m``); None raises ``TypeError``.

    Returns:
      (..., 2, 2) J [m/rad]: rows [x, z] of the foot, columns [hip, knee].
    """
    _, l1, l2 = _lengths(lengths_m)
    xp = _namespace(joint_angles)
    joint_angles = xp.asarray(joint_angles)
    q1, q2 = joint_angles[..., 0], joint_angles[..., 1]
    c1, s1 = xp.cos(q1), xp.sin(q1)
    c12, s12 = xp.cos(q1 + q2), xp.sin(q1 + q2)
    row_x = xp.stack([-l1 * c1 - l2 * c12, -l2 * c12], axis=-1)
    row_z = xp.stack([l1 * s1 + l2 * s12, l2 * s12], axis=-1)
    return xp.stack([row_x, row_z], axis=-2)


def knee_jacobian(joint_angles, lengths_m):
    """Jacobian of the knee position with respect to [hip, knee] (eq. 22).

    Args:
      joint_angles: (..., 2) joint angles [hip, knee] [rad].
      lengths_m: the leg's (l0, l1, l2) [m] (``Robot.lengths_m``); None raises ``TypeError``.

    Returns:
      (..., 2, 2) [m/rad]: rows [x, z] of the knee, columns [hip, knee]; the knee column is zero.
    """
    _, l1, _ = _lengths(lengths_m)
    xp = _namespace(joint_angles)
    q1 = xp.asarray(joint_angles)[..., 0]
    zero = xp.zeros_like(q1)
    row_x = xp.stack([-l1 * xp.cos(q1), zero], axis=-1)
    row_z = xp.stack([l1 * xp.sin(q1), zero], axis=-1)
    return xp.stack([row_x, row_z], axis=-2)


def leg_inverse_kinematics(foot_xz, knee_forward, lengths_m):
    """Joint angles [hip, knee] that put the foot at ``foot_xz`` in H (numpy, used by the planners).

    Args:
      foot_xz: (..., 2) foot centre [x, z] in H [m].
      knee_forward: bool, broadcastable to (...): the branch with the knee ahead of the hip-foot line (front
        legs; positive knee angle) where True, behind it where False.
      lengths_m: the leg's (l0, l1, l2) [m] (``Robot.lengths_m``); None raises ``TypeError``.

    Returns:
      (..., 2) numpy float64 joint angles [hip, knee] [rad], each in (-pi, pi].

    Raises:
      ValueError: a point of ``foot_xz`` is out of the leg's reach (message lists the points).
    """
    l0, l1, l2 = _lengths(lengths_m)
    foot_xz = np.asarray(foot_xz, dtype=float)
    dx, dz = foot_xz[..., 0], foot_xz[..., 1] + l0
    dist2 = dx**2 + dz**2
    cos_knee = (dist2 - l1**2 - l2**2) / (2 * l1 * l2)
    if np.any(np.abs(cos_knee) > 1.0):
        raise ValueError(f"foot position {foot_xz.tolist()} is out of the leg's reach")
    knee_mag = np.arccos(cos_knee)
    knee = np.where(knee_forward, knee_mag, -knee_mag)
    # direction of hip->foot measured like the joint angles (0 = straight down, positive = backward)
    line = np.arctan2(-dx, -dz)
    hip = line - np.arctan2(l2 * np.sin(knee), l1 + l2 * np.cos(knee))
    # the difference of two angles in (-pi, pi] spans (-2 pi, 2 pi): a foot above the hip joint (a folded leg)
    # came out a turn off (-274.5 deg for 85.5 deg); the joint's own angle is the one in (-pi, pi]
    hip = np.where(hip > np.pi, hip - 2 * np.pi, np.where(hip <= -np.pi, hip + 2 * np.pi, hip))
    return np.stack([hip, knee], axis=-1)


def rotation_matrix_from_quat(quat):
    """World-from-body rotation R_WC from a MuJoCo quaternion.

    Args:
      quat: (..., 4) unit quaternion [w, x, y, z] (not normalised here).

    Returns:
      (..., 3, 3) rotation matrix R_WC.
    """
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def roll_pitch_from_rotation(rotation):
    """Roll (about x) and pitch (about y) of the Z-Y-X Euler decomposition of R_WC.

    Args:
      rotation: (..., 3, 3) rotation matrix R_WC.

    Returns:
      (..., 2) [roll, pitch] [rad]; pitch in [-pi/2, pi/2].
    """
    roll = jnp.arctan2(rotation[..., 2, 1], rotation[..., 2, 2])
    pitch = jnp.arcsin(jnp.clip(-rotation[..., 2, 0], -1.0, 1.0))
    return jnp.stack([roll, pitch], axis=-1)
