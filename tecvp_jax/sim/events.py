"""What happened when in one recorded rollout: the push, the first step at a joint stop, the first foot or
wheel that slips, the first non-finite value (``tecvp simulate`` marks them in its plots and writes them
into ``metrics.json``'s ``events``).

Post-processing, outside the controller and the compiled loop: ``tecvp simulate`` records every control
step (``record_every`` 1; its plots and ``trajectory.npz`` keep every ``--record-every``-th of them), so the
first step of each event is exact to the 1 ms control step. Times are a step's start, ``step x 1 ms``.

- push: the steps at which ``perturbations.push_force`` (the loop's own function) is not zero: ``[t0, t1]``,
  t1 the end of the last pushed step;
- joint stop: the first step with a leg joint within ``metrics.JOINT_LIMIT_MARGIN_RAD`` of the end of its
  range, the criterion ``metrics.update_metrics`` counts for ``joint_limit`` (here on every step, also after
  a fall, where the metrics stop counting);
- slip: the first step at which a foot or wheel geom that has carried more than ``SLIP_MIN_LOAD_N`` of normal
  force for at least ``SLIP_SETTLE_STEPS`` steps in a row slides: the point of its contact moves faster than
  ``SLIP_SPEED_M_S`` along the contact plane. The settling time leaves out touchdowns: a landing foot or
  knee wheel that scuffs along the ground is the impact of a touchdown, not a foot that loses its grip. C MuJoCo
  recomputes the contacts from the recorded state: the step's qpos and qvel, the torques the motors got and
  the push, on the rollout's own model (terrain, perturbation draw: ``run_model``); ``mj_forward`` gives the
  contacts and their forces (``mj_contactForce``), and the contact point's velocity on either geom is its
  body's velocity at that point (``mj_objectVelocity`` of the geom, moved to the contact position); the
  ground, ramps and heightfield belong to the world body, at rest;
- non-finite: the first step whose recorded state (qpos, qvel), torso pose, torques or contact forces hold a
  NaN or an infinity.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from tecvp_jax.model import robot
from tecvp_jax.model.robot import Robot, resolve
from tecvp_jax.sim import backend_mujoco
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.sim.metrics import JOINT_LIMIT_MARGIN_RAD

SLIP_SPEED_M_S = 0.05  # a loaded contact point sliding faster than this slips [m/s]
SLIP_MIN_LOAD_N = 10.0  # a contact carries load above this normal force [N] (1.8 % of the paper robot's weight;
# another robot's: this times Robot.weight_scale)
SLIP_SETTLE_STEPS = 50  # a geom must have carried load this many control steps (50 ms) before it can slip
CONTACT_GEOMS = (*(f"{n}_foot" for n in robot.LEG_NAMES), *(f"{n}_wheel" for n in robot.LEG_NAMES),
                 "active_wheel")  # those a robot has (not every leg carries a knee wheel)
EVENT_KEYS = ("push_s", "first_joint_stop_s", "first_joint_stop_joint", "first_slip_s", "first_slip_contact",
              "first_nonfinite_s")


class Slip(NamedTuple):
    """A slip that ``first_slip`` found.

    Attributes:
      step: the control step.
      contact: the foot or wheel geom's name.
      speed_m_s: the contact point's sliding speed along the contact plane [m/s].
      load_n: the normal force on the geom, summed over its contacts [N].
    """
    step: int
    contact: str  # the foot or wheel geom's name
    speed_m_s: float
    load_n: float


def step_time(step: int, dt_s: float | None = None) -> float:
    """The start of control step ``step`` [s] at period ``dt_s`` [s] (default: the paper robot's), rounded to the
    microsecond (no float32 noise in JSON).
    """
    return round(step * (resolve(None).control_dt_s if dt_s is None else dt_s), 6)


def joint_name(leg: int, joint: int) -> str:
    """A leg joint's name: ``{leg}_hip`` for ``joint`` 0, ``{leg}_knee`` otherwise (``leg`` indexes
    ``robot.LEG_NAMES``).
    """
    return f"{robot.LEG_NAMES[leg]}_{'hip' if joint == 0 else 'knee'}"


def pushed_steps(draw: pert.Perturbation | None, num_steps: int, dt_s: float) -> np.ndarray:
    """The push on the torso at each control step.

    Args:
      draw: one unbatched ``Perturbation``, or None (no push).
      num_steps: the number of control steps.
      dt_s: the control period [s].

    Returns:
      (num_steps, 3) float64 world forces [N] (``perturbations.push_forces``; zeros without a push).
    """
    if draw is None:
        return np.zeros((num_steps, 3))
    one = jax.tree.map(jnp.asarray, draw)
    return np.asarray(pert.push_forces(one, 0, num_steps, dt_s), np.float64)


def push_interval(forces: np.ndarray, dt_s: float | None = None):
    """When the push acts.

    Args:
      forces: (num_steps, 3) the push at each control step [N] (``pushed_steps``).
      dt_s: the control period [s] (default: the paper robot's).

    Returns:
      ``[t0, t1]`` [s]: the start of the first pushed step and the end of the last, or None without a push.
    """
    on = np.flatnonzero(np.any(forces != 0.0, axis=1))
    if not on.size:
        return None
    return [step_time(int(on[0]), dt_s), step_time(int(on[-1]) + 1, dt_s)]


def first_joint_stop(joint_angles: np.ndarray, robot_value: Robot | None = None):
    """The first step with a leg joint within ``JOINT_LIMIT_MARGIN_RAD`` of its stop.

    Args:
      joint_angles: (T, 6, 2) leg joint angles [rad] (NaN never counts).
      robot_value: the robot whose joint ranges apply (default: the paper's).

    Returns:
      (step, joint name (``joint_name``)), or None when no joint reaches its stop.
    """
    limit = np.asarray(resolve(robot_value).leg_joint_range_rad, np.float32) - np.float32(JOINT_LIMIT_MARGIN_RAD)
    at = np.abs(np.asarray(joint_angles)) >= limit  # (T, 6, 2); NaN compares False
    steps = np.flatnonzero(at.reshape(len(at), -1).any(axis=1))
    if not steps.size:
        return None
    k = int(steps[0])
    leg, joint = np.argwhere(at[k])[0]
    return k, joint_name(int(leg), int(joint))


def first_nonfinite(traj) -> int | None:
    """The first step of a one-rollout trajectory with a non-finite value.

    Args:
      traj: a ``rollout.StepRecord`` of one rollout, leaves (T, ...); its qpos, qvel, torso pose, torques,
        applied torques and contact forces are checked.

    Returns:
      The step, or None when every value is finite.
    """
    fields = ("qpos", "qvel", "torso_pose", "torques", "applied_torques", "foot_force", "knee_wheel_force",
              "active_wheel_force")
    bad = np.zeros(len(traj.time), bool)
    for name in fields:
        x = np.asarray(getattr(traj, name))
        bad |= ~np.isfinite(x.reshape(len(x), -1)).all(axis=1)
    steps = np.flatnonzero(bad)
    return int(steps[0]) if steps.size else None


def run_model(mj_model, scenario, spec: pert.PerturbationSpec | None = None, draw: pert.Perturbation | None = None):
    """The C MuJoCo model one rollout of ``scenario`` ran on (``backend_mujoco``'s per-environment model).

    Args:
      mj_model: the model the scenario was built on (with the spec's heightfield).
      scenario: the ``scenarios.Scenario``.
      spec: the ``PerturbationSpec``, or None.
      draw: the rollout's unbatched ``Perturbation``, or None.

    Returns:
      ``backend_mujoco.environment_model``: the scenario's contact pairs and terrain, and the draw's physics when
      ``spec`` perturbs the model or the ground.
    """
    model = robot.contact_model(mj_model, scenario.setup.ramp_contacts)
    if spec is None or draw is None or not (spec.model_on or spec.terrain_on):
        draw = None
    return backend_mujoco.environment_model(model, scenario.terrain, scenario.setup.index.ramp_geoms, draw,
                                            None if draw is None else pert.model_addresses(model))


def _point_velocity(model, data, geom: int, point: np.ndarray) -> np.ndarray:
    """World velocity [m/s] of the point ``point`` moving with geom ``geom``'s body (zero on the world body)."""
    if model.geom_bodyid[geom] == 0:
        return np.zeros(3)
    velocity = np.zeros(6)  # [angular, linear] at the geom's centre, world axes
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_GEOM, geom, velocity, 0)
    return velocity[3:] + np.cross(velocity[:3], point - data.geom_xpos[geom])


def first_slip(model, traj, push: np.ndarray, speed_m_s: float = SLIP_SPEED_M_S,
               min_load_n: float = SLIP_MIN_LOAD_N, settle_steps: int = SLIP_SETTLE_STEPS) -> Slip | None:
    """The first step at which a settled, loaded foot or wheel contact slides (module docstring).

    Args:
      model: the rollout's C MjModel (``run_model``).
      traj: a ``rollout.StepRecord`` of one rollout recorded every control step, leaves (T, ...).
      push: (T, 3) the push on the torso at each step [N] (``pushed_steps``).
      speed_m_s: the sliding speed above which a loaded contact slips [m/s].
      min_load_n: the normal force above which a geom carries load [N].
      settle_steps: how many steps in a row a geom must have carried load before it can slip.

    Returns:
      The ``Slip``, or None when nothing slips or the recorded state turns non-finite first.
    """
    watched = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name): name for name in CONTACT_GEOMS}
    watched.pop(-1, None)
    loaded_for = dict.fromkeys(watched, 0)  # consecutive steps each geom has carried load, up to the last one
    data = mujoco.MjData(model)
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    force = np.zeros(6)
    qpos, qvel = np.asarray(traj.qpos, np.float64), np.asarray(traj.qvel, np.float64)
    applied = np.asarray(traj.applied_torques, np.float64)
    for k in range(len(qpos)):
        if not (np.all(np.isfinite(qpos[k])) and np.all(np.isfinite(qvel[k])) and np.all(np.isfinite(applied[k]))):
            return None  # the state diverged before anything slipped: first_nonfinite says when
        data.qpos[:], data.qvel[:] = qpos[k], qvel[k]
        data.ctrl[:] = np.clip(applied[k], low, high)  # as backend_mujoco clips them
        data.xfrc_applied[:] = 0.0
        data.xfrc_applied[torso, :3] = push[k]
        mujoco.mj_forward(model, data)
        load, speed = dict.fromkeys(watched, 0.0), dict.fromkeys(watched, 0.0)
        for i in range(data.ncon):
            contact = data.contact[i]
            mine = [g for g in (contact.geom1, contact.geom2) if g in watched]
            if not mine:
                continue
            mujoco.mj_contactForce(model, data, i, force)
            point, normal = np.asarray(contact.pos), np.asarray(contact.frame[:3])
            relative = (_point_velocity(model, data, contact.geom1, point)
                        - _point_velocity(model, data, contact.geom2, point))
            tangential = float(np.linalg.norm(relative - np.dot(relative, normal) * normal))
            for g in mine:
                load[g] += float(force[0])
                speed[g] = max(speed[g], tangential)
        for g in watched:
            settled = loaded_for[g] >= settle_steps
            loaded_for[g] = loaded_for[g] + 1 if load[g] > min_load_n else 0
            if settled and load[g] > min_load_n and speed[g] > speed_m_s:
                return Slip(k, watched[g], speed[g], load[g])
    return None


def find_events(model, traj, draw: pert.Perturbation | None = None, robot_value: Robot | None = None) -> dict:
    """``metrics.json``'s ``events`` of one rollout.

    Args:
      model: the rollout's C MjModel (``run_model``).
      traj: a ``rollout.StepRecord`` of one rollout recorded every control step, leaves (T, ...).
      draw: the rollout's unbatched ``Perturbation`` (its push), or None.
      robot_value: the robot (default: the paper's): its control period, joint ranges and weight (the slip load
        threshold is ``SLIP_MIN_LOAD_N`` x ``Robot.weight_scale``).

    Returns:
      ``EVENT_KEYS`` -> value: ``push_s`` ``[t0, t1]`` [s], ``first_joint_stop_s`` [s], ``first_joint_stop_joint``
      (a joint name), ``first_slip_s`` [s], ``first_slip_contact`` (a geom name), ``first_nonfinite_s`` [s]; each
      None when the event did not happen.
    """
    robot_value = resolve(robot_value)
    dt = robot_value.control_dt_s
    push = pushed_steps(draw, len(traj.time), dt)
    stop = first_joint_stop(traj.joint_angles, robot_value)
    slip = first_slip(model, traj, push, min_load_n=SLIP_MIN_LOAD_N * robot_value.weight_scale)
    nonfinite = first_nonfinite(traj)
    return {"push_s": push_interval(push, dt),
            "first_joint_stop_s": None if stop is None else step_time(stop[0], dt),
            "first_joint_stop_joint": None if stop is None else stop[1],
            "first_slip_s": None if slip is None else step_time(slip.step, dt),
            "first_slip_contact": None if slip is None else slip.contact,
            "first_nonfinite_s": None if nonfinite is None else step_time(nonfinite, dt)}
