"""The robot file (issue 20, items 1, 2, 5 and 9): the paper's robot file compiles with MjSpec to hexapod.xml's
model field by field and hexapod.xml is the MJCF writer's output of it, bad robot files are refused in one line naming the key, a scaled robot's kinematics
agree with MuJoCo's sites, and `tecvp robot` prints the designer's checks. No MJX compilation here."""

from __future__ import annotations

import contextlib
import copy
import io
import json
import os

import mujoco
import numpy as np
import pytest
import yaml

from tecvp_jax import cli
from tecvp_jax.control import gains, planners, stability
from tecvp_jax.model import build, checks, kinematics, robot, robot_file

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAPER = os.path.join(ROOT, "configs", "robots", "paper_hexapod.yaml")
SCHEMA_FILE = os.path.join(ROOT, "configs", robot_file.SCHEMA_ID)
HEIGHTFIELD = dict(shape=(12, 30), half_size_m=(2.0, 0.8), centre_x_m=0.6, max_height_m=0.04)
PAPER_REL, HEXAPOD_XML_REL = "configs/robots/paper_hexapod.yaml", "tecvp_jax/model/mjcf/hexapod.xml"


def paper_raw() -> dict:
    return yaml.safe_load(open(PAPER, encoding="utf-8"))


@pytest.fixture(scope="module")
def paper():
    return robot_file.load_robot(PAPER)


def _first_difference(a, b) -> str:
    diffs = build.model_differences(a, b)
    return diffs[0] if diffs else ""


@pytest.mark.parametrize("heightfield", [None, HEIGHTFIELD], ids=["plain", "heightfield"])
def test_the_mjspec_model_equals_hexapod_xml_in_every_field(paper, heightfield):
    """Every array of MjModel (body masses, inertias, poses; geom types, sizes, poses, friction, contact bits,
    solref/solimp; joint axes, ranges, damping, armature; actuator gears, ranges, gain/bias; sites; sensors;
    names and their order), every option and every size count: bit for bit."""
    built = build.compile_model(paper, heightfield)
    with open(robot.MJCF_PATH, encoding="utf-8") as handle:  # the committed MJCF, read as MuJoCo's viewer would
        xml = handle.read() if heightfield is None else robot.heightfield_xml(handle.read(), **heightfield)
    today = build.movable_ramps(mujoco.MjModel.from_xml_string(xml))
    assert _first_difference(built, today) == "", f"first field that differs: {_first_difference(built, today)}"
    assert built.opt.timestep == paper.control.period_s == robot.paper_robot().control_dt_s
    index = robot.model_index(built)
    assert index.total_mass == pytest.approx(checks.total_mass_kg(paper), abs=1e-12) and index.total_mass == 57.8


def test_model_differences_names_what_differs():
    a, b = robot.load_mj_model(), robot.load_mj_model()
    b.body_mass[2] += 1e-9
    b.opt.iterations = 7
    assert build.model_differences(a, b) == ["body_mass", "opt.iterations"]
    assert build.model_differences(a, b, skip=("body_mass", "opt.iterations")) == []


def test_the_committed_hexapod_xml_is_the_writers_output_of_the_paper_file(paper):
    """mjcf/hexapod.xml is generated, not hand-written: it cannot go stale (the model it compiles to is the
    builder's: test_the_mjspec_model_equals_hexapod_xml_in_every_field)."""
    committed = open(robot.MJCF_PATH, encoding="utf-8").read()
    assert os.path.samefile(robot.MJCF_PATH, os.path.join(ROOT, HEXAPOD_XML_REL))
    assert committed == build.mjcf_text(paper, PAPER_REL, HEXAPOD_XML_REL), \
        f"regenerate it: tecvp robot {PAPER_REL} --mjcf {HEXAPOD_XML_REL}"
    assert committed.startswith("<!--\n  Generated from configs/robots/paper_hexapod.yaml by")
    assert 'range="-150 150"' in committed and 'range="-165 165"' in committed  # degrees, as the builder gave them


