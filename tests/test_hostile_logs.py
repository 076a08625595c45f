"""Hostile but realistic identification logs (``tecvp identify`` / ``tecvp record``, ``tecvp_jax/identify``): each
gets one line "tecvp: error: ..." on stderr naming the file and the field or column, exit status 2, no
traceback, no library advice, nothing written, and every input's cost is bounded before the work starts.

The logs are built by hand (``_columns``: 0.12 s of a robot standing still, valid as it is), so nothing here
compiles a rollout; a log this short is refused by the fit as "too short", which is how the tests see that a
log got past the reader's checks. The last tests fuzz the reader (``hypothesis``)."""

from __future__ import annotations

import contextlib
import io
import json
import os
import struct
import threading
import warnings
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tecvp_jax import cli
from tecvp_jax.identify import commands
from tecvp_jax.identify import log as log_lib
from tecvp_jax.model import robot

COMPACT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs", "robots",
                       "compact_hexapod.yaml")
META = {"schema": "tecvp-log/1", "controller": "tecvp", "gains_file": "tuned", "robot": None,
        "terrain": {"scenario": None}, "source": {"note": "built by hand"}}
TOO_SHORT = "too short"  # the fit's refusal of a 0.12 s log: it got past the reader


def _columns(rows: int = 120, torso: bool = True) -> dict:
    """Column name -> (rows,) float64 of a robot standing still, sampled at 1 ms."""
    cols = {"time_s": np.arange(rows) * 1e-3}
    cols.update({c: np.full(rows, 2.0) for c in log_lib.TORQUE_COLUMNS})
    cols.update({c: np.full(rows, 0.4) for c in log_lib.ANGLE_COLUMNS})
    cols.update({c: np.zeros(rows) for c in (*log_lib.RATE_COLUMNS, log_lib.WHEEL_COLUMN, *log_lib.GYRO_COLUMNS)})
    cols.update({"quat_w": np.ones(rows), "quat_x": np.zeros(rows), "quat_y": np.zeros(rows), "quat_z": np.zeros(rows)})
    if torso:
        cols.update({c: np.zeros(rows) for c in (*log_lib.POS_COLUMNS, *log_lib.VEL_COLUMNS)})
        cols["pos_z_m"] = np.full(rows, 0.55)
    return cols


def _npz(path, cols=None, meta=None, meta_text=None) -> str:
    cols = _columns() if cols is None else cols
    text = json.dumps(META if meta is None else meta) if meta_text is None else meta_text
    np.savez(str(path), metadata=np.array(text), **cols)
    return str(path)


def _csv(path, cols=None, meta=None, rows=None) -> str:
    cols = _columns() if cols is None else cols
    table = np.column_stack(list(cols.values()))
    lines = [f"# tecvp-log/1 {json.dumps(META if meta is None else meta)}", ",".join(cols)]
    lines += rows if rows is not None else [",".join(f"{v:.17g}" for v in row) for row in table]
    with open(path, "w") as handle:
        handle.write("\n".join(lines) + "\n")
    return str(path)


def _changed(column: str, row: int, value) -> dict:
    cols = _columns()
    cols[column] = cols[column].copy()
    cols[column][row] = value
    return cols


def identify(paths, tmp_path, capsys, *extra):
    out = str(tmp_path / "out")
    rc = cli.main(["identify", *map(str, paths), "--params", "payload_kg", "--out", out, "--quiet", *extra])
    captured = capsys.readouterr()
    assert not os.path.exists(out), "a refused identify wrote its output"
    return rc, captured.err


