"""The logs cut into replay windows: the model a log's robot runs on (``Environment``, ``build_model``), the
windows' starts, their logged signals and initial states (``make_windows``)."""

from __future__ import annotations

import os
from typing import NamedTuple

import mujoco
import numpy as np

from tecvp_jax.identify import log as log_lib
from tecvp_jax.identify.keys import IdentifyError
from tecvp_jax.identify.settings import Settings
from tecvp_jax.model import robot
from tecvp_jax.sim import events, scenarios
from tecvp_jax.sim import perturbations as pert


class Environment(NamedTuple):
    """The ground a log was recorded on with the nominal robot: its model, perturbation addresses and index."""
    model: object  # MjModel: the ground of the log, nominal robot, mj_setConst done
    addresses: object  # perturbations.ModelAddresses
    index: robot.ModelIndex


def environment(log: log_lib.RobotLog, base=None, robot_value=None) -> Environment:
    """The nominal robot on the ground of ``log``'s metadata ``terrain``.

    The ground is flat unless the terrain names the paper's ``wheeled_slope`` with its variant and slope: then the
    ramps' poses and contact pairs of that scenario, placed for this robot.

    Args:
      log: the log.
      base: the robot's ``MjModel``, or None to load it.
      robot_value: a ``Robot``; None: the paper's.

    Returns:
      The ``Environment``.

    Raises:
      IdentifyError: ``terrain.scenario`` is not a known scenario.
    """
    base = robot.load_mj_model(robot_value) if base is None else base
    terrain = log.metadata.get("terrain") or {}
    name = terrain.get("scenario") or "tripod"
    if name not in scenarios.SCENARIOS:
        raise IdentifyError(f"{os.path.basename(log.path)}: metadata terrain.scenario must be one of "
                            f"{', '.join(scenarios.SCENARIOS)} or null, got {name!r}")
    kwargs = {}
    if name == "wheeled_slope":
        kwargs = {"variant": terrain.get("variant"), "slope_deg": terrain.get("slope_deg")}
    scenario = scenarios.make_scenario(name, mj_model=base, duration_s=0.01, robot=robot_value, **kwargs)
    model = events.run_model(base, scenario)
    return Environment(model, pert.model_addresses(model), robot.model_index(model))


def build_model(env: Environment, values: dict):
    """``env``'s model with the perturbation values ``values``, its derived constants recomputed (``mj_setConst``).

    Args:
      env: the log's environment.
      values: fit parameter name -> value (each key's unit; per-leg link errors as ``<key>.<leg>`` [m]); every key
        left out is nominal.

    Returns:
      A new ``MjModel``.
    """
    p = pert.nominal_draw(pert.make_spec(1, 0, {}))
    links = np.zeros((robot.NUM_LEGS, 2))
    for name, value in values.items():
        base, _, leg = name.partition(".")
        column = {"thigh_length_error_m": 0, "shank_length_error_m": 1}.get(base)
        if column is not None:
            rows = [robot.LEG_NAMES.index(leg)] if leg else slice(None)
            links[rows, column] += value
    offset = np.array([values.get("payload_offset_x_m", 0.0), values.get("payload_offset_y_m", 0.0)])
    p = p._replace(payload_kg=np.asarray(values.get("payload_kg", 0.0)), payload_offset_m=offset,
                   friction=np.asarray(values.get("friction", np.nan)),
                   joint_damping_scale=np.asarray(values.get("joint_damping_scale", 1.0)),
                   joint_armature_scale=np.asarray(values.get("joint_armature_scale", 1.0)),
                   motor_strength_scale=np.asarray(values.get("motor_strength_scale", 1.0)),
                   link_length_error_m=links)
    model = pert.perturbed_mj_model(env.model, p, env.addresses)
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


