"""``tecvp record``: a simulated robot variant's run written as a log (``log.py``), the source of the tests and
the demo of identification.

The run is ``tecvp simulate SCENARIO --perturb KEY=VALUE,... --seed N`` on the ``mujoco`` backend (draw 0 of
that one-sample spec, ``sim/simulate.py``). The log holds what the robot's own controller read at every
control step: the state at the step's start with the draw's encoder quantisation and sensor noise (the very
numbers ``perturbations.sensed_observation`` gave the controller, from the draw's noise stream), and the
torques it commanded (before the draw's latency and motor strength act on them). The IMU's quaternion is the
noisy attitude, its rate the body-frame angular velocity plus the IMU rate noise; the torso's position and
velocity (frame C's origin, world axes) carry the torso noise keys, or are left out (``torso=False``: a
robot without motion capture or a state estimator).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from tecvp_jax.identify import log as log_lib
from tecvp_jax.model import robot
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.sim import scenarios
from tecvp_jax.sim import simulate as sim_lib
from tecvp_jax.store.gains_io import gains_to_dict
from tecvp_jax.tuning import replay


def _quat_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions w, x, y, z of (N, 3, 3) rotation matrices (MuJoCo's conversion), w >= 0."""
    out = np.empty((rotation.shape[0], 4))
    for i, r in enumerate(rotation):
        mujoco.mju_mat2Quat(out[i], np.ascontiguousarray(r, np.float64).reshape(9))
    return out * np.where(out[:, :1] < 0, -1.0, 1.0)


