"""``tecvp identify``: the perturbation keys of a robot fitted to its logs with ``mujoco.sysid``.

**Multiple shooting.** A legged robot's open-loop replay drifts within a second (a foot that lands a
millimetre early changes everything after it), so the fit never replays a whole log. It cuts each log into
short windows (``window_s``, default 20 ms, one every ``stride_s``), starts each window from the logged
state and replays the logged commands through the candidate model with plain C MuJoCo (``mujoco.rollout``,
every window and every finite-difference column in one call, one model per column): the commands issued
``latency_steps`` earlier, scaled by the motor strength as the actuators' gain. The residual is the
predicted minus the logged joint angles, joint rates, wheel rate, attitude (as a rotation vector), IMU rate
and, when logged, torso position and velocity, every ``residual_every``-th step, each channel divided by its
scale (``CHANNEL_SCALES``). Where the log has no torso position and velocity, each window's initial torso
height and velocity are four more parameters of the fit (first guess: the lowest foot or wheel on flat
ground, kept still), fitted alone for the nominal robot first; their Jacobian columns are computed for all
windows at once (a window's state moves only its own residual). The knee wheels' rates, never logged, are
set so that a wheel in contact rolls without sliding.

**The fit.** The physical parameters are a ``mujoco.sysid`` ``ParameterDict`` (bounds, nominal values),
fitted by ``sysid.optimize`` (MuJoCo's bounded Levenberg-Marquardt, ``mujoco.minimize``) with the block
finite-difference Jacobian above and a window-robust norm (``WindowCauchy``): on the wheeled logs a few
windows flip the active wheel from grip to slip for a slightly wrong model and made the plain quadratic fit
stall far from the optimum (measured: cost 250 against 19 at the optimum on 20 ms windows, 1655 on 50 ms).
Longer windows carry more information but a rougher cost: ``--window-s`` longer than ``coarse_window_s``
first fits the short windows and starts the long ones from there. The latency is an integer: it is
*profiled*, the other parameters fitted at every latency from 0 to ``max_latency_steps``; its value is the
best of the profile and its 95 % interval the latencies whose cost lies within the chi-square(1) bound of the
best (3.84 x the residual variance).

**Intervals.** The 95 % half-width of each parameter is the largest of three: ``sysid.calculate_intervals``
(residuals taken as independent), the window-clustered sandwich (``window_intervals``: a window's residuals
share the error of its logged initial state), and a delete-one-log jackknife (``jackknife_half_widths``:
what the logs' different motions disagree on, from refits and from one Gauss-Newton step each; measured, the
first two alone missed the payload on the CI logs, 8.018 +- 0.011 kg for 8 kg).

**Identifiable or not.** A parameter the logs do not constrain shows as a near-null direction of J^T J: its
interval from ``calculate_intervals`` is infinite or wider than ``IDENTIFIABLE_FRACTION`` of its search
range. Such a parameter is frozen at its nominal value (one warning line), the others are fitted again
without it, and ``identified.json`` marks it ``identifiable: false`` with no interval. Only when none of the
asked parameters is identifiable is it an error.

**Held out.** The last window of each log is never fitted: its residual, before (nominal model) and after
the fit, says whether the fit generalises beyond the windows it saw (without a logged torso, its initial
torso state is fitted for each model, the parameters fixed).
"""

from __future__ import annotations

import io
import math
import os
from typing import NamedTuple

import numpy as np

from tecvp_jax._errors import TecvpError
from tecvp_jax.identify import log as log_lib
from tecvp_jax.model import robot

SCHEMA = "tecvp-identified/1"


class IdentifyError(TecvpError, ValueError):
    """Bad input to the fit (one line) or nothing identifiable."""


def check_available() -> None:
    """One line naming the extra when ``mujoco.sysid`` cannot be used (its own imports: absl, tabulate, ...),
    before any log is read."""
    import importlib.util

    missing = [m for m in ("absl", "tabulate", "colorama", "jinja2") if importlib.util.find_spec(m) is None]
    if missing:
        raise IdentifyError(f"tecvp identify needs mujoco.sysid's extra ({', '.join(missing)} missing): "
                            "pip install -e \".[sysid]\"")


class Key(NamedTuple):
    """A fit parameter: its perturbation key, search bounds, nominal value and scale (the finite-difference
    step is ``FD_FRACTION`` of the scale)."""

    name: str
    low: float
    high: float
    nominal: float
    scale: float


# what `--params` takes -> the fit's parameters (perturbation keys of sim/perturbations.py)
ASKABLE = ("payload_kg", "payload_offset_xy_m", "friction", "joint_damping_scale", "joint_armature_scale",
           "motor_strength_scale", "latency_steps", "link_length_error_m")
