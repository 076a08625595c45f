"""Hostile inputs get one short line and exit status 2, with a bounded cost: configs, robot files, gains files,
identified.json and summary.json named by a config, --perturbations files and tune checkpoints that are device
files, FIFOs, huge, deeply nested, duplicated, binary, out of float32's range or asking for unbounded work. A
hypothesis fuzz test over the robot-file reader closes it. No MJX compilation here."""

from __future__ import annotations

import contextlib
import copy
import io
import json
import os
import re
import time
import zipfile

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tecvp_jax import cli
from tecvp_jax.control import gains
from tecvp_jax.model import robot_file
from tecvp_jax.store import checkpoint, gains_io
from tecvp_jax.tuning import config, experiment, tune_checkpoint

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAPER = os.path.join(ROOT, "tecvp_jax", "model", "robots", "paper_hexapod.yaml")
PAPER_TEXT = open(PAPER, encoding="utf-8").read()
IDENTIFIED = os.path.join(ROOT, "sweeps", "identify_demo", "identified", "identified.json")
TINY_TUNE = os.path.join(ROOT, "tests", "data", "tiny_tune.yaml")
GOOD_GAINS = {**gains_io.gains_to_dict(gains.tuned_gains()), "schema": "tecvp-gains/1"}
SHORT = 300  # the longest refusal accepted, the file's path left out [characters]


