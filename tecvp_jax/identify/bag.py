"""ROS 2 bags (rosbag2, sqlite3 or MCAP storage) as logs, through the ``rosbags`` package (extra ``[ros]``).

A topic mapping (``--topics`` as ``ROLE=/topic,...`` or a YAML file ``{topics: {ROLE: /topic}, metadata: {...}}``)
names the topic of each role; ``DEFAULT_TOPICS`` otherwise:

- ``joint_states``: ``sensor_msgs/msg/JointState``, the measured ``position`` of the 12 leg joints and the
  ``velocity`` of those and of ``active_wheel``, matched by ``name`` (LF_hip, LF_knee, ..., RR_knee, active_wheel);
- ``command``: ``sensor_msgs/msg/JointState``, the commanded torques as ``effort`` of the 13 actuators, by name;
- ``imu``: ``sensor_msgs/msg/Imu``, ``orientation`` (torso to world) and ``angular_velocity`` (torso frame);
- ``pose`` (optional): ``geometry_msgs/msg/PoseStamped``, the torso frame's origin in the world; its velocity
  is the central difference of the positions at their own stamps, interpolated.

Every message is placed at its ``header.stamp``. The topics' common span is resampled onto the control period
on the controller's clock (from the first command stamped once every topic has begun, to the earliest last
stamp): states linearly, the quaternion normalised (its
sign kept continuous), the commands held from the last one at or before each grid time. The misalignment is
reported per topic (``RobotLog.alignment``): its median period and jitter, its first stamp's offset from the
common start, the largest gap between messages, and the median delay from header stamp to the bag's
receive time.

The work is bounded before the bag is opened: its ``metadata.yaml`` (at most ``MAX_METADATA_YAML_BYTES``, no
YAML aliases) and every storage file it lists must be regular files (``tecvp_jax._files``; devices and FIFOs
are refused unopened) of at most ``log.MAX_BYTES``; at most ``MAX_FILES`` files and ``MAX_TOPICS`` topics; the
messages (``MESSAGE_BYTES`` each) and the log's rows on the grid (``log.ROW_BYTES`` each) within
``log.MEMORY_BUDGET_BYTES`` (the messages counted from the bag's metadata first, then as read, then with the
grid's rows), each message at most ``MAX_MESSAGE_BYTES``; the topic mapping's roles are ``ROLES``, each once,
its topics at most ``MAX_TOPIC_NAME`` characters. A refusal is one ``log.LogError`` line.
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import yaml

from tecvp_jax import _files
from tecvp_jax.identify import log as log_lib

DEFAULT_TOPICS = {"joint_states": "/joint_states", "command": "/joint_commands", "imu": "/imu", "pose": "/pose"}
ROLES = ("joint_states", "command", "imu", "pose")
TYPES = {"joint_states": "sensor_msgs/msg/JointState", "command": "sensor_msgs/msg/JointState",
         "imu": "sensor_msgs/msg/Imu", "pose": "geometry_msgs/msg/PoseStamped"}
WHEEL = "active_wheel"
MAX_METADATA_YAML_BYTES = 16 << 20  # a bag's metadata.yaml [bytes]
MAX_FILES = 1000  # storage files of one bag
MAX_TOPICS = 10_000  # connections (topics) of one bag
MAX_MESSAGE_BYTES = 1 << 20  # one serialized message [bytes] (a JointState of 13 joints: about 600)
MAX_TOPIC_NAME = 256  # a topic's name in the mapping [characters]
WIDTHS = {"joint_states": 25, "command": 13, "imu": 7, "pose": 3}  # values kept per message (``_values``)
# what one message of each role holds while the bag is read [bytes]: its values, stamp and receive time as read
# and sorted by stamp (float64), and its place in that sort; the messages and the log's rows on the grid
# (``log.ROW_BYTES`` each) share ``log.MEMORY_BUDGET_BYTES`` (a bag of the four topics at 1 kHz: 1,400,000
# messages each)
MESSAGE_BYTES = {role: 16 * (WIDTHS[role] + 2) + 8 for role in ROLES}


def check_available() -> None:
    """Refuse to read a bag when ``rosbags`` is missing (before anything is read).

    Raises:
      LogError: one line naming the extra that installs it.
    """
    if importlib.util.find_spec("rosbags") is None:
        raise log_lib.LogError("reading a ROS 2 bag needs the rosbags package: pip install -e \".[ros]\"")


def _stamp(msg) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def load_yaml(data: bytes, where: str, error: type[Exception]):
    """``data`` parsed as YAML (``yaml.safe_load``) without aliases nor nesting deeper than 32.

    An alias expands without bound where its value is walked or printed, so none is allowed.

    Args:
      data: the file's bytes (UTF-8).
      where: what the message names (the file).
      error: the exception class raised.

    Returns:
      The parsed document.

    Raises:
      error: not UTF-8, not valid YAML, an alias or too deep (one line naming ``where``).
    """
    class _NoAliases(yaml.SafeLoader):
        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                raise yaml.composer.ComposerError(None, None, "aliases are not allowed", self.peek_event().start_mark)
            if len(self.yaml_path) > 32:
                raise yaml.composer.ComposerError(None, None, "nested deeper than 32 levels",
                                                  self.peek_event().start_mark)
            self.yaml_path.append(index)
            try:
                return super().compose_node(parent, index)
            finally:
                self.yaml_path.pop()

    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{where}: not UTF-8 text") from None
    loader = _NoAliases(text)
    loader.yaml_path = []
    try:
        return loader.get_single_data()
    except yaml.YAMLError as problem:
        mark = getattr(problem, "problem_mark", None)
        detail = getattr(problem, "problem", None) or "not valid YAML"
        raise error(f"{where}: {detail}{f' (line {mark.line + 1})' if mark is not None else ''}") from None
    except RecursionError:
        raise error(f"{where}: nested deeper than 32 levels") from None
    finally:
        loader.dispose()


def check_topics(given: dict) -> dict:
    """The topic mapping ``given`` checked: known roles, topic names.

    Args:
      given: role -> topic, and optionally ``__metadata__``.

    Returns:
      ``given`` itself.

    Raises:
      LogError: an unknown role, or a topic that is not a name of 1-``MAX_TOPIC_NAME`` characters.
    """
    unknown = [r for r in given if r not in ROLES and r != "__metadata__"]
    if unknown:
        raise log_lib.LogError(f"--topics: unknown roles {log_lib.listed(unknown)}; "
                               f"allowed: {', '.join(ROLES)}")
    for role, topic in given.items():
        if role != "__metadata__" and not (isinstance(topic, str) and 0 < len(topic) <= MAX_TOPIC_NAME):
            raise log_lib.LogError(f"--topics: {role} must be a topic name of 1-{MAX_TOPIC_NAME} characters")
    return given


def check_bag_files(path: str) -> str:
    """The folder of the bag ``path``, once its ``metadata.yaml`` and the storage files it lists are checked.

    Each must be a regular file within its bound (module docstring).

    Args:
      path: a rosbag2 folder, or a storage file in one.

    Returns:
      The bag's folder.

    Raises:
      LogError: no metadata.yaml, a bad one, too many files or topics, or a storage file refused.
    """
    name = os.path.basename(os.path.normpath(path))
    if os.path.isdir(path):
        folder = path
    else:
        _files.check_input_file(path, "ROS 2 bag", log_lib.LogError, log_lib.MAX_BYTES)
        folder = os.path.dirname(path) or "."
    meta_path = os.path.join(folder, "metadata.yaml")
    if not os.path.lexists(meta_path):
        raise log_lib.LogError(f"{name}: not a ROS 2 bag (no metadata.yaml in {folder})")
    raw = load_yaml(_files.read_input_bytes(meta_path, "bag's metadata.yaml", log_lib.LogError,
                                            MAX_METADATA_YAML_BYTES), f"{name}: metadata.yaml", log_lib.LogError)
    info = raw.get("rosbag2_bagfile_information") if isinstance(raw, dict) else None
    files = info.get("relative_file_paths") if isinstance(info, dict) else None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise log_lib.LogError(f"{name}: metadata.yaml has no rosbag2_bagfile_information.relative_file_paths list")
    if len(files) > MAX_FILES:
        raise log_lib.LogError(f"{name}: {len(files)} storage files; a bag may have at most {MAX_FILES}")
    topics = info.get("topics_with_message_count")
    if isinstance(topics, list) and len(topics) > MAX_TOPICS:
        raise log_lib.LogError(f"{name}: {len(topics)} topics; a bag may have at most {MAX_TOPICS}")
    for relative in files:
        _files.check_input_file(os.path.join(folder, relative), "bag storage file", log_lib.LogError,
                                log_lib.MAX_BYTES)
    return folder


class _Rows:
    """A growing (n, width) float64 table of one topic's messages (their stamps and receive times beside)."""

    def __init__(self, width: int, expected: int):
        self.values = np.empty((max(expected, 16), width))
        self.t = np.empty(self.values.shape[0])
        self.received = np.empty(self.values.shape[0])
        self.size = 0

    def add(self, t: float, received: float, values: np.ndarray, room: int) -> bool:
        """Append one message.

        Args:
          t: its header stamp [s].
          received: the bag's receive time [s].
          values: (width,) its values.
          room: the most rows the table may grow to.

        Returns:
          False when the table is full and may not grow (nothing appended), else True.
        """
        if self.size == self.t.size:
            grow = min(2 * self.size, room)
            if grow <= self.size:
                return False
            self.values = np.concatenate([self.values, np.empty((grow - self.size, self.values.shape[1]))])
            self.t = np.concatenate([self.t, np.empty(grow - self.size)])
            self.received = np.concatenate([self.received, np.empty(grow - self.size)])
        self.t[self.size], self.received[self.size], self.values[self.size] = t, received, values
        self.size += 1
        return True


