"""The replay problem: every window of every log through a candidate model (``Problem``: residuals scaled per
channel, the block finite-difference Jacobian, the free initial torso states), and a fit's result (``Fit``)."""

from __future__ import annotations

import io
from typing import NamedTuple

import mujoco
import mujoco.rollout as mj_rollout
import numpy as np
from mujoco import minimize

from tecvp_jax.identify import log as log_lib
from tecvp_jax.identify.settings import Settings
from tecvp_jax.identify.windows import (
    Windows,
    build_model,
    environment,
    make_windows,
    rolling_wheel_rates,
    signal_names,
    window_starts,
)
from tecvp_jax.model import robot
from tecvp_jax.sim import backend_mujoco

# residual channels: scale of each (a model error of this size weighs 1)
CHANNEL_SCALES = {"q": 1e-3, "qd": 0.02, "wheel": 0.5, "attitude": 1e-3, "gyro": 0.01, "pos": 1e-3, "vel": 0.01}


FD_FRACTION = 1e-3


# a log without the torso's position and velocity: each window's initial torso state [z, vx, vy, vz] is fitted
FREE_STATE = 4


FREE_STATE_FD = np.array([1e-5, 1e-4, 1e-4, 1e-4])  # finite-difference steps [m, m/s, m/s, m/s]


FREE_STATE_SCALE = np.array([1e-3, 0.05, 0.05, 0.05])


def attitude_error(q_pred: np.ndarray, q_meas: np.ndarray) -> np.ndarray:
    """The rotation vector of q_meas^-1 q_pred (small angle: twice the vector part, sign of the shorter way).

    Args:
      q_pred: (..., 4) predicted unit quaternions w, x, y, z.
      q_meas: (..., 4) measured ones.

    Returns:
      (..., 3) [rad].
    """
    w1, v1 = q_meas[..., :1], q_meas[..., 1:]
    w2, v2 = q_pred[..., :1], q_pred[..., 1:]
    w = w1 * w2 + np.sum(v1 * v2, axis=-1, keepdims=True)  # conj(q1) * q2
    v = w1 * v2 - w2 * v1 - np.cross(v1, v2)
    return 2.0 * v * np.sign(np.where(w == 0, 1.0, w))