_KEYS = {
    "payload_kg": Key("payload_kg", -10.0, 60.0, 0.0, 5.0),  # negative: the robot is lighter than its model
    "payload_offset_x_m": Key("payload_offset_x_m", -0.3, 0.3, 0.0, 0.05),
    "payload_offset_y_m": Key("payload_offset_y_m", -0.3, 0.3, 0.0, 0.05),
    "friction": Key("friction", 0.05, 2.0, 1.0, 0.3),  # nominal: the MJCF's 1.0
    "joint_damping_scale": Key("joint_damping_scale", 0.05, 10.0, 1.0, 0.3),
    "joint_armature_scale": Key("joint_armature_scale", 0.05, 10.0, 1.0, 0.3),
    "motor_strength_scale": Key("motor_strength_scale", 0.3, 2.0, 1.0, 0.1),
    "thigh_length_error_m": Key("thigh_length_error_m", -0.05, 0.05, 0.0, 0.005),
    "shank_length_error_m": Key("shank_length_error_m", -0.05, 0.05, 0.0, 0.005),
}
EXPANDS = {"payload_offset_xy_m": ("payload_offset_x_m", "payload_offset_y_m"),
           "link_length_error_m": ("thigh_length_error_m", "shank_length_error_m")}
# residual channels: scale of each (a model error of this size weighs 1)
CHANNEL_SCALES = {"q": 1e-3, "qd": 0.02, "wheel": 0.5, "attitude": 1e-3, "gyro": 0.01, "pos": 1e-3, "vel": 0.01}
FD_FRACTION = 1e-3
# a log without the torso's position and velocity: each window's initial torso state [z, vx, vy, vz] is fitted
FREE_STATE = 4
FREE_STATE_FD = np.array([1e-5, 1e-4, 1e-4, 1e-4])  # finite-difference steps [m, m/s, m/s, m/s]
FREE_STATE_SCALE = np.array([1e-3, 0.05, 0.05, 0.05])
IDENTIFIABLE_FRACTION = 0.1  # a 95 % half-width above this fraction of the search range: not identifiable
CHI2_1_95 = 3.841458820694124  # the 95 % quantile of chi-square with 1 degree of freedom


class Settings(NamedTuple):
    window_s: float = 0.02  # the replayed windows of the final fit [s]
    stride_s: float = 0.1  # one window every stride_s [s]
    residual_every: int = 2  # compare every k-th step of a window
    max_latency_steps: int = 5
    max_iters: int = 30
    per_leg: bool = False
    threads: int = 0  # 0: backend_mujoco.thread_count()
    coarse_window_s: float = 0.02  # the first fit's windows (the same starts), 0: none
    starts_window_s: float | None = None  # the window length that places the starts (default window_s)
    robot: object = None  # the model.robot.Robot of the logs (``--robot``; None: the paper's)

    @property
    def dt_s(self) -> float:
        """The robot's control period, the logs' row spacing [s]."""
        return robot.resolve(self.robot).control_dt_s


def coarse(settings: Settings) -> Settings | None:
    """The settings of the first, short-window fit (None when ``coarse_window_s`` is 0 or not shorter)."""
    if not 0 < settings.coarse_window_s < settings.window_s:
        return None
    every = max(1, int(round(settings.residual_every * settings.coarse_window_s / settings.window_s)))
    return settings._replace(window_s=settings.coarse_window_s, residual_every=every,
                             starts_window_s=settings.window_s)


def fit_keys(asked: list[str], per_leg: bool) -> tuple[list[str], bool]:
    """(the fit's continuous parameter names, whether latency is profiled) of ``--params``."""
    names, latency = [], False
    for key in asked:
        if key == "latency_steps":
            latency = True
            continue
        for name in EXPANDS.get(key, (key,)):
            if per_leg and name in ("thigh_length_error_m", "shank_length_error_m"):
                names += [f"{name}.{leg}" for leg in robot.LEG_NAMES]
            else:
                names.append(name)
    return names, latency


def key_of(name: str) -> Key:
    base = name.split(".")[0]
    k = _KEYS[base]
    return k._replace(name=name)


def parse_params(text: str) -> list[str]:
    """``--params KEY[,KEY...]`` checked: known keys, none twice."""
    keys = [k.strip() for k in text.split(",") if k.strip()]
    if not keys:
        raise IdentifyError(f"--params: give at least one of {', '.join(ASKABLE)}")
    for k in keys:
        if k not in ASKABLE:
            raise IdentifyError(f"--params: unknown key {k!r}; allowed: {', '.join(ASKABLE)}")
    if len(set(keys)) != len(keys):
        raise IdentifyError("--params: a key is given twice")
    return keys


# ----------------------------------------------------------------------------------------------- models


class Environment(NamedTuple):
    model: object  # MjModel: the ground of the log, nominal robot, mj_setConst done
    addresses: object  # perturbations.ModelAddresses
    index: robot.ModelIndex


def environment(log: log_lib.RobotLog, base=None, robot_value=None) -> Environment:
    """The nominal robot (``robot_value``, a ``Robot``; None: the paper's) on the ground of ``log``'s metadata
    ``terrain`` (flat unless it names the paper's ``wheeled_slope`` with its variant and slope: the ramps' poses
    and contact pairs of that scenario, placed for this robot); ``base``: the robot's model."""
    from tecvp_jax.sim import events, scenarios
    from tecvp_jax.sim import perturbations as pert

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
    """``env``'s model with the perturbation values ``values`` (fit parameter name -> value; the others
    nominal), its derived constants recomputed (``mj_setConst``)."""
    import mujoco

    from tecvp_jax.sim import perturbations as pert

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