def read_bag(path: str, topics: dict | None = None, control_dt_s: float | None = None,
             robot_value=None, max_rows: int | None = None) -> log_lib.RobotLog:
    """The bag at ``path`` as a checked ``RobotLog`` (module docstring).

    Args:
      path: a rosbag2 folder, or an ``.mcap`` / ``.db3`` file in one.
      topics: role -> topic (``commands.parse_topics``, with ``__metadata__`` for the log's metadata), or None for
        ``DEFAULT_TOPICS``.
      control_dt_s: the grid's period [s], as ``log.from_columns``'s ``dt``.
      robot_value: as for ``log.from_columns``.
      max_rows: as for ``log.from_columns``.

    Returns:
      The ``RobotLog``, its ``alignment`` the per-topic misalignment (periods, offsets and gaps [s]).

    Raises:
      LogError: ``rosbags`` missing, a bad topic mapping, a bag that cannot be read or lacks a topic, a message
        too large or malformed, or a log that ``from_columns`` refuses (one line).
    """
    check_available()
    name = os.path.basename(os.path.normpath(path))
    given = check_topics(dict(topics or {}))
    metadata = given.pop("__metadata__", None)
    if metadata is not None and not isinstance(metadata, dict):
        raise log_lib.LogError("--topics: metadata must be a mapping (gains_file, terrain, ...)")
    metadata = metadata or {}
    mapping = {**DEFAULT_TOPICS, **given}
    bag_path = check_bag_files(path)

    from rosbags.rosbag2 import Reader  # lazy: optional dependency rosbags (extra [ros])
    from rosbags.typesys import Stores, get_typestore  # lazy: optional dependency rosbags (extra [ros])

    store = get_typestore(Stores.ROS2_HUMBLE)
    try:
        reader = Reader(bag_path)
        reader.open()
    except Exception as problem:  # rosbags raises its own errors for a folder that is no bag
        detail = log_lib.printable(str(problem).splitlines()[0] if str(problem) else type(problem).__name__, 120)
        raise log_lib.LogError(f"{name}: not a readable ROS 2 bag ({detail})") from None
    try:
        if len(reader.connections) > MAX_TOPICS:
            raise log_lib.LogError(f"{name}: {len(reader.connections)} topics; a bag may have at most {MAX_TOPICS}")
        present = {c.topic: c for c in reader.connections}
        for role in ROLES:
            topic = mapping[role]
            if topic not in present:
                if role == "pose" and "pose" not in given:
                    mapping.pop("pose")
                    continue
                shown = log_lib.listed(sorted(present)) or "no topics"
                raise log_lib.LogError(f"{name}: no topic {topic} (mapped as {role}); the bag has {shown}")
            if present[topic].msgtype != TYPES[role]:
                raise log_lib.LogError(f"{name}: topic {topic} ({role}) is {log_lib.printable(present[topic].msgtype)}, "
                                       f"not {TYPES[role]}")
        counts = {role: int(getattr(present[mapping[role]], "msgcount", 0) or 0) for role in mapping}
        budget = _budget(max_rows)
        _check_cost(name, counts, 0, budget, "its metadata counts")
        rows = {role: _Rows(WIDTHS[role], counts[role]) for role in mapping}

        def room(role):  # the rows the role's table may grow to: the budget less the other tables
            others = sum(t.t.size * MESSAGE_BYTES[r] for r, t in rows.items() if r != role)
            return (budget - others) // MESSAGE_BYTES[role]

        by_topic = {mapping[r]: r for r in mapping}
        connections = [present[mapping[r]] for r in mapping]
        try:
            for connection, received_ns, raw in reader.messages(connections=connections):
                role = by_topic[connection.topic]
                if len(raw) > MAX_MESSAGE_BYTES:
                    raise log_lib.LogError(f"{name}: topic {connection.topic} ({role}): a message of {len(raw)} "
                                           f"bytes; at most {MAX_MESSAGE_BYTES}")
                try:
                    msg = store.deserialize_cdr(raw, connection.msgtype)
                    stamp = _stamp(msg)
                except Exception:  # rosbags' decoder raises what its parsing meets on a malformed message
                    raise log_lib.LogError(f"{name}: topic {connection.topic} ({role}): message "
                                           f"{rows[role].size + 1} is not a valid {connection.msgtype}") from None
                if not rows[role].add(stamp, received_ns * 1e-9, _values(name, role, msg), room(role)):
                    raise log_lib.LogError(
                        f"{name}: topic {connection.topic} ({role}): more than the {counts[role]} messages its "
                        f"metadata counts, and no memory left for more after {rows[role].size} (at most "
                        f"{budget / 2**30:.3g} GiB of memory, {MESSAGE_BYTES[role]} bytes a {role} message)")
        except log_lib.LogError:
            raise
        except Exception as problem:  # the storage (sqlite3, MCAP) is damaged
            detail = log_lib.printable(str(problem).splitlines()[0] if str(problem) else type(problem).__name__, 120)
            raise log_lib.LogError(f"{name}: not a readable ROS 2 bag ({detail})") from None
    finally:
        reader.close()
    for role, table in rows.items():
        if table.size < 2:
            raise log_lib.LogError(f"{name}: topic {mapping[role]} ({role}) has {table.size} messages; at least 2")
    with np.errstate(all="ignore"):  # huge or non-finite values: refused by from_columns, naming the column
        counts = {role: table.size for role, table in rows.items()}
        series = {}
        for role in list(rows):  # each table freed once sorted
            series[role] = _series(name, role, rows.pop(role))
        dt = log_lib.robot.resolve(robot_value).control_dt_s if control_dt_s is None else control_dt_s
        first = max(s["t"][0] for s in series.values())
        commands_t = series["command"]["t"]
        # the grid runs on the controller's clock: from the first command stamped once every topic has begun
        start = float(commands_t[min(np.searchsorted(commands_t, first - 1e-9), commands_t.size - 1)])
        end = min(s["t"][-1] for s in series.values())
        if end - start < 10 * dt:
            raise log_lib.LogError(f"{name}: the topics overlap for {max(end - start, 0):.4g} s only (their header "
                                   "stamps)")
        steps = int(np.floor((end - start) / dt + 1e-9)) + 1
        limit = log_lib.MAX_ROWS if max_rows is None else max_rows
        if steps > limit:
            raise log_lib.LogError(f"{name}: the topics overlap for {end - start:.6g} s, {steps} rows at "
                                   f"{dt * 1e3:g} ms; {log_lib.rows_limit(limit)}")
        _check_cost(name, counts, steps, budget, f"with {steps} rows on the {dt * 1e3:g} ms grid")
        grid = start + dt * np.arange(steps)
        cols = {"time_s": grid - start}
        js, cmd, imu = series["joint_states"], series["command"], series["imu"]
        for c, v in zip(log_lib.ANGLE_COLUMNS, js["position"].T):
            cols[c] = np.interp(grid, js["t"], v)
        for c, v in zip(log_lib.RATE_COLUMNS, js["velocity"][:, :12].T):
            cols[c] = np.interp(grid, js["t"], v)
        cols[log_lib.WHEEL_COLUMN] = np.interp(grid, js["t"], js["velocity"][:, 12])
        held = np.clip(np.searchsorted(cmd["t"], grid + 1e-12, side="right") - 1, 0, cmd["t"].size - 1)
        for c, v in zip(log_lib.TORQUE_COLUMNS, cmd["effort"].T):
            cols[c] = v[held]
        quat = np.column_stack([np.interp(grid, imu["t"], v) for v in imu["quat"].T])
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        for c, v in zip(log_lib.QUAT_COLUMNS, quat.T):
            cols[c] = v
        for c, v in zip(log_lib.GYRO_COLUMNS, imu["gyro"].T):
            cols[c] = np.interp(grid, imu["t"], v)
        if "pose" in series:
            pose = series["pose"]
            pos = np.column_stack([np.interp(grid, pose["t"], v) for v in pose["position"].T])
            rate = np.gradient(pose["position"], pose["t"], axis=0)  # central differences at the pose's own stamps
            vel = np.column_stack([np.interp(grid, pose["t"], v) for v in rate.T])
            for c, v in zip(log_lib.POS_COLUMNS, pos.T):
                cols[c] = v
            for c, v in zip(log_lib.VEL_COLUMNS, vel.T):
                cols[c] = v
        alignment = {role: _alignment(s, start) for role, s in series.items()}
    meta = {"schema": log_lib.SCHEMA, "controller": "tecvp", "gains_file": None, "robot": None,
            "terrain": {"scenario": None}, "source": {"bag": path, "topics": mapping}, **metadata}
    alignment["common_span_s"] = [0.0, float(end - start)]
    return log_lib.from_columns(path, cols, meta, dt, robot_value, max_rows, release=True)._replace(alignment=alignment)


