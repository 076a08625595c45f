"""Controller-only cost: TeCVP's and VMC's tripod stance computations timed on a batch of states.

The paper (Section 5.1) times whole simulations: one 2 s tripod period at 1 kHz took 0.2216 s with TeCVP
and 0.2967 s with VMC (Matlab/Simulink, i7-10510U), a ratio of 0.747 (the paper's "about 33.89% less" is
(0.2967 - 0.2216) / 0.2216; relative to VMC it is 25.3% less). Those times include the plant, the planner
and the swing legs. Here only the stance computation is timed, jitted and vmapped over a batch of random but
plausible stance states of a tripod phase (group B = MR, LF, RF in stance, group A swinging):

(a) TeCVP: ``controllers.stance_torques`` for the 3 stance legs (eq. 5-11), vmapped over the legs;
(b) VMC: ``controllers.vmc_support_torques`` with the tripod's leg modes (eq. 23-25), which distributes the
    torso wrench over the same 3 stance feet.

Both take the same torso states and joint angles; reference and gains are shared across the batch.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from tecvp_jax.control import controllers as ctl
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.control import planners
from tecvp_jax.model import kinematics, robot

STANCE_GROUP = robot.GROUP_B  # in stance during the tripod's first phase
PAPER_RUNTIME_S = {"tecvp": 0.2216, "vmc": 0.2967}  # one 2 s tripod period, Section 5.1


class StanceBatch(NamedTuple):
    """A batch of measured states (leading axis B) and the shared reference of one tripod phase."""

    joint_angles: jnp.ndarray  # (B, 6, 2)
    joint_rates: jnp.ndarray  # (B, 6, 2)
    velocity_error_integral: jnp.ndarray  # (B, 3, 2) of the stance legs
    torso: ctl.TorsoState  # leaves with a leading B axis
    reference: ctl.Reference  # unbatched
    leg_mode: jnp.ndarray  # (6,)
    weight_n: float


def _rotation(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    one, zero = np.ones_like(roll), np.zeros_like(roll)
    rz = np.stack([np.stack([cy, -sy, zero], -1), np.stack([sy, cy, zero], -1), np.stack([zero, zero, one], -1)], -2)
    ry = np.stack([np.stack([cp, zero, sp], -1), np.stack([zero, one, zero], -1), np.stack([-sp, zero, cp], -1)], -2)
    rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cr, -sr], -1), np.stack([zero, sr, cr], -1)], -2)
    return rz @ ry @ rx


def stance_batch(batch: int, seed: int = 0, weight_n: float | None = None) -> StanceBatch:
    """Random but plausible states in the middle of a tripod phase.

    Joint angles: the plan's joints at the phase start plus N(0, 0.03 rad); rates N(0, 0.2 rad/s); torso CoM
    at the reference plus N(0, 5 mm), roll, pitch and yaw N(0, 0.01 rad), velocities N(0, 0.02); the stance
    legs' integrals at their planned load (``stance_entry_integral``) plus N(0, 1e-4 m).

    Args:
      batch: states B.
      seed: the numpy generator's seed (the same seed gives the same batch).
      weight_n: the robot's weight [N] the plan carries (default: the paper robot model's mass times g).

    Returns:
      The ``StanceBatch`` (float32 arrays) at the middle of the tripod plan's first phase.
    """
    if weight_n is None:
        weight_n = robot.model_index(robot.load_mj_model()).total_mass * robot.GRAVITY
    plan = planners.tripod_plan(weight_n, periods=1)
    segment = 1  # first tripod phase: group A swings, group B stands
    t_mid = float(plan.start_time[segment] + 0.5 * plan.duration[segment])
    reference = planners.reference_at(plan, t_mid)
    mode = np.asarray(plan.leg_mode[segment])
    stance = np.asarray(STANCE_GROUP)
    assert np.all(mode[stance] == ctl.STANCE)
    rng = np.random.default_rng(seed)
    q = np.asarray(plan.joints_start[segment], np.float64)[None] + rng.normal(0.0, 0.03, (batch, 6, 2))
    qd = rng.normal(0.0, 0.2, (batch, 6, 2))
    pose = np.asarray(reference.torso_pose, np.float64)
    com = np.array([pose[0], 0.0, pose[1]])[None] + rng.normal(0.0, 0.005, (batch, 3))
    rotation = _rotation(*rng.normal(0.0, 0.01, (3, batch)))
    f32 = lambda a: jnp.asarray(a, jnp.float32)  # noqa: E731
    torso = ctl.TorsoState(f32(com), f32(rotation), kinematics.roll_pitch_from_rotation(f32(rotation)),
                           f32(rng.normal(0.0, 0.02, (batch, 3))), f32(rng.normal(0.0, 0.02, (batch, 3))))
    kk = gains_lib.tuned_gains().stance.Kk
    entry = jax.vmap(ctl.stance_entry_integral, in_axes=(0, None, None))(torso, reference.support_load_n, kk)
    integral = np.asarray(entry)[:, stance] + rng.normal(0.0, 1e-4, (batch, len(stance), 2))
    return StanceBatch(f32(q), f32(qd), f32(integral), torso, reference, jnp.asarray(mode, jnp.int32),
                       float(weight_n))


def tecvp_tripod_stance(joint_angles, joint_rates, velocity_error_integral, torso, reference: ctl.Reference,
                        gains: gains_lib.TecvpGains):
    """TeCVP stance step of a tripod: ``stance_torques`` for the 3 stance legs (``STANCE_GROUP``), vmapped.

    Args:
      joint_angles: (6, 2) [hip, knee] [rad].
      joint_rates: (6, 2) [rad/s].
      velocity_error_integral: (3, 2) integrals of dV [m] of the stance legs.
      torso: the measured torso (unbatched).
      reference: the planner's reference.
      gains: the TeCVP gains (``stance`` used).

    Returns:
      (torques (3, 2) [N m], new integrals (3, 2) [m]) of the stance legs.
    """
    legs = np.asarray(STANCE_GROUP)
    hip_in_com = jnp.asarray(robot.paper_robot().hip_in_com_m[legs], joint_angles.dtype)
    return jax.vmap(ctl.stance_torques, in_axes=(0, 0, 0, None, None, 0, None, None, None))(
        joint_angles[legs], joint_rates[legs], velocity_error_integral, torso, reference.torso_pose, hip_in_com,
        gains.stance, robot.paper_robot().control_dt_s, reference.stance_pose_mask)


def vmc_tripod_stance(joint_angles, torso, reference: ctl.Reference, leg_mode, gains: gains_lib.VmcGains,
                      weight_n):
    """VMC stance step of a tripod: ``vmc_support_torques`` with the tripod's leg modes.

    Args:
      joint_angles: (6, 2) [hip, knee] [rad].
      torso: the measured torso (unbatched).
      reference: the planner's reference (``torso_pose``, ``torso_velocity``).
      leg_mode: (6,) int32 leg modes.
      gains: the VMC gains.
      weight_n: the robot's weight [N].

    Returns:
      (6, 2) joint torques [N m]; zero on the swing legs, whose torques come from ``swing_torques`` in both
      controllers.
    """
    return ctl.vmc_support_torques(joint_angles, torso, reference.torso_pose, reference.torso_velocity, leg_mode,
                                   gains, weight_n)


def _best_time(fn, args, repeats):
    jax.block_until_ready(fn(*args))  # compile and warm up (excluded)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - start)
    return best


def controller_eval_rates(batch: int = 4096, repeats: int = 20, seed: int = 0) -> dict:
    """Evaluations per second of the TeCVP and VMC tripod stance steps, jitted and vmapped over ``batch``.

    Each timing is the best of ``repeats`` calls after a warm-up call, with ``block_until_ready``.

    Args:
      batch: states per call (``stance_batch``).
      repeats: timed calls per controller.
      seed: the states' seed.

    Returns:
      ``{batch, repeats, device, tecvp_s_per_call, vmc_s_per_call [s], tecvp_evals_per_s, vmc_evals_per_s,
      time_ratio_tecvp_over_vmc, paper_time_ratio_tecvp_over_vmc, paper_runtime_s_per_gait_period}``.
    """
    states = stance_batch(batch, seed)
    tecvp_gains, vmc_gains = gains_lib.tuned_gains(), gains_lib.table4_gains()
    tecvp_fn = jax.jit(jax.vmap(tecvp_tripod_stance, in_axes=(0, 0, 0, 0, None, None)))
    vmc_fn = jax.jit(jax.vmap(vmc_tripod_stance, in_axes=(0, 0, None, None, None, None)))
    tecvp_args = (states.joint_angles, states.joint_rates, states.velocity_error_integral, states.torso,
                  states.reference, tecvp_gains)
    vmc_args = (states.joint_angles, states.torso, states.reference, states.leg_mode, vmc_gains,
                jnp.float32(states.weight_n))
    tecvp_s = _best_time(tecvp_fn, tecvp_args, repeats)
    vmc_s = _best_time(vmc_fn, vmc_args, repeats)
    return {
        "batch": batch,
        "repeats": repeats,
        "device": str(jax.devices()[0]),
        "tecvp_s_per_call": tecvp_s,
        "vmc_s_per_call": vmc_s,
        "tecvp_evals_per_s": batch / tecvp_s,
        "vmc_evals_per_s": batch / vmc_s,
        "time_ratio_tecvp_over_vmc": tecvp_s / vmc_s,
        "paper_time_ratio_tecvp_over_vmc": PAPER_RUNTIME_S["tecvp"] / PAPER_RUNTIME_S["vmc"],
        "paper_runtime_s_per_gait_period": dict(PAPER_RUNTIME_S),
    }


def _main():  # python -m tecvp_jax.perf.controller_cost
    for key, value in controller_eval_rates().items():
        print(f"{key}: {value}")


if __name__ == "__main__":
    _main()