# ---------------------------------------------------------------------------------------------- windows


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
    """(fitted window starts, held-out window start) in rows of a log of ``steps`` rows."""
    w = int(round((settings.starts_window_s or settings.window_s) / settings.dt_s))
    stride = int(round(settings.stride_s / settings.dt_s))
    first = max(settings.max_latency_steps, 1)
    last = steps - w - 1
    starts = np.arange(first, last + 1, stride)
    return starts[:-1], int(starts[-1]) if starts.size else -1


def signal_names(has_torso: bool) -> list[str]:
    names = ["q"] * 12 + ["qd"] * 12 + ["wheel"] + ["attitude"] * 3 + ["gyro"] * 3
    return names + (["pos"] * 3 + ["vel"] * 3 if has_torso else [])


def logged_signals(log: log_lib.RobotLog, rows: np.ndarray) -> np.ndarray:
    """(len(rows), C) the log's signals (attitude as the quaternion, expanded by ``attitude_error``)."""
    parts = [log.q_rad[rows], log.qd_rad_s[rows], log.wheel_rate_rad_s[rows, None], log.quat[rows], log.gyro_rad_s[rows]]
    if log.has_torso:
        parts += [log.pos_m[rows], log.vel_m_s[rows]]
    return np.concatenate(parts, axis=-1)


def _stance_height_and_velocity(env: Environment, qpos: np.ndarray, qvel: np.ndarray) -> tuple[float, np.ndarray]:
    """Without a logged torso: (the torso height that puts the lowest foot or wheel on z = 0, the torso
    velocity that keeps that contact still)."""
    import mujoco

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