def _budget(max_rows: int | None) -> int:
    """The bytes a bag may hold while it is read: what ``max_rows`` rows of a log would (``log.ROW_BYTES``
    each); None: ``log.MEMORY_BUDGET_BYTES``."""
    return log_lib.MEMORY_BUDGET_BYTES if max_rows is None else max(max_rows, 0) * log_lib.ROW_BYTES


def _check_cost(bag: str, counts: dict, steps: int, budget: int, when: str) -> None:
    """Refuse a bag whose messages (``counts``: role -> messages) and rows on the grid (``steps``) hold more than
    ``budget`` bytes (``MESSAGE_BYTES``, ``log.ROW_BYTES``); ``when`` says where the counts come from."""
    cost = sum(n * MESSAGE_BYTES[role] for role, n in counts.items()) + steps * log_lib.ROW_BYTES
    if cost > budget:
        held = ", ".join(f"{n} {role}" for role, n in counts.items())
        each = ", ".join(f"{MESSAGE_BYTES[role]} a {role} message" for role in counts)
        raise log_lib.LogError(f"{bag}: {held} messages {when}: {cost / 1e9:.3g} GB while read; at most "
                               f"{budget / 2**30:.3g} GiB of memory ({each}"
                               f"{f', {log_lib.ROW_BYTES} a row' if steps else ''})")