class Windows(NamedTuple):
    """The windows of one log: start rows, the initial state of each, the measured signals after it."""

    log_index: int
    starts: np.ndarray  # (w,) row of each window's initial state
    qpos: np.ndarray  # (w, nq) initial state (torso velocity: the logged one or the first guess)
    qvel: np.ndarray  # (w, nv)
    warmstart: np.ndarray  # (w, nv)
    measured: np.ndarray  # (w, k, C) the logged signals at the compared steps (channel units)
    held_out: bool


def window_starts(steps: int, settings: Settings) -> tuple[np.ndarray, int]:
    """The fitted windows' starts and the held-out window's start, in rows of a log.

    Starts lie every ``stride_s`` from row max(``max_latency_steps``, 1), each with a whole window after it; the
    last is held out.

    Args:
      steps: the log's rows.
      settings: the fit's settings.

    Returns:
      ((n,) int rows of the fitted windows, the held-out window's row or -1 when there is no start at all).
    """
    w = int(round((settings.starts_window_s or settings.window_s) / settings.dt_s))
    stride = int(round(settings.stride_s / settings.dt_s))
    first = max(settings.max_latency_steps, 1)
    last = steps - w - 1
    starts = np.arange(first, last + 1, stride)
    return starts[:-1], int(starts[-1]) if starts.size else -1


def signal_names(has_torso: bool) -> list[str]:
    """The residual channel of each signal column (``CHANNEL_SCALES``' keys), the attitude as 3 components.

    Args:
      has_torso: the log has the torso's position and velocity.

    Returns:
      31 names, or 37 with the torso.
    """
    names = ["q"] * 12 + ["qd"] * 12 + ["wheel"] + ["attitude"] * 3 + ["gyro"] * 3
    return names + (["pos"] * 3 + ["vel"] * 3 if has_torso else [])


def logged_signals(log: log_lib.RobotLog, rows: np.ndarray) -> np.ndarray:
    """The log's signals at ``rows`` (attitude as the quaternion, expanded by ``attitude_error``).

    Args:
      log: the log.
      rows: (m,) int rows.

    Returns:
      (m, C) float64: 12 joint angles [rad], 12 joint rates [rad/s], the wheel rate [rad/s], the quaternion (4),
      the IMU rate (3) [rad/s], and with a torso its position (3) [m] and velocity (3) [m/s]; C = 32 or 38.
    """
    parts = [log.q_rad[rows], log.qd_rad_s[rows], log.wheel_rate_rad_s[rows, None], log.quat[rows], log.gyro_rad_s[rows]]
    if log.has_torso:
        parts += [log.pos_m[rows], log.vel_m_s[rows]]
    return np.concatenate(parts, axis=-1)


def _stance_height_and_velocity(env: Environment, qpos: np.ndarray, qvel: np.ndarray) -> tuple[float, np.ndarray]:
    """Without a logged torso: (the torso height that puts the lowest foot or wheel on z = 0, the torso
    velocity that keeps that contact still)."""
    m, d = env.model, mujoco.MjData(env.model)
    d.qpos[:] = qpos
    d.qpos[2] = 0.0
    d.qvel[:] = qvel
    d.qvel[0:3] = 0.0
    mujoco.mj_forward(m, d)
    geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in
             [f"{leg}_foot" for leg in robot.LEG_NAMES] + [f"{leg}_wheel" for leg in robot.LEG_NAMES] + ["active_wheel"]]
    geoms = [g for g in geoms if g >= 0]
    bottoms = [d.geom_xpos[g, 2] - m.geom_rbound[g] if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_SPHERE
               else d.geom_xpos[g, 2] - m.geom_size[g, 0] for g in geoms]
    low = int(np.argmin(bottoms))
    velocity = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, geoms[low], velocity, 0)
    return -float(bottoms[low]), -velocity[3:]


