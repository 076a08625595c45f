"""A robot's run as a log (``schema: tecvp-log/1``, docs/identify.md): its columns and units, the NPZ and CSV
readers and writers, resampling to the control period, and the checks that refuse a bad log with one line.

A log is a table sampled at the control period (1 ms): one row per control step, the state at the step's
start and the torques the controller commanded at it. Columns (SI units, the name says the unit):

- ``time_s``: time since the start of the run [s], strictly increasing;
- ``tau_<joint>_nm``: the commanded torque of each of the 13 actuators (``TORQUE_COLUMNS``: the 12 leg joints,
  LF_hip, LF_knee, ..., RR_knee, then ``active_wheel``) [N m];
- ``q_<leg>_<joint>_rad`` and ``qd_<leg>_<joint>_rad_s``: the 12 leg joint angles [rad] and rates [rad/s];
- ``wheel_rate_rad_s``: the active wheel's rate [rad/s];
- ``quat_w, quat_x, quat_y, quat_z``: the IMU's attitude, torso frame to world, unit quaternion;
- ``gyro_x_rad_s, gyro_y_rad_s, gyro_z_rad_s``: the IMU's angular rate in the torso frame [rad/s];
- optional, all six or none: ``pos_x_m, pos_y_m, pos_z_m`` (the torso frame's origin in the world [m]) and
  ``vel_x_m_s, vel_y_m_s, vel_z_m_s`` (its velocity in world axes [m/s]), from motion capture or a state
  estimator.

The metadata (NPZ: the ``metadata`` entry, a JSON string; CSV: the first line, ``# tecvp-log/1 {JSON}``)
holds ``schema``, ``controller`` and ``gains_file`` (the gains in effect, a ``tecvp-gains/1`` file, and a copy
of them as ``gains``), ``robot`` (a robot file, or null for the built-in robot) and ``terrain`` (the ground the
run was on: ``{"scenario": NAME, "variant": ..., "slope_deg": ...}`` for the paper's scenarios' ramps, or
``{"scenario": null}`` for flat ground).
"""

from __future__ import annotations

import json
import os
from typing import NamedTuple

import numpy as np

from tecvp_jax.model import robot

SCHEMA = "tecvp-log/1"
JOINT_NAMES = tuple(f"{leg}_{j}" for leg in robot.LEG_NAMES for j in ("hip", "knee"))  # actuator order
TORQUE_COLUMNS = tuple(f"tau_{n}_nm" for n in JOINT_NAMES) + ("tau_active_wheel_nm",)
ANGLE_COLUMNS = tuple(f"q_{n}_rad" for n in JOINT_NAMES)
RATE_COLUMNS = tuple(f"qd_{n}_rad_s" for n in JOINT_NAMES)
WHEEL_COLUMN = "wheel_rate_rad_s"
QUAT_COLUMNS = ("quat_w", "quat_x", "quat_y", "quat_z")
GYRO_COLUMNS = ("gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s")
POS_COLUMNS = ("pos_x_m", "pos_y_m", "pos_z_m")
VEL_COLUMNS = ("vel_x_m_s", "vel_y_m_s", "vel_z_m_s")
REQUIRED = ("time_s", *TORQUE_COLUMNS, *ANGLE_COLUMNS, *RATE_COLUMNS, WHEEL_COLUMN, *QUAT_COLUMNS, *GYRO_COLUMNS)
OPTIONAL = (*POS_COLUMNS, *VEL_COLUMNS)
COLUMNS = (*REQUIRED, *OPTIONAL)
MAX_ROWS = 10_000_000  # 2.8 hours at 1 kHz
MAX_BYTES = 4 << 30
# a leg joint beyond this angle cannot be one of ours (the hips stop at 150 deg = 2.62 rad, the knees at
# 165 deg = 2.88 rad): radians past pi + a little are degrees (a joint at 10 deg reads 10, not 0.17)
MAX_ANGLE_RAD = np.pi + 0.2
DT_TOLERANCE = 1e-3  # a log whose steps all lie within this fraction of the control period is on its grid


class LogError(ValueError):
    """A bad log: one line naming the file and what is wrong."""