def _by_name(bag: str, role: str, names, values, wanted, field: str) -> np.ndarray:
    index = {n: i for i, n in enumerate(names)}
    missing = [w for w in wanted if w not in index]
    if missing:
        raise log_lib.LogError(f"{bag}: {role} has no {field} for joints {', '.join(missing[:4])} (names: "
                               f"{log_lib.listed(names)})")
    if len(values) != len(names):
        raise log_lib.LogError(f"{bag}: {role}: {field} has {len(values)} values for {len(names)} names")
    return np.array([values[index[w]] for w in wanted], np.float64)


def _values(bag: str, role: str, msg) -> np.ndarray:
    """The values of one message that the log keeps (``WIDTHS[role]`` floats): joint states, the 12 leg
    positions then the 13 velocities; commands, the 13 efforts; the IMU, w, x, y, z then the angular velocity;
    the pose, the position."""
    legs = list(log_lib.JOINT_NAMES)
    if role == "joint_states":
        return np.concatenate([_by_name(bag, role, msg.name, msg.position, legs, "position"),
                               _by_name(bag, role, msg.name, msg.velocity, legs + [WHEEL], "velocity")])
    if role == "command":
        return _by_name(bag, role, msg.name, msg.effort, legs + [WHEEL], "effort")
    if role == "imu":
        o, w = msg.orientation, msg.angular_velocity
        return np.array([o.w, o.x, o.y, o.z, w.x, w.y, w.z], np.float64)
    p = msg.pose.position
    return np.array([p.x, p.y, p.z], np.float64)


