"""Identification (issue 21): the log format and its refusals, ROS 2 bags, ``tecvp record`` and ``tecvp identify``
recovering a hidden robot, unidentifiable parameters, determinism, and a robust config's ``perturbations: {from:}``.

The logs are recorded once per module (1.5 s each of tripod, switching and the wheeled slope: shorter than the
demo's 10 s, sweeps/identify_demo/) from the issue's hidden robot."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from tecvp_jax import cli
from tecvp_jax.identify import log as log_lib

HIDDEN = {"payload_kg": 8.0, "friction": 0.6, "joint_damping_scale": 1.5, "motor_strength_scale": 0.9,
          "latency_steps": 2}
PERTURB = ",".join(f"{k}={v:g}" for k, v in HIDDEN.items()) + ",joint_angle_noise_rad=5e-5"
SCENARIOS = ("tripod", "switching", "wheeled_slope")


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """{scenario: path} of the hidden robot's logs, recorded with ``tecvp record``."""
    folder = tmp_path_factory.mktemp("logs")
    out = {}
    for i, name in enumerate(SCENARIOS):
        path = str(folder / f"{name}.npz")
        assert cli.main(["record", name, "--gains", "tuned", "--perturb", PERTURB, "--duration", "1.5",
                         "--seed", str(i + 1), "--out", path]) == 0
        out[name] = path
    return out


def run(argv, capsys):
    rc = cli.main(argv)
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


# ------------------------------------------------------------------------------------------ log format


def test_record_writes_a_checked_log_with_the_documented_columns(logs):
    log = log_lib.read_npz(logs["tripod"])
    assert log.steps == 1500 and log.has_torso
    assert set(log.columns()) == set(log_lib.COLUMNS)
    assert np.allclose(np.diff(log.time_s), 1e-3)
    assert log.metadata["schema"] == "tecvp-log/1" and log.metadata["gains_file"] == "tuned"
    assert log.metadata["gains"]["stance"]["K"]  # the gains in effect travel with the log
    assert np.allclose(np.linalg.norm(log.quat, axis=1), 1.0)
    # the torso stands about 0.55 m up (COM_HEIGHT_LEGGED, frame C 3 cm above the CoM) and the legs move
    assert 0.5 < log.pos_m[0, 2] < 0.65 and np.ptp(log.q_rad[:, 0]) > 0.1
    # the angle noise the controller read is in the log: the angle minus a smooth fit of it has ~5e-5 rad std
    q = log.q_rad[200:400, 0]
    t = np.arange(q.size)
    smooth = np.polyval(np.polyfit(t, q, 5), t)
    assert 3e-5 < np.std(q - smooth) < 8e-5


def test_npz_and_csv_round_trip_and_resampling(logs, tmp_path):
    log = log_lib.read_npz(logs["tripod"])
    log_lib.write_csv(str(tmp_path / "a.csv"), log)
    back = log_lib.read_csv(str(tmp_path / "a.csv"))
    for name, column in log.columns().items():
        assert np.array_equal(back.columns()[name], column), name
    # a log at 500 Hz is resampled onto the 1 ms control period: states interpolated, commands held
    cols = {k: v[::2] for k, v in log.columns().items()}
    half = log_lib.from_columns("half.npz", cols, log.metadata)
    assert np.allclose(np.diff(half.time_s), 1e-3)
    assert np.array_equal(half.torques_nm[1], log.torques_nm[0])  # held from the last command (t = 0)
    assert np.allclose(half.q_rad[1], 0.5 * (log.q_rad[0] + log.q_rad[2]))


def _bad(log, change):
    cols = dict(log.columns())
    change(cols)
    return cols