def _rolling_wheel_rates(env: Environment, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """``qvel`` with each knee wheel in contact turning so that its contact point does not slide (the knee
    wheels' rates are not logged)."""
    import mujoco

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
        qv = _rolling_wheel_rates(env, qp, qv)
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


# --------------------------------------------------------------------------------------------- rollouts


def attitude_error(q_pred: np.ndarray, q_meas: np.ndarray) -> np.ndarray:
    """(..., 3) the rotation vector (small angle: twice the vector part) of q_meas^-1 q_pred, both (..., 4)."""
    w1, v1 = q_meas[..., :1], q_meas[..., 1:]
    w2, v2 = q_pred[..., :1], q_pred[..., 1:]
    w = w1 * w2 + np.sum(v1 * v2, axis=-1, keepdims=True)  # conj(q1) * q2
    v = w1 * v2 - w2 * v1 - np.cross(v1, v2)
    return 2.0 * v * np.sign(np.where(w == 0, 1.0, w))


class Problem:
    """The windows of every log and what replays them: ``residual(values, latency, velocities)``."""

    def __init__(self, logs: list[log_lib.RobotLog], settings: Settings, names: list[str]):
        import mujoco

        from tecvp_jax.sim import backend_mujoco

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
        """Without a logged torso: the held-out windows' initial [z, vx, vy, vz] fitted for the model of ``values``
        (its parameters fixed), so that the held-out residual judges the parameters, not a guessed start."""
        from mujoco import minimize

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
        parts = [np.column_stack([w.qpos[:, 2], w.qvel[:, 0:3]]).reshape(-1) for i, w in enumerate(self.fit_windows)
                 if self.free_velocity[i]]
        return np.concatenate(parts) if parts else np.zeros(0)

    def _states(self, windows: Windows, velocity: np.ndarray | None) -> np.ndarray:
        import mujoco

        env = self.envs[windows.log_index]
        qpos, qvel = windows.qpos.copy(), windows.qvel.copy()
        if velocity is not None:  # [z, vx, vy, vz] per window
            free = velocity.reshape(-1, FREE_STATE)
            qpos[:, 2] = free[:, 0]
            qvel[:, 0:3] = free[:, 1:4]
            qvel = np.stack([_rolling_wheel_rates(env, qp, qv) for qp, qv in zip(qpos, qvel)])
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
        """[(w, k, C) predicted signals of each log's windows] for one candidate, several candidates at once
        when ``models_per_log`` holds lists (one model per candidate) and ``velocities`` is (n_cand, nv_par)."""
        import mujoco.rollout as mj_rollout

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
        """(w, k, C') scaled residual of predicted minus measured (the attitude as 3 components)."""
        scales = np.array([CHANNEL_SCALES[c] for c in self.channels])
        a = slice(25, 29)
        att = attitude_error(predicted[..., a], measured[..., a])
        diff = np.concatenate([predicted[..., :25] - measured[..., :25], att,
                               predicted[..., 29:] - measured[..., 29:]], axis=-1)
        return diff / scales

    def models(self, values_list: list[dict]) -> list[list]:
        """[per log: [model per candidate]]: one build per (log ground, candidate)."""
        return [[build_model(env, v) for v in values_list] for env in self.envs]

    def residual_vectors(self, values_list: list[dict], latency: int, velocities: np.ndarray | None,
                         held: bool = False) -> list[list[np.ndarray]]:
        """[candidate][log] flat scaled residuals."""
        preds = self.predicted(self.models(values_list), latency, velocities, held)
        windows = self.held_windows if held else self.fit_windows
        masks = [np.ones(w.starts.size) for w in windows] if held else self.masks
        return [[(self.residuals(p[i], windows[i].measured) * masks[i][:, None, None]).reshape(-1)
                 for i in range(len(windows))] for p in preds]


# ------------------------------------------------------------------------------------------------ fitting


def _values(names: list[str], x: np.ndarray, frozen: dict) -> dict:
    out = dict(frozen)
    out.update({n: float(v) for n, v in zip(names, x)})
    return out


class Fit(NamedTuple):
    x: np.ndarray  # the free physical parameters' values
    velocities: np.ndarray
    cost: float  # sum of squared scaled residuals
    residual_count: int
    jacobian: np.ndarray  # at the optimum (residuals x (params + velocities))
    residuals: list  # per log, at the optimum
    trace: dict  # objective per iteration (sysid's optimize extras)


class WindowCauchy:
    """A ``mujoco.minimize`` norm that robustifies each window's cost s_w = |r_w|^2 / 2 as c log(1 + s_w / c):
    a window whose replay has flipped a contact from grip to slip (a cost 20-100 x the others', measured on the
    wheeled logs) pulls with weight c / (c + s_w) instead of 1, so a few such windows cannot hold the fit away
    from the optimum the others agree on; near the optimum, where every window fits, it is the quadratic
    norm. Gauss-Newton Hessian with those weights (positive semi-definite)."""

    def __init__(self, rows_per_window: int, c: float):
        self.rows, self.c = rows_per_window, float(c)

    def _costs(self, r):
        return 0.5 * np.sum(np.asarray(r).reshape(-1, self.rows) ** 2, axis=1)

    def value(self, r):
        s = self._costs(r)
        return float(np.sum(self.c * np.log1p(s / self.c)))

    def grad_hess(self, r, proj):
        w = 1.0 / (1.0 + self._costs(r) / self.c)
        weights = np.repeat(w, self.rows)[:, None]
        return proj.T @ (weights * r), proj.T @ (weights * proj)


ROBUST_ROUNDS = 3  # outer rounds of the robust fit, each with c from the current windows' costs
ROBUST_C_FACTOR = 3.0  # c = this x the median window cost at the round's start


def fit_at_latency(problem: Problem, free: list[str], frozen: dict, latency: int, x0: np.ndarray, v0: np.ndarray,
                   max_iters: int) -> Fit:
    """Least squares of the free parameters (and window velocities) at one latency with ``sysid.optimize``:
    ``ROBUST_ROUNDS`` rounds of the window-robust norm (``WindowCauchy``), c set from the current windows'
    median cost at each round's start."""
    fit = None
    for _ in range(ROBUST_ROUNDS):
        fit = _fit_once(problem, free, frozen, latency, x0, v0, max_iters)
        if fit.x.size + fit.velocities.size == 0 or (np.allclose(fit.x, x0, rtol=1e-6, atol=0)
                                                     and np.allclose(fit.velocities, v0, rtol=1e-6, atol=0)):
            break
        x0, v0 = fit.x, fit.velocities
    return fit


def _window_rows(problem: Problem) -> int:
    return len(np.arange(problem.settings.residual_every, problem.steps + 1, problem.settings.residual_every)) * len(
        problem.channels)


def _fit_once(problem: Problem, free: list[str], frozen: dict, latency: int, x0: np.ndarray, v0: np.ndarray,
              max_iters: int) -> Fit:
    from mujoco import sysid

    keys = [key_of(n) for n in free]
    params = sysid.ParameterDict()
    for k, value in zip(keys, x0):
        params.add(sysid.Parameter(k.name, float(value), k.low, k.high))
    if v0.size:
        params.add(sysid.Parameter("window_torso_z_m_and_velocity_m_s", v0, v0 - 1.0, v0 + 1.0))
    nx = len(keys)
    steps = np.array([FD_FRACTION * k.scale for k in keys])

    def split(x):
        x = np.asarray(x, np.float64).reshape(-1)
        return x[:nx], x[nx:]

    def flat(x):
        xp, xv = split(x)
        return np.concatenate(problem.residual_vectors([_values(free, xp, frozen)], latency,
                                                       xv[None] if xv.size else None)[0])

    def residual_fn(x, _params):
        return [flat(x)[:, None]], None, None

    def jacobian(x, r):
        xp, xv = split(x)
        r = np.asarray(r).reshape(-1)
        cands, deltas = [], []
        for j in range(nx):
            h = steps[j] if xp[j] + steps[j] <= keys[j].high else -steps[j]
            e = xp.copy()
            e[j] += h
            cands.append((e, xv))
            deltas.append(h)
        blocks = []
        if xv.size:
            for comp in range(FREE_STATE):
                e = xv.copy()
                e[comp::FREE_STATE] += FREE_STATE_FD[comp]
                blocks.append(e)
        values = [_values(free, c[0], frozen) for c in cands] + [_values(free, xp, frozen)] * len(blocks)
        vel = None
        if xv.size:
            vel = np.stack([c[1] for c in cands] + blocks)
        rows = problem.residual_vectors(values, latency, vel) if values else []
        jac = np.zeros((r.size, nx + xv.size))
        for j in range(nx):
            jac[:, j] = (np.concatenate(rows[j]) - r) / deltas[j]
        if xv.size:
            dr = [np.concatenate(rows[nx + comp]) - r for comp in range(FREE_STATE)]
            # a window's velocity moves only its own rows: map each velocity column to its window's rows
            owners = _row_owners(problem)
            for col in range(xv.size):
                comp, window = col % FREE_STATE, col // FREE_STATE
                sel = owners == window
                jac[sel, nx + col] = dr[comp][sel] / FREE_STATE_FD[comp]
        return jac

    x_start = np.concatenate([x0, v0])
    rows = _window_rows(problem)
    costs = 0.5 * np.sum(flat(x_start).reshape(-1, rows) ** 2, axis=1)
    norm = WindowCauchy(rows, max(ROBUST_C_FACTOR * float(np.median(costs)), 1e-9))
    output = io.StringIO()
    from absl import logging as absl_logging  # sysid's own warnings (a start at a bound) are ours to report

    level = absl_logging.get_verbosity()
    absl_logging.set_verbosity(absl_logging.ERROR)
    try:
        opt_params, result = sysid.optimize(params, residual_fn, optimizer="mujoco", verbose=False, jacobian=jacobian,
                                            max_iters=max_iters, output=output, norm=norm,
                                            x_scale=np.concatenate([[k.scale for k in keys],
                                                                    np.tile(FREE_STATE_SCALE, v0.size // FREE_STATE)]))
    finally:
        absl_logging.set_verbosity(level)
    x = np.asarray(result.x, np.float64).reshape(-1) if result.x is not None else x_start
    r = flat(x)
    jac = np.asarray(result.jac) if getattr(result, "jac", None) is not None else jacobian(x[:, None], r[:, None])
    if jac.shape != (r.size, x.size):
        jac = jacobian(x[:, None], r[:, None])
    xp, xv = split(x)
    per_log = problem.residual_vectors([_values(free, xp, frozen)], latency, xv[None] if xv.size else None)[0]
    lines = [line for line in output.getvalue().splitlines() if line.startswith("Terminated")]
    return Fit(xp, xv, float(r @ r), int(r.size), jac, per_log,
               {"objective": [float(o) for o in result.extras.get("objective", [])],
                "candidate": [np.asarray(c, np.float64).reshape(-1)[:nx] for c in result.extras.get("candidate", [])],
                "message": lines[-1] if lines else ""})


def _row_owners(problem: Problem) -> np.ndarray:
    """For each row of the flat residual: the index of its window among the free-velocity windows (-1: none)."""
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


def rms(vectors: list[np.ndarray]) -> float:
    v = np.concatenate([np.asarray(x).reshape(-1) for x in vectors])
    return float(np.sqrt(np.mean(v ** 2))) if v.size else float("nan")


def intervals(fit: Fit, count: int) -> np.ndarray:
    """95 % half-widths of the fit's first ``count`` parameters from ``sysid.calculate_intervals`` (residuals
    taken as independent: inf where J^T J is singular along a parameter)."""
    from mujoco import sysid

    with np.errstate(invalid="ignore", divide="ignore"):  # an all-zero J^T J: every interval infinite
        _, half = sysid.calculate_intervals([np.concatenate(fit.residuals)], fit.jacobian)
    return np.nan_to_num(np.asarray(half, np.float64)[:count], nan=np.inf)


def window_intervals(fit: Fit, problem: Problem, count: int) -> np.ndarray:
    """95 % half-widths that take each window as one independent sample (a cluster-robust "sandwich"
    covariance (J^T J)^-1 (sum_w J_w^T r_w r_w^T J_w) (J^T J)^-1, G / (G - 1) corrected, normal quantile).
    A window's residuals are not independent: the error of its logged initial state (sensor noise, the
    knee wheels' unlogged rates) moves all of them together, so the independent-residual interval of
    ``calculate_intervals`` is too narrow; windows are independent of each other."""
    r = np.concatenate(fit.residuals)
    j = fit.jacobian
    per = len(np.arange(problem.settings.residual_every, problem.steps + 1, problem.settings.residual_every))
    rows = per * len(problem.channels)
    g = r.size // rows
    h = j.T @ j
    try:
        h_inv = np.linalg.pinv(h, rcond=1e-15, hermitian=True)
    except np.linalg.LinAlgError:
        return np.full(count, np.inf)
    meat = np.zeros_like(h)
    for w in range(g):
        s = j[w * rows:(w + 1) * rows].T @ r[w * rows:(w + 1) * rows]
        meat += np.outer(s, s)
    cov = h_inv @ meat @ h_inv * (g / max(g - 1, 1))
    return 1.959963984540054 * np.sqrt(np.maximum(np.diag(cov)[:count], 0.0))


def _groups(problem: Problem) -> list[list[tuple[int, np.ndarray]]]:
    """The jackknife's groups: [(log index, windows left out)] per group, a log each with 3 or more logs, else 3
    interleaved groups of windows."""
    if len(problem.logs) >= 3:
        return [[(g, np.ones(problem.fit_windows[g].starts.size, bool))] for g in range(len(problem.logs))]
    return [[(i, np.arange(w.starts.size) % 3 == g) for i, w in enumerate(problem.fit_windows)] for g in range(3)]


def _jackknife(estimates: np.ndarray) -> np.ndarray:
    import scipy.stats

    g = estimates.shape[0]
    if g < 2:
        return np.full(estimates.shape[1], np.inf)
    variance = (g - 1) / g * np.sum((estimates - estimates.mean(axis=0)) ** 2, axis=0)
    return float(scipy.stats.t.ppf(0.975, g - 1)) * np.sqrt(variance)


def jackknife_half_widths(problem: Problem, free: list[str], frozen: dict, latency: int, fit: Fit,
                          max_iters: int) -> np.ndarray:
    """95 % half-widths from a delete-one-group jackknife (``_groups``): variance (G - 1) / G sum (x_g - mean)^2,
    Student's t with G - 1 degrees of freedom, the larger of two estimates x_g of the fit without group g: the
    fit repeated from the optimum, and one Gauss-Newton step from it, x_g = x - (J_-g^T J_-g)^-1 J_-g^T r_-g (the
    infinitesimal jackknife: it needs no rollout and does not stall where the optimizer stops at once on a rough
    cost, measured with all nine keys free: its refits did not move and the widths missed the truth by 0.3 %).
    Unlike the Jacobian's intervals, it sees what differs between the logs' motions (a bias of the replay that
    one gait shows and another does not), not only the noise."""
    groups = _groups(problem)
    refits, steps = [], []
    r = np.concatenate(fit.residuals)
    j = fit.jacobian
    rows = _window_rows(problem)
    offsets = np.cumsum([0] + [w.starts.size for w in problem.fit_windows])
    for group in groups:
        keep = np.ones(r.size, bool)
        for i, leave in group:
            for w in np.flatnonzero(leave):
                at = (offsets[i] + w) * rows
                keep[at:at + rows] = False
        if not keep.any():
            continue
        jk, rk = j[keep], r[keep]
        step = np.linalg.lstsq(jk, -rk, rcond=None)[0]
        steps.append(fit.x + step[:fit.x.size])
        saved = [m.copy() for m in problem.masks]
        for i, leave in group:
            problem.masks[i] = np.where(leave, 0.0, problem.masks[i])
        try:
            refits.append(fit_at_latency(problem, free, frozen, latency, fit.x, fit.velocities, max_iters).x)
        finally:
            problem.masks = saved
    if not steps:
        return np.full(fit.x.size, np.inf)
    return np.maximum(_jackknife(np.stack(refits)), _jackknife(np.stack(steps)))


# the parameters released only once the others have converged (their valley with the payload is narrow)
GEOMETRY = ("payload_offset_x_m", "payload_offset_y_m", "thigh_length_error_m", "shank_length_error_m")


def staged_fit(problem: Problem, free: list[str], frozen: dict, latency: int, x0: np.ndarray, v0: np.ndarray,
               max_iters: int) -> Fit:
    """``fit_at_latency`` in two stages when geometry is fitted: first with the geometric parameters held at
    their start values, then all of them from there (from the nominal robot at once, the fit stalled in the
    payload-length valley: cost 200 against 31 at the optimum, measured)."""
    geo = [n for n in free if n.split(".")[0] in GEOMETRY]
    if not geo or len(geo) == len(free):
        return fit_at_latency(problem, free, frozen, latency, x0, v0, max_iters)
    start = dict(zip(free, x0))
    dyn = [n for n in free if n not in geo]
    first = fit_at_latency(problem, dyn, {**frozen, **{n: start[n] for n in geo}}, latency,
                           np.array([start[n] for n in dyn]), v0, max_iters)
    start.update(zip(dyn, first.x))
    return fit_at_latency(problem, free, frozen, latency, np.array([start[n] for n in free]), first.velocities,
                          max_iters)


def _profile(problem: Problem, first: Problem | None, free: list[str], frozen: dict, latencies: list[int],
             x_start: np.ndarray, v0: np.ndarray, settings: Settings, say) -> tuple[dict, dict]:
    """({latency: cost}, {latency: Fit}) of the final windows. Multiple shooting's continuation: every latency
    is first fitted on the short windows of ``first`` from ``x_start`` (their residual is nearly linear in
    the parameters: from the nominal robot straight to the truth, where the final windows' cost is rough
    with the active wheel's grip and slip and stalled the optimizer 100x above its optimum, measured); the
    final windows then start from that fit, for the best short-window latency, its neighbours and every
    latency within the short windows' 95 % bound."""
    starts = {lat: (x_start, v0) for lat in latencies}
    candidates = list(latencies)
    if first is not None:
        short = {}
        for lat in latencies:
            short[lat] = staged_fit(first, free, frozen, lat, x_start, v0, settings.max_iters)
            say(f"latency {lat} steps, {first.settings.window_s:g} s windows: cost {short[lat].cost:.6g}"
                + "".join(f", {n} {v:.5g}" for n, v in zip(free, short[lat].x)))
        best = min(short, key=lambda k: (short[k].cost, k))
        s2 = short[best].cost / max(short[best].residual_count - short[best].x.size - short[best].velocities.size, 1)
        candidates = sorted({lat for lat in latencies if short[lat].cost - short[best].cost <= CHI2_1_95 * s2}
                            | {lat for lat in (best - 1, best, best + 1) if lat in latencies})
        starts = {lat: (short[lat].x, short[lat].velocities) for lat in latencies}
    profile, fits = {}, {}
    for lat in candidates:
        fit = staged_fit(problem, free, frozen, lat, *starts[lat], settings.max_iters)
        profile[lat], fits[lat] = fit.cost, fit
        say(f"latency {lat} steps, {settings.window_s:g} s windows: cost {fit.cost:.6g}"
            + "".join(f", {n} {v:.5g}" for n, v in zip(free, fit.x)))
    return profile, fits


def identify(logs: list[log_lib.RobotLog], asked: list[str], settings: Settings, progress=None) -> dict:
    """The fit of ``asked`` (``--params``) to ``logs``: the ``identified.json`` document (module docstring)."""
    say = progress or (lambda line: None)
    names, profile_latency = fit_keys(asked, settings.per_leg)
    check_logs(logs, names, profile_latency, settings)
    problem = Problem(logs, settings, names)
    short = coarse(settings)
    first_problem = Problem(logs, short, names) if short is not None else None
    nominal = {n: key_of(n).nominal for n in names}
    v0 = problem.initial_velocities()
    latencies = list(range(settings.max_latency_steps + 1)) if profile_latency else [0]
    if v0.size:  # no torso logged: first the windows' initial torso states alone, for the nominal robot
        v0 = fit_at_latency(first_problem or problem, [], dict(nominal), 0, np.zeros(0), v0, settings.max_iters).velocities
    before_fit = problem.residual_vectors([nominal], 0, v0[None] if v0.size else None)[0]
    held_nominal = problem.held_states(nominal, 0)
    before_held = problem.residual_vectors([nominal], 0, None if held_nominal is None else held_nominal[None],
                                           held=True)[0]
    free, frozen = list(names), {}
    warnings, unidentifiable = [], []
    x_start = np.array([nominal[n] for n in free])
    while True:
        profile, fits = _profile(problem, first_problem, free, frozen, latencies, x_start, v0, settings, say)
        best = min(profile, key=lambda k: (profile[k], k))
        fit = fits[best]
        dof = max(fit.residual_count - fit.x.size - fit.velocities.size, 1)
        s2 = fit.cost / dof
        half_iid = intervals(fit, fit.x.size) if free else np.zeros(0)
        half = np.maximum(window_intervals(fit, problem, fit.x.size), half_iid) if free else np.zeros(0)
        newly = []
        for n, h in zip(free, half_iid):
            k = key_of(n)
            if not math.isfinite(h) or h > IDENTIFIABLE_FRACTION * (k.high - k.low):
                newly.append(n)
        if not newly:
            break
        for n in newly:
            unidentifiable.append(n)
            frozen[n] = nominal[n]
            warnings.append(f"{n}: not identifiable from these logs (its 95 % half-width from J^T J exceeds "
                            f"{IDENTIFIABLE_FRACTION:g} of its search range [{key_of(n).low:g}, {key_of(n).high:g}]); "
                            f"kept at its nominal {nominal[n]:g}")
        last = dict(zip(free, fit.x))
        free = [n for n in free if n not in newly]
        x_start = np.array([last[n] for n in free])
        if not free and not profile_latency:
            break
    if free:
        half_jk = jackknife_half_widths(problem, free, frozen, best, fit, settings.max_iters)
        half = np.maximum(half, half_jk)
    else:
        half_jk = np.zeros(0)
    threshold = CHI2_1_95 * s2
    latency_doc = None
    if profile_latency:
        inside = [lat for lat, c in profile.items() if c - profile[best] <= threshold]
        latency_ok = len(inside) < len(latencies) or len(latencies) == 1
        latency_doc = {"value": int(best), "low95": int(min(inside)), "high95": int(max(inside)),
                       "identifiable": bool(latency_ok), "profile_cost": {str(k): v for k, v in profile.items()}}
        if not latency_ok:
            warnings.append(f"latency_steps: not identifiable from these logs (every latency 0-{latencies[-1]} fits "
                            "within the 95 % bound of the best)")
            latency_doc = {"value": None, "identifiable": False, "profile_cost": latency_doc["profile_cost"]}
    if not free and not (latency_doc and latency_doc["identifiable"]):
        raise IdentifyError("none of the asked parameters can be identified from these logs: " + "; ".join(warnings))
    fitted_values = _values(free, fit.x, frozen)
    held_fitted = problem.held_states(fitted_values, best)
    after_held = problem.residual_vectors([fitted_values], best, None if held_fitted is None else held_fitted[None],
                                          held=True)[0]
    parameters = {}
    for n in names:
        k = key_of(n)
        if n in free:
            j = free.index(n)
            value, h = float(fit.x[j]), float(half[j])
            parameters[n] = {"value": value, "low95": value - h, "high95": value + h, "half_width95": h,
                             "half_width95_independent_residuals": float(half_iid[j]),
                             "half_width95_jackknife": float(half_jk[j]),
                             "identifiable": True, "nominal": k.nominal, "search_range": [k.low, k.high]}
        else:
            parameters[n] = {"value": None, "identifiable": False, "nominal": k.nominal,
                             "search_range": [k.low, k.high]}
    if latency_doc is not None:
        parameters["latency_steps"] = latency_doc
    per_log = []
    for i, log in enumerate(logs):
        per_log.append({"path": log.path, "steps": log.steps, "torso_logged": log.has_torso,
                        "fitted_windows": int(problem.fit_windows[i].starts.size),
                        "held_out_window_start_s": float(log.time_s[problem.held_windows[i].starts[0]]),
                        "residual_rms": {"fitted_before": rms([before_fit[i]]), "fitted_after": rms([fit.residuals[i]]),
                                         "held_out_before": rms([before_held[i]]), "held_out_after": rms([after_held[i]])},
                        **({"alignment": log.alignment} if log.alignment else {})})
    cond = _scaled_condition(fit, free)
    doc = {
        "schema": SCHEMA,
        "asked": list(asked),
        "parameters": parameters,
        "residual": {"fitted": {"before": rms(before_fit), "after": rms(fit.residuals)},
                     "held_out": {"before": rms(before_held), "after": rms(after_held)},
                     "units": "RMS of the residual channels, each divided by its scale",
                     "channel_scales": CHANNEL_SCALES, "residual_variance": s2},
        "conditioning": {"cond_jtj_scaled": cond, "unidentifiable": unidentifiable},
        "logs": per_log,
        "settings": {**{k: v for k, v in settings._asdict().items() if k != "robot"}, "threads": None},
        "warnings": warnings,
    }
    extras = {"held_out": held_out_signals(problem, nominal, fitted_values, best, held_nominal, held_fitted),
              "fit": fit, "free": free,
              "half_widths": half, "initial": {n: nominal[n] for n in free}, "latency": int(best)}
    return doc, extras


def held_out_signals(problem: Problem, nominal: dict, fitted: dict, latency: int, held_nominal=None,
                     held_fitted=None) -> list[dict]:
    """Per log, its held-out window: time, logged signals, and the nominal (latency 0) and fitted models'."""
    before = problem.predicted(problem.models([nominal]), 0, None if held_nominal is None else held_nominal[None],
                               held=True)[0]
    after = problem.predicted(problem.models([fitted]), latency, None if held_fitted is None else held_fitted[None],
                              held=True)[0]
    out = []
    every = problem.settings.residual_every
    for i, w in enumerate(problem.held_windows):
        k = int(w.starts[0])
        t = problem.logs[i].time_s[k + np.arange(every, problem.steps + 1, every)]
        out.append({"path": problem.logs[i].path, "time_s": t, "measured": w.measured[0], "before": before[i][0],
                    "after": after[i][0]})
    return out


def _scaled_condition(fit: Fit, free: list[str]) -> float | None:
    """cond(J^T J) of the physical parameters' columns, each scaled by its key's scale (what sysid's
    ``optimize(check_conditioning=True)`` warns on above 1e12)."""
    if not free:
        return None
    j = fit.jacobian[:, :len(free)] * np.array([key_of(n).scale for n in free])
    s = np.linalg.svd(j, compute_uv=False)
    return float((s[0] / s[-1]) ** 2) if s[-1] > 0 else float("inf")


def check_logs(logs: list[log_lib.RobotLog], names: list[str], latency: bool, settings: Settings) -> None:
    """Refuse logs that cannot serve the fit: too short for the parameters asked, mixed torso columns."""
    dt = settings.dt_s
    w = int(round(settings.window_s / dt))
    if len({log.has_torso for log in logs}) > 1:
        raise IdentifyError("the logs must all have the torso columns (pos_*, vel_*) or all lack them")
    unknowns = len(names) + (1 if latency else 0)
    total_windows = 0
    for log in logs:
        fitted, held = window_starts(log.steps, settings)
        if held < 0 or fitted.size < 1:
            need = settings.max_latency_steps + 1 + 2 * max(int(round(settings.stride_s / dt)), w) + w
            raise IdentifyError(f"{os.path.basename(log.path)}: {log.steps * dt:g} s is too short: "
                                f"a log needs at least {need * dt:g} s (a fitted and a held-out window of "
                                f"{settings.window_s:g} s, every {settings.stride_s:g} s)")
        total_windows += fitted.size
    if total_windows < max(2, unknowns):
        raise IdentifyError(f"the logs are too short for {unknowns} parameters: {total_windows} fitted windows of "
                            f"{settings.window_s:g} s; give at least {max(2, unknowns)} (longer logs or a smaller "
                            "--stride-s)")