def _series(bag: str, role: str, table: _Rows) -> dict:
    """A role's messages as arrays at their header stamps (sorted; repeated stamps refused)."""
    n = table.size
    order = np.argsort(table.t[:n], kind="stable")
    t, received, values = table.t[:n][order], table.received[:n][order], table.values[:n][order]
    if np.any(np.diff(t) <= 0):
        raise log_lib.LogError(f"{bag}: {role}: header stamps are not strictly increasing (repeated stamps)")
    out = {"t": t, "received": received}
    if role == "joint_states":
        out["position"], out["velocity"] = values[:, :12], values[:, 12:]
    elif role == "command":
        out["effort"] = values
    elif role == "imu":
        quat = values[:, :4].copy()
        norm = np.linalg.norm(quat, axis=1)
        bad = np.flatnonzero(~(np.abs(norm - 1.0) <= 1e-2))
        if bad.size:
            raise log_lib.LogError(f"{bag}: imu: orientation is not a unit quaternion (message {int(bad[0]) + 1} by "
                                   f"stamp: norm {norm[bad[0]]:.6g})")
        # q and -q are the same attitude: keep the sign continuous
        flips = np.where(np.sum(quat[1:] * quat[:-1], axis=1) < 0, -1.0, 1.0)
        quat *= np.concatenate([[1.0], np.cumprod(flips)])[:, None]
        out["quat"], out["gyro"] = quat, values[:, 4:7]
    else:
        out["position"] = values
    return out


def _alignment(series: dict, start: float) -> dict:
    period = np.diff(series["t"])
    return {"median_period_s": float(np.median(period)), "period_jitter_s": float(np.std(period)),
            "first_stamp_offset_s": float(series["t"][0] - start), "largest_gap_s": float(np.max(period)),
            "stamp_to_receive_median_s": float(np.median(series["received"] - series["t"]))}