@pytest.mark.parametrize("case, expected", [
    ("missing", "missing columns: q_LF_hip_rad"),
    ("degrees", "look like degrees"),
    ("nan", "NaN"),
    ("time", "not strictly increasing"),
    ("short", "too short"),
])
def test_bad_logs_get_one_line_and_exit_2_with_nothing_written(logs, tmp_path, capsys, case, expected):
    log = log_lib.read_npz(logs["tripod"])
    cols = dict(log.columns())
    if case == "missing":
        cols.pop("q_LF_hip_rad")
    elif case == "degrees":
        cols = {k: (np.rad2deg(v) if k.startswith("q_") else v) for k, v in cols.items()}
    elif case == "nan":
        cols["qd_MF_knee_rad_s"] = cols["qd_MF_knee_rad_s"].copy()
        cols["qd_MF_knee_rad_s"][700] = np.nan
    elif case == "time":
        cols["time_s"] = cols["time_s"].copy()
        cols["time_s"][900] = cols["time_s"][899]
    elif case == "short":
        cols = {k: v[:120] for k, v in cols.items()}
    path = str(tmp_path / "bad.npz")
    np.savez(path, metadata=np.array(json.dumps(log.metadata)), **cols)
    out = str(tmp_path / "out")
    rc, _, err = run(["identify", path, "--params", "payload_kg", "--out", out, "--quiet"], capsys)
    assert rc == 2 and expected in err and err.count("\n") == 1, err
    assert not os.path.exists(out)


def test_a_log_too_short_for_the_parameters_asked_is_refused(logs, tmp_path, capsys):
    """0.45 s hold 4 fitted windows of 20 ms (one every 0.1 s) and a held-out one: enough for 1 parameter, not 6."""
    log = log_lib.read_npz(logs["tripod"])
    path = str(tmp_path / "short.npz")
    np.savez(path, metadata=np.array(json.dumps(log.metadata)), **{k: v[:450] for k, v in log.columns().items()})
    out = str(tmp_path / "out")
    rc, _, err = run(["identify", path, "--params", ",".join(HIDDEN) + ",joint_armature_scale", "--out", out], capsys)
    assert rc == 2 and "too short for 6 parameters: 4 fitted windows" in err and err.count("\n") == 1, err
    assert not os.path.exists(out)


# ------------------------------------------------------------------------------------------ ROS 2 bags


