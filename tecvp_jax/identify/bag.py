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
"""

from __future__ import annotations

import os

import numpy as np

from tecvp_jax.identify import log as log_lib

DEFAULT_TOPICS = {"joint_states": "/joint_states", "command": "/joint_commands", "imu": "/imu", "pose": "/pose"}
ROLES = ("joint_states", "command", "imu", "pose")
TYPES = {"joint_states": "sensor_msgs/msg/JointState", "command": "sensor_msgs/msg/JointState",
         "imu": "sensor_msgs/msg/Imu", "pose": "geometry_msgs/msg/PoseStamped"}
WHEEL = "active_wheel"


def check_available() -> None:
    """One line naming the extra when ``rosbags`` is missing (before anything is read)."""
    import importlib.util

    if importlib.util.find_spec("rosbags") is None:
        raise log_lib.LogError("reading a ROS 2 bag needs the rosbags package: pip install -e \".[ros]\"")


def _stamp(msg) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def read_bag(path: str, topics: dict | None = None, control_dt_s: float | None = None) -> log_lib.RobotLog:
    """The bag at ``path`` as a checked ``RobotLog`` (module docstring)."""
    check_available()
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    name = os.path.basename(os.path.normpath(path))
    given = dict(topics or {})
    metadata = given.pop("__metadata__", {}) if isinstance(given.get("__metadata__"), dict) else {}
    unknown = sorted(set(given) - set(ROLES))
    if unknown:
        raise log_lib.LogError(f"--topics: unknown role {unknown[0]!r}; allowed: {', '.join(ROLES)}")
    mapping = {**DEFAULT_TOPICS, **given}
    store = get_typestore(Stores.ROS2_HUMBLE)
    bag_path = os.path.dirname(path) if os.path.isfile(path) else path
    try:
        reader = Reader(bag_path)
        reader.open()
    except Exception as problem:  # rosbags raises its own errors for a folder that is no bag
        raise log_lib.LogError(f"{name}: not a readable ROS 2 bag ({str(problem).splitlines()[0]})") from None
    try:
        present = {c.topic: c for c in reader.connections}
        for role in ROLES:
            topic = mapping[role]
            if topic not in present:
                if role == "pose" and "pose" not in given:
                    mapping.pop("pose")
                    continue
                raise log_lib.LogError(f"{name}: no topic {topic} (mapped as {role}); the bag has "
                                       f"{', '.join(sorted(present)) or 'no topics'}")
            if present[topic].msgtype != TYPES[role]:
                raise log_lib.LogError(f"{name}: topic {topic} ({role}) is {present[topic].msgtype}, not {TYPES[role]}")
        messages = {role: [] for role in mapping}
        by_topic = {mapping[r]: r for r in mapping}
        connections = [present[mapping[r]] for r in mapping]
        for connection, received_ns, raw in reader.messages(connections=connections):
            msg = store.deserialize_cdr(raw, connection.msgtype)
            messages[by_topic[connection.topic]].append((msg, received_ns * 1e-9))
    finally:
        reader.close()
    for role, items in messages.items():
        if len(items) < 2:
            raise log_lib.LogError(f"{name}: topic {mapping[role]} ({role}) has {len(items)} messages; at least 2")
    series = {role: _series(name, role, items) for role, items in messages.items()}
    first = max(s["t"][0] for s in series.values())
    commands_t = series["command"]["t"]
    # the grid runs on the controller's clock: from the first command stamped once every topic has begun
    start = float(commands_t[min(np.searchsorted(commands_t, first - 1e-9), commands_t.size - 1)])
    end = min(s["t"][-1] for s in series.values())
    dt = log_lib.robot.paper_robot().control_dt_s if control_dt_s is None else control_dt_s
    if end - start < 10 * dt:
        raise log_lib.LogError(f"{name}: the topics overlap for {max(end - start, 0):.4g} s only (their header stamps)")
    grid = start + dt * np.arange(int(np.floor((end - start) / dt + 1e-9)) + 1)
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
    meta = {"schema": log_lib.SCHEMA, "controller": "tecvp", "gains_file": None, "robot": None,
            "terrain": {"scenario": None}, "source": {"bag": path, "topics": mapping}, **metadata}
    alignment = {role: _alignment(s, start) for role, s in series.items()}
    alignment["common_span_s"] = [0.0, float(end - start)]
    return log_lib.from_columns(path, cols, meta, dt)._replace(alignment=alignment)


def _by_name(bag: str, role: str, names, values, wanted, field: str) -> np.ndarray:
    index = {n: i for i, n in enumerate(names)}
    missing = [w for w in wanted if w not in index]
    if missing:
        raise log_lib.LogError(f"{bag}: {role} has no {field} for joints {', '.join(missing[:4])} (names: "
                               f"{', '.join(list(names)[:6])} ...)")
    if len(values) != len(names):
        raise log_lib.LogError(f"{bag}: {role}: {field} has {len(values)} values for {len(names)} names")
    return np.array([values[index[w]] for w in wanted], np.float64)


def _series(bag: str, role: str, items: list) -> dict:
    """A role's messages as arrays at their header stamps (sorted; repeated stamps refused)."""
    t = np.array([_stamp(m) for m, _ in items])
    received = np.array([r for _, r in items])
    order = np.argsort(t, kind="stable")
    t, received = t[order], received[order]
    msgs = [items[i][0] for i in order]
    if np.any(np.diff(t) <= 0):
        raise log_lib.LogError(f"{bag}: {role}: header stamps are not strictly increasing (repeated stamps)")
    out = {"t": t, "received": received}
    legs = list(log_lib.JOINT_NAMES)
    if role == "joint_states":
        out["position"] = np.stack([_by_name(bag, role, m.name, m.position, legs, "position") for m in msgs])
        out["velocity"] = np.stack([_by_name(bag, role, m.name, m.velocity, legs + [WHEEL], "velocity") for m in msgs])
    elif role == "command":
        out["effort"] = np.stack([_by_name(bag, role, m.name, m.effort, legs + [WHEEL], "effort") for m in msgs])
    elif role == "imu":
        quat = np.array([[m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z] for m in msgs])
        for i in range(1, quat.shape[0]):  # q and -q are the same attitude: keep the sign continuous
            if quat[i] @ quat[i - 1] < 0:
                quat[i] = -quat[i]
        out["quat"] = quat
        out["gyro"] = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in msgs])
    else:
        out["position"] = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in msgs])
    return out


def _alignment(series: dict, start: float) -> dict:
    period = np.diff(series["t"])
    return {"median_period_s": float(np.median(period)), "period_jitter_s": float(np.std(period)),
            "first_stamp_offset_s": float(series["t"][0] - start), "largest_gap_s": float(np.max(period)),
            "stamp_to_receive_median_s": float(np.median(series["received"] - series["t"]))}