def _run(argv):
    """(exit status, stderr) of ``tecvp argv``."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(argv)
    return code, err.getvalue()


def _short_line(message: str, *paths) -> str:
    """``message``, checked to be one line of at most SHORT characters once ``paths`` are left out."""
    text = str(message)
    for path in paths:
        text = text.replace(str(path), "FILE")
    assert "\n" not in text.strip() and "Traceback" not in text, text
    assert len(text) <= SHORT, (len(text), text[:400])
    return text


def _refused(argv, expected, *paths):
    code, err = _run(argv)
    assert code == cli.EXIT_BAD_INPUT, err[-2000:]
    line = _short_line(err.strip(), *paths)
    assert line.startswith("tecvp: error: ") and expected in err, (expected, err)
    return line


def _paper_with(old: str, new: str) -> str:
    assert old in PAPER_TEXT, old
    return PAPER_TEXT.replace(old, new, 1)


# ---------------------------------------------------------------- 1. device files, FIFOs, size caps

@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom", "fifo"])
def test_device_files_and_fifos_are_refused_unread(tmp_path, device):
    """/dev/zero reports a size of 0: a size cap alone would read it without end (a FIFO would block). Every
    reader refuses it as not a regular file before opening it."""
    if device == "fifo":
        device = str(tmp_path / "fifo")
        os.mkfifo(device)
    elif not os.path.exists(device):
        pytest.skip(f"{device} is absent here")
    readers = [(robot_file.load_robot, robot_file.RobotError), (config.read_config_file, config.ConfigError),
               (gains_io.read_document, gains_io.GainsFileError), (checkpoint.load, checkpoint.CheckpointError),
               (config.read_identified, config.ConfigError)]
    for read, error in readers:
        with pytest.raises(error, match="not a regular file|a character device|a FIFO") as caught:
            read(device)
        _short_line(caught.value, device)
    _refused(["robot", device], "not a robot file", device)
    _refused(["sweep", device, "--out", str(tmp_path / "never")], "not a config", device)
    assert not (tmp_path / "never").exists()


def test_a_config_has_a_size_cap(tmp_path):
    """A config of comments only but 2.5 MB is refused by its size, before YAML reads it."""
    big = tmp_path / "big.yaml"
    big.write_text("# padding\n" * 250_000)
    start = time.perf_counter()
    with pytest.raises(config.ConfigError, match=r"bytes; a config may have at most 1048576$"):
        experiment.load_config(str(big))
    assert time.perf_counter() - start < 2.0
    assert config.MAX_CONFIG_BYTES == 1 << 20


# ---------------------------------------------------------------- 2. duplicate keys, tags, aliases

def test_a_duplicate_key_is_refused_at_any_depth(tmp_path):
    """safe_load keeps the last of two keys (a torso of 40 then 4 kg ran as a 21.8 kg robot): refused, naming
    the key and both lines, in robot files and configs, at the top and deep inside."""
    robot = tmp_path / "robot.yaml"
    robot.write_text(_paper_with("  mass_kg: 40.0\n", "  mass_kg: 40.0\n  mass_kg: 4.0\n"))
    with pytest.raises(robot_file.RobotError, match=r"line \d+: torso\.mass_kg: duplicate key \(first at line \d+\)"):
        robot_file.load_robot(str(robot))
    top = tmp_path / "top.yaml"
    top.write_text(_paper_with("name: paper_hexapod\n", "name: paper_hexapod\nname: other\n"))
    with pytest.raises(robot_file.RobotError, match=r"name: duplicate key"):
        robot_file.load_robot(str(top))
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("batch_size: 8\nperturbations: {samples: 2, push: {force_n: 1, force_n: 9}}\nbatch_size: 4\n")
    with pytest.raises(config.ConfigError, match=r"line 3: batch_size: duplicate key \(first at line 1\)"):
        experiment.load_config(str(cfg))
    cfg.write_text("scenarios:\n  - {name: tripod, periods: 1, periods: 2}\n")
    with pytest.raises(config.ConfigError, match=r"line 2: scenarios\[0\]\.periods: duplicate key"):
        experiment.load_config(str(cfg))
    _refused(["robot", str(robot)], "torso.mass_kg: duplicate key", robot)


def test_python_tags_and_aliases_stay_refused(tmp_path):
    """SafeLoader's refusal of Python tags is kept; an alias (the billion-laughs bomb: each level nine times the
    last, shared when parsed, expanded by anything that walks or prints it) is refused where it is written."""
    tag = tmp_path / "tag.yaml"
    tag.write_text("name: !!python/object/apply:os.system ['touch pwned']\n")
    with pytest.raises(config.ConfigError, match="not valid YAML at line 1"):
        experiment.load_config(str(tag))
    assert not os.path.exists("pwned")
    levels = ["  joint_damping_scale: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i, key in enumerate(["friction", "payload_kg", "motor_strength_scale", "joint_armature_scale",
                             "payload_offset_m", "link_length_error_m", "latency_steps"]):
        levels.append(f"  {key}: &{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 9) + "]")
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("perturbations:\n  samples: 2\n" + "\n".join(levels) + "\n")
    start = time.perf_counter()
    line = _refused(["sweep", str(bomb), "--out", str(tmp_path / "never")],
                    "line 4: perturbations.friction[0]: an alias (*a) is not accepted", bomb)
    assert time.perf_counter() - start < 5.0, line
    robot = tmp_path / "robot.yaml"
    robot.write_text(_paper_with("  thigh_m: 0.31\n", "  thigh_m: &l 0.31\n").replace("  shank_m: 0.29\n",
                                                                                     "  shank_m: *l\n"))
    with pytest.raises(robot_file.RobotError, match=r"legs\.shank_m: an alias \(\*l\) is not accepted"):
        robot_file.load_robot(str(robot))


def test_deep_yaml_is_one_line(tmp_path):
    """PyYAML composes nested lists by recursion: 100000 brackets would raise RecursionError."""
    deep = tmp_path / "deep.yaml"
    deep.write_text("slopes_deg: " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(config.ConfigError, match="nested deeper than 32 levels"):
        experiment.load_config(str(deep))


# ---------------------------------------------------------------- 3. long lists, short refusals

def test_long_lists_are_refused_early_and_summarised(tmp_path):
    """5000 slopes: refused by the schema's bound in a short line that summarises the list; 20000 (in one line
    of the file): refused while the YAML is read, before the rest is parsed; both in well under a second or two."""
    mid = tmp_path / "mid.yaml"
    mid.write_text("scenarios: [{name: wheeled_slope}]\nslopes_deg: [" + ", ".join(f"{i / 200:g}" for i in range(5000))
                   + "]\n")
    start = time.perf_counter()
    with pytest.raises(config.ConfigError) as caught:
        experiment.load_config(str(mid))
    message = _short_line(caught.value)
    assert message.startswith("slopes_deg: must be a list of at most 1000 numbers, got [0, 0.005, 0.01,")
    assert message.endswith("... (5000 in all)]"), message
    huge = tmp_path / "huge.yaml"
    huge.write_text("slopes_deg: [" + ", ".join(["1.5"] * 20_000) + "]\n")
    with pytest.raises(config.ConfigError, match=r"line 1: slopes_deg: more than 10000 entries in one list"):
        experiment.load_config(str(huge))
    assert time.perf_counter() - start < 6.0
    twice = tmp_path / "twice.yaml"
    twice.write_text("scenarios: [{name: wheeled_slope}]\nslopes_deg: [" + ", ".join(["1.5"] * 900) + "]\n")
    with pytest.raises(config.ConfigError, match=r"^slopes_deg: lists a slope twice: 1\.5, .*\(900 in all\)$"):
        experiment.load_config(str(twice))


def test_refusals_cut_long_values_short():
    """A value of a megabyte (a key, a string, a list of lists) is named in a short line."""
    cases = [{"name": "x" * 1_000_000}, {"x" * 1_000_000: 1}, {"batch_size": [[1] * 1000] * 1000},
             {"reference": "y" * 100_000}, {"scenarios": [{"name": "z" * 100_000}]},
             {"gain_space": {"parameters": [{"gain": "K", "low": 1, "high": 2, "elements": [10**500]}]}}]
    for raw in cases:
        with pytest.raises(config.ConfigError) as caught:
            experiment.validate(raw, "x")
        _short_line(caught.value)


# ---------------------------------------------------------------- 4. numbers in refusals, physical bounds

def test_numbers_are_short_in_refusals_and_robot_bounds_are_physical():
    """A 1e300 kg torso was accepted by its key and refused with a 300-digit torque; a 1e-300 m foot was
    accepted. Every length, mass and radius has a physical range (lengths 1 mm to 10 m, masses 1 g to 10 t)."""
    raw = yaml.safe_load(PAPER_TEXT)
    cases = [(("torso", "mass_kg"), 1e300, "robot.torso.mass_kg: must be >= 0.001 and <= 10000, got 1e+300"),
             (("torso", "mass_kg"), 10**400, "robot.torso.mass_kg: must be a number, got 1.00000e+400"),
             (("legs", "foot_radius_m"), 1e-300, "robot.legs.foot_radius_m: must be >= 0.001 and <= 10, got 1e-300"),
             (("legs", "thigh_m"), 1e-4, "robot.legs.thigh_m: must be >= 0.001 and <= 10, got 0.0001"),
             (("legs", "knee_wheel_mass_kg"), 1e-6, "robot.legs.knee_wheel_mass_kg: must be >= 0.001"),
             (("motors", "hip_torque_nm"), 1e300, "robot.motors.hip_torque_nm: must be > 0 and <= 100000"),
             (("joints", "leg_damping_nm_s_per_rad"), 1e39, "robot.joints.leg_damping_nm_s_per_rad: must be >= 0"),
             (("posture", "stance_foot_offset_m"), 1e300, "robot.posture.stance_foot_offset_m: must be >= 0 and <= 10"),
             (("legs", "knee_wheels"), ["LF"] * 1000, "robot.legs.knee_wheels: lists a leg twice: LF, LF,")]
    for (section, key), value, expected in cases:
        doc = copy.deepcopy(raw)
        doc[section][key] = value
        with pytest.raises(robot_file.RobotError) as caught:
            robot_file.validate_robot(doc)
        assert _short_line(caught.value).startswith(expected), str(caught.value)
    doc = copy.deepcopy(raw)
    doc["legs"]["thigh_inertia_kg_m2"] = [1e300, 1.0, 1.0]
    with pytest.raises(robot_file.RobotError, match=r"thigh_inertia_kg_m2\[0\]: must be >= 1e-09 and <= 1e\+06"):
        robot_file.validate_robot(doc)
    bounds = (robot_file.MIN_LENGTH_M, robot_file.MAX_LENGTH_M, robot_file.MIN_MASS_KG, robot_file.MAX_MASS_KG)
    assert bounds == (1e-3, 10.0, 1e-3, 1e4)


# ---------------------------------------------------------------- 5. deep and malformed JSON

def _write_json(path, doc):
    path.write_text(json.dumps(doc))
    return str(path)


def test_deeply_nested_json_is_one_line_everywhere(tmp_path):
    """json.load raises RecursionError on 100000 brackets: gains files, identified.json, a compare_sweep
    summary.json and a --perturbations JSON are refused in one line instead."""
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(gains_io.GainsFileError, match="deep.json: nested deeper than 32 levels"):
        gains_io.load_gains(str(deep), "tecvp")
    with pytest.raises(config.ConfigError, match="perturbations.from: .*deep.json: nested deeper than"):
        config.read_identified(str(deep))
    with pytest.raises(config.Refusal, match="deep.json: nested deeper than"):
        experiment.sweep_summary(str(deep), str(tmp_path))
    _refused(["simulate", "tripod", "--gains", str(deep), "--out", str(tmp_path / "never")],
             "nested deeper than 32 levels", deep)
    _refused(["simulate", "tripod", "--perturbations", str(deep), "--draw", "0", "--out", str(tmp_path / "never")],
             "--perturbations: ", deep)
    dup = _write_json(tmp_path / "dup.json", {})
    open(dup, "w").write('{"schema": "tecvp-gains/1", "schema": "tecvp-gains/1"}')
    with pytest.raises(gains_io.GainsFileError, match="duplicate key 'schema'"):
        gains_io.load_gains(dup, "tecvp")
    assert not (tmp_path / "never").exists()


# ---------------------------------------------------------------- 6. identified.json of the wrong types

def test_a_malformed_identified_json_is_one_line_naming_the_key(tmp_path):
    """A string where a number belongs, a parameter that is not a mapping, an unknown key, a binary file:
    one ConfigError line naming the file and the key (each was a traceback)."""
    good = json.load(open(IDENTIFIED, encoding="utf-8"))
    cases = [(("payload_kg", "value"), "heavy", r"parameters\.payload_kg\.value: must be a number .*got 'heavy'"),
             (("payload_kg", "half_width95"), [1], r"parameters\.payload_kg\.half_width95: must be a number"),
             (("latency_steps", "low95"), None, r"parameters\.latency_steps\.low95: must be a number"),
             (("friction", "identifiable"), "yes", r"parameters\.friction\.identifiable: must be true or false"),
             (("friction",), 3, r"parameters\.friction: must be a mapping"),
             (("bogus",), {"identifiable": True, "value": 1, "half_width95": 1}, r"parameters\.bogus: unknown key")]
    for where, value, expected in cases:
        doc = copy.deepcopy(good)
        node = doc["parameters"]
        for key in where[:-1]:
            node = node[key]
        node[where[-1]] = value
        path = _write_json(tmp_path / "identified.json", doc)
        cfg = tmp_path / "c.yaml"
        cfg.write_text("perturbations: {from: identified.json, widen: 2}\n")
        pattern = r"^perturbations\.from: .*identified\.json: " + expected
        with pytest.raises(config.ConfigError, match=pattern) as caught:
            experiment.load_config(str(cfg))
        _short_line(caught.value, path)
    (tmp_path / "identified.json").write_bytes(bytes(range(256)) * 4)
    _refused(["sweep", str(tmp_path / "c.yaml"), "--out", str(tmp_path / "never")],
             "identified.json: not UTF-8 text (a binary file?)", tmp_path)
    doc = copy.deepcopy(good)
    doc["parameters"] = ["payload_kg"]
    _write_json(tmp_path / "identified.json", doc)
    with pytest.raises(config.ConfigError, match=r"identified\.json: parameters: must be a mapping"):
        experiment.load_config(str(tmp_path / "c.yaml"))


# ---------------------------------------------------------------- 7. float32 overflow

def test_values_past_float32_are_refused_where_they_enter_the_simulation(tmp_path):
    """1e308 is finite in float64 and inf in float32 (the JAX program's): a gains file, a config's gain bounds,
    weights and start factor, naming the field."""
    doc = copy.deepcopy(GOOD_GAINS)
    doc["stance"]["K"][0] = 1e308
    path = _write_json(tmp_path / "big.json", doc)
    with pytest.raises(gains_io.GainsFileError, match=r"stance\.K\[0\] must be at most 3\.40282e\+38 .*got 1e\+308"):
        gains_io.load_gains(path, "tecvp")
    _refused(["simulate", "tripod", "--gains", path, "--out", str(tmp_path / "never")], "stance.K[0] must be at most",
             path)
    doc["stance"]["K"][0] = 3.0e38  # finite in float32: accepted
    gains_io.load_gains(_write_json(tmp_path / "edge.json", doc), "tecvp")
    cases = [({"gain_space": {"parameters": [{"gain": "K", "low": 1, "high": 1e308}]}},
              r"^gain_space\.parameters\[0\]\.high: must be at most 3\.40282e\+38 in magnitude .*got 1e\+308$"),
             ({"objective": {"weights": {"x_rmse_m": 1e39}}}, r"^objective\.weights\.x_rmse_m: must be at most"),
             ({"gain_space": {"parameters": [{"gain": "K", "low": 1, "high": 2}]},
               "tune": {"start": {"gain_set": "table3", "factor": 1e38}}},
              r"^tune\.start\.factor: x1e\+38 takes the start gains to .*past float32's 3\.40282e\+38")]
    for raw, expected in cases:
        with pytest.raises(config.ConfigError, match=expected):
            experiment.validate(raw, "x", need_tune="tune" in raw)


# ---------------------------------------------------------------- 8. the cost of a request

def test_simulate_bounds_the_horizon_before_any_work(tmp_path):
    """--duration-s 1e-9 (zero steps) was a traceback and --periods 1000000000 ran without end: both one line,
    naming the limit (at least one control step, at most 600 s of simulated time per rollout)."""
    out = str(tmp_path / "never")
    _refused(["simulate", "tripod", "--duration-s", "1e-9", "--backend", "mujoco", "--out", out],
             "--duration-s: must be at least one control step (0.001 s) and at most 4.5 s, got 1e-09")
    start = time.perf_counter()
    _refused(["simulate", "tripod", "--periods", "1000000000", "--out", out],
             "--periods: must be at most 299 (at most 600 s of simulated time per rollout), got 1000000000")
    assert time.perf_counter() - start < 5.0
    assert not os.path.exists(out)


def test_a_config_bounds_each_horizon_and_the_whole_run():
    """A scenario entry: at least one control step, at most MAX_HORIZON_S of plan (its periods); the run: at
    most MAX_RUN_ROLLOUTS rollouts and MAX_RUN_STEPS steps."""
    from tecvp_jax.sim import scenarios

    assert scenarios.MAX_HORIZON_S == 600.0 and scenarios.max_periods() == 299
    cases = [({"scenarios": [{"name": "tripod", "duration_s": 1e-9}]},
              r"^scenarios\[0\]\.duration_s: must be at least one control step \(0\.001 s\) and at most 2\.5 s"),
             ({"scenarios": [{"name": "tripod", "periods": 300}]},
              r"^scenarios\[0\]\.periods: must be >= 1 and <= 299"),
             ({"scenarios": [{"name": "wheeled_slope"}], "slopes_deg": {"start": 0, "stop": 30, "count": 1000},
               "sampler": {"type": "sobol", "count": 1_000_000},
               "gain_space": {"parameters": [{"gain": "K", "low": 1, "high": 100}]}},
              r"^the config: asks for 1000001000 rollouts, 3\.3\d*e\+12 simulated control steps in all; a run may "
              r"have at most 10000000 rollouts and 1e\+11 steps"),
             ({"scenarios": [{"name": "tripod", "periods": 299}], "perturbations": {"samples": 10_000},
               "gain_space": {"parameters": [{"gain": "K", "low": 1, "high": 100}]},
               "tune": {"iterations": 1000, "es": {"population": 64}}}, r"^the config: asks for ")]
    for raw, expected in cases:
        with pytest.raises(config.ConfigError, match=expected) as caught:
            experiment.validate(raw, "x", need_tune="tune" in raw)
        _short_line(caught.value)
    rollouts, steps = experiment.run_cost(experiment.validate({"scenarios": [{"name": "tripod", "duration_s": 0.3}]}, "x").config)
    assert (rollouts, steps) == (2, 600)  # the base gain set and the reference, 300 steps each


# ---------------------------------------------------------------- 9. tune checkpoints

def _npz(path, **arrays):
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)
    return str(path)


def test_a_malformed_checkpoint_is_one_line(tmp_path, monkeypatch):
    """Not a zip, metadata that is not JSON, repeats a key, is nested 100000 deep or is not an object, a
    member that unpacks past the cap (a zip bomb), a FIFO: each one CheckpointError line."""
    (tmp_path / "text.npz").write_text("hello")
    cases = [(str(tmp_path / "text.npz"), "is not a readable checkpoint (BadZipFile"),
             (_npz(tmp_path / "bad.npz", **{"meta.json": np.array("{not json")}), "its meta.json: not valid JSON (line 1"),
             (_npz(tmp_path / "dup.npz", **{"meta.json": np.array('{"a": 1, "a": 2}')}), "its meta.json: duplicate key 'a'"),
             (_npz(tmp_path / "deep.npz", **{"meta.json": np.array("[" * 100_000 + "]" * 100_000)}),
              "its meta.json: nested deeper than 32 levels"),
             (_npz(tmp_path / "list.npz", **{"meta.json": np.array("[1]")}), "must be a JSON object, got list")]
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("x.npy", b"\0" * (4 << 20))
    monkeypatch.setattr(checkpoint, "MAX_CHECKPOINT_BYTES", 1 << 20)
    cases.append((str(bomb), "its arrays unpack to 4194304 bytes; a checkpoint may hold at most 1048576"))
    for path, expected in cases:
        with pytest.raises(checkpoint.CheckpointError) as caught:
            checkpoint.load(path)
        assert expected in _short_line(caught.value, path), str(caught.value)
    meta = {"history": [float("nan"), float("inf")]}  # the tuner's history records non-finite objectives
    checkpoint.save(str(tmp_path / "ok.npz"), meta, {"x": np.arange(3.0)})
    loaded, arrays = checkpoint.load(str(tmp_path / "ok.npz"))
    assert np.isnan(loaded["history"][0]) and loaded["history"][1] == float("inf") and arrays["x"].tolist() == [0, 1, 2]


def test_tune_resume_refuses_a_checkpoint_that_is_a_fifo_or_garbage(tmp_path):
    """What `tecvp tune --resume` reads (tune_checkpoint.load_checkpoint): a FIFO (np.load would block on it) or a
    garbage file in place of checkpoint.npz is one ResumeError line."""

    for name, make in (("fifo", os.mkfifo), ("garbage", lambda p: open(p, "wb").write(b"PK\x03\x04" + b"\0" * 64))):
        folder = tmp_path / name
        folder.mkdir()
        make(str(folder / tune_checkpoint.CHECKPOINT))
        with pytest.raises(tune_checkpoint.ResumeError, match=r"^--resume: ") as caught:
            tune_checkpoint.load_checkpoint(str(folder), "0" * 64)
        _short_line(caught.value, folder)


# ---------------------------------------------------------------- the robot-file reader, fuzzed

def _paths(node, prefix=()):
    """Every key path (and list index) of the parsed paper robot."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for key, value in items:
        out.append((*prefix, key))
        out += _paths(value, (*prefix, key))
    return out


PAPER_RAW = yaml.safe_load(PAPER_TEXT)
PATHS = _paths(PAPER_RAW)
EXTREMES = [1e300, -1e300, 1e-300, -1e-300, 10**400, -(10**400), 3.5e38, 1e39, 0, -1, 0.0, 1e5, 1e-9]
VALUES = st.one_of(st.sampled_from(EXTREMES), st.floats(allow_nan=True, allow_infinity=True), st.integers(),
                   st.text(max_size=12), st.none(), st.booleans(),
                   st.lists(st.one_of(st.floats(allow_nan=True), st.sampled_from(EXTREMES), st.text(max_size=3)),
                            max_size=5),
                   st.dictionaries(st.text(max_size=4), st.integers(-3, 3), max_size=3))
TAGS = ["!!python/object/apply:os.system", "!!python/name:os.system", "!!binary", "!!set", "!!timestamp",
        "!!float", "!!int", "!!str", "!!omap", "!custom", "!!map", "!!seq"]
EDITS = st.one_of(st.tuples(st.just("set"), st.sampled_from(PATHS), VALUES),
                  st.tuples(st.just("delete"), st.sampled_from(PATHS), st.none()),
                  st.tuples(st.just("duplicate"), st.integers(0, 200), st.none()),
                  st.tuples(st.just("tag"), st.integers(0, 200), st.sampled_from(TAGS)),
                  st.tuples(st.just("alias"), st.integers(0, 200), st.integers(0, 200)))


def _mutated(edits) -> str:
    doc = copy.deepcopy(PAPER_RAW)
    for kind, where, value in edits:
        if kind not in ("set", "delete"):
            continue
        node = doc
        try:
            for key in where[:-1]:
                node = node[key]
            if kind == "delete":
                del node[where[-1]]
            else:
                node[where[-1]] = value
        except (KeyError, IndexError, TypeError):  # an earlier edit replaced or removed a parent
            continue
    lines = yaml.safe_dump(doc, sort_keys=False, width=1000).splitlines()
    keyed = [i for i, line in enumerate(lines) if re.match(r"^\s*[A-Za-z_]\w*:", line)]
    for kind, where, value in edits:
        if not keyed or kind in ("set", "delete"):
            continue
        i = keyed[where % len(keyed)]
        if kind == "duplicate" and ": " in lines[i]:
            lines.insert(i + 1, lines[i])
        elif kind == "tag" and ": " in lines[i]:
            key, _, rest = lines[i].partition(": ")
            lines[i] = f"{key}: {value} {rest}"
        elif kind == "alias" and ": " in lines[i]:
            j = keyed[value % len(keyed)]
            key, _, rest = lines[i].partition(": ")
            lines[i] = f"{key}: &x {rest}"
            lines[j] = lines[j].partition(": ")[0] + ": *x" if ": " in lines[j] else lines[j]
        keyed = [k for k, line in enumerate(lines) if re.match(r"^\s*[A-Za-z_]\w*:", line)]
    return "\n".join(lines) + "\n"


def _load_or_refuse(path):
    """load_robot succeeds or raises RobotError in one short line; no other exception escapes."""
    try:
        robot_file.load_robot(path)
    except robot_file.RobotError as error:
        _short_line(error, path)


@pytest.fixture(scope="module")
def fuzz_file(tmp_path_factory):
    return str(tmp_path_factory.mktemp("fuzz") / "robot.yaml")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(EDITS, min_size=1, max_size=3))
def test_a_mutated_paper_robot_loads_or_is_refused_in_one_short_line(fuzz_file, edits):
    with open(fuzz_file, "w", encoding="utf-8") as handle:
        handle.write(_mutated(edits))
    _load_or_refuse(fuzz_file)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(st.binary(max_size=300), st.text(max_size=300).map(lambda t: t.encode("utf-8", "surrogatepass")),
                 st.sampled_from([b"[" * 5000, b"{a: " * 5000, b"- " * 5000, b"a: &x [1]\nb: *x\n", b"\xef\xbb\xbf",
                                  PAPER_TEXT.encode()[:500], PAPER_TEXT.encode()[::-1]])))
def test_arbitrary_bytes_are_a_robot_or_one_short_line(fuzz_file, data):
    with open(fuzz_file, "wb") as handle:
        handle.write(data)
    _load_or_refuse(fuzz_file)


def test_the_shipped_robots_still_load():
    """The paper and compact robot files load through the strict reader to the numbers of a plain safe_load."""
    for path in (PAPER, os.path.join(ROOT, "configs", "robots", "compact_hexapod.yaml")):
        assert robot_file.load_robot(path).to_dict() == yaml.safe_load(open(path, encoding="utf-8"))