def rolling_wheel_rates(env: Environment, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """``qvel`` with each knee wheel in contact turning so that its contact point does not slide.

    The knee wheels' rates are not logged.

    Args:
      env: the log's environment.
      qpos: (nq,) a state's positions.
      qvel: (nv,) its velocities.

    Returns:
      (nv,) a copy of ``qvel`` with the knee wheels' rates [rad/s] set.
    """
    m, d = env.model, mujoco.MjData(env.model)
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    mujoco.mj_forward(m, d)
    out = qvel.copy()
    for leg, name in enumerate(robot.LEG_NAMES):
        geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{name}_wheel")
        if geom < 0:  # this leg carries no knee wheel
            continue
        joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{name}_wheel")
        dof = int(m.jnt_dofadr[joint])
        for c in d.contact[:d.ncon]:
            if geom not in (c.geom1, c.geom2):
                continue
            point, normal = c.pos.copy(), c.frame[:3].copy()
            jacp = np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, jacp, None, point, int(m.geom_bodyid[geom]))
            v = jacp @ out
            tangent = lambda x: x - normal * (x @ normal)  # noqa: E731
            column = tangent(jacp[:, dof])
            if column @ column > 1e-12:
                out[dof] -= (tangent(v) @ column) / (column @ column)
            break
    return out


def make_windows(log: log_lib.RobotLog, log_index: int, starts: np.ndarray, env: Environment, settings: Settings,
                 held_out: bool) -> Windows:
    """The windows of ``log`` that start at ``starts``: their initial states and their logged signals.

    Each initial state is the logged one (the torso's from the first guess without torso columns: the lowest foot
    or wheel on z = 0, kept still), the knee wheels rolling (``rolling_wheel_rates``) and the accelerations'
    warm start from the previous row.

    Args:
      log: the log.
      log_index: its index among the fit's logs.
      starts: (w,) int start rows.
      env: its environment.
      settings: the fit's settings.
      held_out: whether these are held-out windows.

    Returns:
      The ``Windows``.
    """
    idx = env.index
    m = env.model
    w = int(round(settings.window_s / settings.dt_s))
    compared = np.arange(settings.residual_every, w + 1, settings.residual_every)  # steps after the start
    qpos = np.zeros((starts.size, m.nq))
    qvel = np.zeros((starts.size, m.nv))
    warm = np.zeros((starts.size, m.nv))
    for i, k in enumerate(starts):
        qp = np.array(m.qpos0, np.float64)
        qv = np.zeros(m.nv)
        qp[3:7] = log.quat[k]
        qp[idx.leg_qpos.reshape(-1)] = log.q_rad[k]
        qv[idx.leg_qvel.reshape(-1)] = log.qd_rad_s[k]
        qv[idx.active_wheel_qvel] = log.wheel_rate_rad_s[k]
        qv[3:6] = log.gyro_rad_s[k]
        if log.has_torso:
            qp[0:3] = log.pos_m[k]
            qv[0:3] = log.vel_m_s[k]
        else:
            height, velocity = _stance_height_and_velocity(env, qp, qv)
            qp[2] = height
            qv[0:3] = velocity
        qv = rolling_wheel_rates(env, qp, qv)
        previous = np.zeros(m.nv)
        previous[idx.leg_qvel.reshape(-1)] = log.qd_rad_s[k - 1]
        previous[idx.active_wheel_qvel] = log.wheel_rate_rad_s[k - 1]
        previous[3:6] = log.gyro_rad_s[k - 1]
        if log.has_torso:
            previous[0:3] = log.vel_m_s[k - 1]
        else:
            previous[0:3] = qv[0:3]
        moving = np.concatenate([idx.leg_qvel.reshape(-1), [idx.active_wheel_qvel], np.arange(6)])
        warm[i, moving] = (qv[moving] - previous[moving]) / settings.dt_s
        qpos[i], qvel[i] = qp, qv
    measured = np.stack([logged_signals(log, k + compared) for k in starts]) if starts.size else np.zeros((0, 0, 0))
    return Windows(log_index, starts, qpos, qvel, warm, measured, held_out)
