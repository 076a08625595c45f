"""The peer a user would otherwise write: TeCVP in plain NumPy (float64) driving C MuJoCo in a Python loop.

One environment, one ``mujoco.mj_step`` per 1 ms control step, for the tripod scenario (stance and swing
legs only; a plan with a leg in ``WHEEL`` mode is rejected with a ValueError). Everything here is a line-by-
line port of the JAX code, with the same frames, sign conventions and equation numbers:

- ``observation_from_state``            <- ``rollout.observation_from_state``
- ``foot_position`` / ``foot_jacobian`` <- ``kinematics``
- ``stance_torques`` (eq. 5-11), ``swing_torques`` (eq. 12-14), ``stance_entry_integral``, ``drive_torque``
                                        <- ``controllers``
- ``tecvp_step``                        <- ``controllers.tecvp_control`` restricted to STANCE and SWING legs,
  with the integral bookkeeping at mode changes of ``controllers._common_legs``: a leg whose mode changed
  starts from ``stance_entry_integral`` if it entered stance, from 0 otherwise; swing legs carry 0.

The leg functions take a leading leg axis (``(..., 2)`` joint arrays), so ``tecvp_step`` evaluates the
stance legs in one call and the swing legs in another, as the JAX code's ``vmap`` does; unlike the JAX code
it computes only the branch each leg needs (JAX computes stance, swing and wheeled torques for every leg and
selects). Both choices favour the peer.

The reference (planner output) is precomputed once for every control step with the JAX planner
(``jax.vmap`` of ``planners.reference_at`` over the step times, without terrain following, as the tripod
setup has ``follow_terrain`` False) into NumPy arrays. Its cost is excluded from the peer's loop time,
which favours the peer too: the JAX rollout evaluates the planner inside its loop.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from tecvp_jax.control import planners
from tecvp_jax.control.controllers import STANCE, SWING, WHEEL, ControllerState, Observation, Reference, TorsoState
from tecvp_jax.model import robot
from tecvp_jax.sim import rollout

# ------------------------------------------------------------------------------------- kinematics


def rotation_matrix_from_quat(quat):
    """World-from-body rotation R_WC, (3, 3), from a MuJoCo unit quaternion [w, x, y, z] (``kinematics``)."""
    w, x, y, z = np.asarray(quat, dtype=np.float64).tolist()
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def roll_pitch_from_rotation(rotation):
    """(2,) roll (about x) and pitch (about y) [rad] of the Z-Y-X Euler decomposition of R_WC (3, 3)."""
    roll = np.arctan2(rotation[2, 1], rotation[2, 2])
    pitch = np.arcsin(np.clip(-rotation[2, 0], -1.0, 1.0))
    return np.array([roll, pitch])


def skew(w):
    """(3, 3) [w]_x of a (3,) vector ``w``, so that skew(w) @ r = w x r."""
    wx, wy, wz = np.asarray(w, dtype=np.float64).tolist()
    return np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])


def foot_position(joint_angles):
    """Foot position P_Hf = [x, z] in H [m], (..., 2), from joint angles (..., 2) [hip, knee] [rad] (forward
    kinematics with the paper robot's lengths)."""
    q1, q2 = joint_angles[..., 0], joint_angles[..., 1]
    q12 = q1 + q2
    x = -robot.paper_robot().lengths_m[1] * np.sin(q1) - robot.paper_robot().lengths_m[2] * np.sin(q12)
    z = -robot.paper_robot().lengths_m[0] - robot.paper_robot().lengths_m[1] * np.cos(q1) - robot.paper_robot().lengths_m[2] * np.cos(q12)
    return np.stack([x, z], axis=-1)


def foot_jacobian(joint_angles):
    """Jacobian J = d P_Hf / d q of the foot, (..., 2, 2) [m/rad], from joint angles (..., 2) [rad] (the paper
    robot's lengths); J^T maps a foot force to torques (eq. 11, 14)."""
    q1, q2 = joint_angles[..., 0], joint_angles[..., 1]
    c1, s1 = np.cos(q1), np.sin(q1)
    c12, s12 = np.cos(q1 + q2), np.sin(q1 + q2)
    jac = np.empty(joint_angles.shape[:-1] + (2, 2))
    jac[..., 0, 0] = -robot.paper_robot().lengths_m[1] * c1 - robot.paper_robot().lengths_m[2] * c12
    jac[..., 0, 1] = -robot.paper_robot().lengths_m[2] * c12
    jac[..., 1, 0] = robot.paper_robot().lengths_m[1] * s1 + robot.paper_robot().lengths_m[2] * s12
    jac[..., 1, 1] = robot.paper_robot().lengths_m[2] * s12
    return jac


def _matvec(matrix, vector):
    """matrix [..., 2, 2] @ vector [..., 2]."""
    return (matrix @ vector[..., None])[..., 0]


def _matvec_transposed(matrix, vector):
    """matrix^T [..., 2, 2] @ vector [..., 2] (tau = J^T F)."""
    return (np.swapaxes(matrix, -1, -2) @ vector[..., None])[..., 0]


# ------------------------------------------------------------------------------------ observation


def observation_from_state(qpos, qvel, index: robot.ModelIndex) -> Observation:
    """Measured state from generalised coordinates (``rollout.observation_from_state``), NumPy arrays.

    Free joint: qpos[0:3] frame-C origin, qpos[3:7] quaternion; qvel[0:3] origin velocity in W, qvel[3:6]
    angular velocity in C.

    Args:
      qpos: (nq,) generalised coordinates.
      qvel: (nv,) generalised velocities.
      index: the model's ``robot.ModelIndex``.

    Returns:
      The ``Observation`` (torso CoM at the paper robot's ``torso_com_in_c_m``; velocities in W).
    """
    rotation = rotation_matrix_from_quat(qpos[3:7])
    com_offset = rotation @ robot.paper_robot().torso_com_in_c_m
    angular_w = rotation @ qvel[3:6]
    torso = TorsoState(
        com_position=qpos[0:3] + com_offset,
        rotation=rotation,
        roll_pitch=roll_pitch_from_rotation(rotation),
        linear_velocity=qvel[0:3] + skew(angular_w) @ com_offset,
        angular_velocity=angular_w,
    )
    return Observation(torso=torso, joint_angles=qpos[index.leg_qpos], joint_rates=qvel[index.leg_qvel],
                       active_wheel_rate=float(qvel[index.active_wheel_qvel]))


def torso_pose(torso: TorsoState):
    """(4,) torso pose P = [x, z, roll, pitch] [m, m, rad, rad] (eq. 5)."""
    return np.array([torso.com_position[0], torso.com_position[2], torso.roll_pitch[0], torso.roll_pitch[1]])


# ------------------------------------------------------------------------------------- controller


def stance_torques(joint_angles, joint_rates, velocity_error_integral, torso: TorsoState, reference_pose,
                   hip_in_com, gains, dt, pose_error_mask=1.0):
    """TeCVP stance legs (eq. 5-11), evaluated for a leading leg axis L at once.

    Signs as in ``controllers``: V_fd = -R^T (v + w x r_cf) (eq. 8), dV = V_fd - V_f (eq. 9),
    F = Kd dV + Kk int(dV) (eq. 10), tau = J^T F.

    Args:
      joint_angles: (L, 2) [hip, knee] [rad].
      joint_rates: (L, 2) [rad/s].
      velocity_error_integral: (L, 2) integral of dV [m] entering the step.
      torso: the measured torso (shared by the legs).
      reference_pose: (4,) desired [x, z, roll, pitch].
      hip_in_com: (L, 3) hips from the torso CoM in C [m] (``Robot.hip_in_com_m``).
      gains: a NumPy ``StanceGains`` (K, Kd, Kk).
      dt: the control period [s].
      pose_error_mask: (4,) or scalar factor on the pose error.

    Returns:
      (torques (L, 2) [N m], the new integral of dV (L, 2) [m]).
    """
    error = (reference_pose - torso_pose(torso)) * pose_error_mask  # eq. 6
    twist = gains.K * error  # eq. 7
    v = np.array([twist[0], 0.0, twist[1]])
    w = np.array([twist[2], twist[3], 0.0])
    foot = foot_position(joint_angles)
    jac = foot_jacobian(joint_angles)
    point_c = np.array(hip_in_com, dtype=np.float64)  # hip + [x, 0, z] of the foot, in C
    point_c[..., 0] += foot[..., 0]
    point_c[..., 2] += foot[..., 1]
    rotation = torso.rotation
    point_from_com = point_c @ rotation.T  # rows R p (P_cf of eq. 8, world)
    velocity_w = v + point_from_com @ skew(w).T  # v + w x r_cf
    velocity_h = -(velocity_w @ rotation)  # rows -R^T (.)  (eq. 8)
    target = velocity_h[..., (0, 2)]
    velocity_error = target - _matvec(jac, joint_rates)  # eq. 9
    integral = velocity_error_integral + velocity_error * dt
    force = gains.Kd * velocity_error + gains.Kk * integral  # eq. 10
    return _matvec_transposed(jac, force), integral  # eq. 11


def swing_torques(joint_angles, joint_rates, foot_reference, foot_reference_velocity, gains):
    """Swing legs as a virtual spring-damper on the foot (eq. 12-14), for a leading leg axis L at once.

    Args:
      joint_angles: (L, 2) [hip, knee] [rad].
      joint_rates: (L, 2) [rad/s].
      foot_reference: (L, 2) desired foot [x, z] in H [m].
      foot_reference_velocity: (L, 2) [m/s].
      gains: a NumPy ``SwingGains`` (Kdf, Kkf).

    Returns:
      (L, 2) joint torques [N m].
    """
    jac = foot_jacobian(joint_angles)
    position_error = foot_reference - foot_position(joint_angles)  # eq. 12
    velocity_error = foot_reference_velocity - _matvec(jac, joint_rates)  # d/dt of eq. 12
    force = gains.Kkf * position_error + gains.Kdf * velocity_error  # eq. 13
    return _matvec_transposed(jac, force)  # eq. 14


def stance_entry_integral(torso: TorsoState, support_load_n, Kk):
    """Integral of dV at touch-down: F_load / Kk with F_load = R^T [0, 0, -load] (``controllers``).

    Args:
      torso: the measured torso.
      support_load_n: (6,) vertical load each leg takes over [N].
      Kk: (2,) stance stiffness (``StanceGains.Kk``).

    Returns:
      (6, 2) integrals [m], [x, z] in H.
    """
    push_w = np.zeros((len(support_load_n), 3))
    push_w[:, 2] = -np.asarray(support_load_n)
    push_h = push_w @ torso.rotation  # rows: R^T f
    return push_h[:, (0, 2)] / Kk


def drive_torque(observation: Observation, reference: Reference, params, enabled: bool) -> float:
    """Active-wheel speed loop: omega_ref = (v_ref + k_x (x_ref - x)) / r, torque = k (omega_ref - omega).

    Args:
      observation: the measured state (torso x [m], wheel rate [rad/s]).
      reference: the planner's reference (``drive_speed`` [m/s], torso x [m]).
      params: the ``ControlParams`` (``drive_gain`` k, ``drive_position_gain`` k_x [1/s]).
      enabled: False while the wheel is suspended.

    Returns:
      The wheel torque [N m]; 0.0 when not ``enabled`` (the wheel runs free). r is the paper robot's wheel radius.
    """
    x_error = reference.torso_pose[0] - observation.torso.com_position[0]
    speed = reference.drive_speed + params.drive_position_gain * x_error
    if not enabled:
        return 0.0  # the suspended wheel runs free (controllers.drive_torque)
    return float(params.drive_gain * (speed / robot.paper_robot().active_wheel_radius_m - observation.active_wheel_rate))


def initial_controller_state(torso: TorsoState, reference: Reference, Kk) -> ControllerState:
    """Integral state at t = 0: every stance leg already carries its planned share of the weight.

    Args:
      torso: the measured torso at t = 0.
      reference: the reference at t = 0.
      Kk: (2,) stance stiffness (``StanceGains.Kk``).

    Returns:
      ``ControllerState``: (6, 2) integrals [m] (``stance_entry_integral`` on stance legs, 0 elsewhere) and the
      reference's leg modes.
    """
    integral = stance_entry_integral(torso, reference.support_load_n, Kk)
    integral = np.where((reference.leg_mode == STANCE)[:, None], integral, 0.0)
    return ControllerState(velocity_error_integral=integral, previous_mode=np.array(reference.leg_mode))


def tecvp_step(observation: Observation, reference: Reference, state: ControllerState, gains, params,
               dt=robot.paper_robot().control_dt_s):
    """One TeCVP step for a robot whose legs are in STANCE or SWING (``controllers.tecvp_control``).

    Args:
      observation: the measured state.
      reference: the planner's reference for this step.
      state: the controller state entering the step.
      gains: a ``TecvpGains`` of NumPy arrays (``numpy_gains``).
      params: the ``ControlParams``.
      dt: the control period [s] (default: the paper robot's).

    Returns:
      (ctrl (13,) torques [N m]: [hip, knee] per leg in ``LEG_NAMES`` order, then the active wheel (0, the
      wheel runs free); the new ``ControllerState``).

    Raises:
      ValueError: a leg is in WHEEL mode (the peer covers the tripod gait only).
    """
    mode = reference.leg_mode
    stance = mode == STANCE
    swing = mode == SWING
    if not np.all(stance | swing):
        raise ValueError(f"peer: leg modes {mode.tolist()} include WHEEL ({WHEEL}); only STANCE and SWING "
                         "(the tripod gait) are ported")
    torso = observation.torso
    q, qd = observation.joint_angles, observation.joint_rates
    integral = state.velocity_error_integral
    entered = mode != state.previous_mode
    if entered.any():  # _common_legs: a leg entering stance starts from its planned load, any other from 0
        entry = stance_entry_integral(torso, reference.support_load_n, gains.stance.Kk)
        integral = np.where(entered[:, None], np.where(stance[:, None], entry, 0.0), integral)
    torques = np.zeros((robot.NUM_LEGS, 2))
    new_integral = np.zeros((robot.NUM_LEGS, 2))  # swing legs carry no integral
    legs = np.flatnonzero(stance)
    if legs.size:
        torques[legs], new_integral[legs] = stance_torques(
            q[legs], qd[legs], integral[legs], torso, reference.torso_pose, robot.paper_robot().hip_in_com_m[legs], gains.stance,
            dt, reference.stance_pose_mask)
    legs = np.flatnonzero(swing)
    if legs.size:
        torques[legs] = swing_torques(q[legs], qd[legs], reference.foot_position[legs],
                                      reference.foot_velocity[legs], gains.swing)
    tau_wheel = drive_torque(observation, reference, params, enabled=False)  # no leg in WHEEL mode
    ctrl = np.append(torques.reshape(-1), tau_wheel)
    return ctrl, ControllerState(new_integral, mode)


def numpy_gains(gains):
    """``gains`` (a JAX gains pytree, e.g. ``TecvpGains``) with every leaf as a float64 NumPy array."""
    return jax.tree.map(lambda leaf: np.asarray(leaf, dtype=np.float64), gains)


# -------------------------------------------------------------------------------------- reference


def precompute_references(plan, num_steps: int, press_m: float = 0.0) -> list[Reference]:
    """The planner's reference at every control step t_k = k * CONTROL_DT, as NumPy ``Reference``s.

    One jitted ``jax.vmap`` of ``planners.reference_at`` over the step times (float32 times, computed as the
    JAX rollout computes them), no terrain following. Not part of the peer's timed loop.

    Args:
      plan: the scenario's plan (``setup.plan``).
      num_steps: control steps.
      press_m: the scenario's ``press_m`` [m], passed to ``reference_at``.

    Returns:
      ``num_steps`` references, floating-point fields as float64.

    Raises:
      ValueError: the plan puts a leg in WHEEL mode within ``num_steps`` (names the first such step).
    """
    times = jnp.arange(num_steps, dtype=jnp.int32) * robot.paper_robot().control_dt_s
    batched = jax.jit(jax.vmap(lambda t: planners.reference_at(plan, t, None, None, press_m)))(times)
    arrays = Reference(*[np.asarray(a) for a in batched])
    arrays = arrays._replace(**{f: np.asarray(a, np.float64) for f, a in arrays._asdict().items()
                                if np.issubdtype(a.dtype, np.floating)})
    if np.any(arrays.leg_mode == WHEEL):
        first = int(np.argmax(np.any(arrays.leg_mode == WHEEL, axis=1)))
        raise ValueError(f"peer: the plan puts a leg in WHEEL mode at step {first}; only STANCE and SWING "
                         "(the tripod gait) are ported")
    return [Reference(*[a[k] for a in arrays]) for k in range(num_steps)]


# ------------------------------------------------------------------------------------------- loop


class PeerSnapshot(NamedTuple):
    """State entering control step ``step`` and what the peer's controller made of it."""

    step: int
    qpos: np.ndarray
    qvel: np.ndarray
    controller_state: ControllerState  # entering the step
    reference: Reference  # the precomputed reference the step used
    ctrl: np.ndarray  # (13,) torques the step applied
    new_controller_state: ControllerState


class PeerResult(NamedTuple):
    """What ``run_numpy_peer`` measured: its speed and the recorded torso motion."""

    env_steps: int
    wall_s: float  # the control loop only (observation, controller, mj_step, recording); no precomputation
    env_steps_per_s: float
    qpos: np.ndarray  # final
    torso_x: np.ndarray  # (env_steps,) measured torso CoM x at each step's start [m]
    torso_z: np.ndarray  # (env_steps,) [m]
    torso_pitch: np.ndarray  # (env_steps,) [rad]
    reference_pose: np.ndarray  # (env_steps, 4) planned [x, z, roll, pitch]
    snapshots: dict  # step -> PeerSnapshot, for the steps asked for in ``capture_steps``


def run_numpy_peer(scenario, gains, mj_model=None, num_steps: int | None = None, capture_steps=()) -> PeerResult:
    """Run ``scenario`` with the NumPy TeCVP on C MuJoCo, one environment.

    The state starts at ``rollout.initial_qpos`` followed by ``mj_forward``; each step sets ``data.ctrl`` and
    calls ``mj_step`` once (the model's timestep is the control period).

    Args:
      scenario: a TeCVP ``scenarios.Scenario`` on flat ground without terrain following (the tripod).
      gains: a JAX ``TecvpGains``, converted to NumPy once.
      mj_model: the paper robot's model (default: ``robot.load_mj_model()``).
      num_steps: control steps (default: the scenario's horizon).
      capture_steps: steps whose ``PeerSnapshot`` is kept.

    Returns:
      The ``PeerResult``; ``wall_s`` [s] covers the control loop only.

    Raises:
      ValueError: the scenario is not TeCVP, follows the terrain, enables a ramp or has a leg in WHEEL mode, or
        the model's timestep differs from the control period.
    """
    setup = scenario.setup
    if setup.controller != "tecvp":
        raise ValueError(f"peer: the NumPy peer ports TeCVP only, not {setup.controller!r}")
    if setup.follow_terrain:
        raise ValueError("peer: terrain following is not ported (use the tripod scenario)")
    if np.any(np.asarray(scenario.terrain.enabled) > 0.5):
        raise ValueError("peer: runs on flat ground only (the model's ramps stay parked)")
    model = robot.load_mj_model() if mj_model is None else mj_model
    if abs(model.opt.timestep - robot.paper_robot().control_dt_s) > 1e-12:
        raise ValueError(f"peer: model timestep {model.opt.timestep} differs from CONTROL_DT {robot.paper_robot().control_dt_s}")
    index = robot.model_index(model)
    steps = int(round(scenario.duration_s / robot.paper_robot().control_dt_s)) if num_steps is None else int(num_steps)
    references = precompute_references(setup.plan, steps, setup.press_m)
    g = numpy_gains(gains)
    params = setup.params

    data = mujoco.MjData(model)
    data.qpos[:] = rollout.initial_qpos(model, setup.plan)
    mujoco.mj_forward(model, data)
    obs = observation_from_state(data.qpos, data.qvel, index)
    state = initial_controller_state(obs.torso, references[0], g.stance.Kk)

    torso_x, torso_z, torso_pitch = np.empty(steps), np.empty(steps), np.empty(steps)
    capture = frozenset(int(k) for k in capture_steps)
    snapshots = {}
    start = time.perf_counter()
    for k in range(steps):
        obs = observation_from_state(data.qpos, data.qvel, index)
        ctrl, new_state = tecvp_step(obs, references[k], state, g, params)
        if k in capture:
            snapshots[k] = PeerSnapshot(k, data.qpos.copy(), data.qvel.copy(), state, references[k], ctrl.copy(),
                                        new_state)
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data)
        com = obs.torso.com_position
        torso_x[k], torso_z[k], torso_pitch[k] = com[0], com[2], obs.torso.roll_pitch[1]
        state = new_state
    wall = time.perf_counter() - start
    reference_pose = np.array([r.torso_pose for r in references]).reshape(steps, 4)
    return PeerResult(env_steps=steps, wall_s=wall, env_steps_per_s=steps / wall if wall > 0 else float("inf"),
                      qpos=data.qpos.copy(), torso_x=torso_x, torso_z=torso_z, torso_pitch=torso_pitch,
                      reference_pose=reference_pose, snapshots=snapshots)