class RobotLog(NamedTuple):
    """A checked log on the control-period grid (numpy float64; ``pos``/``vel`` None when not logged)."""

    path: str
    time_s: np.ndarray  # (N,)
    torques_nm: np.ndarray  # (N, 13) commanded, actuator order
    q_rad: np.ndarray  # (N, 12) leg joints, JOINT_NAMES order
    qd_rad_s: np.ndarray  # (N, 12)
    wheel_rate_rad_s: np.ndarray  # (N,)
    quat: np.ndarray  # (N, 4) w, x, y, z
    gyro_rad_s: np.ndarray  # (N, 3) torso frame
    pos_m: np.ndarray | None  # (N, 3) torso frame origin, world
    vel_m_s: np.ndarray | None  # (N, 3) world
    metadata: dict
    alignment: dict | None = None  # a bag's per-topic misalignment (bag.py), None for NPZ and CSV

    @property
    def steps(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def has_torso(self) -> bool:
        return self.pos_m is not None

    def columns(self) -> dict:
        """Column name -> (N,) array (the optional torso columns only when logged)."""
        out = {"time_s": self.time_s}
        groups = [(TORQUE_COLUMNS, self.torques_nm), (ANGLE_COLUMNS, self.q_rad), (RATE_COLUMNS, self.qd_rad_s),
                  ((WHEEL_COLUMN,), self.wheel_rate_rad_s[:, None]), (QUAT_COLUMNS, self.quat),
                  (GYRO_COLUMNS, self.gyro_rad_s)]
        if self.has_torso:
            groups += [(POS_COLUMNS, self.pos_m), (VEL_COLUMNS, self.vel_m_s)]
        for names, block in groups:
            out.update({n: block[:, i] for i, n in enumerate(names)})
        return out


def _where(path: str) -> str:
    return os.path.basename(path) if path else "log"


def from_columns(path: str, columns: dict, metadata: dict, dt: float | None = None) -> RobotLog:
    """A checked ``RobotLog`` from column arrays (module docstring; ``LogError`` names what is wrong): every
    required column present, the torso's six all or none, finite values, time strictly increasing, angles
    in radians, unit quaternions; resampled onto the control period ``dt`` [s] when logged at another rate
    (default: the paper robot's; ``tecvp identify --robot`` reads its robot's)."""
    dt = robot.paper_robot().control_dt_s if dt is None else float(dt)
    name = _where(path)
    missing = [c for c in REQUIRED if c not in columns]
    if missing:
        shown = ", ".join(missing[:6]) + (f" and {len(missing) - 6} more" if len(missing) > 6 else "")
        raise LogError(f"{name}: missing columns: {shown} (docs/identify.md lists the log's columns)")
    torso = [c for c in OPTIONAL if c in columns]
    if torso and len(torso) != len(OPTIONAL):
        lacking = [c for c in OPTIONAL if c not in columns]
        raise LogError(f"{name}: the torso columns come all six or none; missing {', '.join(lacking)}")
    unknown = sorted(set(columns) - set(COLUMNS))
    if unknown:
        raise LogError(f"{name}: unknown columns: {', '.join(unknown[:6])} (allowed: docs/identify.md)")
    names = [c for c in COLUMNS if c in columns]
    try:
        table = np.column_stack([np.asarray(columns[c], np.float64).reshape(-1) for c in names])
    except ValueError:
        raise LogError(f"{name}: columns of different lengths or not numbers") from None
    rows = table.shape[0]
    if rows > MAX_ROWS:
        raise LogError(f"{name}: {rows} rows; at most {MAX_ROWS}")
    if rows < 2:
        raise LogError(f"{name}: {rows} rows; a log needs at least 2")
    bad = ~np.isfinite(table)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise LogError(f"{name}: {int(bad.any(axis=1).sum())} rows with NaN or infinite values (first: row {row}, "
                       f"column {names[col]})")
    t = table[:, 0]
    step = np.diff(t)
    if np.any(step <= 0):
        row = int(np.argmax(step <= 0)) + 1
        raise LogError(f"{name}: time_s is not strictly increasing (row {row}: {t[row]:g} s after {t[row - 1]:g} s)")
    col = {c: table[:, i] for i, c in enumerate(names)}
    q = np.column_stack([col[c] for c in ANGLE_COLUMNS])
    if np.max(np.abs(q)) > MAX_ANGLE_RAD:
        j = int(np.argmax(np.max(np.abs(q), axis=0)))
        raise LogError(f"{name}: {ANGLE_COLUMNS[j]} reaches {np.max(np.abs(q[:, j])):.4g}: joint angles look like "
                       f"degrees; the log takes radians")
    quat = np.column_stack([col[c] for c in QUAT_COLUMNS])
    norm = np.linalg.norm(quat, axis=1)
    if np.any(np.abs(norm - 1.0) > 1e-3):
        row = int(np.argmax(np.abs(norm - 1.0) > 1e-3))
        raise LogError(f"{name}: quat_w..quat_z is not a unit quaternion (row {row}: norm {norm[row]:.6g})")
    if not (np.all(np.abs(step - dt) <= DT_TOLERANCE * dt)):
        col = resample_columns(col, dt)
        quat = np.column_stack([col[c] for c in QUAT_COLUMNS])
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    has_torso = bool(torso)
    return RobotLog(
        path=path, time_s=col["time_s"], torques_nm=np.column_stack([col[c] for c in TORQUE_COLUMNS]),
        q_rad=np.column_stack([col[c] for c in ANGLE_COLUMNS]), qd_rad_s=np.column_stack([col[c] for c in RATE_COLUMNS]),
        wheel_rate_rad_s=col[WHEEL_COLUMN].copy(), quat=quat, gyro_rad_s=np.column_stack([col[c] for c in GYRO_COLUMNS]),
        pos_m=np.column_stack([col[c] for c in POS_COLUMNS]) if has_torso else None,
        vel_m_s=np.column_stack([col[c] for c in VEL_COLUMNS]) if has_torso else None,
        metadata=dict(metadata))


def resample_columns(col: dict, dt: float) -> dict:
    """The columns on the grid t0, t0 + dt, ... up to the last sample: states linearly interpolated (the
    quaternion renormalised by the caller), commanded torques held from the last command at or before each
    grid time (a command is piecewise constant), ``time_s`` the grid itself."""
    t = col["time_s"]
    grid = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    held = np.clip(np.searchsorted(t, grid + 1e-12, side="right") - 1, 0, t.size - 1)
    out = {"time_s": grid}
    for name, values in col.items():
        if name == "time_s":
            continue
        out[name] = values[held] if name in TORQUE_COLUMNS else np.interp(grid, t, values)
    return out


# ----------------------------------------------------------------------------------------------- files


def _metadata(name: str, text: str) -> dict:
    try:
        meta = json.loads(text)
    except (json.JSONDecodeError, TypeError):
        raise LogError(f"{name}: metadata is not JSON") from None
    if not isinstance(meta, dict) or meta.get("schema") != SCHEMA:
        raise LogError(f"{name}: metadata schema must be {SCHEMA!r}, got {meta.get('schema') if isinstance(meta, dict) else meta!r}")
    return meta


def read_npz(path: str, dt: float | None = None) -> RobotLog:
    name = _where(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except (OSError, ValueError) as problem:
        raise LogError(f"{name}: not a readable NPZ log ({problem})") from None
    if "metadata" not in arrays:
        raise LogError(f"{name}: no metadata entry (a JSON string with schema {SCHEMA!r})")
    meta = _metadata(name, str(arrays.pop("metadata")))
    for key, value in arrays.items():
        if value.dtype.kind not in "fiu" or value.ndim != 1:
            raise LogError(f"{name}: column {key} must be a 1-D array of numbers, got {value.dtype} {value.shape}")
    return from_columns(path, arrays, meta, dt)


def read_csv(path: str, dt: float | None = None) -> RobotLog:
    name = _where(path)
    try:
        with open(path, encoding="utf-8") as handle:
            first = handle.readline()
            header = handle.readline()
    except (OSError, UnicodeDecodeError) as problem:
        raise LogError(f"{name}: cannot read CSV log ({problem})") from None
    prefix = f"# {SCHEMA} "
    if not first.startswith(prefix):
        raise LogError(f"{name}: the first line must be '{prefix}{{metadata JSON}}'")
    meta = _metadata(name, first[len(prefix):])
    names = [h.strip() for h in header.strip().split(",")]
    if len(set(names)) != len(names):
        raise LogError(f"{name}: repeated column names in the header")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=2, ndmin=2, dtype=np.float64)
    except ValueError as problem:
        raise LogError(f"{name}: a row is not {len(names)} numbers ({str(problem).splitlines()[0]})") from None
    if data.shape[1] != len(names):
        raise LogError(f"{name}: rows have {data.shape[1]} values, the header {len(names)} names")
    return from_columns(path, {n: data[:, i] for i, n in enumerate(names)}, meta, dt)


def write_npz(path: str, log: RobotLog) -> None:
    """``log`` as an NPZ file (one float64 array per column and the metadata JSON), written atomically."""
    from tecvp_jax.store.atomic import atomic_file

    arrays = {k: np.asarray(v, np.float64) for k, v in log.columns().items()}
    with atomic_file(path, ".npz") as tmp:
        np.savez_compressed(tmp, metadata=np.array(json.dumps(log.metadata, sort_keys=True)), **arrays)


def write_csv(path: str, log: RobotLog) -> None:
    """``log`` as CSV: the metadata line, the header, one row per step (17 significant digits)."""
    from tecvp_jax.store.atomic import atomic_text

    cols = log.columns()
    table = np.column_stack(list(cols.values()))
    lines = [f"# {SCHEMA} {json.dumps(log.metadata, sort_keys=True)}", ",".join(cols)]
    lines += [",".join(f"{v:.17g}" for v in row) for row in table]
    atomic_text(path, "\n".join(lines) + "\n")