def _matrix_from_quat(quat: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices of (N, 4) quaternions w, x, y, z."""
    out = np.empty((quat.shape[0], 9))
    for i, qt in enumerate(np.asarray(quat, np.float64)):
        mujoco.mju_quat2Mat(out[i], qt / np.linalg.norm(qt))
    return out.reshape(-1, 3, 3)


def sensed_columns(qpos: np.ndarray, qvel: np.ndarray, index: robot.ModelIndex, draw, spec, torso: bool = True) -> dict:
    """The log's columns (but time and torques) of the states as draw ``draw``'s sensors read them (module docstring).

    Args:
      qpos: (N, nq) positions at control steps 0..N-1.
      qvel: (N, nv) velocities.
      index: the model's index of the leg joints and the active wheel.
      draw: the ``Perturbation`` (its encoder resolution and noise levels).
      spec: its ``PerturbationSpec`` (which keys it sets).
      torso: include the torso's position and velocity columns.

    Returns:
      Column name -> (N,) float64, in the log's units (``log.py``).
    """
    steps = qpos.shape[0]
    q = qpos[:, index.leg_qpos.reshape(-1)].astype(np.float64)
    qd = qvel[:, index.leg_qvel.reshape(-1)].astype(np.float64)
    wheel = qvel[:, index.active_wheel_qvel].astype(np.float64)
    rotation = _matrix_from_quat(qpos[:, 3:7])
    gyro = qvel[:, 3:6].astype(np.float64)
    pos, vel = qpos[:, 0:3].astype(np.float64), qvel[:, 0:3].astype(np.float64)
    res = float(draw.encoder_resolution_rad) if spec.has("encoder_resolution_rad") else 0.0
    if res > 0:
        q = np.round(q / res) * res
    if spec.noise_on:
        n = np.asarray(jax.vmap(lambda k: pert.step_normals(jnp.asarray(draw.noise_key), k, pert.NOISE_SIZE))(
            jnp.arange(steps, dtype=jnp.int32)), np.float64)
        q = q + float(draw.joint_angle_noise_rad) * n[:, 0:12]
        qd = qd + float(draw.joint_rate_noise_rad_s) * n[:, 12:24]
        wheel = wheel + float(draw.joint_rate_noise_rad_s) * n[:, 24]
        small = np.asarray(jax.vmap(pert.small_rotation)(jnp.asarray(float(draw.imu_attitude_noise_rad) * n[:, 25:28],
                                                                      jnp.float32)), np.float64)
        rotation = rotation @ small
        gyro = gyro + float(draw.imu_rate_noise_rad_s) * n[:, 28:31]
        pos = pos + float(draw.torso_position_noise_m) * n[:, 31:34]
        vel = vel + float(draw.torso_velocity_noise_m_s) * n[:, 34:37]
    cols = {}
    cols.update({c: q[:, i] for i, c in enumerate(log_lib.ANGLE_COLUMNS)})
    cols.update({c: qd[:, i] for i, c in enumerate(log_lib.RATE_COLUMNS)})
    cols[log_lib.WHEEL_COLUMN] = wheel
    quat = _quat_from_matrix(rotation)
    cols.update({c: quat[:, i] for i, c in enumerate(log_lib.QUAT_COLUMNS)})
    cols.update({c: gyro[:, i] for i, c in enumerate(log_lib.GYRO_COLUMNS)})
    if torso:
        cols.update({c: pos[:, i] for i, c in enumerate(log_lib.POS_COLUMNS)})
        cols.update({c: vel[:, i] for i, c in enumerate(log_lib.VEL_COLUMNS)})
    return cols


def terrain_metadata(scenario_name: str, variant: str | None, slope_deg: float | None) -> dict:
    """The log's ``terrain`` entry: the ground of the paper's scenario (its ramps).

    ``windows.environment`` rebuilds that ground from it.

    Args:
      scenario_name: the scenario.
      variant: its variant (``wheeled_slope`` only).
      slope_deg: its slope [deg] (``wheeled_slope`` only).

    Returns:
      ``{"scenario": name}``, with ``variant`` and ``slope_deg`` for ``wheeled_slope``.
    """
    if scenario_name != "wheeled_slope":
        return {"scenario": scenario_name}
    return {"scenario": scenario_name, "variant": variant, "slope_deg": float(slope_deg)}


def record_log(scenario_name: str, gains, gains_name: str, perturb: str, seed: int = 0, duration_s: float | None = None,
               variant: str | None = None, slope_deg: float | None = None, periods: int | None = None,
               torso: bool = True, robot_file: str | None = None,
               robot_value=None) -> tuple[log_lib.RobotLog, dict]:
    """The log of one simulated run and its metrics (module docstring).

    Args:
      scenario_name: the scenario (``tripod``, ``wheeled_slope``, ...).
      gains: the TeCVP gain set the controller runs.
      gains_name: what the metadata's ``gains_file`` records (a file or a gain set's name).
      perturb: ``--perturb``'s text (``tuning/replay.perturb_spec``); empty: the ideal robot, noiseless.
      seed: the spec's seed.
      duration_s: the run's length [s], or None for the scenario's.
      variant: ``wheeled_slope``'s variant, or None for its default.
      slope_deg: ``wheeled_slope``'s slope [deg], or None for its default.
      periods: ``tripod``'s gait periods, or None for its default.
      torso: log the torso's position and velocity.
      robot_file: the robot file ``robot_value`` came from, recorded in the metadata.
      robot_value: the ``Robot``; None: the paper's.

    Returns:
      (the checked ``RobotLog`` on the control period, the run's metrics).

    Raises:
      ReplayError: a bad ``perturb`` text.
    """
    spec = replay.perturb_spec(perturb, seed) if perturb else None
    mj_model = sim_lib.replay_model(spec, robot_value)
    defaults = scenarios.default_config(scenario_name, robot_value)
    dt = robot.resolve(robot_value).control_dt_s
    if scenario_name == "wheeled_slope":
        variant = defaults.variant if variant is None else variant
        slope_deg = defaults.slope_deg if slope_deg is None else slope_deg
    scenario = scenarios.make_scenario(scenario_name, variant=variant, slope_deg=slope_deg, periods=periods,
                                       mj_model=mj_model, duration_s=duration_s, robot=robot_value)
    result = sim_lib.simulate(scenario, gains, record_every=1, mj_model=mj_model, backend="mujoco",
                              perturbations=spec, draw_index=0)
    traj = result.trajectory
    qpos, qvel = np.asarray(traj.qpos, np.float64), np.asarray(traj.qvel, np.float64)
    if spec is None:
        spec_used = pert.make_spec(1, seed, {})
        draw = pert.nominal_draw(spec_used)
    else:
        spec_used, draw = spec, result.draw
    cols = {"time_s": np.arange(qpos.shape[0]) * dt}
    torques = np.asarray(traj.torques, np.float64)
    cols.update({c: torques[:, i] for i, c in enumerate(log_lib.TORQUE_COLUMNS)})
    cols.update(sensed_columns(qpos, qvel, scenario.setup.index, draw, spec_used, torso))
    meta = {"schema": log_lib.SCHEMA, "controller": "tecvp", "gains_file": gains_name, "gains": gains_to_dict(gains),
            "robot": robot_file, "terrain": terrain_metadata(scenario_name, variant, slope_deg),
            "control_dt_s": dt,
            "source": {"simulated": {"scenario": scenario_name, "perturb": perturb, "seed": int(seed),
                                     "duration_s": float(qpos.shape[0] * dt), "status":
                                     result.metrics["status"]}}}
    return log_lib.from_columns("", cols, meta, dt), result.metrics