def _write_bag(path, log, storage, skip=()):
    """``log`` as a ROS 2 bag: joint states and commands at 1 kHz, the IMU at 500 Hz stamped 0.4 ms late, the
    pose at 250 Hz; header stamps from the log's time (start 100 s), receive times 2 ms later."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    header = T["std_msgs/msg/Header"]
    stamp_t = T["builtin_interfaces/msg/Time"]
    names = list(log_lib.JOINT_NAMES) + ["active_wheel"]

    def hdr(t):
        sec = int(np.floor(t))
        return header(stamp=stamp_t(sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id="base")

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {}
        for topic, msgtype in [("/joint_states", "sensor_msgs/msg/JointState"),
                               ("/joint_commands", "sensor_msgs/msg/JointState"), ("/imu", "sensor_msgs/msg/Imu"),
                               ("/pose", "geometry_msgs/msg/PoseStamped")]:
            if topic not in skip:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
        js_t, cmd_t = T["sensor_msgs/msg/JointState"], T["sensor_msgs/msg/JointState"]
        for k in range(log.steps):
            t = 100.0 + log.time_s[k]
            rx = int(round((t + 0.002) * 1e9))
            if "/joint_states" in conns:
                msg = js_t(header=hdr(t), name=names, position=np.r_[log.q_rad[k], 0.0],
                           velocity=np.r_[log.qd_rad_s[k], log.wheel_rate_rad_s[k]], effort=np.zeros(0))
                writer.write(conns["/joint_states"], rx, store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
            msg = cmd_t(header=hdr(t), name=names, position=np.zeros(0), velocity=np.zeros(0),
                        effort=log.torques_nm[k])
            writer.write(conns["/joint_commands"], rx, store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
            if k % 2 == 0 and "/imu" in conns:
                q = log.quat[k]
                imu = T["sensor_msgs/msg/Imu"](
                    header=hdr(t + 4e-4), orientation=T["geometry_msgs/msg/Quaternion"](x=q[1], y=q[2], z=q[3], w=q[0]),
                    orientation_covariance=np.zeros(9),
                    angular_velocity=T["geometry_msgs/msg/Vector3"](*log.gyro_rad_s[k]),
                    angular_velocity_covariance=np.zeros(9),
                    linear_acceleration=T["geometry_msgs/msg/Vector3"](0.0, 0.0, 9.81),
                    linear_acceleration_covariance=np.zeros(9))
                writer.write(conns["/imu"], rx, store.serialize_cdr(imu, "sensor_msgs/msg/Imu"))
            if k % 4 == 0 and "/pose" in conns:
                p = log.pos_m[k]
                pose = T["geometry_msgs/msg/PoseStamped"](header=hdr(t), pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](*p), orientation=T["geometry_msgs/msg/Quaternion"](0, 0, 0, 1)))
                writer.write(conns["/pose"], rx, store.serialize_cdr(pose, "geometry_msgs/msg/PoseStamped"))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_is_aligned_on_its_stamps_and_resampled(logs, tmp_path, storage):
    from tecvp_jax.identify import commands

    log = log_lib.read_npz(logs["tripod"])
    log = log._replace(**{f: getattr(log, f)[:600] for f in ("time_s", "torques_nm", "q_rad", "qd_rad_s",
                                                                "wheel_rate_rad_s", "quat", "gyro_rad_s", "pos_m",
                                                                "vel_m_s")})
    path = str(tmp_path / f"bag_{storage}")
    _write_bag(path, log, storage)
    back = commands.read_log(path, None)
    # the grid starts at the first command once every topic has begun (the IMU, 0.4 ms late): 1 ms in
    assert back.alignment["imu"]["first_stamp_offset_s"] == pytest.approx(-6e-4, abs=1e-6)
    assert back.alignment["joint_states"]["first_stamp_offset_s"] == pytest.approx(-1e-3, abs=1e-6)
    assert back.alignment["imu"]["median_period_s"] == pytest.approx(2e-3, rel=1e-6)
    assert back.alignment["pose"]["stamp_to_receive_median_s"] == pytest.approx(2e-3, abs=1e-6)
    shift = 1e-3
    rows = np.arange(back.steps - 5)
    expected_q = np.stack([np.interp(back.time_s[rows] + shift, log.time_s, log.q_rad[:, j]) for j in range(12)], 1)
    assert np.allclose(back.q_rad[rows], expected_q, atol=1e-12)
    held = np.floor((back.time_s[rows] + shift) / 1e-3 + 1e-9).astype(int)
    assert np.array_equal(back.torques_nm[rows], log.torques_nm[held])
    assert np.allclose(back.pos_m[rows], np.stack([np.interp(back.time_s[rows] + shift, log.time_s[::4],
                                                             log.pos_m[::4, j]) for j in range(3)], 1), atol=1e-12)
    assert np.allclose(back.q_rad[rows], log.q_rad[rows + 1], atol=1e-9)  # on the commands' clock: as logged
    assert back.has_torso and np.max(np.abs(back.vel_m_s[20:-20] - log.vel_m_s[21:back.steps - 19])) < 0.01


def test_a_bag_without_a_mapped_topic_is_refused(logs, tmp_path, capsys):
    log = log_lib.read_npz(logs["tripod"])
    log = log._replace(**{f: getattr(log, f)[:300] for f in ("time_s", "torques_nm", "q_rad", "qd_rad_s",
                                                                "wheel_rate_rad_s", "quat", "gyro_rad_s", "pos_m",
                                                                "vel_m_s")})
    path = str(tmp_path / "bag")
    _write_bag(path, log, "mcap", skip=("/imu",))
    out = str(tmp_path / "out")
    rc, _, err = run(["identify", path, "--params", "payload_kg", "--out", out], capsys)
    assert rc == 2 and "no topic /imu (mapped as imu)" in err and err.count("\n") == 1, err
    assert not os.path.exists(out)
    rc, _, err = run(["identify", path, "--params", "payload_kg", "--topics", "imu=/imu_data", "--out", out], capsys)
    assert rc == 2 and "no topic /imu_data" in err and not os.path.exists(out)


# ----------------------------------------------------------------------------------------------- identify


@pytest.fixture(scope="module")
def identified(logs, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("identified") / "fit")
    argv = ["identify", *logs.values(), "--params", ",".join(HIDDEN), "--max-latency-steps", "3",
            "--stride-s", "0.2", "--out", out, "--quiet"]
    assert cli.main(argv) == 0
    return out


@pytest.mark.slow
def test_identify_recovers_the_hidden_robot(identified):
    doc = json.load(open(os.path.join(identified, "identified.json")))
    assert doc["schema"] == "tecvp-identified/1"
    for key, truth in HIDDEN.items():
        entry = doc["parameters"][key]
        assert entry["identifiable"], key
        if key == "latency_steps":
            assert entry["value"] == truth and entry["low95"] <= truth <= entry["high95"]
            continue
        assert entry["low95"] <= truth <= entry["high95"], (key, entry)
        assert abs(entry["value"] - truth) <= 0.1 * abs(truth), (key, entry)
    r = doc["residual"]
    assert r["fitted"]["after"] < 0.1 * r["fitted"]["before"]
    assert r["held_out"]["after"] < 0.1 * r["held_out"]["before"]  # it generalises to windows it never saw
    assert {"fit.png", "latency_profile.png", "perturbations.yaml", "provenance.json"} <= set(os.listdir(identified))


@pytest.mark.slow
def test_a_robust_config_takes_the_identified_ranges(identified, tmp_path):
    from tecvp_jax.tuning import config as config_lib
    from tecvp_jax.tuning import experiment, replay

    doc = json.load(open(os.path.join(identified, "identified.json")))
    spec = replay.read_perturbations(os.path.join(identified, "perturbations.yaml"))
    ranges = dict(spec.ranges)
    for key in ("payload_kg", "friction", "joint_damping_scale", "motor_strength_scale"):
        entry = doc["parameters"][key]
        assert ranges[key].low == pytest.approx(entry["value"] - 2 * entry["half_width95"])
        assert ranges[key].low <= HIDDEN[key] <= ranges[key].high
    assert ranges["latency_steps"] == (1.0, 3.0)  # 2 +- 2 x half a step
    cfg_path = tmp_path / "robust.yaml"
    cfg_path.write_text("scenarios: [{name: tripod, periods: 1}]\ngain_space: {parameters: [{gain: K, low: 10, high: 100}]}\n"
                        f"perturbations: {{from: {os.path.join(identified, 'identified.json')}, widen: 1, samples: 4}}\n")
    exp, _ = experiment.load_config(str(cfg_path))
    one = dict(exp.perturbation_spec.ranges)
    entry = doc["parameters"]["payload_kg"]
    assert exp.perturbation_spec.samples == 4
    assert one["payload_kg"].high == pytest.approx(entry["value"] + entry["half_width95"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenarios: [{name: tripod}]\ngain_space: {parameters: [{gain: K, low: 10, high: 100}]}\n"
                   f"perturbations: {{from: {os.path.join(identified, 'provenance.json')}, widen: 2}}\n")
    with pytest.raises(config_lib.ConfigError, match="schema must be 'tecvp-identified/1'"):
        experiment.load_config(str(bad))


def test_an_unidentifiable_parameter_is_marked_and_the_others_fitted(logs, tmp_path, capsys):
    """The payload's offset moves no mass when the payload itself is not fitted (the model's is 0 kg): J^T J
    is singular along it. It is marked, without an interval, in one warning line; the strength is fitted."""
    out = str(tmp_path / "fit")
    argv = ["identify", logs["tripod"], "--params", "payload_offset_xy_m,motor_strength_scale", "--max-latency-steps",
            "2", "--stride-s", "0.3", "--max-iters", "10", "--out", out, "--quiet"]
    rc, stdout, _ = run(argv, capsys)
    assert rc == 0
    doc = json.load(open(os.path.join(out, "identified.json")))
    for key in ("payload_offset_x_m", "payload_offset_y_m"):
        assert doc["parameters"][key]["identifiable"] is False and "low95" not in doc["parameters"][key]
        assert sum(line.startswith(f"tecvp: warning: {key}: not identifiable") for line in stdout.splitlines()) == 1
    assert doc["parameters"]["motor_strength_scale"]["identifiable"]
    section = open(os.path.join(out, "perturbations.yaml")).read().split("\nperturbations:\n")[1]
    assert "payload_offset" not in section and "motor_strength_scale" in section
    # the same logs and options write the same identified.json, byte for byte
    again = str(tmp_path / "again")
    assert run([*argv[:-3], "--out", again, "--quiet"], capsys)[0] == 0
    assert open(os.path.join(out, "identified.json"), "rb").read() == open(os.path.join(again, "identified.json"),
                                                                           "rb").read()
    # nothing identifiable: exit 2, nothing written
    none_out = str(tmp_path / "none")
    rc, _, err = run(["identify", logs["tripod"], "--params", "payload_offset_xy_m", "--stride-s", "0.3",
                      "--out", none_out], capsys)
    assert rc == 2 and "none of the asked parameters can be identified" in err and not os.path.exists(none_out)


# fragile: with mujoco 4.2.0 and the step before issue 29's packed carry the fit stayed at its start (1.0), on a log
# that differed from 4.0.1's by 1e-15 (docs/files.md); so a newer release may move it, and the newest-versions job
# of .ci/run leaves it out
@pytest.mark.locked
def test_identify_without_torso_columns_fits_each_windows_velocity(tmp_path, capsys):
    """A robot without motion capture: each window's initial torso velocity is fitted with the rest."""
    path = str(tmp_path / "no_torso.npz")
    assert cli.main(["record", "tripod", "--perturb", "motor_strength_scale=0.9", "--duration", "0.8",
                     "--no-torso", "--out", path]) == 0
    log = log_lib.read_npz(path)
    assert not log.has_torso
    out = str(tmp_path / "fit")
    rc, _, err = run(["identify", path, "--params", "motor_strength_scale", "--max-latency-steps", "0",
                      "--stride-s", "0.2", "--out", out, "--quiet"], capsys)
    assert rc == 0, err
    entry = json.load(open(os.path.join(out, "identified.json")))["parameters"]["motor_strength_scale"]
    assert entry["low95"] <= 0.9 <= entry["high95"] and abs(entry["value"] - 0.9) < 0.01
    residual = json.load(open(os.path.join(out, "identified.json")))["residual"]
    assert residual["held_out"]["after"] < 0.1 * residual["held_out"]["before"]