def refused(rc: int, err: str, *expected: str) -> None:
    """One line "tecvp: error: ...", exit 2, holding each of ``expected``, no traceback nor library advice."""
    assert rc == 2, err
    assert err.startswith("tecvp: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err and "pickle" not in err and "usecols" not in err, err
    for text in expected:
        assert text in err, (text, err)


# ------------------------------------------------------------------------- 1. time_s and the resampled grid


def test_a_log_spanning_a_huge_time_is_refused_before_resampling(tmp_path, capsys):
    """One time_s of 1e6 s in a 0.12 s log: resampled onto 1 ms it would be 1e9 rows (24 GB)."""
    path = _npz(tmp_path / "span.npz", _changed("time_s", 119, 1e6))
    rc, err = identify([path], tmp_path, capsys)
    refused(rc, err, f"span.npz: time_s spans 1e+06 s, 1000000001 rows at 1 ms; at most {log_lib.MAX_ROWS} (2 GiB of "
            "memory at 600 bytes a row)")


def test_the_row_limit_holds_after_resampling(tmp_path, monkeypatch):
    """Rows within the limit as read, beyond it on the 1 ms grid (a log at 100 Hz): refused before allocation."""
    monkeypatch.setattr(log_lib, "MAX_ROWS", 1000)
    cols = _columns(200)
    cols["time_s"] = np.arange(200) * 0.01  # 2 s: 1991 rows at 1 ms
    with pytest.raises(log_lib.LogError, match=r"time_s spans 1.99 s, 1991 rows at 1 ms; at most 1000 \(2 GiB"):
        log_lib.from_columns("slow.npz", cols, META)


@pytest.mark.parametrize("value, expected", [
    (np.nan, "column time_s"), (np.inf, "column time_s"), (0.05, "time_s is not strictly increasing (row 51"),
    (1e300, "time_s is 1e+300 at row 7; time takes |t| <= 1e+10 s")])
def test_bad_time_is_refused_naming_the_column(tmp_path, capsys, value, expected):
    row = 51 if value == 0.05 else 7
    rc, err = identify([_npz(tmp_path / "t.npz", _changed("time_s", row, value))], tmp_path, capsys)
    refused(rc, err, "t.npz: ", expected)


# ------------------------------------------------------------------------------- 2. devices and FIFOs


class _Unblocker:
    """Opens ``path`` (a FIFO) for writing whenever a reader waits on it, so that a reader that should never
    have opened it fails its test instead of hanging it."""

    def __init__(self, path):
        self.path, self.done = path, threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self.done.wait(0.05):
            try:
                os.close(os.open(self.path, os.O_WRONLY | os.O_NONBLOCK))
            except OSError:  # no reader: nothing to unblock
                pass

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        self.thread.join()


@pytest.mark.parametrize("kind", ["/dev/zero", "/dev/urandom", "fifo.npz", "fifo.csv", "fifo.mcap", "bag_fifo"])
def test_devices_and_fifos_are_refused_without_being_read(tmp_path, capsys, kind):
    if kind.startswith("/dev/"):
        path, expected = kind, f"{kind}: a character device, not a log"
    elif kind == "bag_fifo":  # a bag folder whose metadata.yaml is a FIFO
        path = tmp_path / "bag"
        path.mkdir()
        os.mkfifo(path / "metadata.yaml")
        expected = "metadata.yaml: a FIFO, not a bag's metadata.yaml"
    else:
        path = tmp_path / kind
        os.mkfifo(path)
        expected = f"{kind}: a FIFO, not a log"
    fifo = path / "metadata.yaml" if kind == "bag_fifo" else path
    with contextlib.nullcontext() if kind.startswith("/dev/") else _Unblocker(fifo):
        rc, err = identify([path], tmp_path, capsys)
    refused(rc, err, expected)


# ----------------------------------------------------------------------------------- 3. unreadable NPZ


def _zip(path, members: dict) -> str:
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return str(path)


def _npy_header(shape, descr="<f8") -> bytes:
    """A .npy file's magic and header (version 1.0) for ``shape`` and ``descr``, without the data."""
    header = repr({"descr": descr, "fortran_order": False, "shape": tuple(shape)}).encode()
    header += b" " * (63 - (10 + len(header)) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header


@pytest.mark.parametrize("case", ["empty", "truncated", "text", "random", "zip_of_text"])
def test_unreadable_npz_files_get_one_line_and_no_pickle_advice(tmp_path, capsys, case):
    good = open(_npz(tmp_path / "good.npz"), "rb").read()
    data = {"empty": b"", "truncated": good[:len(good) // 2], "text": b"time_s,tau\n1,2\n",
            "random": np.random.default_rng(0).bytes(5000)}.get(case)
    path = tmp_path / "log.npz"
    if case == "zip_of_text":
        _zip(path, {"metadata.npy": b"not an array", "time_s.npy": b"1,2,3"})
        expected = "log.npz: metadata is not a readable numpy array"
    else:
        path.write_bytes(data)
        expected = "log.npz: not a readable NPZ archive (truncated or not a zip file)"
    rc, err = identify([path], tmp_path, capsys)
    refused(rc, err, expected)


def test_an_object_array_in_an_npz_is_refused_unread(tmp_path, capsys):
    """np.savez pickles an object array; the reader never unpickles (allow_pickle stays False)."""
    cols = _columns()
    cols["gyro_x_rad_s"] = np.array([object()] * 120)
    rc, err = identify([_npz(tmp_path / "obj.npz", cols)], tmp_path, capsys)
    refused(rc, err, "obj.npz: column gyro_x_rad_s holds Python objects; a log holds numbers")


# ---------------------------------------------------------------------------------------- 4. metadata


@pytest.mark.parametrize("change, expected", [
    ({"terrain": "flat"}, "metadata.terrain must be a mapping {scenario, variant, slope_deg} or null, got 'flat'"),
    ({"terrain": {"scenario": "wheeled_slope", "variant": "bumpy"}},
     "metadata.terrain.variant must be one of all, one_side, one_side_active or null, got 'bumpy'"),
    ({"terrain": {"scenario": "moon"}}, "metadata.terrain.scenario must be one of tripod, switching, wheeled_slope"),
    ({"terrain": {"scenario": "wheeled_slope", "slope_deg": "steep"}},
     "metadata.terrain.slope_deg must be a number in [0, "),
    ({"terrain": {"scenario": "wheeled_slope", "slope_deg": 1e6}}, "metadata.terrain.slope_deg must be a number"),
    ({"terrain": {"scenario": "tripod", "variant": "all"}}, "metadata.terrain.variant applies to scenario wheeled_slope"),
    ({"terrain": {"scenario": None, "ramp": 1}}, "metadata.terrain: unknown fields ramp; allowed: scenario, variant"),
    ({"controller": 3}, "metadata.controller must be one of tecvp, vmc or null, got 3"),
    ({"gains_file": ["a"]}, "metadata.gains_file must be a string"),
    ({"gains": "tuned"}, "metadata.gains must be a mapping or null, got 'tuned'"),
    ({"robot": {"name": "x"}}, "metadata.robot must be a string"),
    ({"robot_record": {"name": "x"}}, "metadata.robot_record must be {name, sha256}"),
    ({"control_dt_s": -1}, "metadata.control_dt_s must be a number in (0, 1] s or null, got -1"),
    ({"source": 5}, "metadata.source must be a mapping or null, got 5"),
    ({"schema": "tecvp-log/2"}, "metadata.schema must be 'tecvp-log/1', got 'tecvp-log/2'"),
    ({"terain": {"scenario": None}}, "metadata: unknown fields terain; allowed: schema, controller"),
])
@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_every_metadata_field_is_checked(tmp_path, capsys, change, expected, suffix):
    meta = {**META, **change}
    path = (_npz if suffix == ".npz" else _csv)(tmp_path / f"m{suffix}", meta=meta)
    rc, err = identify([path], tmp_path, capsys)
    refused(rc, err, f"m{suffix}: {expected}")


@pytest.mark.parametrize("text, expected", [
    ('{"schema": "tecvp-log/1", "schema": "x"}', "metadata: duplicate key 'schema'"),
    ('{"schema": "tecvp-log/1", "control_dt_s": NaN}', "metadata: NaN is not a number JSON allows"),
    ('{"schema": "tecvp-log/1",', "metadata: not valid JSON (line 1"),
    ("[" * 100 + "]" * 100, "metadata: nested deeper than 32 levels"),
    ('"tecvp-log/1"', "metadata must be a JSON object with schema 'tecvp-log/1', got 'tecvp-log/1'"),
])
def test_metadata_json_is_parsed_strictly(tmp_path, capsys, text, expected):
    rc, err = identify([_npz(tmp_path / "j.npz", meta_text=text)], tmp_path, capsys)
    refused(rc, err, f"j.npz: {expected}")


# ------------------------------------------------------------------------------------------- 5. CSV


def test_a_csv_with_only_a_header_has_no_data_rows_and_no_numpy_warning(tmp_path, capsys):
    path = _csv(tmp_path / "header.csv", rows=[])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning fails the test
        rc, err = identify([path], tmp_path, capsys)
    assert err == "tecvp: error: header.csv: no data rows\n"
    refused(rc, err)


@pytest.mark.parametrize("rows, expected", [
    (["1,2,3"], "bad.csv: line 3 has 3 values, the header 52 names"),
    (["x" * 70_000], f"bad.csv: line 3 is longer than {log_lib.MAX_LINE_BYTES} bytes"),
    ([",".join(["1"] * 51 + ["abc"])], "bad.csv: data row 1, column vel_z_m_s: 'abc' is not a number"),
])
def test_bad_csv_rows_are_refused_before_they_are_parsed(tmp_path, capsys, rows, expected):
    rc, err = identify([_csv(tmp_path / "bad.csv", rows=rows)], tmp_path, capsys)
    refused(rc, err, expected)


# ------------------------------------------------------------------------ 6. absurd values, MuJoCo's log


@pytest.mark.parametrize("column, value, expected", [
    ("tau_LF_hip_nm", 1e308, "tau_LF_hip_nm is 1e+308 at row 7; commanded torques take |x| <= 10 x the actuator's "
                             "limit, 1500 N m"),
    ("tau_active_wheel_nm", -601, "tau_active_wheel_nm is -601 at row 7; commanded torques take |x| <= 10 x"),
    ("pos_x_m", 1e308, "pos_x_m is 1e+308 at row 7; positions take |x| <= 1000 m"),
    ("vel_z_m_s", 51, "vel_z_m_s is 51 at row 7; velocities take |x| <= 50 m/s"),
    ("qd_MF_knee_rad_s", 1e308, "qd_MF_knee_rad_s is 1e+308 at row 7; rates take |x| <= 500 rad/s"),
    ("wheel_rate_rad_s", 1e4, "wheel_rate_rad_s is 1e+04 at row 7; rates take |x| <= 500 rad/s"),
    ("gyro_y_rad_s", -600, "gyro_y_rad_s is -600 at row 7; rates take |x| <= 500 rad/s"),
    ("quat_x", 1e308, "quat_x is 1e+308 at row 7; quaternion components take |x| <= 1.001"),
    ("q_RR_knee_rad", 1e308, "q_RR_knee_rad is 1e+308 at row 7; joint angles take |x| <= 3.342 rad"),
    ("q_RR_knee_rad", 90.0, "q_RR_knee_rad reaches 90 (row 7): joint angles look like degrees"),
])
def test_absurd_values_are_refused_naming_column_and_first_row(tmp_path, capsys, column, value, expected):
    cols = _changed(column, 7, value)
    cols[column][100] = value  # a later row too: the first is named
    rc, err = identify([_npz(tmp_path / "huge.npz", cols)], tmp_path, capsys)
    refused(rc, err, f"huge.npz: {expected}")


def test_a_huge_joint_rate_leaves_no_mujoco_log_in_the_working_directory(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = _npz(tmp_path / "rate.npz", _changed("qd_LF_hip_rad_s", 100, 1e308))
    rc, err = identify([path], tmp_path, capsys)
    refused(rc, err, "qd_LF_hip_rad_s is 1e+308 at row 100")
    assert not os.path.exists(tmp_path / "MUJOCO_LOG.TXT")


def test_mujoco_warnings_are_routed_not_written_to_the_working_directory(tmp_path, capsys, monkeypatch):
    """``commands.mujoco_warnings`` (around record's and identify's simulations): an unstable step warns once, in
    one line on stderr, and MuJoCo writes no MUJOCO_LOG.TXT; the previous handler comes back after."""
    import mujoco

    monkeypatch.chdir(tmp_path)
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='.1'/></body>"
                                           "</worldbody></mujoco>")
    data = mujoco.MjData(model)
    data.qvel[:] = 1e308
    before = mujoco.get_mju_user_warning()
    with commands.mujoco_warnings() as seen:
        mujoco.mj_step(model, data)
    assert seen.count == 1 and "Nan, Inf or huge value in QVEL" in seen[0]
    assert mujoco.get_mju_user_warning() is before
    err = capsys.readouterr().err
    assert err.startswith("tecvp: warning: MuJoCo warned 1 time (first: Nan, Inf or huge value in QVEL")
    assert err.count("\n") == 1 and not os.path.exists(tmp_path / "MUJOCO_LOG.TXT")


# --------------------------------------------------------------------------------------- 7. another robot


def test_a_log_of_another_robot_is_refused_unless_any_robot(tmp_path, capsys):
    compact = robot.Robot.load(COMPACT)
    path = _npz(tmp_path / "compact.npz", meta={**META, "robot": COMPACT, "robot_record": compact.record})
    rc, err = identify([path], tmp_path, capsys)
    paper = robot.paper_robot()
    refused(rc, err, f"compact.npz: recorded on robot compact_hexapod (sha256 {compact.sha256[:12]}), not on "
                     f"{paper.name} (sha256 {paper.sha256[:12]}), the robot fitted", "--robot FILE", "--any-robot")
    refused(*identify([path], tmp_path, capsys, "--any-robot"), TOO_SHORT)  # past the robot check
    refused(*identify([path], tmp_path, capsys, "--robot", COMPACT), TOO_SHORT)
    # a log that names a robot file but records no robot: it cannot be checked
    named = _npz(tmp_path / "named.npz", meta={**META, "robot": "robots/other.yaml"})
    refused(*identify([named], tmp_path, capsys), "named.npz: metadata.robot names robot file robots/other.yaml but "
                                                  "the log has no robot_record", "--any-robot")
    refused(*identify([named], tmp_path, capsys, "--any-robot"), TOO_SHORT)
    # the paper robot's own log, and a log that names no robot
    own = _npz(tmp_path / "own.npz", meta={**META, "robot_record": paper.record})
    refused(*identify([own, _npz(tmp_path / "plain.npz")], tmp_path, capsys), TOO_SHORT)


def test_tecvp_record_writes_the_robot_record(tmp_path, monkeypatch):
    """``tecvp record`` adds ``robot_record`` ({name, sha256} of the robot recorded) to the log's metadata (the
    simulation replaced by a hand-built log: only the command's metadata is checked here)."""
    from tecvp_jax.identify import record

    def fake(*args, **kwargs):
        meta = {**META, "robot": kwargs.get("robot_file"), "source": {"simulated": {}}}
        return log_lib.from_columns("", _columns(), meta), {"status": "ok"}

    monkeypatch.setattr(record, "record_log", fake)
    out = str(tmp_path / "rec.npz")
    assert cli.main(["record", "tripod", "--robot", COMPACT, "--gains", "tuned", "--out", out]) == 0
    meta = log_lib.read_npz(out).metadata
    assert meta["robot_record"] == robot.Robot.load(COMPACT).record and meta["robot"] == COMPACT


# -------------------------------------------------------------------------- 8. sizes and counts bounded


def test_npz_sizes_and_counts_are_checked_before_allocation(tmp_path, capsys):
    # a column whose header claims 10^12 rows: a 200-byte file that np.load would allocate 8 TB for
    buffer = io.BytesIO()
    np.save(buffer, np.array(json.dumps(META)))
    huge = _zip(tmp_path / "claims.npz", {"metadata.npy": buffer.getvalue(), "time_s.npy": _npy_header((10**12,))})
    refused(*identify([huge], tmp_path, capsys), f"claims.npz: column time_s has 1000000000000 rows; at most {log_lib.MAX_ROWS}")
    two_d = _zip(tmp_path / "two_d.npz", {"time_s.npy": _npy_header((3, 4))})
    refused(*identify([two_d], tmp_path, capsys), "two_d.npz: column time_s must be a 1-D array of numbers (float or "
                                                  "int, at most 64 bits), got 2-D float64")
    many = _zip(tmp_path / "many.npz", {f"c{i}.npy": b"" for i in range(100)})
    refused(*identify([many], tmp_path, capsys), "many.npz: 100 entries; an NPZ log holds at most 64")
    unknown = _zip(tmp_path / "unknown.npz", {f"extra_{i}.npy": b"" for i in range(20)})
    refused(*identify([unknown], tmp_path, capsys),
            "unknown.npz: unknown columns: extra_0, extra_1, extra_2, extra_3, ... (20 in all)")
    short = _columns()
    short["q_LF_hip_rad"] = short["q_LF_hip_rad"][:10]
    refused(*identify([_npz(tmp_path / "len.npz", short)], tmp_path, capsys),
            "len.npz: column q_LF_hip_rad has 10 rows, time_s 120")


def test_csv_headers_are_bounded_and_their_refusals_short(tmp_path, capsys):
    names = [f"col_{i}" for i in range(5000)]
    path = tmp_path / "wide.csv"
    path.write_text(f"# tecvp-log/1 {json.dumps(META)}\n" + ",".join(names) + "\n")
    rc, err = identify([path], tmp_path, capsys)
    refused(rc, err, "wide.csv: unknown columns: col_0, col_1, col_2, col_3, ... (5000 in all)")
    assert len(err) < 200
    path.write_text(f"# tecvp-log/1 {json.dumps(META)}\n" + "x" * 70_000 + "\n")
    refused(*identify([path], tmp_path, capsys), f"wide.csv: the header (line 2) is longer than {log_lib.MAX_LINE_BYTES}")


def _write_bag(path, log, skip=()):
    """``log`` as an MCAP bag: joint states, commands, the IMU at every row, stamped from 100 s."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    names = list(log_lib.JOINT_NAMES) + ["active_wheel"]

    def header(t):
        sec = int(np.floor(t))
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9))),
                                        frame_id="base")

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {topic: writer.add_connection(topic, kind, typestore=store) for topic, kind in [
            ("/joint_states", "sensor_msgs/msg/JointState"), ("/joint_commands", "sensor_msgs/msg/JointState"),
            ("/imu", "sensor_msgs/msg/Imu")] if topic not in skip}
        joint_state = T["sensor_msgs/msg/JointState"]
        vector = T["geometry_msgs/msg/Vector3"]
        for k in range(log.steps):
            t = 100.0 + log.time_s[k]
            at = int(round(t * 1e9))
            msg = joint_state(header=header(t), name=names, position=np.r_[log.q_rad[k], 0.0],
                              velocity=np.r_[log.qd_rad_s[k], log.wheel_rate_rad_s[k]], effort=np.zeros(0))
            writer.write(conns["/joint_states"], at, store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
            msg = joint_state(header=header(t), name=names, position=np.zeros(0), velocity=np.zeros(0),
                              effort=log.torques_nm[k])
            writer.write(conns["/joint_commands"], at, store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
            q = log.quat[k]
            imu = T["sensor_msgs/msg/Imu"](
                header=header(t), orientation=T["geometry_msgs/msg/Quaternion"](x=q[1], y=q[2], z=q[3], w=q[0]),
                orientation_covariance=np.zeros(9), angular_velocity=vector(*log.gyro_rad_s[k]),
                angular_velocity_covariance=np.zeros(9), linear_acceleration=vector(0.0, 0.0, 9.81),
                linear_acceleration_covariance=np.zeros(9))
            writer.write(conns["/imu"], at, store.serialize_cdr(imu, "sensor_msgs/msg/Imu"))


@pytest.fixture(scope="module")
def bag_log():
    return log_lib.from_columns("", _columns(200, torso=False), META)


def test_bags_are_bounded_before_they_are_read(tmp_path, capsys, monkeypatch, bag_log):
    pytest.importorskip("rosbags")
    path = str(tmp_path / "bag")
    _write_bag(path, bag_log)
    refused(*identify([path], tmp_path, capsys), TOO_SHORT)  # a valid bag
    refused(*identify([path], tmp_path, capsys, "--topics", "imu=/imu,imu=/imu2"), "--topics: role 'imu' is given twice")
    refused(*identify([path], tmp_path, capsys, "--topics", "a=/a,b=/b,c=/c,d=/d,e=/e"), "--topics: at most 4 roles")
    refused(*identify([path], tmp_path, capsys, "--topics", "lidar=/scan"),
            "--topics: unknown roles lidar; allowed: joint_states, command, imu, pose")
    topics = tmp_path / "topics.yaml"
    topics.write_text("a: &x [1, 2]\nb: *x\n")
    refused(*identify([path], tmp_path, capsys, "--topics", str(topics)), "topics.yaml: aliases are not allowed")
    topics.write_text("topics: {imu: /imu}\nmetadata: {terrain: flat}\n")
    refused(*identify([path], tmp_path, capsys, "--topics", str(topics)), "bag: metadata.terrain must be a mapping")
    # the bag's metadata counts 200 messages a topic: 168,000 bytes while read, and 200 rows on the grid 120,000;
    # the memory a log may hold is its rows' (identify gives each log what the logs before it left)
    monkeypatch.setattr(log_lib, "MAX_ROWS", 250)  # 150,000 bytes
    refused(*identify([path], tmp_path, capsys), "bag: 200 joint_states, 200 command, 200 imu messages its metadata "
            "counts: 0.000168 GB while read; at most 0.00014 GiB of memory (440 a joint_states message, 248 a "
            "command message, 152 a imu message)")
    monkeypatch.setattr(log_lib, "MAX_ROWS", 416)  # 249,600 bytes
    refused(*identify([path], tmp_path, capsys), "bag: 200 joint_states, 200 command, 200 imu messages with 200 rows "
            "on the 1 ms grid: 0.000288 GB while read; at most 0.000232 GiB of memory (440 a joint_states message, "
            "248 a command message, 152 a imu message, 600 a row)")
    meta = (tmp_path / "bag" / "metadata.yaml").read_text()
    (tmp_path / "bag" / "metadata.yaml").write_text(meta.replace("message_count: 200", "message_count: 1"))
    monkeypatch.setattr(log_lib, "MAX_ROWS", 250)  # the metadata undercounts: caught as read
    refused(*identify([path], tmp_path, capsys), "bag: topic /joint_commands (command): more than the 1 messages "
            "its metadata counts, and no memory left for more after ")


def test_a_bag_listing_a_fifo_or_device_as_storage_is_refused_unread(tmp_path, capsys, bag_log):
    pytest.importorskip("rosbags")
    path = tmp_path / "bag"
    _write_bag(str(path), bag_log)
    meta = (path / "metadata.yaml").read_text()
    (path / "metadata.yaml").write_text(meta.replace("- bag.mcap", "- /dev/zero", 1))
    refused(*identify([path], tmp_path, capsys), "/dev/zero: a character device, not a bag storage file")
    os.mkfifo(path / "pipe.mcap")
    (path / "metadata.yaml").write_text(meta.replace("- bag.mcap", "- pipe.mcap", 1))
    with _Unblocker(path / "pipe.mcap"):
        refused(*identify([path], tmp_path, capsys), "pipe.mcap: a FIFO, not a bag storage file")


def test_a_bag_with_a_zero_quaternion_or_huge_values_is_refused(tmp_path, capsys, bag_log):
    pytest.importorskip("rosbags")
    zero = bag_log._replace(quat=bag_log.quat.copy())
    zero.quat[50] = 0.0
    _write_bag(str(tmp_path / "zero"), zero)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        refused(*identify([tmp_path / "zero"], tmp_path, capsys),
                "zero: imu: orientation is not a unit quaternion (message 51 by stamp: norm 0)")
    huge = bag_log._replace(qd_rad_s=bag_log.qd_rad_s.copy())
    huge.qd_rad_s[60:, 3] = 1e308
    _write_bag(str(tmp_path / "huge"), huge)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        refused(*identify([tmp_path / "huge"], tmp_path, capsys), "huge: qd_MF_knee_rad_s is ",
                "; rates take |x| <= 500 rad/s")


# ------------------------------------------------------------------------------------------------ fuzz


def _read(path):
    """The reader's answer to ``path``: a RobotLog, or a LogError's message (checked to be one short line)."""
    try:
        log = (log_lib.read_npz if str(path).endswith(".npz") else log_lib.read_csv)(str(path))
    except log_lib.LogError as error:
        message = str(error)
        assert "\n" not in message and "\r" not in message and 0 < len(message) < 300, message
        assert "pickle" not in message, message
        return message
    assert log.steps >= 2 and np.all(np.isfinite(log.q_rad)) and np.all(np.diff(log.time_s) > 0)
    assert log.torques_nm.shape == (log.steps, 13) and log.quat.shape == (log.steps, 4)
    return log


FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                        HealthCheck.too_slow])


@FUZZ
@given(data=st.binary(max_size=3000), suffix=st.sampled_from([".npz", ".csv"]))
def test_fuzz_arbitrary_bytes(tmp_path, data, suffix):
    path = tmp_path / f"fuzz{suffix}"
    path.write_bytes(data)
    _read(path)


@FUZZ
@given(cuts=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=6),
       truncate=st.one_of(st.none(), st.integers(0, 10**6)))
def test_fuzz_damaged_npz_files(tmp_path, cuts, truncate):
    """A valid NPZ with bytes overwritten and maybe cut short (zip headers, .npy headers, the data)."""
    data = bytearray(open(_npz(tmp_path / "base.npz", {k: v[:20] for k, v in _columns().items()}), "rb").read())
    for at, value in cuts:
        data[at % len(data)] = value
    if truncate is not None:
        data = data[:truncate % (len(data) + 1)]
    path = tmp_path / "damaged.npz"
    path.write_bytes(bytes(data))
    _read(path)


VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**20, 10**20),
                   st.sampled_from([0.0, 1e308, -1e308, 1e-320, 600.0, 3.5]))
JSON = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False),
                              st.text(max_size=10)),
                    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=8), inner,
                                                                                        max_size=3)), max_leaves=8)
FIELDS = st.sampled_from([*log_lib.METADATA_FIELDS, "terrain.scenario", "terrain.variant", "terrain.slope_deg",
                          "robot_record.sha256", "extra"])


@st.composite
def mutated_logs(draw):
    """(columns, metadata text) of a valid 20-row log with some columns and metadata fields changed."""
    cols = {k: v[:20].copy() for k, v in _columns(torso=draw(st.booleans())).items()}
    for column in draw(st.lists(st.sampled_from(sorted(cols)), max_size=3, unique=True)):
        how = draw(st.sampled_from(["value", "drop", "shorten", "dtype", "2d", "constant"]))
        if how == "value":
            cols[column] = cols[column].astype(np.float64)
            cols[column][draw(st.integers(0, 19))] = draw(VALUES)
        elif how == "drop":
            cols.pop(column)
        elif how == "shorten":
            cols[column] = cols[column][:draw(st.integers(0, 19))]
        elif how == "dtype":
            cols[column] = cols[column].astype(draw(st.sampled_from([np.int8, np.uint64, np.float16, np.bool_,
                                                                     np.complex128, "U3", np.float32])))
        elif how == "2d":
            cols[column] = np.stack([cols[column], cols[column]], 1)
        else:
            cols[column] = np.full(20, draw(VALUES), dtype=np.float64)
    if draw(st.integers(0, 4)) == 4:  # 1 in 5: an unknown column (not a name that np.savez takes itself)
        extra = draw(st.text(alphabet="abz_é ,\n#", min_size=1, max_size=12))
        if extra not in ("file", "allow_pickle", "metadata"):
            cols[extra] = np.zeros(20)
    meta = json.loads(json.dumps({**META, "terrain": {"scenario": "wheeled_slope", "variant": "all",
                                                      "slope_deg": 10.0}}))
    for field in draw(st.lists(FIELDS, max_size=2)):
        value = draw(JSON)
        head, _, tail = field.partition(".")
        if tail and isinstance(meta.get(head), dict):
            meta[head][tail] = value
        else:
            meta[head] = value
    text = json.dumps(meta, allow_nan=True)
    if draw(st.integers(0, 19)) == 19:  # 1 in 20
        text = draw(st.text(min_size=1, max_size=40))  # garbage metadata
    return cols, text


@FUZZ
@given(log=mutated_logs(), suffix=st.sampled_from([".npz", ".csv"]))
def test_fuzz_mutated_logs(tmp_path, log, suffix):
    cols, text = log
    path = tmp_path / f"mutated{suffix}"
    if suffix == ".npz":
        np.savez(str(path), metadata=np.array(text), **{k: v for k, v in cols.items() if "/" not in k and k})
    else:
        lines = [f"# tecvp-log/1 {text}", ",".join(cols)]
        width = max((v.shape[0] for v in cols.values() if v.ndim), default=0)
        for row in range(width):
            lines.append(",".join(str(v[row] if v.ndim == 1 and row < v.shape[0] else "") for v in cols.values()))
        with open(path, "w", encoding="utf-8", errors="surrogatepass") as handle:
            handle.write("\n".join(lines) + "\n")
    _read(path)
