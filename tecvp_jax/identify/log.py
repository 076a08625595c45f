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

The metadata (NPZ: the ``metadata`` entry, a JSON string; CSV: the first line, ``# tecvp-log/1 {JSON}``, after a
UTF-8 byte order mark if a spreadsheet program wrote one)
holds ``schema``, ``controller`` and ``gains_file`` (the gains in effect, a ``tecvp-gains/1`` file, and a copy
of them as ``gains``), ``robot`` (a robot file, or null for the built-in robot) and ``terrain`` (the ground the
run was on: ``{"scenario": NAME, "variant": ..., "slope_deg": ...}`` for the paper's scenarios' ramps, or
``{"scenario": null}`` for flat ground). Each field is checked (``check_metadata``: its type and allowed values,
one line naming ``metadata.<field>``); ``robot_record`` (``{"name", "sha256"}``, ``model.robot.Robot.record``)
names the robot the log was recorded on, ``control_dt_s`` its control period [s], ``source`` (a mapping, free
form) how the log was made.

Every input's cost is bounded before it is read: the file (a regular file of at most ``MAX_BYTES``; devices,
FIFOs and sockets are refused unopened, ``tecvp_jax._files``), an NPZ's zip directory and entries (at most
``MAX_NPZ_ENTRIES``, each entry's shape and dtype read from its header before its data: 1-D numbers, no Python
objects), a CSV's lines (at most ``MAX_LINE_BYTES`` each, exactly one value per header name), the rows
(``MAX_ROWS``, also on the control-period grid: the row count a resampling would make is computed from
``time_s``'s span before anything is allocated). Values must be finite and within the bounds of their kind of
column (``MAX_TIME_S``, ``MAX_ANGLE_RAD``, ``MAX_RATE_RAD_S``, ``TORQUE_LIMIT_FACTOR`` x the robot's torque
limit, ``MAX_QUAT_COMPONENT``, ``MAX_POSITION_M``, ``MAX_SPEED_M_S``): a refusal names the column and the first
row. Every refusal is one ``LogError`` line naming the file.

Memory is bounded by what is read, within one budget (``MEMORY_BUDGET_BYTES``, the logs of one command
together): a log is read a column at a time (an NPZ entry, or a CSV's column parsed in batches), each column
checked and put on the grid before the next, so that a row costs at most ``ROW_BYTES`` while it is read and
``MAX_ROWS`` derives from the two; ``tecvp identify`` gives each log what the logs before it left
(``from_columns``' ``max_rows``). A resampling that changes the row count by more than
``RESAMPLE_NOTICE_FACTOR`` is said in one line on stderr (the rows before and after: the fit's work grows with
them).
"""

from __future__ import annotations

import collections
import json
import math
import os
import re
import struct
import sys
import zipfile
import zlib
from typing import NamedTuple

import numpy as np
from numpy.lib import format as npy_format

from tecvp_jax import _files
from tecvp_jax._errors import TecvpError
from tecvp_jax.model import robot
from tecvp_jax.model import terrain as terrain_lib
from tecvp_jax.sim import scenarios
from tecvp_jax.store.atomic import atomic_file, atomic_text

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
MEMORY_BUDGET_BYTES = 2 << 30  # what the logs of one command hold in memory while they are read and after [bytes]
# the most one row of a log costs while it is read: its 52 float64 columns as read (a CSV's) and on the grid, a
# group of 13 of them allocated before the as-read ones are freed, and the reader's temporaries (measured:
# tests/test_bounded_inputs.py reads a log of MAX_ROWS rows under a limit of its address space)
ROW_BYTES = 600
MAX_ROWS = MEMORY_BUDGET_BYTES // ROW_BYTES // 100_000 * 100_000  # rows as read, and on the control-period grid
RESAMPLE_NOTICE_FACTOR = 2.0  # a resampling that changes the row count by more than this is said on stderr
MAX_BYTES = 4 << 30  # a log file [bytes]
MAX_METADATA_BYTES = 1 << 20  # the metadata JSON [bytes]
MAX_LINE_BYTES = 1 << 16  # a CSV log's header and each of its rows [bytes]
UTF8_BOM = b"\xef\xbb\xbf"  # skipped before a CSV log's first line (spreadsheet programs write it)
MAX_NPZ_ENTRIES = 64  # an NPZ log's entries (its columns and the metadata: 53 at most)
MAX_ZIP_DIRECTORY_BYTES = 1 << 20  # an NPZ log's zip central directory [bytes]
MAX_TEXT = 4096  # a metadata string (a file name) [characters]
# The largest magnitude of each kind of column. Beyond these a value is a unit or logging error, not the robot's
# motion (and replayed, it only makes MuJoCo's simulation unstable); the recorded logs stay far inside them
# (the wheeled slope's run that ends at a joint limit: 102 rad/s at the active wheel, 4.3x the hip's torque limit).
MAX_TIME_S = 1e10  # |time_s| [s] (a Unix time fits, to 2e-6 s)
# a leg joint beyond this angle cannot be one of ours (the hips stop at 150 deg = 2.62 rad, the knees at
# 165 deg = 2.88 rad): radians past pi + a little are degrees (a joint at 10 deg reads 10, not 0.17)
MAX_ANGLE_RAD = np.pi + 0.2
MAX_RATE_RAD_S = 500.0  # joint, active wheel and IMU rates [rad/s] (4800 rpm)
TORQUE_LIMIT_FACTOR = 10.0  # commanded torques: |tau| <= this x the actuator's limit (the robot file's motors)
MAX_QUAT_COMPONENT = 1.0 + 1e-3  # each quaternion component (before the unit-norm check)
MAX_POSITION_M = 1e3  # the torso's position [m]
MAX_SPEED_M_S = 50.0  # each component of the torso's velocity [m/s]
DT_TOLERANCE = 1e-3  # a log whose steps all lie within this fraction of the control period is on its grid
METADATA_FIELDS = ("schema", "controller", "gains_file", "gains", "robot", "robot_record", "terrain", "control_dt_s",
                   "source")
TERRAIN_FIELDS = ("scenario", "variant", "slope_deg")


class LogError(TecvpError, ValueError):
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
        """N, the log's rows (control steps)."""
        return int(self.time_s.shape[0])

    @property
    def has_torso(self) -> bool:
        """Whether the torso's position and velocity were logged."""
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


def printable(text, limit: int = 80) -> str:
    """``text`` (a name from the file) as one short printable line: other characters as ``?``, cut at ``limit``.

    Args:
      text: any value; its ``str``.
      limit: the characters kept; ``...`` marks a cut.

    Returns:
      The line.
    """
    text = str(text)
    out = "".join(c if c.isprintable() else "?" for c in text[:limit])
    return out + ("..." if len(text) > limit else "")


def listed(items) -> str:
    """``items`` (names from a file) as a short one-line list.

    Each item is printable and cut at 32 characters; the first four are shown and a count after more
    (``_files.short_list``).

    Args:
      items: the names.

    Returns:
      The list as text.
    """
    return _files.short_list((printable(item, 32) for item in items), 4)


def check_names(name: str, names: list) -> None:
    """Refuse a log's column names.

    Args:
      name: the file, for the message.
      names: the column names.

    Raises:
      LogError: a name repeated or unknown, a required column missing, or the torso's six not all or none.
    """
    if len(set(names)) != len(names):
        repeated = sorted(n for n, k in collections.Counter(names).items() if k > 1)
        raise LogError(f"{name}: repeated column names: {listed(repeated)}")
    unknown = [n for n in names if n not in COLUMNS]
    if unknown:
        raise LogError(f"{name}: unknown columns: {listed(unknown)} (allowed: "
                       "docs/identify.md)")
    missing = [c for c in REQUIRED if c not in names]
    if missing:
        raise LogError(f"{name}: missing columns: {listed(missing)} (docs/identify.md lists the log's "
                       "columns)")
    torso = [c for c in OPTIONAL if c in names]
    if torso and len(torso) != len(OPTIONAL):
        lacking = [c for c in OPTIONAL if c not in names]
        raise LogError(f"{name}: the torso columns come all six or none; missing {', '.join(lacking)}")


def _got(value) -> str:
    """What a metadata field holds, for a refusal (short, one line)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return repr(printable(value, 40))
    if isinstance(value, (int, float)):
        return printable(repr(value), 40)
    return {dict: "a mapping", list: "a list"}.get(type(value), f"a {type(value).__name__}")


def _number(value) -> float | None:
    """``value`` as a finite float, None when it is not one (a bool, a string, NaN, an int too large)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def check_metadata(name: str, meta) -> dict:
    """``meta`` (the metadata of the log ``name``) checked field by field (module docstring).

    Args:
      name: the file, for the message.
      meta: the parsed metadata.

    Returns:
      A copy of ``meta``.

    Raises:
      LogError: not a mapping, a wrong schema, an unknown field, or a field of the wrong type or value (one line
        naming ``metadata.<field>`` and what it allows).
    """
    if not isinstance(meta, dict):
        raise LogError(f"{name}: metadata must be a JSON object with schema {SCHEMA!r}, got {_got(meta)}")
    if meta.get("schema") != SCHEMA:
        raise LogError(f"{name}: metadata.schema must be {SCHEMA!r}, got {_got(meta.get('schema'))}")
    unknown = [k for k in meta if k not in METADATA_FIELDS]
    if unknown:
        raise LogError(f"{name}: metadata: unknown fields {listed(unknown)}; "
                       f"allowed: {', '.join(METADATA_FIELDS)} (free-form notes go in source)")

    def refuse(field, allowed, value):
        raise LogError(f"{name}: metadata.{field} must be {allowed}, got {_got(value)}")

    def text(field, value):
        if value is not None and not (isinstance(value, str) and len(value) <= MAX_TEXT):
            refuse(field, f"a string of at most {MAX_TEXT} characters or null", value)

    def mapping(field, value):
        if value is not None and not isinstance(value, dict):
            refuse(field, "a mapping or null", value)

    def choice(field, value, allowed):
        if value is not None and (not isinstance(value, str) or value not in allowed):
            refuse(field, f"one of {', '.join(allowed)} or null", value)

    choice("controller", meta.get("controller"), scenarios.CONTROLLERS)
    text("gains_file", meta.get("gains_file"))
    mapping("gains", meta.get("gains"))
    text("robot", meta.get("robot"))
    mapping("source", meta.get("source"))
    record = meta.get("robot_record")
    if record is not None:
        digest = record.get("sha256") if isinstance(record, dict) else None
        if (not isinstance(record, dict) or set(record) != {"name", "sha256"} or not isinstance(record["name"], str)
                or not 0 < len(record["name"]) <= 200 or not isinstance(digest, str) or len(digest) != 64
                or any(c not in "0123456789abcdef" for c in digest)):
            refuse("robot_record", "{name, sha256} (a name and a 64-digit hex sha256) or null", record)
    dt = meta.get("control_dt_s")
    if dt is not None and not (_number(dt) is not None and 0 < dt <= 1):
        refuse("control_dt_s", "a number in (0, 1] s or null", dt)
    terrain = meta.get("terrain")
    if terrain is None:
        return dict(meta)
    if not isinstance(terrain, dict):
        refuse("terrain", "a mapping {scenario, variant, slope_deg} or null", terrain)
    extra = [k for k in terrain if k not in TERRAIN_FIELDS]
    if extra:
        raise LogError(f"{name}: metadata.terrain: unknown fields {listed(extra)}; "
                       f"allowed: {', '.join(TERRAIN_FIELDS)}")
    scenario = terrain.get("scenario")
    choice("terrain.scenario", scenario, scenarios.SCENARIOS)
    variant, slope = terrain.get("variant"), terrain.get("slope_deg")
    if scenario != "wheeled_slope":
        for field, value in (("variant", variant), ("slope_deg", slope)):
            if value is not None:
                raise LogError(f"{name}: metadata.terrain.{field} applies to scenario wheeled_slope only "
                               f"(scenario {_got(scenario)})")
        return dict(meta)
    choice("terrain.variant", variant, scenarios.WHEELED_VARIANTS)
    if slope is not None and not (_number(slope) is not None and 0 <= slope <= terrain_lib.MAX_SLOPE_DEG):
        refuse("terrain.slope_deg", f"a number in [0, {terrain_lib.MAX_SLOPE_DEG:g}] degrees or null", slope)
    return dict(meta)


def column_bounds(robot_value=None) -> dict:
    """Column name -> (the largest magnitude accepted, what the refusal says of it) (module docstring).

    Args:
      robot_value: the ``Robot`` whose torque limits bound the torque columns; None: the paper's.

    Returns:
      The bound of every column of ``COLUMNS``, in the column's unit.
    """
    limits = robot.resolve(robot_value).torque_limits_nm
    out = {"time_s": (MAX_TIME_S, f"time takes |t| <= {MAX_TIME_S:g} s")}
    for column, limit in zip(TORQUE_COLUMNS, limits):
        out[column] = (TORQUE_LIMIT_FACTOR * float(limit), f"commanded torques take |x| <= {TORQUE_LIMIT_FACTOR:g} x "
                       f"the actuator's limit, {TORQUE_LIMIT_FACTOR * float(limit):g} N m")
    out.update({c: (MAX_ANGLE_RAD, f"joint angles take |x| <= {MAX_ANGLE_RAD:.4g} rad") for c in ANGLE_COLUMNS})
    rates = f"rates take |x| <= {MAX_RATE_RAD_S:g} rad/s"
    out.update({c: (MAX_RATE_RAD_S, rates) for c in (*RATE_COLUMNS, WHEEL_COLUMN, *GYRO_COLUMNS)})
    out.update({c: (MAX_QUAT_COMPONENT, f"quaternion components take |x| <= {MAX_QUAT_COMPONENT:g}")
                for c in QUAT_COLUMNS})
    out.update({c: (MAX_POSITION_M, f"positions take |x| <= {MAX_POSITION_M:g} m") for c in POS_COLUMNS})
    out.update({c: (MAX_SPEED_M_S, f"velocities take |x| <= {MAX_SPEED_M_S:g} m/s") for c in VEL_COLUMNS})
    return out


def rows_limit(limit: int | None = None) -> str:
    """The text of a refusal's row limit: ``limit`` and where it comes from (``MEMORY_BUDGET_BYTES``).

    Args:
      limit: the rows left to this log (``from_columns``' ``max_rows``); None: ``MAX_ROWS``.

    Returns:
      "at most N (...)", one line.
    """
    budget = f"{MEMORY_BUDGET_BYTES / 2**30:g} GiB of memory at {ROW_BYTES} bytes a row"
    if limit is None or limit >= MAX_ROWS:
        return f"at most {MAX_ROWS} ({budget})"
    return (f"at most {limit}: the logs before it hold {MAX_ROWS - limit} of the {MAX_ROWS} rows that one command's "
            f"logs hold together ({budget})")


def _float64(value) -> np.ndarray:
    """``value`` (a 1-D array of numbers) as float64 (no copy when it is one); a float128 beyond float64 becomes
    inf, refused with its column."""
    with np.errstate(all="ignore"):
        return np.asarray(value, dtype=np.float64)


_GROUPS = ((TORQUE_COLUMNS, "torques_nm"), (ANGLE_COLUMNS, "q_rad"), (RATE_COLUMNS, "qd_rad_s"),
           ((WHEEL_COLUMN,), "wheel_rate_rad_s"), (QUAT_COLUMNS, "quat"), (GYRO_COLUMNS, "gyro_rad_s"),
           (POS_COLUMNS, "pos_m"), (VEL_COLUMNS, "vel_m_s"))
_GROUP_OF = {c: (field, names.index(c), len(names)) for names, field in _GROUPS for c in names}
_SLICE = 1 << 16  # grid rows resampled at a time


def _build(path: str, name: str, rows: int, present: list, take, metadata: dict, dt: float, robot_value,
           max_rows: int | None) -> RobotLog:
    """The checked ``RobotLog`` of a log of ``rows`` rows whose columns ``present`` (``COLUMNS`` order, checked
    by ``check_names``) ``take`` gives one at a time.

    Each column is read, checked and put on the grid before the next is read, so that at most the log on the
    grid, the as-read time column and one as-read column are held (an NPZ's; a CSV's as-read columns, parsed
    first, are freed one by one as they are put on the grid): ``ROW_BYTES`` a row at most. The refusals come in
    this order whatever the column: non-finite values, values beyond their bound (``column_bounds``), time not
    strictly increasing, a grid beyond the rows left, a quaternion that is not unit.

    Args:
      path: the log's path (the ``RobotLog``'s).
      name: the file, for the message.
      rows: N, every column's length.
      present: the column names.
      take: column name -> (N,) numbers (read when called).
      metadata: the checked metadata.
      dt: the control period [s].
      robot_value: the ``Robot`` whose torque limits bound the torques.
      max_rows: the rows left to this log (as read and on the grid); None: ``MAX_ROWS``.

    Returns:
      The ``RobotLog`` on the grid of ``dt``.

    Raises:
      LogError: one line naming what is wrong.
    """
    limit = MAX_ROWS if max_rows is None else max(int(max_rows), 0)
    if rows > limit:
        raise LogError(f"{name}: {rows} rows; {rows_limit(limit)}")
    if rows < 2:
        raise LogError(f"{name}: {rows} rows; a log needs at least 2")
    try:
        return _assemble(path, name, rows, present, take, metadata, dt, robot_value, limit)
    except MemoryError:  # a machine with less free memory than MEMORY_BUDGET_BYTES
        raise LogError(f"{name}: out of memory holding {rows} rows ({rows * ROW_BYTES / 1e9:.3g} GB at most); free "
                       "some memory or give fewer rows") from None


def _assemble(path: str, name: str, rows: int, present: list, take, metadata: dict, dt: float, robot_value,
              limit: int) -> RobotLog:
    """``_build``'s work, the rows checked (its arguments; ``limit``: the rows left)."""
    bounds = column_bounds(robot_value)
    bad_rows = None  # (N,) bool: rows with a non-finite value, once one is seen
    first_bad = first_over = None  # (row, column index[, value]) of the first
    problem = None  # what is wrong with time_s or the grid
    t = grid = held = norm2 = None
    blocks: dict = {}
    on_grid = True
    for i, column in enumerate(present):
        values = _float64(take(column))
        within = np.abs(values) <= bounds[column][0]  # False for NaN and infinities too
        if not within.all():
            finite = np.isfinite(values)
            if not finite.all():
                bad_rows = ~finite if bad_rows is None else np.logical_or(bad_rows, ~finite, out=bad_rows)
                row = int(np.argmin(finite))
                if first_bad is None or row < first_bad[0]:
                    first_bad = (row, i)
            else:
                row = int(np.argmin(within))
                if first_over is None or row < first_over[0]:
                    first_over = (row, i, float(values[row]))
            del finite
        del within
        if column in QUAT_COLUMNS:
            with np.errstate(all="ignore"):  # a huge component: refused above, for its bound
                norm2 = values * values if norm2 is None else np.add(norm2, values * values, out=norm2)
        if i == 0:  # time_s, the first of COLUMNS: the grid
            t = values
            if first_bad is not None or first_over is not None:
                problem = ""  # refused for its values below
                continue
            step = np.diff(t)
            decreasing = step <= 0
            if decreasing.any():
                row = int(np.argmax(decreasing)) + 1
                problem = f"{name}: time_s is not strictly increasing (row {row}: {t[row]:g} s after {t[row - 1]:g} s)"
                continue
            span = float(t[-1] - t[0])
            grid_rows = int(math.floor(span / dt + 1e-9)) + 1
            if grid_rows > limit:
                problem = f"{name}: time_s spans {span:.6g} s, {grid_rows} rows at {dt * 1e3:g} ms; {rows_limit(limit)}"
                continue
            on_grid = bool(np.all(np.abs(step - dt) <= DT_TOLERANCE * dt))
            del step, decreasing
            grid = t if on_grid else t[0] + dt * np.arange(grid_rows)
            continue
        if problem is not None:
            continue
        field, j, width = _GROUP_OF[column]
        if field not in blocks:
            blocks[field] = np.empty((grid.size, width) if width > 1 else grid.size)
        target = blocks[field] if width == 1 else blocks[field][:, j]
        if on_grid:
            target[...] = values
        elif column in TORQUE_COLUMNS:
            if held is None:
                held = np.clip(np.searchsorted(t, grid + 1e-12, side="right") - 1, 0, rows - 1)
            for a in range(0, grid.size, _SLICE):  # in slices: no (M,) temporary
                target[a:a + _SLICE] = values[held[a:a + _SLICE]]
        else:
            for a in range(0, grid.size, _SLICE):
                target[a:a + _SLICE] = np.interp(grid[a:a + _SLICE], t, values)
        del values, target
    if first_bad is not None:
        row, i = first_bad
        raise LogError(f"{name}: {int(bad_rows.sum())} rows with NaN or infinite values (first: row {row}, "
                       f"column {present[i]})")
    if first_over is not None:
        row, i, value = first_over
        column = present[i]
        if column in ANGLE_COLUMNS and abs(value) <= 400:
            raise LogError(f"{name}: {column} reaches {value:.4g} (row {row}): joint angles look like degrees; the "
                           f"log takes radians (|q| <= {MAX_ANGLE_RAD:.4g})")
        raise LogError(f"{name}: {column} is {value:.4g} at row {row}; {bounds[column][1]}")
    if problem:
        raise LogError(problem)
    off = np.abs(np.sqrt(norm2) - 1.0) > 1e-3
    if off.any():
        row = int(np.argmax(off))
        raise LogError(f"{name}: quat_w..quat_z is not a unit quaternion (row {row}: norm {np.sqrt(norm2[row]):.6g})")
    del norm2, off, held
    quat = blocks["quat"]
    for start in range(0, quat.shape[0], _SLICE):  # normalised in slices: no (M, 4) temporary
        part = quat[start:start + _SLICE]
        part /= np.linalg.norm(part, axis=1, keepdims=True)
    if not on_grid and (grid.size > RESAMPLE_NOTICE_FACTOR * rows or grid.size * RESAMPLE_NOTICE_FACTOR < rows):
        print(f"tecvp: note: {name}: {rows} rows, one every {(t[-1] - t[0]) / (rows - 1) * 1e3:.4g} ms on average, "
              f"resampled onto the {dt * 1e3:g} ms control period: {grid.size} rows", file=sys.stderr, flush=True)
    return RobotLog(path=path, time_s=grid, metadata=metadata, **{field: blocks.get(field) for _, field in _GROUPS})


def from_columns(path: str, columns: dict, metadata: dict, dt: float | None = None, robot_value=None,
                 max_rows: int | None = None, release: bool = False) -> RobotLog:
    """A checked ``RobotLog`` from column arrays (module docstring).

    Checked are the metadata's fields, every required column present, the torso's six all or none, finite values
    within their columns' bounds, time strictly increasing, angles in radians and unit quaternions. A log sampled at
    another rate than ``dt`` is resampled onto it (states linearly interpolated, commands held, as
    ``resample_columns``), the grid's row count checked against the rows left first, and a one-line note on
    stderr says so when the row count changes by more than ``RESAMPLE_NOTICE_FACTOR``; the quaternions are
    normalised.

    Args:
      path: the log's path (its name in messages; "" for none).
      columns: column name -> (N,) numbers, in the units the names say.
      metadata: the log's metadata (``check_metadata``).
      dt: the control period [s]; None: the robot's (``tecvp identify --robot`` reads its robot's).
      robot_value: the ``Robot`` whose torque limits bound the torques; None: the paper's.
      max_rows: the rows this log may have, as read and on the grid; None: ``MAX_ROWS`` (``tecvp identify``
        gives each log what the logs before it left of ``MAX_ROWS``).
      release: take each column out of ``columns`` once it is on the grid (the caller's dict ends empty), so
        that its memory is freed while the log is built.

    Returns:
      The ``RobotLog`` on the grid of ``dt``.

    Raises:
      LogError: one line naming what is wrong.
    """
    dt = robot.resolve(robot_value).control_dt_s if dt is None else float(dt)
    name = _where(path)
    metadata = check_metadata(name, metadata)
    check_names(name, list(columns))
    names = [c for c in COLUMNS if c in columns]
    rows = None
    for c in names:
        try:
            value = np.asarray(columns[c])
        except (TypeError, ValueError, OverflowError):
            value = np.asarray(None, dtype=object)
        if value.dtype.kind not in "fiu" or value.ndim != 1:
            raise LogError(f"{name}: column {c} must be a 1-D array of numbers, got {value.ndim}-D {value.dtype.name}")
        if rows is not None and value.shape[0] != rows:
            raise LogError(f"{name}: column {c} has {value.shape[0]} rows, time_s {rows}")
        rows = value.shape[0]
    take = columns.pop if release else columns.__getitem__
    return _build(path, name, rows, names, take, metadata, dt, robot_value, max_rows)


def resample_columns(col: dict, dt: float) -> dict:
    """The columns on the grid t0, t0 + dt, ... up to the last sample.

    States are linearly interpolated (the quaternion renormalised by the caller), commanded torques held from the
    last command at or before each grid time (a command is piecewise constant), ``time_s`` is the grid itself.

    Args:
      col: column name -> (N,) values, ``time_s`` strictly increasing [s].
      dt: the grid's period [s].

    Returns:
      Column name -> (M,) values, M = floor((t_last - t0) / dt) + 1.
    """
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


def _metadata(name: str, text) -> dict:
    """The metadata JSON ``text`` (str or bytes) of the log ``name``, parsed strictly (``_files.parse_json``) and
    checked (``check_metadata``)."""
    if len(text) > MAX_METADATA_BYTES:
        raise LogError(f"{name}: metadata of {len(text)} bytes; at most {MAX_METADATA_BYTES}")
    return check_metadata(name, _files.parse_json(text, f"{name}: metadata", LogError))


def _zip_directory(handle, size: int) -> tuple[int, int] | None:
    """(entries, bytes) of the zip central directory that ``zipfile`` would read from ``handle`` (a file of
    ``size`` bytes), found as ``zipfile`` finds it (the end record, and a zip64 record just before it when its
    locator is there), before ``zipfile`` reads it; None when there is no end record."""
    tail_size = min(size, 22 + 65535)
    handle.seek(size - tail_size)
    tail = handle.read(tail_size)
    if tail[-22:-18] == b"PK\x05\x06" and tail[-2:] == b"\0\0":
        at = len(tail) - 22
    else:
        at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < 22:
        return None
    entries, directory = struct.unpack("<HI", tail[at + 10:at + 16])
    end = size - tail_size + at  # the end record's offset in the file
    if end >= 20 + 56:
        handle.seek(end - 20 - 56)
        record, locator = handle.read(56), handle.read(20)
        if locator[:4] == b"PK\x06\x07" and record[:4] == b"PK\x06\x06":
            entries, directory = struct.unpack("<QQ", record[32:48])
    return entries, directory


def _npy_header(name: str, key: str, member, declared: int) -> tuple[tuple, np.dtype]:
    """(shape, dtype) of the NPZ entry ``key`` (``member``, an open zip entry of ``declared`` uncompressed bytes),
    read from its header and checked before its data is read (1-D numbers for a column, a 0-d string for the
    metadata; never Python objects; at most ``MAX_ROWS`` rows)."""
    what = "metadata" if key == "metadata" else f"column {key}"
    try:
        version = npy_format.read_magic(member)
        read_header = {(1, 0): npy_format.read_array_header_1_0, (2, 0): npy_format.read_array_header_2_0}[version]
        shape, _, dtype = read_header(member, max_header_size=10_000)
    except (ValueError, KeyError, SyntaxError, TypeError, EOFError, RecursionError, MemoryError):
        raise LogError(f"{name}: {what} is not a readable numpy array") from None
    if dtype.hasobject:
        raise LogError(f"{name}: {what} holds Python objects; a log holds numbers (and the metadata, a string)")
    if any(d < 0 for d in shape) or dtype.itemsize == 0:
        raise LogError(f"{name}: {what} is not a readable numpy array")
    if key == "metadata":
        if shape != () or dtype.kind not in "US":
            raise LogError(f"{name}: metadata must be one JSON string, got {len(shape)}-D {dtype.name}")
        if dtype.itemsize > MAX_METADATA_BYTES * (4 if dtype.kind == "U" else 1):
            raise LogError(f"{name}: metadata of {dtype.itemsize} bytes; at most {MAX_METADATA_BYTES} characters")
    else:
        if len(shape) != 1 or dtype.kind not in "fiu" or dtype.itemsize > 8:
            raise LogError(f"{name}: column {key} must be a 1-D array of numbers (float or int, at most 64 bits), "
                           f"got {len(shape)}-D {dtype.name}")
        if shape[0] > MAX_ROWS:
            raise LogError(f"{name}: column {key} has {shape[0]} rows; {rows_limit()}")
    if math.prod(shape) * dtype.itemsize > declared:
        raise LogError(f"{name}: {what} is truncated ({declared} bytes hold {math.prod(shape) * dtype.itemsize} "
                       "bytes of data)")
    return shape, dtype


def _npy_data(name: str, key: str, member, shape: tuple, dtype: np.dtype) -> np.ndarray:
    """The data of the NPZ entry ``key`` (``member``, past its header: ``_npy_header``), read in slices straight
    into its array (no copy of the whole entry), to the entry's end (where ``zipfile`` checks its CRC)."""
    what = "metadata" if key == "metadata" else f"column {key}"
    array = np.empty(shape, dtype)
    view = array.reshape(-1).view(np.uint8)
    size, at = view.size, 0
    while at < size:
        data = member.read(min(size - at, 1 << 24))
        if not data:
            raise LogError(f"{name}: {what} is truncated ({at} of {size} bytes of data)")
        view[at:at + len(data)] = np.frombuffer(data, np.uint8)
        at += len(data)
    member.read(1)  # to the entry's end, where zipfile checks its CRC
    return array


_BROKEN_ZIP = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, OSError, ValueError, KeyError,
               IndexError, NotImplementedError, RuntimeError, OverflowError, struct.error)


def _npz_entries(path: str, name: str, archive: zipfile.ZipFile) -> dict:
    """Entry name (``.npy`` dropped) -> (its ``ZipInfo``, shape, dtype) of the NPZ ``archive``, every entry's header
    read and checked (``_npy_header``) and none of its data."""
    infos = archive.infolist()
    if len(infos) > MAX_NPZ_ENTRIES:
        raise LogError(f"{name}: {len(infos)} entries; an NPZ log holds at most {MAX_NPZ_ENTRIES}")
    keys = [info.filename[:-4] if info.filename.endswith(".npy") else info.filename for info in infos]
    strange = [k for k, info in zip(keys, infos) if not info.filename.endswith(".npy")]
    if strange:
        raise LogError(f"{name}: entries that are not numpy arrays (.npy): {listed(strange)}")
    if keys.count("metadata") > 1:
        raise LogError(f"{name}: the metadata entry appears twice")
    check = [k for k in keys if k != "metadata"]
    if len(set(check)) != len(check) or any(k not in COLUMNS for k in check):
        check_names(name, check)
    entries = {}
    for info, key in zip(infos, keys):
        with archive.open(info) as member:
            entries[key] = (info, *_npy_header(name, key, member, info.file_size))
    return entries


def read_npz(path: str, dt: float | None = None, robot_value=None, max_rows: int | None = None) -> RobotLog:
    """The NPZ log at ``path`` (module docstring), checked.

    Every entry's header is read first (its shape and dtype: the rows known before any data); then the columns
    are read one at a time, each checked and put on the grid before the next (``from_columns``).

    Args:
      path: the file.
      dt: as for ``from_columns``.
      robot_value: as for ``from_columns``.
      max_rows: as for ``from_columns``.

    Returns:
      The ``RobotLog``.

    Raises:
      LogError: the file, its archive, an entry or the log's content is refused (one line).
    """
    name = _where(path)
    size = _files.check_input_file(path, "log", LogError, MAX_BYTES)
    unreadable = f"{name}: not a readable NPZ archive (truncated or not a zip file)"
    try:
        with open(path, "rb") as handle:
            directory = _zip_directory(handle, size)
    except OSError as problem:
        raise LogError(f"{name}: cannot read log ({problem.strerror})") from None
    if directory is None:
        raise LogError(unreadable)
    entries, directory_bytes = directory
    if entries > MAX_NPZ_ENTRIES:
        raise LogError(f"{name}: {entries} entries; an NPZ log holds at most {MAX_NPZ_ENTRIES} (its columns and "
                       "metadata)")
    if directory_bytes > MAX_ZIP_DIRECTORY_BYTES:
        raise LogError(f"{name}: a zip directory of {directory_bytes} bytes; at most {MAX_ZIP_DIRECTORY_BYTES}")
    try:
        with zipfile.ZipFile(path) as archive:
            found = _npz_entries(path, name, archive)

            def read(key):
                info, shape, dtype = found[key]
                with archive.open(info) as member:
                    _npy_header(name, key, member, info.file_size)
                    return _npy_data(name, key, member, shape, dtype)

            if "metadata" not in found:
                raise LogError(f"{name}: no metadata entry (a JSON string with schema {SCHEMA!r})")
            raw = read("metadata")[()]
            meta = _metadata(name, bytes(raw) if isinstance(raw, bytes) else str(raw))
            del found["metadata"]
            check_names(name, list(found))
            names = [c for c in COLUMNS if c in found]
            rows = found[names[0]][1][0]
            for c in names:
                if found[c][1][0] != rows:
                    raise LogError(f"{name}: column {c} has {found[c][1][0]} rows, time_s {rows}")
            dt = robot.resolve(robot_value).control_dt_s if dt is None else float(dt)
            return _build(path, name, rows, names, read, meta, dt, robot_value, max_rows)
    except LogError:
        raise
    except _BROKEN_ZIP:
        raise LogError(unreadable) from None


def _text_line(name: str, raw: bytes, label: str) -> str:
    """``raw`` (one line read with ``readline(MAX_LINE_BYTES + 1)``) as text; longer than ``MAX_LINE_BYTES`` or
    not UTF-8 is one line naming ``label`` ("line 7", "the header (line 2)")."""
    if len(raw) > MAX_LINE_BYTES:
        raise LogError(f"{name}: {label} is longer than {MAX_LINE_BYTES} bytes")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise LogError(f"{name}: {label} is not UTF-8 text") from None


def _csv_line_checked(name: str, raw: bytes, line_number: int, width: int) -> str | None:
    """One data line of a CSV log (``raw``, its bytes with its line ending) as text, checked before it is parsed:
    at most ``MAX_LINE_BYTES``, UTF-8, exactly ``width`` values; None for a comment or blank line."""
    line = _text_line(name, raw, f"line {line_number}")
    values = line.split("#", 1)[0]
    if not values.strip():
        return None
    if values.count(",") + 1 != width:
        raise LogError(f"{name}: line {line_number} has {values.count(',') + 1} values, the header {width} names")
    return line


CSV_BLOCK_BYTES = 1 << 20  # a CSV log is read this much at a time, its lines checked together
NEWLINE = b"\n"


def _csv_lines(name: str, handle, width: int, limit: int):
    """The data lines of an open CSV log (after its header) as text, each checked before it is parsed
    (``_csv_line_checked``), at most ``limit`` of them (comment and blank lines skipped).

    The file is read in blocks of ``CSV_BLOCK_BYTES``; a block of plain lines (ASCII, no comment, each with
    ``width`` values: what a logger writes) is checked at once, any other line by line."""
    rows = 0
    line_number = 2  # the lines before the block
    carry = b""
    while True:
        block = handle.read(CSV_BLOCK_BYTES)
        data = carry + block
        if not data:
            return
        cut = data.rfind(b"\n") + 1 if block else len(data)  # the last block may end without a line ending
        chunk, carry = data[:cut], data[cut:]
        if len(carry) > MAX_LINE_BYTES:
            at = line_number + chunk.count(NEWLINE) + 1
            raise LogError(f"{name}: line {at} is longer than {MAX_LINE_BYTES} bytes")
        if not chunk:
            continue
        codes = np.frombuffer(chunk, np.uint8)
        ends = np.flatnonzero(codes == 10)
        if ends.size == 0 or ends[-1] != codes.size - 1:
            ends = np.append(ends, codes.size - 1)
        commas = np.cumsum(codes == 44)[ends]
        per_line = np.diff(commas, prepend=0)
        lengths = np.diff(ends, prepend=-1)
        if (per_line.min() == per_line.max() == width - 1 and lengths.max() <= MAX_LINE_BYTES
                and codes.max() < 128 and not (codes == 35).any()):
            lines = chunk.decode("ascii").split("\n")
            lines = lines[:-1] if lines[-1] == "" else lines
        else:  # line by line, for the messages
            lines = []
            raws = chunk.split(NEWLINE)
            raws = [raw + NEWLINE for raw in raws[:-1]] + ([raws[-1]] if raws[-1] else [])
            for k, raw in enumerate(raws):
                line = _csv_line_checked(name, raw, line_number + k + 1, width)
                if line is not None:
                    lines.append(line)
        line_number += ends.size
        if rows + len(lines) > limit:
            raise LogError(f"{name}: more than {limit} rows; {rows_limit(limit)}")
        rows += len(lines)
        yield from lines


def _line_count(handle) -> int:
    """The line endings from ``handle``'s position to its end (read in 16 MiB blocks; the position is restored),
    plus one: at least the lines left."""
    at = handle.tell()
    count = 1
    while block := handle.read(1 << 24):
        count += block.count(b"\n")
    handle.seek(at)
    return count


CSV_BATCH_ROWS = 8192  # a CSV log's rows parsed at a time (``np.loadtxt``), straight into its columns


def _csv_columns(name: str, handle, names: list, limit: int) -> dict:
    """Column name -> (N,) float64 of the data lines of an open CSV log, parsed in batches straight into columns
    allocated once (their length bounded first by the lines left in the file).

    Raises:
      LogError: a line refused (``_csv_lines``), no data rows, or a value that is not a number (its data row and
        column).
    """
    capacity = max(min(_line_count(handle), limit), 1)
    columns = {n: np.empty(capacity) for n in names}
    rows = 0

    def parse(batch):
        try:
            data = np.loadtxt(batch, delimiter=",", ndmin=2, dtype=np.float64)
        except ValueError as problem:  # numpy's "could not convert string 'x' to float64 at row 8, column 2."
            found = re.search(r"string (.*) to \w+ at row (\d+), column (\d+)", str(problem))
            if found is None or not 1 <= int(found[3]) <= len(names):
                raise LogError(f"{name}: a row is not {len(names)} numbers") from None
            raise LogError(f"{name}: data row {rows + int(found[2]) + 1}, column {names[int(found[3]) - 1]}: "
                           f"{printable(found[1], 40)} is not a number") from None
        for i, n in enumerate(names):
            columns[n][rows:rows + data.shape[0]] = data[:, i]
        return data.shape[0]

    batch = []
    for line in _csv_lines(name, handle, len(names), limit):
        if rows + len(batch) == capacity:
            raise LogError(f"{name}: the file grew while it was read")
        batch.append(line)
        if len(batch) == CSV_BATCH_ROWS:
            rows += parse(batch)
            batch = []
    if batch:
        rows += parse(batch)
    if rows == 0:
        raise LogError(f"{name}: no data rows")
    for column in columns.values():
        column.resize(rows, refcheck=False)  # in place: the lines that were comments give their memory back
    return columns


def read_csv(path: str, dt: float | None = None, robot_value=None, max_rows: int | None = None) -> RobotLog:
    """The CSV log at ``path`` (module docstring), checked.

    The first line is the metadata (a UTF-8 byte order mark before it, as spreadsheet programs write, is
    skipped), the second the header. The rows are parsed in batches into the columns, which are then checked
    and put on the grid one at a time (``from_columns``).

    Args:
      path: the file.
      dt: as for ``from_columns``.
      robot_value: as for ``from_columns``.
      max_rows: as for ``from_columns``.

    Returns:
      The ``RobotLog``.

    Raises:
      LogError: the file, a line or the log's content is refused (one line).
    """
    name = _where(path)
    _files.check_input_file(path, "log", LogError, MAX_BYTES)
    prefix = f"# {SCHEMA} "
    limit = MAX_ROWS if max_rows is None else max(int(max_rows), 0)
    try:
        with open(path, "rb") as handle:
            first = handle.readline(len(UTF8_BOM) + len(prefix) + MAX_METADATA_BYTES + 2)
            first = first[len(UTF8_BOM):] if first.startswith(UTF8_BOM) else first
            if not first.startswith(prefix.encode()):
                raise LogError(f"{name}: the first line must be '{prefix}{{metadata JSON}}'")
            if not first.endswith(b"\n") and len(first) > len(prefix) + MAX_METADATA_BYTES:
                raise LogError(f"{name}: metadata of more than {MAX_METADATA_BYTES} bytes")
            meta = _metadata(name, first[len(prefix):].rstrip(b"\r\n"))  # JSON's line 1 is the file's
            header = _text_line(name, handle.readline(MAX_LINE_BYTES + 1), "the header (line 2)")
            if not header.strip():
                raise LogError(f"{name}: no header (line 2: the column names, comma-separated)")
            names = [h.strip() for h in header.strip().split(",")]
            check_names(name, names)
            columns = _csv_columns(name, handle, names, limit)
    except MemoryError:
        raise LogError(f"{name}: out of memory reading its rows; free some memory or give fewer rows") from None
    except OSError as problem:
        raise LogError(f"{name}: cannot read CSV log ({problem.strerror})") from None
    return from_columns(path, columns, meta, dt, robot_value, max_rows, release=True)


def write_npz(path: str, log: RobotLog) -> None:
    """``log`` as an NPZ file (one float64 array per column and the metadata JSON), written atomically.

    Args:
      path: the file to write.
      log: the log.
    """
    arrays = {k: np.asarray(v, np.float64) for k, v in log.columns().items()}
    with atomic_file(path, ".npz") as tmp:
        np.savez_compressed(tmp, metadata=np.array(json.dumps(log.metadata, sort_keys=True)), **arrays)


def write_csv(path: str, log: RobotLog) -> None:
    """``log`` as CSV: the metadata line, the header, one row per step (17 significant digits), written atomically.

    Args:
      path: the file to write.
      log: the log.
    """
    cols = log.columns()
    table = np.column_stack(list(cols.values()))
    lines = [f"# {SCHEMA} {json.dumps(log.metadata, sort_keys=True)}", ",".join(cols)]
    lines += [",".join(f"{v:.17g}" for v in row) for row in table]
    atomic_text(path, "\n".join(lines) + "\n")
