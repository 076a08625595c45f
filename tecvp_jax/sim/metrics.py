"""Per-rollout metrics, accumulated step by step inside the scan carry (constant memory in the horizon).

Conventions:
- tracking errors compare the measured torso pose with the planner's reference at the same step;
- contact forces are the normal forces of the touch sensors (on flat ground, the vertical force);
- the active wheel is judged on the steps where the plan has it on the ground (some leg in one-joint
  support) and at least ``CONTACT_GRACE_S`` after t = 0, and a passive wheel when its leg is in one-joint
  support;
- a rollout is at a joint limit on a step where some leg joint is within ``JOINT_LIMIT_MARGIN_RAD`` of the end
  of its range, and saturates its torques on a step where some actuator command exceeds its limit (the
  actuators clamp it);
- the rollout's ``status`` is decided here, inside the compiled program, worst first: ``nonfinite`` (the
  state went NaN/inf), ``fell``, ``joint_limit`` (at least ``JOINT_LIMIT_MIN_STEPS`` standing steps at a
  limit), ``torque_saturated`` (at least ``TORQUE_SATURATED_MIN_FRACTION`` of the standing steps), ``ok``
  (codes in ``STATUSES``);
- a rollout "fell" when the torso CoM dropped below ``FALL_HEIGHT_M``, its height left the reference by more
  than ``FALL_HEIGHT_ERROR_M`` (the legs gave way or threw it up), |roll| or |pitch| passed ``FALL_TILT_RAD``,
  or the state went non-finite (latched); both heights are the paper robot's (its torso stands 0.39 m up on
  its wheels, 0.55 m on its legs), another robot's are these times ``Robot.height_scale`` (its own standing
  height over the paper robot's);
- every criterion is accumulated only over the steps before the fall, so a fallen or diverged rollout still
  has finite errors (those of the time it stood) and ``survival_fraction`` (standing steps / all steps)
  says how long that was: the objective's fall penalty grows as the fall comes earlier, which gives
  tuners a gradient out of regions where every gain set falls.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from tecvp_jax.control import controllers as ctl
from tecvp_jax.model.robot import Robot, resolve

STATUSES = ("ok", "torque_saturated", "joint_limit", "fell", "nonfinite")  # in order of severity
OK = STATUSES.index("ok")  # the status code of a rollout that did its job (0: the codes order by severity)
JOINT_LIMIT_MARGIN_RAD = 0.01
JOINT_LIMIT_MIN_STEPS = 10
TORQUE_SATURATED_MIN_FRACTION = 0.05
CONTACT_GRACE_S = 0.2
FALL_HEIGHT_M = 0.2
FALL_TILT_RAD = 0.6
FALL_HEIGHT_ERROR_M = 0.1
BIG = 1e9


class MetricAccumulator(NamedTuple):
    """The running sums of one rollout, updated by ``update_metrics`` (float32 scalars; ``fell`` and ``nonfinite``
    bool).

    Over the standing steps: ``x_sq_error`` and ``z_sq_error`` sum the squared torso x and z tracking errors
    [m^2]; ``roll_max_abs`` and ``pitch_max_abs`` are the largest |roll| and |pitch| [rad]; ``active_min_force``
    is the active wheel's smallest normal force over the steps it should be down [N] (``BIG`` until one), and
    ``passive_min_force`` / ``passive_max_force`` the knee wheels' over the judged steps [N] (+-``BIG`` until one);
    ``active_contact_steps`` counts the steps the active wheel should be down and touches.
    """
    steps: jnp.ndarray  # all steps
    standing_steps: jnp.ndarray  # steps before the fall (the steps every criterion is accumulated over)
    x_sq_error: jnp.ndarray
    z_sq_error: jnp.ndarray
    roll_max_abs: jnp.ndarray
    pitch_max_abs: jnp.ndarray
    active_steps: jnp.ndarray  # steps on which the active wheel should be down
    active_contact_steps: jnp.ndarray
    active_min_force: jnp.ndarray
    passive_min_force: jnp.ndarray
    passive_max_force: jnp.ndarray
    torque_sq: jnp.ndarray  # sum over steps of the mean squared leg torque [N^2 m^2]
    limit_steps: jnp.ndarray  # standing steps with a leg joint at the end of its range
    saturated_steps: jnp.ndarray  # standing steps with an actuator command beyond its limit
    fell: jnp.ndarray
    nonfinite: jnp.ndarray


def initial_metrics() -> MetricAccumulator:
    """The accumulators before the first step: zero counts and sums, the minima at ``BIG`` and the maximum at
    ``-BIG``, ``fell`` and ``nonfinite`` False.
    """
    z = jnp.zeros((), jnp.float32)
    return MetricAccumulator(
        steps=z, standing_steps=z, x_sq_error=z, z_sq_error=z, roll_max_abs=z, pitch_max_abs=z, active_steps=z,
        active_contact_steps=z, active_min_force=z + BIG, passive_min_force=z + BIG, passive_max_force=z - BIG,
        torque_sq=z, limit_steps=z, saturated_steps=z, fell=jnp.zeros((), bool), nonfinite=jnp.zeros((), bool))


def mean_in_order(values):
    """The mean of a short vector as additions from its first element to its last.

    The same bits at every batch size: XLA:CPU vectorises a ``jnp.mean`` over a vmapped batch by the batch's
    size, so a batch split in halves (``backend_mujoco.overlap_on``) rounded it differently.

    Args:
      values: (n,) with n >= 1.

    Returns:
      () their mean.
    """
    total = values[0]
    for k in range(1, values.shape[0]):
        total = total + values[k]
    return total / values.shape[0]


def update_metrics(acc: MetricAccumulator, time, obs: ctl.Observation, ref: ctl.Reference, forces, ctrl, qpos, qvel,
                   robot: Robot | None = None):
    """The accumulators after one step of ``robot``.

    Args:
      acc: the accumulators before the step.
      time: the step's start [s].
      obs: the true ``controllers.Observation`` at the step's start.
      ref: the ``controllers.Reference`` of the step.
      forces: the ``rollout.ContactForces`` after the step [N].
      ctrl: (13,) the torques sent to the motors [N m] (before the actuators clamp them).
      qpos: (nq,) generalised coordinates after the step (non-finite: ``nonfinite`` and ``fell``).
      qvel: (nv,) generalised velocities after the step.
      robot: the robot (default: the paper's): its joint ranges, torque limits and fall heights.

    Returns:
      The new ``MetricAccumulator``.
    """
    robot = resolve(robot)
    pose = ctl.torso_pose(obs.torso)
    error = ref.torso_pose - pose
    wheel_legs = ref.leg_mode == ctl.WHEEL
    active_expected = jnp.any(wheel_legs) & (time >= CONTACT_GRACE_S)
    judged = wheel_legs & (time >= CONTACT_GRACE_S)
    finite = jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel))
    tilted = jnp.any(jnp.abs(obs.torso.roll_pitch) > FALL_TILT_RAD)
    lost_height = jnp.abs(error[1]) > FALL_HEIGHT_ERROR_M * robot.height_scale
    fell_now = (obs.torso.com_position[2] < FALL_HEIGHT_M * robot.height_scale) | lost_height | tilted | ~finite
    use = ~acc.fell & ~fell_now  # this step counts: the robot still stands and the state is finite
    active_now = use & active_expected
    judged = judged & use

    def add(total, value):
        return total + jnp.where(use, value, 0.0)

    at_limit = jnp.any(jnp.abs(obs.joint_angles) >= jnp.asarray(robot.leg_joint_range_rad, qpos.dtype)
                       - JOINT_LIMIT_MARGIN_RAD)
    saturated = jnp.any(jnp.abs(ctrl) > jnp.asarray(robot.torque_limits_nm, ctrl.dtype))

    return MetricAccumulator(
        steps=acc.steps + 1,
        standing_steps=acc.standing_steps + use,
        x_sq_error=add(acc.x_sq_error, error[0] ** 2),
        z_sq_error=add(acc.z_sq_error, error[1] ** 2),
        roll_max_abs=jnp.where(use, jnp.maximum(acc.roll_max_abs, jnp.abs(pose[2])), acc.roll_max_abs),
        pitch_max_abs=jnp.where(use, jnp.maximum(acc.pitch_max_abs, jnp.abs(pose[3])), acc.pitch_max_abs),
        active_steps=acc.active_steps + active_now,
        active_contact_steps=acc.active_contact_steps + (active_now & (forces.active_wheel > 0)),
        active_min_force=jnp.where(active_now, jnp.minimum(acc.active_min_force, forces.active_wheel),
                                   acc.active_min_force),
        passive_min_force=jnp.minimum(acc.passive_min_force, jnp.min(jnp.where(judged, forces.knee_wheel, BIG))),
        passive_max_force=jnp.maximum(acc.passive_max_force, jnp.max(jnp.where(judged, forces.knee_wheel, -BIG))),
        torque_sq=add(acc.torque_sq, mean_in_order(ctrl[:12] ** 2)),
        limit_steps=add(acc.limit_steps, at_limit.astype(jnp.float32)),
        saturated_steps=add(acc.saturated_steps, saturated.astype(jnp.float32)),
        fell=acc.fell | fell_now,
        nonfinite=acc.nonfinite | ~finite,
    )


def finalize_metrics(acc: MetricAccumulator, final_obs: ctl.Observation, planned_distance, start_x):
    """The metrics of one rollout from its accumulators (jnp scalars).

    Args:
      acc: the accumulators after the last step.
      final_obs: the ``controllers.Observation`` after the last step.
      planned_distance: the plan's torso travel along x [m] (a Python float; 0 or less: ``progress_ratio`` NaN).
      start_x: the torso's planned start x [m].

    Returns:
      name -> value: ``status`` (int32 index into ``STATUSES``), ``fell``, ``nonfinite`` (bool); ``x_rmse_m``,
      ``z_rmse_m`` [m]; ``roll_max_abs_rad``, ``pitch_max_abs_rad`` [rad]; ``progress_ratio`` (x travelled /
      ``planned_distance``); ``active_wheel_min_fz_n`` [N], ``active_wheel_contact_fraction``;
      ``passive_wheel_fz_min_n``, ``passive_wheel_fz_max_n`` [N]; ``torque_rms_nm`` [N m] (the leg torques);
      ``survival_fraction`` (standing steps / all steps); ``joint_limit_steps``; ``torque_saturated_fraction``
      (of the standing steps). NaN marks a criterion that did not apply (no wheeled steps, no knee wheel judged).
    """
    n = jnp.maximum(acc.standing_steps, 1.0)
    has_active = acc.active_steps > 0
    has_passive = acc.passive_max_force > -BIG / 2
    travelled = final_obs.torso.com_position[0] - start_x
    status = jnp.select(
        [acc.nonfinite, acc.fell, acc.limit_steps >= JOINT_LIMIT_MIN_STEPS,
         acc.saturated_steps >= TORQUE_SATURATED_MIN_FRACTION * n],
        [STATUSES.index("nonfinite"), STATUSES.index("fell"), STATUSES.index("joint_limit"),
         STATUSES.index("torque_saturated")], STATUSES.index("ok")).astype(jnp.int32)
    return {
        "status": status,
        "fell": acc.fell,
        "nonfinite": acc.nonfinite,
        "x_rmse_m": jnp.sqrt(acc.x_sq_error / n),
        "z_rmse_m": jnp.sqrt(acc.z_sq_error / n),
        "roll_max_abs_rad": acc.roll_max_abs,
        "pitch_max_abs_rad": acc.pitch_max_abs,
        "progress_ratio": travelled / planned_distance if planned_distance > 0 else jnp.nan * travelled,
        "active_wheel_min_fz_n": jnp.where(has_active, acc.active_min_force, jnp.nan),
        "active_wheel_contact_fraction": jnp.where(has_active, acc.active_contact_steps / jnp.maximum(acc.active_steps, 1), jnp.nan),
        "passive_wheel_fz_min_n": jnp.where(has_passive, acc.passive_min_force, jnp.nan),
        "passive_wheel_fz_max_n": jnp.where(has_passive, acc.passive_max_force, jnp.nan),
        "torque_rms_nm": jnp.sqrt(acc.torque_sq / n),
        "survival_fraction": acc.standing_steps / jnp.maximum(acc.steps, 1.0),
        "joint_limit_steps": acc.limit_steps,
        "torque_saturated_fraction": acc.saturated_steps / n,
    }