@pytest.mark.parametrize("scale", [1.0, 1.3])
def test_tecvp_robot_mjcf_writes_an_mjcf_that_compiles_to_the_builders_model(scale, tmp_path):
    """`tecvp robot FILE --mjcf OUT.xml` writes every number exactly: the file compiles to the MjSpec model in
    every array, option and name. Some of the 1.3-scaled robot's numbers need all 17 digits (its foot radius
    0.02 x 1.3 = 0.026000000000000002 m)."""
    r = robot_file.load_robot(PAPER) if scale == 1.0 else _scaled(scale)
    source = tmp_path / "robot.yaml"
    source.write_text(yaml.safe_dump(r.to_dict()), encoding="utf-8")
    out = tmp_path / "robot.xml"
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(["robot", str(source), "--mjcf", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert text == build.mjcf_text(r, str(source), str(out))
    written = build.movable_ramps(mujoco.MjModel.from_xml_path(str(out)))
    assert build.model_differences(written, build.compile_model(r)) == []
    if scale != 1.0:
        assert 'size="0.026000000000000002"' in text, "no number needed full precision"


def test_the_mjcf_writer_refuses_an_mjcf_that_compiles_to_another_model(paper, monkeypatch):
    """mjcf_text checks its XML before returning it: MjSpec's default to_xml (6 significant digits, compiled
    values) narrows the joint ranges by 3.9e-6 rad, and is refused."""
    monkeypatch.setattr(build, "spec_xml", lambda spec: spec.to_xml())
    with pytest.raises(ValueError, match="does not compile to its MjSpec model: .* differs"):
        build.mjcf_text(paper)


def test_the_paper_file_restates_the_module_constants(paper):
    assert checks.leg_lengths(paper) == (robot.paper_robot().lengths_m[0], robot.paper_robot().lengths_m[1], robot.paper_robot().lengths_m[2])
    np.testing.assert_array_equal(paper.hips.xy_in_c_m.as_array(), robot.paper_robot().hip_xy_in_c_m)
    assert paper.hips.z_in_c_m == robot.paper_robot().hip_z_in_c_m and tuple(paper.torso.com_in_c_m) == tuple(robot.paper_robot().torso_com_in_c_m)
    assert (paper.joints.hip_range_rad, paper.joints.knee_range_rad) == (robot.paper_robot().hip_range_rad, robot.paper_robot().knee_range_rad)
    assert (paper.motors.hip_torque_nm, paper.motors.knee_torque_nm, paper.motors.wheel_torque_nm) == \
        (robot.paper_robot().hip_torque_nm, robot.paper_robot().knee_torque_nm, robot.paper_robot().wheel_torque_nm)
    assert paper.posture.legged_com_height_m == robot.paper_robot().legged_com_height_m
    assert checks.wheeled_com_height(paper) == pytest.approx(robot.paper_robot().wheel_contact_com_height_m, abs=1e-15)
    assert paper.posture.stance_foot_offset_m == robot.paper_robot().stance_foot_offset_m
    assert paper.posture.wheeled_knee_fold_rad == robot.paper_robot().wheeled_knee_fold_rad
    assert [n in paper.legs.knee_wheels for n in robot.LEG_NAMES] == robot.paper_robot().has_knee_wheel.tolist()
    assert [n in paper.legs.knee_forward for n in robot.LEG_NAMES] == robot.paper_robot().knee_forward.tolist()
    # the checks' postures are the planners' own
    postures = checks.postures(paper)
    np.testing.assert_array_equal(postures["legged"], planners.stance_joints(robot.paper_robot().legged_com_height_m))
    np.testing.assert_array_equal(postures["wheeled"], planners.wheeled_joints(planners.wheeled_com_height()))
    np.testing.assert_array_equal(postures["low stance"], planners.stance_joints(planners.wheeled_com_height()))


def _scaled(scale: float) -> robot_file.RobotFile:
    raw = paper_raw()
    for section, keys in (("legs", ("l0_m", "thigh_m", "shank_m", "foot_radius_m", "knee_wheel_radius_m")),
                          ("active_wheel", ("radius_m", "z_in_c_m")), ("posture", ("legged_com_height_m",
                                                                                   "stance_foot_offset_m")),
                          ("hips", ("z_in_c_m",))):
        for key in keys:
            raw[section][key] *= scale
    raw["torso"]["com_in_c_m"] = [scale * v for v in raw["torso"]["com_in_c_m"]]
    raw["hips"]["xy_in_c_m"] = {k: [scale * v for v in xy] for k, xy in raw["hips"]["xy_in_c_m"].items()}
    raw["name"] = "scaled"
    return robot_file.validate_robot(raw)


@pytest.mark.parametrize("scale", [0.6, 1.3])
def test_a_scaled_robots_kinematics_agree_with_mujocos_sites(scale):
    """kinematics.foot_position / knee_position with the scaled robot's lengths put each foot and knee wheel
    where the MjSpec model's sites are, for random joint angles (torso frame C = the torso body's frame)."""
    r = _scaled(scale)
    model = build.compile_model(r)
    data = mujoco.MjData(model)
    index = robot.model_index(model)
    q = np.random.default_rng(int(scale * 10)).uniform(-1.2, 1.2, (6, 2))
    data.qpos[index.leg_qpos.ravel()] = q.ravel()
    mujoco.mj_kinematics(model, data)
    torso = data.xpos[index.torso_body]
    lengths = checks.leg_lengths(r)
    foot = np.asarray(kinematics.foot_position(q, lengths), np.float64)
    knee = np.asarray(kinematics.knee_position(q[:, 0], lengths), np.float64)
    hips = r.hips.xy_in_c_m.as_array()
    for i, name in enumerate(robot.LEG_NAMES):
        site = data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{name}_foot")] - torso
        expected = [hips[i, 0] + foot[i, 0], hips[i, 1], r.hips.z_in_c_m + foot[i, 1]]
        np.testing.assert_allclose(site, expected, atol=2e-6, err_msg=name)
        if name in r.legs.knee_wheels:
            wheel = data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{name}_wheel")] - torso
            np.testing.assert_allclose(wheel, [hips[i, 0] + knee[i, 0], hips[i, 1], r.hips.z_in_c_m + knee[i, 1]],
                                       atol=2e-6, err_msg=name)
    # the standing posture's feet land on the ground: foot sphere bottom at z = 0 with the torso at its height
    legged = checks.postures(r)["legged"]
    data.qpos[index.leg_qpos.ravel()] = legged.ravel()
    mujoco.mj_kinematics(model, data)
    feet = [data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{n}_foot")] for n in robot.LEG_NAMES]
    np.testing.assert_allclose(np.array(feet)[:, 2], r.legs.foot_radius_m, atol=1e-9)


def _edit(path, value):
    def apply(raw):
        node = raw
        for key in path[:-1]:
            node = node[key]
        if value is _DELETE:
            del node[path[-1]]
        else:
            node[path[-1]] = value
        return raw
    return apply


_DELETE = object()
BAD = [
    (_edit(("legs", "thigh_m"), 0.0), "robot.legs.thigh_m: must be >= 0.001 and <= 10, got 0.0"),
    (_edit(("torso", "mass_kg"), -40.0), "robot.torso.mass_kg: must be >= 0.001 and <= 10000, got -40.0"),
    (_edit(("legs", "shank_mass_kg"), "heavy"), "robot.legs.shank_mass_kg: must be a number, got 'heavy'"),
    (_edit(("torso", "inertia_kg_m2"), [1.3, 1.9]), "robot.torso.inertia_kg_m2: must be a list of 3 numbers"),
    (_edit(("torso", "inertia_kg_m2"), [1.3, -1.9, 3.0]), "robot.torso.inertia_kg_m2[1]: must be >= 1e-09"),
    (_edit(("hips", "xy_in_c_m", "LF"), [0.25]), "robot.hips.xy_in_c_m.LF: must be a list of 2 numbers"),
    (_edit(("torso", "colour"), "red"), "robot.torso.colour: unknown key; allowed: mass_kg, inertia_kg_m2"),
    (_edit(("motors",), _DELETE), "robot.motors: is missing"),
    (_edit(("schema",), "tecvp-robot/2"), "robot.schema: must be tecvp-robot/1, got 'tecvp-robot/2'"),
    (_edit(("name",), "my robot"), "robot.name: must be a non-empty name of letters, digits, _ and -"),
    (_edit(("legs", "knee_forward"), ["LF", "XX"]), "robot.legs.knee_forward[1]: unknown leg 'XX'"),
    (_edit(("legs", "foot_radius_m"), 0.3), "robot.legs.foot_radius_m: must be below shank_m"),
    (_edit(("posture", "legged_com_height_m"), 1.2), "robot.posture.legged_com_height_m: the legged posture puts "
                                                      "a foot out of the leg's reach"),
    (_edit(("posture", "legged_com_height_m"), 0.35), "robot.posture.legged_com_height_m: must be above 0.390 m"),
    (_edit(("joints", "knee_range_rad"), 1.5), "robot.joints.knee_range_rad: the legged posture puts LF's knee at "
                                                "93.3 deg, past the joint's +-85.9 deg"),
    (_edit(("posture", "wheeled_knee_fold_rad"), 2.95), "robot.joints.knee_range_rad: the wheeled posture puts LF's "
                                                         "knee at 169.0 deg"),
    (_edit(("motors", "knee_torque_nm"), 30.0), "robot.motors.knee_torque_nm: 30 N m cannot hold the tripod stance: "
                                                "MF's knee needs 35.9 N m"),
    (_edit(("motors", "hip_torque_nm"), 20.0), "robot.motors.hip_torque_nm: 20 N m cannot hold the tripod stance: "
                                               "MF's hip needs 21.8 N m"),
    (_edit(("hips", "xy_in_c_m", "LR"), [0.1, 0.245]), "robot.hips.xy_in_c_m.LR: must be behind C's origin"),
    (_edit(("hips", "xy_in_c_m", "RF"), [0.25, 0.245]), "robot.hips.xy_in_c_m.RF: must be on the right"),
    (_edit(("hips", "xy_in_c_m", "RF"), [0.3, -0.245]), "robot.hips.xy_in_c_m.RF: must mirror LF across C's x axis"),
    (_edit(("torso", "com_in_c_m"), [0.6, 0.0, -0.03]), "robot.hips.xy_in_c_m: tripod B (MR, LF, RF) must surround "
                                                         "the robot's CoM"),
    (_edit(("legs", "knee_wheels"), ["LF", "RF"]), "robot.legs.knee_wheels: must include LF, RF, LR, RR"),
    (_edit(("control", "period_s"), 0.0), "robot.control.period_s: must be >= 1e-05 and <= 0.1, got 0.0"),
]


@pytest.mark.parametrize("edit, message", BAD, ids=[m.split(":")[0] + f"-{i}" for i, (_, m) in enumerate(BAD)])
def test_bad_robot_files_are_refused_in_one_line(edit, message):
    with pytest.raises(robot_file.RobotError) as caught:
        robot_file.validate_robot(edit(copy.deepcopy(paper_raw())))
    text = str(caught.value)
    assert "\n" not in text and text.startswith(message), text


@pytest.mark.parametrize("content, message", [("", "robot: must be a mapping"), ("- 1\n- 2\n", "robot: must be a "
                                              "mapping"), ("torso: [\n", "not valid YAML at line")])
def test_a_file_that_is_no_robot_is_refused(tmp_path, content, message):
    path = tmp_path / "bad.yaml"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(robot_file.RobotError, match=message):
        robot_file.load_robot(str(path))


def test_tecvp_robot_refuses_a_bad_file_with_exit_2_and_writes_nothing(tmp_path, capsys):
    raw = paper_raw()
    raw["motors"]["knee_torque_nm"] = 10.0
    bad = tmp_path / "weak.yaml"
    bad.write_text(yaml.safe_dump(raw), encoding="utf-8")
    out = tmp_path / "weak.xml"
    assert cli.main(["robot", str(bad), "--mjcf", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith(f"tecvp: error: {bad}: robot.motors.knee_torque_nm: 10 N m cannot hold")
    assert not out.exists() and os.listdir(tmp_path) == ["weak.yaml"]
    assert cli.main(["robot", PAPER, "--mjcf", str(tmp_path / "no" / "such.xml")]) == 2


def test_tecvp_robot_prints_the_designers_checks_for_the_paper_robot(paper):
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert cli.main(["robot", PAPER]) == 0
    text = printed.getvalue()
    model = robot.load_mj_model()
    mass = float(np.sum(model.body_mass))
    assert f"total mass {mass:.3f} kg" in text and mass == pytest.approx(57.8)
    assert "legged 0.550 m, wheeled 0.390 m" in text
    report = checks.design_report(paper)
    for entry in report["tripod"].values():  # statics: the three feet carry the weight, moments balance
        assert sum(entry["foot_loads_n"]) == pytest.approx(mass * 9.81)
    # MF's foot is 0.10 m ahead of its hip joint: hip torque = load x 0.10 m lever
    mf = report["tripod"]["A"]["foot_loads_n"][0]
    assert report["tripod_torque_nm"]["hip"][1] == pytest.approx(0.10 * mf, rel=1e-5)
    assert f"MF {0.10 * mf:.1f}" in text
    routh = stability.routh_margins(gains.tuned_gains().stance, mass)
    assert f"tripod {float(routh['routh_margin_tripod']):.2f}" in text and float(routh["routh_margin_tripod"]) > 1
    # the knee's margin in the wheeled fold: 165 - 160 = 5 deg
    assert "margin to the knee limit [deg]: LF 5.0  RF 5.0  LR 5.0  RR 5.0" in text
    assert all(0 < f < 1 for f in report["postures"]["legged"]["reach_fraction"])


def test_tecvp_schema_robot_prints_the_committed_schema():
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert cli.main(["schema", "--robot"]) == 0
    current = open(SCHEMA_FILE, encoding="utf-8").read()
    assert printed.getvalue() == current, "regenerate it: tecvp schema --robot > configs/tecvp-robot.schema.json"
    schema = json.loads(current)
    assert schema["properties"]["schema"]["const"] == robot_file.SCHEMA and schema["additionalProperties"] is False
    assert set(schema["required"]) >= {"schema", "torso", "legs", "motors"}
    assert schema["$defs"]["Legs"]["properties"]["thigh_m"]["minimum"] == robot_file.MIN_LENGTH_M
    first = open(PAPER, encoding="utf-8").readline().strip()
    target = os.path.normpath(os.path.join(os.path.dirname(PAPER), first.split("$schema=", 1)[1]))
    assert target == os.path.normpath(SCHEMA_FILE)


def test_the_digest_ignores_comments_and_tells_robots_apart(paper, tmp_path):
    plain = tmp_path / "plain.yaml"
    plain.write_text(yaml.safe_dump(paper_raw()), encoding="utf-8")
    assert robot_file.load_robot(str(plain)).digest == paper.digest
    assert _scaled(0.6).digest != paper.digest
