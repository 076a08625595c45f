"""Closed-loop rollouts: the controller and MJX stepped together under ``lax.scan`` at 1 kHz.

State carried through the scan is an explicit pytree (``RolloutCarry``): the ``mjx.Data``, the controller's
memory and the metric accumulators, so a batch costs memory in proportion to its size, not its length.
A decimated trajectory is recorded only when asked for (``record_every > 0``).

Everything here is a pure function of (scenario, gains, terrain); ``make_rollout`` returns one jittable
function that ``jax.vmap`` maps over batches of gain pytrees and terrains (slopes) alike.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from tecvp_jax.control import controllers as ctl
from tecvp_jax.control import planners
from tecvp_jax.model import kinematics
from tecvp_jax.model import robot as robot_lib
from tecvp_jax.model import terrain as terrain_lib
from tecvp_jax.model.robot import Robot, resolve
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.sim.metrics import MetricAccumulator, finalize_metrics, initial_metrics, update_metrics


class StepRecord(NamedTuple):
    """One recorded sample of the trajectory: the last control step of each block of ``record_every``.

    Units: ``time`` the step's start [s]; ``torso_pose`` and ``reference_pose`` [x, z] [m], [roll, pitch] [rad];
    the forces [N] (touch sensors' normal forces after the step); ``leg_mode`` ``controllers.STANCE``, ``SWING``
    or ``WHEEL``; ``joint_angles`` [rad]; the torques [N m]. ``torso_pose`` and ``joint_angles`` are the true
    state's, not what a perturbed controller sensed. A rollout's trajectory has a leading time axis (T, ...), a
    batch's (B, T, ...).
    """

    time: jnp.ndarray
    torso_pose: jnp.ndarray  # (4,) measured [x, z, roll, pitch]
    reference_pose: jnp.ndarray  # (4,)
    foot_force: jnp.ndarray  # (6,) contact normal force [N]
    knee_wheel_force: jnp.ndarray  # (6,) (0 on legs without a knee wheel)
    active_wheel_force: jnp.ndarray  # ()
    leg_mode: jnp.ndarray  # (6,)
    joint_angles: jnp.ndarray  # (6, 2)
    torques: jnp.ndarray  # (13,) the controller's command [N m]
    qpos: jnp.ndarray  # (nq,) generalised coordinates at the step's start (for replay and video)
    applied_torques: jnp.ndarray  # (13,) the command the motors got at this step (after hold and latency)
    qvel: jnp.ndarray  # (nv,) generalised velocities at the step's start (contact speeds: ``sim/events.py``)


def observation_from_state(qpos, qvel, index: robot_lib.ModelIndex, robot: Robot | None = None) -> ctl.Observation:
    """The measured state from generalised coordinates alone (the same in MJX and C MuJoCo).

    Free joint: qpos[0:3] frame-C origin, qpos[3:7] quaternion; qvel[0:3] origin velocity in W, qvel[3:6]
    angular velocity in C.

    Args:
      qpos: (nq,) generalised coordinates.
      qvel: (nv,) generalised velocities.
      index: the model's ``ModelIndex``.
      robot: the robot whose torso CoM (``Robot.torso_com_in_c_m``) the torso state is of (default: the paper's).

    Returns:
      A ``controllers.Observation``: the torso CoM's position [m] and velocity [m/s] in W, R_WC, roll and pitch
      [rad], the angular velocity in W [rad/s], joint angles (6, 2) [rad] and rates (6, 2) [rad/s], and the active
      wheel's rate [rad/s].
    """
    rotation = kinematics.rotation_matrix_from_quat(qpos[3:7])
    com_offset = rotation @ jnp.asarray(resolve(robot).torso_com_in_c_m, qpos.dtype)
    angular_w = rotation @ qvel[3:6]
    torso = ctl.TorsoState(
        com_position=qpos[0:3] + com_offset,
        rotation=rotation,
        roll_pitch=kinematics.roll_pitch_from_rotation(rotation),
        linear_velocity=qvel[0:3] + jnp.cross(angular_w, com_offset),
        angular_velocity=angular_w,
    )
    return ctl.Observation(
        torso=torso,
        joint_angles=qpos[jnp.asarray(index.leg_qpos)],
        joint_rates=qvel[jnp.asarray(index.leg_qvel)],
        active_wheel_rate=qvel[index.active_wheel_qvel],
    )


class ContactForces(NamedTuple):
    """Normal forces of the touch sensors [N]: ``foot`` (6,), ``knee_wheel`` (6,) (0 on legs without a knee wheel),
    ``active_wheel`` ().
    """
    foot: jnp.ndarray  # (6,)
    knee_wheel: jnp.ndarray  # (6,)
    active_wheel: jnp.ndarray  # ()


def contact_forces(sensordata, index: robot_lib.ModelIndex) -> ContactForces:
    """The contact forces a step's sensors read.

    Args:
      sensordata: (nsensordata,) the model's sensor output.
      index: the model's ``ModelIndex`` (the touch sensors' addresses).

    Returns:
      ``ContactForces`` [N].
    """
    knee = jnp.where(jnp.asarray(index.knee_wheel_touch) >= 0,
                     sensordata[jnp.maximum(jnp.asarray(index.knee_wheel_touch), 0)], 0.0)
    return ContactForces(sensordata[jnp.asarray(index.foot_touch)], knee, sensordata[index.active_wheel_touch])


class Setup(NamedTuple):
    """Everything static about one closed loop (Python objects; closed over, never traced).

    Attributes:
      plan: the reference plan (``planners.Plan``).
      index: the model's ``ModelIndex``.
      controller: "tecvp" or "vmc".
      params: the controllers' ``gains.ControlParams``.
      press_m: lowers the height reference of the plan's ``follow_terrain`` segments by this much [m]
        (``planners.reference_at``).
      follow_terrain: whether the height and roll references follow the terrain (``planners.reference_at``).
      ramp_contacts: which ramp planes (left, centre, right) get contact pairs (``robot.contact_model``).
      robot: the robot (None: the paper's).
    """

    plan: planners.Plan
    index: robot_lib.ModelIndex
    controller: str  # "tecvp" or "vmc"
    params: object  # gains.ControlParams
    press_m: float
    follow_terrain: bool
    # which ramp planes (left, centre, right) the scenario's terrains can enable: the others get no contact
    # pairs at all (MJX sizes its constraint arrays from the pairs, so a flat scenario solves half the rows)
    ramp_contacts: tuple = (True, True, True)
    robot: Robot | None = None  # the robot (model.robot.Robot; None: the paper's)

    @property
    def robot_value(self) -> Robot:
        """The robot: ``robot``, or the paper's for None."""
        return resolve(self.robot)


def control_from_observation(setup: Setup, obs: ctl.Observation, controller_state, time, gains, terrain,
                             dt=None):
    """Observation -> reference -> torques, for one control step.

    ``gains`` is a ``TecvpGains`` for the TeCVP controller, a ``VmcGains`` for VMC (whose force distribution
    also covers knee wheels in one-joint support, outside the paper's VMC).

    Args:
      setup: the loop's ``Setup``.
      obs: what the controller reads (``controllers.Observation``).
      controller_state: the ``controllers.ControllerState`` before the step.
      time: the step's time [s] (the plan's clock).
      gains: the gain pytree of ``setup.controller``.
      terrain: the rollout's ``Terrain`` (followed by the reference when ``setup.follow_terrain``).
      dt: the controller's own period [s] (its integrators' step; default: the robot's control period).

    Returns:
      (torques (13,) [N m], the new controller state, the ``controllers.Reference``).
    """
    rob = setup.robot_value
    dt = rob.control_dt_s if dt is None else dt
    ref = planners.reference_at(setup.plan, time, obs.torso.com_position[0],
                                terrain if setup.follow_terrain else None, setup.press_m, rob)
    if setup.controller == "tecvp":
        ctrl, new_state = ctl.tecvp_control(obs, ref, controller_state, gains, setup.params, dt, rob)
    else:
        ctrl, new_state = ctl.vmc_control(obs, ref, controller_state, gains, setup.params,
                                          setup.index.total_mass * robot_lib.GRAVITY, rob)
    return ctrl, new_state, ref


def control_step(setup: Setup, qpos, qvel, controller_state, time, gains, terrain):
    """State -> observation -> reference -> torques, for one step of the ideal robot (no perturbation).

    Args:
      setup: the loop's ``Setup``.
      qpos: (nq,) generalised coordinates at the step's start.
      qvel: (nv,) generalised velocities at the step's start.
      controller_state: the ``controllers.ControllerState`` before the step.
      time: the step's time [s].
      gains: the gain pytree of ``setup.controller``.
      terrain: the rollout's ``Terrain``.

    Returns:
      (torques (13,) [N m], the new controller state, the ``controllers.Observation``, the
      ``controllers.Reference``).
    """
    obs = observation_from_state(qpos, qvel, setup.index, setup.robot_value)
    ctrl, new_state, ref = control_from_observation(setup, obs, controller_state, time, gains, terrain)
    return ctrl, new_state, obs, ref


class PerturbedController(NamedTuple):
    """The controller side of a perturbed rollout, carried between steps."""

    controller: ctl.ControllerState
    timing: pert.TimingState


def initial_perturbed_controller(setup: Setup, spec: pert.PerturbationSpec, qpos, qvel, gains,
                                 nu: int) -> PerturbedController:
    """The controller side of a perturbed rollout at t = 0.

    Args:
      setup: the loop's ``Setup``.
      spec: the ``PerturbationSpec`` (the pipeline's depth).
      qpos: (nq,) the start pose.
      qvel: (nv,) the start velocities.
      gains: the gain pytree of ``setup.controller``.
      nu: the number of actuators.

    Returns:
      ``PerturbedController``: ``initial_controller_state`` and an empty timing pipeline
      (``perturbations.initial_timing``).
    """
    return PerturbedController(initial_controller_state(setup, qpos, qvel, gains), pert.initial_timing(nu, spec))


def perturbed_control_step(setup: Setup, spec: pert.PerturbationSpec, qpos, qvel, carry: PerturbedController, step,
                           gains, terrain, p: pert.Perturbation):
    """One control step of the robot that draw ``p`` describes (``perturbations``).

    The controller reads a noisy, quantised state, runs every ``control_period_steps`` steps (holding its torques
    between), and its torques reach the motors ``latency_steps`` late. The metrics take the true observation.

    Args:
      setup: the loop's ``Setup``.
      spec: the ``PerturbationSpec`` (static: which effects are traced).
      qpos: (nq,) generalised coordinates at the step's start.
      qvel: (nv,) generalised velocities at the step's start.
      carry: the ``PerturbedController`` before the step.
      step: the control step (int32; its time is step x the control period).
      gains: the gain pytree of ``setup.controller``.
      terrain: the rollout's ``Terrain``.
      p: one draw.

    Returns:
      (torques the motors get (nu,) [N m], the command the controller issued (nu,) [N m], the push on the torso
      (3,) [N], the new carry, the true ``controllers.Observation``, the ``controllers.Reference``).
    """
    dt = setup.robot_value.control_dt_s
    time = step * dt
    true_obs = observation_from_state(qpos, qvel, setup.index, setup.robot_value)
    sensed = pert.sensed_observation(true_obs, p, step, spec) if spec.sensing_on else true_obs
    period = jnp.maximum(p.control_period_steps, 1).astype(jnp.float32) * dt if spec.period_on else dt
    command, controller, ref = control_from_observation(setup, sensed, carry.controller, time, gains, terrain,
                                                        period)
    if spec.period_on:
        runs = pert.controller_runs(step, p)
        controller = jax.tree.map(lambda new, old: jnp.where(runs, new, old), controller, carry.controller)
    else:
        runs = jnp.ones((), bool)
    timing = carry.timing
    if spec.period_on or spec.max_latency_steps:
        applied, timing = pert.timed_controls(timing, command, runs, p, first=step == 0)
        issued = timing.held
    else:
        applied = issued = command
    force = pert.push_force(time, p) if spec.push_on else jnp.zeros(3, command.dtype)
    return applied, issued, force, PerturbedController(controller, timing), true_obs, ref


def initial_controller_state(setup: Setup, qpos, qvel, gains):
    """The controller's state at t = 0, from the start state and the plan's first reference.

    Args:
      setup: the loop's ``Setup``.
      qpos: (nq,) the start pose.
      qvel: (nv,) the start velocities.
      gains: the gain pytree of ``setup.controller``.

    Returns:
      ``controllers.initial_controller_state``: every stance leg already carries its planned load (for VMC, whose
      state is unused, computed with Kk = 1).
    """
    obs = observation_from_state(qpos, qvel, setup.index, setup.robot_value)
    ref = planners.reference_at(setup.plan, 0.0, robot=setup.robot_value)
    kk = gains.stance.Kk if setup.controller == "tecvp" else jnp.ones(2)
    return ctl.initial_controller_state(obs.torso, ref, kk)


def initial_qpos(mj_model, plan: planners.Plan, robot: Robot | None = None) -> np.ndarray:
    """The start pose: the torso at the plan's first pose, level, the legs at the plan's first joint angles.

    Args:
      mj_model: the C MjModel (its ``qpos0`` gives the other joints).
      plan: the ``planners.Plan``.
      robot: the robot whose torso CoM the plan's height is of (default: the paper's).

    Returns:
      (nq,) float64: the frame-C origin at the plan's first x, y = 0, and the height that puts the torso CoM at the
      plan's first z [m]; the identity quaternion.
    """
    qpos = np.array(mj_model.qpos0, dtype=np.float64)
    pose = np.asarray(plan.torso_start[0], dtype=np.float64)
    qpos[0:3] = [pose[0], 0.0, pose[1] - resolve(robot).torso_com_in_c_m[2]]
    qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
    index = robot_lib.model_index(mj_model)
    qpos[index.leg_qpos] = np.asarray(plan.joints_start[0], dtype=np.float64)
    return qpos


class RolloutCarry(NamedTuple):
    """The scan's carry: ``data`` (``mjx.Data``), ``controller`` (a ``ControllerState``, or a
    ``PerturbedController``), ``metrics`` (``MetricAccumulator``), ``step`` (int32, the next control step).
    """
    data: object  # mjx.Data
    controller: ctl.ControllerState
    metrics: MetricAccumulator
    step: jnp.ndarray


class Rollout(NamedTuple):
    """What ``make_rollout`` returns.

    Attributes:
      run: (gains, terrain[, perturbation]) -> (metrics: name -> scalar (``metrics.finalize_metrics``), trajectory:
        ``StepRecord`` of (num_steps // record_every, ...) or None).
      num_steps: control steps of the horizon.
      setup: the loop's ``Setup``.
    """
    run: Callable  # (gains, terrain) -> (metrics dict, trajectory StepRecord or None)
    num_steps: int
    setup: Setup


def make_rollout(mj_model, setup: Setup, duration_s: float | None = None, record_every: int = 0,
                 gradient_steps: int | None = None, perturbations: pert.PerturbationSpec | None = None) -> Rollout:
    """Build the jittable closed loop for ``setup``.

    ``perturbations`` (a spec): ``run`` takes a third argument, a ``Perturbation`` draw, applied to the model
    (fields of the ``mjx.Model``), the sensing, the timing and as a push (``perturbed_control_step``);
    ``mj_model`` must then carry the spec's heightfield if it has one (``perturbations.heightfield_kwargs``).
    Without it, ``run`` takes (gains, terrain) and the loop is the ideal robot's: no perturbation code is traced.

    ``gradient_steps`` (for ``jax.grad``, truncated backpropagation): derivatives flow only through the last
    ``gradient_steps`` control steps; the state entering them is ``stop_gradient``-ed, and each step of the
    window is rematerialised on the backward pass (``jax.checkpoint``), so memory grows with the window,
    not the horizon. The forward values are those of the plain rollout.

    Args:
      mj_model: the C MjModel of ``setup.robot`` (put on the device once, its ramp contacts cut to
        ``setup.ramp_contacts``).
      setup: the loop's ``Setup``.
      duration_s: the horizon [s] (default: the plan's length); num_steps = round(duration_s / control period).
      record_every: record a ``StepRecord`` every this many control steps (0: no trajectory).
      gradient_steps: the window of truncated backpropagation, in control steps (None or 0: the whole horizon);
        ignored when ``record_every`` is set.
      perturbations: the ``PerturbationSpec``, or None for the ideal robot.

    Returns:
      A ``Rollout``; vmap its ``run`` over batches of gains, terrains (and draws).

    Raises:
      ValueError: ``record_every`` does not divide the number of steps.
    """
    from mujoco import mjx  # lazy: mujoco.mjx (~1 s) after configure()'s quiet hook; on tecvp's parser path

    mj_model = robot_lib.contact_model(mj_model, setup.ramp_contacts)
    duration = setup.plan.total_time if duration_s is None else duration_s
    dt = setup.robot_value.control_dt_s
    num_steps = int(round(duration / dt))
    if record_every and num_steps % record_every:
        raise ValueError(f"record_every: {record_every} must divide the number of steps {num_steps}")
    mjx_model = mjx.put_model(mj_model)
    qpos0 = jnp.asarray(initial_qpos(mj_model, setup.plan, setup.robot_value), jnp.float32)
    planned_x_end = float(setup.plan.torso_end[-1][0] - setup.plan.torso_start[0][0])
    spec = perturbations
    if spec is not None:
        addresses = pert.model_addresses(mj_model)
        nu, nbody = mj_model.nu, mj_model.nbody

    def run(gains, terrain: terrain_lib.Terrain, perturbation: pert.Perturbation | None = None):
        model = terrain_lib.apply_terrain(mjx_model, terrain, setup.index.ramp_geoms)
        if spec is not None and (spec.model_on or spec.terrain_on):
            model = pert.perturbed_mjx_model(model, perturbation, addresses)
        data = mjx.make_data(model).replace(qpos=qpos0)
        data = mjx.forward(model, data)
        if spec is None:
            controller = initial_controller_state(setup, data.qpos, data.qvel, gains)
        else:
            controller = initial_perturbed_controller(setup, spec, data.qpos, data.qvel, gains, nu)
        carry = RolloutCarry(data, controller, initial_metrics(), jnp.zeros((), jnp.int32))

        def step(carry: RolloutCarry, _):
            time = carry.step * dt
            if spec is None:
                ctrl, new_controller, obs, ref = control_step(setup, carry.data.qpos, carry.data.qvel,
                                                              carry.controller, time, gains, terrain)
                command, physics_in = ctrl, carry.data.replace(ctrl=ctrl)
            else:
                ctrl, command, force, new_controller, obs, ref = perturbed_control_step(
                    setup, spec, carry.data.qpos, carry.data.qvel, carry.controller, carry.step, gains, terrain,
                    perturbation)
                physics_in = carry.data.replace(ctrl=ctrl)
                if spec.push_on:
                    physics_in = physics_in.replace(xfrc_applied=pert.push_xfrc(force, nbody, setup.index.torso_body))
            data = mjx.step(model, physics_in)
            forces = contact_forces(data.sensordata, setup.index)
            metrics = update_metrics(carry.metrics, time, obs, ref, forces, ctrl, data.qpos, data.qvel,
                                     setup.robot_value)
            record = StepRecord(time, ctl.torso_pose(obs.torso), ref.torso_pose, forces.foot, forces.knee_wheel,
                                forces.active_wheel, ref.leg_mode, obs.joint_angles, command, carry.data.qpos, ctrl,
                                carry.data.qvel)
            return RolloutCarry(data, new_controller, metrics, carry.step + 1), record

        if record_every:
            def chunk(carry, _):
                carry, records = jax.lax.scan(step, carry, None, length=record_every)
                return carry, jax.tree.map(lambda r: r[-1], records)
            carry, trajectory = jax.lax.scan(chunk, carry, None, length=num_steps // record_every)
        elif gradient_steps:
            window = min(int(gradient_steps), num_steps)
            carry, _ = jax.lax.scan(lambda c, x: (step(c, x)[0], None), carry, None, length=num_steps - window)
            carry = jax.lax.stop_gradient(carry)
            carry, _ = jax.lax.scan(jax.checkpoint(lambda c, x: (step(c, x)[0], None)), carry, None, length=window)
            trajectory = None
        else:
            carry, _ = jax.lax.scan(lambda c, x: (step(c, x)[0], None), carry, None, length=num_steps)
            trajectory = None
        final = observation_from_state(carry.data.qpos, carry.data.qvel, setup.index, setup.robot_value)
        metrics = finalize_metrics(carry.metrics, final, planned_x_end, float(setup.plan.torso_start[0][0]))
        return metrics, trajectory

    return Rollout(run=run, num_steps=num_steps, setup=setup)