def test_per_leg_link_lengths_change_only_their_leg_and_export_as_the_envelope():
    import mujoco

    from tecvp_jax.identify import keys, windows
    from tecvp_jax.model import robot
    from tecvp_jax.tuning import config as config_lib

    names, latency = keys.fit_keys(["link_length_error_m", "latency_steps"], per_leg=True)
    assert latency and names == [f"thigh_length_error_m.{leg}" for leg in robot.LEG_NAMES] + [
        f"shank_length_error_m.{leg}" for leg in robot.LEG_NAMES]
    log = log_lib.RobotLog("x.npz", *([None] * 9), metadata={"terrain": {"scenario": None}})
    env = windows.environment(log)
    model = windows.build_model(env, {"thigh_length_error_m.LF": 0.004, "shank_length_error_m.RR": -0.002})
    shank = {leg: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_shank") for leg in robot.LEG_NAMES}
    foot = {leg: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot") for leg in robot.LEG_NAMES}
    for leg in robot.LEG_NAMES:
        thigh = -model.body_pos[shank[leg], 2]
        shank_length = -model.geom_pos[foot[leg], 2]
        assert thigh == pytest.approx(robot.paper_robot().lengths_m[1] + (0.004 if leg == "LF" else 0.0), abs=1e-12), leg
        assert shank_length == pytest.approx(robot.paper_robot().lengths_m[2] + (-0.002 if leg == "RR" else 0.0), abs=1e-12), leg
    doc = {"parameters": {"thigh_length_error_m.LF": {"identifiable": True, "value": 0.004, "half_width95": 0.001},
                          "thigh_length_error_m.RF": {"identifiable": True, "value": -0.001, "half_width95": 0.0005},
                          "latency_steps": {"identifiable": True, "value": 2, "low95": 2, "high95": 3}}}
    ranges, _ = config_lib.ranges_from_identified(doc, 2.0)
    assert ranges["thigh_length_error_m"] == pytest.approx((-0.002, 0.006))
    assert ranges["latency_steps"] == (1, 3)  # 2 +- 2 x max(half-width 0.5, half a step): it holds [2, 3]