class Problem:
    """The windows of every log and what replays them (``residual_vectors``).

    Each log gets its ground (``windows.environment``), its fitted windows (``window_starts``) and its held-out
    window; a log without torso columns has the free initial torso state [z, vx, vy, vz] of each window.

    Args:
      logs: the logs (all with or all without torso columns).
      settings: the fit's settings.
      names: the fitted parameter names.
    """

    def __init__(self, logs: list[log_lib.RobotLog], settings: Settings, names: list[str]):
        self.logs, self.settings, self.names = logs, settings, names
        base = robot.load_mj_model(settings.robot)
        self.envs = [environment(log, base, settings.robot) for log in logs]
        self.fit_windows, self.held_windows = [], []
        for i, (log, env) in enumerate(zip(logs, self.envs)):
            starts, held = window_starts(log.steps, settings)
            self.fit_windows.append(make_windows(log, i, starts, env, settings, False))
            self.held_windows.append(make_windows(log, i, np.array([held]), env, settings, True))
        self.free_velocity = [not log.has_torso for log in logs]
        self.steps = int(round(settings.window_s / settings.dt_s))
        threads = settings.threads or backend_mujoco.thread_count()
        self.datas = [mujoco.MjData(self.envs[0].model) for _ in range(threads)]
        self.state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.nstate = mujoco.mj_stateSize(self.envs[0].model, self.state_spec)
        self.channels = signal_names(logs[0].has_torso)
        self.masks = [np.ones(w.starts.size) for w in self.fit_windows]  # 0: a window left out (jackknife)

    # -- velocity parameters (logs without a torso): one (3,) initial velocity per fitted window
    def velocity_slices(self) -> list[slice | None]:
        """Per log, its fitted windows' slice of the flat free-state vector (4 values per window).

        A log with a torso has none.

        Returns:
          One ``slice`` or None per log.
        """
        out, at = [], 0
        for i, w in enumerate(self.fit_windows):
            if self.free_velocity[i]:
                out.append(slice(at, at + FREE_STATE * w.starts.size))
                at += FREE_STATE * w.starts.size
            else:
                out.append(None)
        return out

    def held_slices(self) -> list[slice | None]:
        """Like ``velocity_slices`` for the held-out windows (one per log)."""
        out, at = [], 0
        for i in range(len(self.logs)):
            out.append(slice(at, at + FREE_STATE) if self.free_velocity[i] else None)
            at += FREE_STATE if self.free_velocity[i] else 0
        return out

    def held_states(self, values: dict, latency: int) -> np.ndarray | None:
        """Without a logged torso: the held-out windows' initial [z, vx, vy, vz] fitted for the model of ``values``.

        Its parameters are fixed, so that the held-out residual judges the parameters, not a guessed start.

        Args:
          values: parameter name -> value of the model.
          latency: the latency [control steps].

        Returns:
          (4 x free-state logs,) [m, m/s, m/s, m/s]; None when every log has a torso.
        """
        parts = [np.r_[w.qpos[0, 2], w.qvel[0, 0:3]] for i, w in enumerate(self.held_windows) if self.free_velocity[i]]
        if not parts:
            return None
        x0 = np.concatenate(parts)

        def residual(x):  # x: (n, k) candidates, one rollout call for all
            x = x.reshape(x0.size, -1)
            models = [[m] * x.shape[1] for m in (log_models[0] for log_models in self.models([values]))]
            preds = self.predicted(models, latency, x.T, held=True)
            return np.stack([np.concatenate([self.residuals(p, w.measured).reshape(-1)
                                             for p, w in zip(pred, self.held_windows)]) for pred in preds], axis=1)

        scale = np.tile(FREE_STATE_SCALE, x0.size // FREE_STATE)
        x, _ = minimize.least_squares(x0, residual, bounds=[x0 - 1.0, x0 + 1.0], x_scale=scale, eps=1e-6,
                                      max_iter=30, verbose=0, output=io.StringIO())
        return np.asarray(x, np.float64).reshape(-1)

    def initial_velocities(self) -> np.ndarray:
        """The first guess of every free-state window's initial [z, vx, vy, vz] (``windows.make_windows``).

        Returns:
          (4 x free-state windows,) [m, m/s, m/s, m/s], in the order of ``velocity_slices``; (0,) when every log has
          a torso.
        """
        parts = [np.column_stack([w.qpos[:, 2], w.qvel[:, 0:3]]).reshape(-1) for i, w in enumerate(self.fit_windows)
                 if self.free_velocity[i]]
        return np.concatenate(parts) if parts else np.zeros(0)

    def _states(self, windows: Windows, velocity: np.ndarray | None) -> np.ndarray:
        env = self.envs[windows.log_index]
        qpos, qvel = windows.qpos.copy(), windows.qvel.copy()
        if velocity is not None:  # [z, vx, vy, vz] per window
            free = velocity.reshape(-1, FREE_STATE)
            qpos[:, 2] = free[:, 0]
            qvel[:, 0:3] = free[:, 1:4]
            qvel = np.stack([rolling_wheel_rates(env, qp, qv) for qp, qv in zip(qpos, qvel)])
        d = mujoco.MjData(env.model)
        out = np.zeros((windows.starts.size, self.nstate))
        for i in range(windows.starts.size):
            d.time = float(self.logs[windows.log_index].time_s[windows.starts[i]])
            d.qpos[:] = qpos[i]
            d.qvel[:] = qvel[i]
            mujoco.mj_getState(env.model, d, out[i], self.state_spec)
        return out

    def _controls(self, windows: Windows, latency: int) -> np.ndarray:
        tau = self.logs[windows.log_index].torques_nm
        rows = windows.starts[:, None] + np.arange(self.steps)[None, :] - latency
        return tau[np.clip(rows, 0, tau.shape[0] - 1)]

    def predicted(self, models_per_log: list, latency: int, velocities: np.ndarray | None, held: bool = False):
        """The predicted signals of each log's windows, for one or several candidates in one ``mujoco.rollout`` call.

        Args:
          models_per_log: per log, one ``MjModel`` per candidate (``models``).
          latency: the latency [control steps]: each step replays the command logged ``latency`` rows earlier.
          velocities: (candidates, free-state values) initial torso states, or None for the windows' own.
          held: the held-out windows instead of the fitted ones.

        Returns:
          [candidate][log] (w, k, C) signals at the compared steps (channel units, the attitude as a quaternion).
        """
        windows = self.held_windows if held else self.fit_windows
        slices = self.held_slices() if held else self.velocity_slices()
        candidates = len(models_per_log[0])
        models, states, controls, warms, shapes = [], [], [], [], []
        for c in range(candidates):
            for i, w in enumerate(windows):
                vel = None
                if self.free_velocity[i] and velocities is not None:
                    vel = velocities[c, slices[i]]
                states.append(self._states(w, vel))
                controls.append(self._controls(w, latency))
                warms.append(w.warmstart)
                models += [models_per_log[i][c]] * w.starts.size
                shapes.append((c, i, w.starts.size))
        state, _ = mj_rollout.rollout(models, self.datas, np.concatenate(states), np.concatenate(controls),
                                      initial_warmstart=np.concatenate(warms), nstep=self.steps)
        m = self.envs[0].model
        idx = self.envs[0].index
        every = self.settings.residual_every
        compared = np.arange(every, self.steps + 1, every) - 1  # rollout row j is the state after step j
        state = state[:, compared]
        qpos = state[..., 1:1 + m.nq]
        qvel = state[..., 1 + m.nq:1 + m.nq + m.nv]
        parts = [qpos[..., idx.leg_qpos.reshape(-1)], qvel[..., idx.leg_qvel.reshape(-1)],
                 qvel[..., idx.active_wheel_qvel, None], qpos[..., 3:7], qvel[..., 3:6]]
        if self.logs[0].has_torso:
            parts += [qpos[..., 0:3], qvel[..., 0:3]]
        signals = np.concatenate(parts, axis=-1)
        out = [[None] * len(windows) for _ in range(candidates)]
        at = 0
        for c, i, n in shapes:
            out[c][i] = signals[at:at + n]
            at += n
        return out

    def residuals(self, predicted: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """The scaled residual of predicted minus measured signals (the attitude as 3 components).

        Args:
          predicted: (w, k, C) signals (``predicted``).
          measured: (w, k, C) logged signals.

        Returns:
          (w, k, C - 1), each channel divided by its ``CHANNEL_SCALES`` entry (dimensionless).
        """
        scales = np.array([CHANNEL_SCALES[c] for c in self.channels])
        a = slice(25, 29)
        att = attitude_error(predicted[..., a], measured[..., a])
        diff = np.concatenate([predicted[..., :25] - measured[..., :25], att,
                               predicted[..., 29:] - measured[..., 29:]], axis=-1)
        return diff / scales

    def models(self, values_list: list[dict]) -> list[list]:
        """One model build per (log ground, candidate).

        Args:
          values_list: per candidate, parameter name -> value.

        Returns:
          [per log: [model per candidate]].
        """
        return [[build_model(env, v) for v in values_list] for env in self.envs]

    def residual_vectors(self, values_list: list[dict], latency: int, velocities: np.ndarray | None,
                         held: bool = False) -> list[list[np.ndarray]]:
        """Flat scaled residuals per candidate and log; a fitted window left out (``masks`` 0) counts as zeros.

        Args:
          values_list: per candidate, parameter name -> value.
          latency: the latency [control steps].
          velocities: (candidates, free-state values) initial torso states, or None.
          held: the held-out windows instead of the fitted ones.

        Returns:
          [candidate][log] (w x k x (C - 1),) residuals.
        """
        preds = self.predicted(self.models(values_list), latency, velocities, held)
        windows = self.held_windows if held else self.fit_windows
        masks = [np.ones(w.starts.size) for w in windows] if held else self.masks
        return [[(self.residuals(p[i], windows[i].measured) * masks[i][:, None, None]).reshape(-1)
                 for i in range(len(windows))] for p in preds]


class Fit(NamedTuple):
    """One least-squares fit: the physical parameters and window states at the optimum, its cost and Jacobian."""
    x: np.ndarray  # the free physical parameters' values
    velocities: np.ndarray
    cost: float  # sum of squared scaled residuals
    residual_count: int
    jacobian: np.ndarray  # at the optimum (residuals x (params + velocities))
    residuals: list  # per log, at the optimum
    trace: dict  # objective per iteration (sysid's optimize extras)


def window_rows(problem: Problem) -> int:
    """The residual rows of one window: its compared steps x the residual channels.

    Args:
      problem: the replay problem.

    Returns:
      The row count.
    """
    return len(np.arange(problem.settings.residual_every, problem.steps + 1, problem.settings.residual_every)) * len(
        problem.channels)


def row_owners(problem: Problem) -> np.ndarray:
    """For each row of the flat residual: the index of its window among the free-velocity windows.

    Args:
      problem: the replay problem.

    Returns:
      (rows,) int, -1 for a window of a log with a torso.
    """
    owners, window = [], 0
    per = len(np.arange(problem.settings.residual_every, problem.steps + 1, problem.settings.residual_every))
    width = len(problem.channels)
    for i, w in enumerate(problem.fit_windows):
        n = w.starts.size
        if problem.free_velocity[i]:
            owners.append(np.repeat(np.arange(window, window + n), per * width))
            window += n
        else:
            owners.append(np.full(n * per * width, -1))
    return np.concatenate(owners)
