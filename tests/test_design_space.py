"""The design space (issue 44 item 4): robots of this kind, drawn over the ranges a designer draws from
(``tecvp_jax.testing.designs``) and committed (``tests/data/robots/``, ``make_robots.py``), each either passes
every flat-ground plan (the tripod, the switching sequence, the wheeled drive) under ideal tracking or is refused
for a physical reason its one line names: a ``RobotError`` naming a robot-file key, or a plan refusal naming the
scenario, the leg, the time and the key to change. Never a traceback or another exception.

A plan walk compiles the planner's reference for each new robot (a few seconds), so drawn robots walk only the
flat-ground plans, and hypothesis draws a few of them (derandomised: CI draws the same ones).
"""

from __future__ import annotations

import importlib.util
import os
import re
import sys

import numpy as np
import pytest
import yaml
from _progress import run_with_hang_guard
from hypothesis import HealthCheck, given, settings
from pydantic import BaseModel

from tecvp_jax import cli
from tecvp_jax import testing as tt
from tecvp_jax.control import postures
from tecvp_jax.model import checks, kinematics, robot_file
from tecvp_jax.model import robot as robot_lib
from tecvp_jax.model.robot import GRAVITY, LEG_NAMES, Robot
from tecvp_jax.sim import plan_checks, scenarios

ROBOTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "robots")
_spec = importlib.util.spec_from_file_location("make_robots", os.path.join(ROBOTS, "make_robots.py"))
make_robots = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_robots)
DRAWN = settings(max_examples=8, deadline=None, derandomize=True, database=None,
                 suppress_health_check=[HealthCheck.too_slow])


def _key_paths(model=robot_file.RobotFile, prefix=()):
    """Every key path of a robot file, sections included (``("hips", "xy_in_c_m", "LF")``)."""
    out = set()
    for name, field in model.model_fields.items():
        path = prefix + (name,)
        out.add(".".join(path))
        if isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel):
            out |= _key_paths(field.annotation, path)
    return out


KEYS = _key_paths()


def flat_checks(robot: Robot) -> list:
    """The ``PlanCheck``s of the flat-ground plans: the tripod, the switching sequence, the wheeled drive at 0 deg
    (its variants are one plan on flat ground)."""
    return [plan_checks.scenario_check("tripod", robot), plan_checks.scenario_check("switching", robot),
            plan_checks.scenario_check("wheeled_slope", robot, "all", 0.0)]


def assert_names_a_key(line: str) -> None:
    """The refusal names a robot-file key: after ``robot.`` (a ``RobotError``) or after ``change``."""
    keys = re.findall(r"(?:^robot\.|: robot\.|change )([a-z_]+(?:\.[A-Za-z_]+)*)", line)
    assert keys and keys[0] in KEYS, line


def verdict(raw: dict):
    """``("accepted", flat PlanChecks)`` or ``("refused", the one line)`` of a robot file's content, with the
    refusal's form checked; any other exception propagates (and fails the test)."""
    try:
        checked = robot_file.validate_robot(raw)
    except robot_file.RobotError as error:
        line = str(error)
        assert "\n" not in line and line.startswith("robot."), line
        assert_names_a_key(line)
        return "refused", line
    walked = flat_checks(Robot.from_file(checked))
    refusal = plan_checks.robot_refusal(walked)
    if refusal is None:
        return "accepted", walked
    assert "\n" not in refusal, refusal
    assert re.match(r"the (tripod|switching|wheeled_slope \w+ [\d.]+ deg) plan ", refusal), refusal
    if " plan has no pose: " not in refusal:
        assert re.search(r"\b(" + "|".join(LEG_NAMES) + r")'s\b|the lifted active wheel", refusal), refusal
        assert re.search(r"\bt \d+\.\d{3} s\b", refusal), refusal
    assert_names_a_key(refusal)
    return "refused", refusal


def assert_joint_margins(walked: list) -> None:
    """Every joint of every flat-ground plan at least ``plan_checks.MIN_JOINT_MARGIN_RAD`` from its stop."""
    for c in walked:
        margins = c.joint_margin_rad[np.isfinite(c.joint_margin_rad)]
        assert margins.size and margins.min() >= plan_checks.MIN_JOINT_MARGIN_RAD, (c.scenario, c.joint_margin_rad)


# ------------------------------------------------------------------------------------------- the builder

def _leaves(tree, prefix=()):
    """{key path: value} of a nested dict's leaves."""
    out = {}
    for key, value in tree.items():
        out.update(_leaves(value, prefix + (key,)) if isinstance(value, dict) else {prefix + (key,): value})
    return out


def test_the_builder_at_the_paper_design_builds_the_paper_robot():
    """The rules carry the paper robot's proportions: its own design builds its file number for number, but the
    inertias (slender rods and a slab, where the paper's are rounded up), and leaves the optional poses out."""
    built, paper = _leaves(tt.design_robot(tt.paper_design())), _leaves(robot_lib.paper_robot().file.to_dict())
    assert built.keys() == paper.keys()
    inertias = {("torso", "inertia_kg_m2"), ("legs", "thigh_inertia_kg_m2"), ("legs", "shank_inertia_kg_m2")}
    for key, value in paper.items():
        if key in inertias:
            continue
        if isinstance(value, str) or isinstance(value, list) and isinstance(value[0], str):
            assert built[key] == value, key
        else:
            np.testing.assert_allclose(built[key], value, rtol=2e-6, err_msg=".".join(key))
    for link in ("thigh", "shank"):  # a slender rod of the paper's link, about its CoM
        mass, length = paper[("legs", f"{link}_mass_kg")], paper[("legs", f"{link}_m")]
        np.testing.assert_allclose(built[("legs", f"{link}_inertia_kg_m2")][:2], mass * length ** 2 / 12, rtol=1e-5)


def test_the_builder_sizes_the_motors_from_the_tripod_it_builds():
    """Hip and knee limits are the drawn multiple of the built robot's worst static tripod torque; below 1 the
    file is refused, naming the motor."""
    design = tt.paper_design()._replace(name="sized", motor_over_tripod_torque=1.05)
    checked = robot_file.validate_robot(tt.design_robot(design))
    torques = checks.tripod_torques(checked, checks.postures(checked)["legged"])
    np.testing.assert_allclose([checked.motors.hip_torque_nm, checked.motors.knee_torque_nm],
                               1.05 * torques.max(), rtol=1e-5)
    with pytest.raises(robot_file.RobotError, match=r"^robot\.motors\.(hip|knee)_torque_nm: .* cannot hold the tripod"):
        robot_file.validate_robot(tt.design_robot(design._replace(motor_over_tripod_torque=0.9)))


# ------------------------------------------------------------------------------------ the committed robots

@pytest.mark.parametrize("name", sorted(make_robots.DESIGNS))
def test_a_committed_robot_is_what_its_design_builds(name):
    with open(make_robots.path_of(name), encoding="utf-8") as f:
        text = f.read()
    assert text == make_robots.text_of(name), "regenerate: PYTHONPATH=. python tests/data/robots/make_robots.py"
    assert yaml.safe_load(text) == tt.design_robot(make_robots.DESIGNS[name][1])


def test_the_committed_robots_span_the_design_space():
    """The extremes a designer draws are committed: a long shank on narrow hips, a short one on wide hips, a
    2 ms period, a heavy off-centre torso, the smallest and the largest, a large l0, both extreme knee wheels;
    the accepted ones lie inside the drawn ranges."""
    designs = {name: d for name, (_, d) in make_robots.DESIGNS.items()}
    value = lambda field: np.array([getattr(d, field) for d in designs.values()])  # noqa: E731
    inside = [name for name, d in designs.items() if make_robots.EXPECTED[name] == "accepted"]
    for name in inside:
        for field, (low, high) in tt.DESIGN_RANGES.items():
            assert low <= getattr(designs[name], field) <= high, (name, field)
        assert designs[name].control_period_s in tt.CONTROL_PERIODS_S
    assert any(d.shank_over_thigh >= 1.35 and d.side_hip_y_over_leg <= 0.4 for d in designs.values())
    assert any(d.shank_over_thigh <= 0.7 and d.side_hip_y_over_leg >= 0.8 for d in designs.values())
    assert 0.002 in value("control_period_s")
    assert any(d.torso_mass_fraction >= 0.75 and abs(d.torso_com_x_over_length) >= 0.04 for d in designs.values())
    assert value("leg_m").min() <= 0.35 and value("leg_m").max() >= 0.95
    assert value("l0_over_leg").max() >= 0.25 and value("l0_over_leg").min() == 0.0
    assert value("knee_wheel_over_shank").min() <= 0.16 and value("knee_wheel_over_shank").max() >= 0.34


@pytest.fixture(scope="module")
def committed_verdicts():
    return {name: verdict(robot_file.read_robot_file(make_robots.path_of(name))[0]) for name in make_robots.DESIGNS}


@pytest.mark.parametrize("name", sorted(make_robots.DESIGNS))
def test_a_committed_robot_passes_its_flat_plans_or_is_refused_as_expected(name, committed_verdicts):
    outcome, detail = committed_verdicts[name]
    expected = make_robots.EXPECTED[name]
    if expected == "accepted":
        assert outcome == "accepted", detail
        assert_joint_margins(detail)
    else:
        assert outcome == "refused" and detail.startswith(expected), detail


def test_most_committed_robots_are_usable():
    accepted = [name for name, outcome in make_robots.EXPECTED.items() if outcome == "accepted"]
    assert len(accepted) >= 8 and len(accepted) < len(make_robots.EXPECTED)


def test_tecvp_robot_exits_0_on_an_accepted_robot_and_2_with_one_line_on_a_refused_one(capsys):
    """In this process on an accepted file; as a command on a robot its plans refuse (the report, then one line)."""
    accepted = next(n for n, e in make_robots.EXPECTED.items() if e == "accepted")
    assert cli.main(["robot", make_robots.path_of(accepted)]) == 0
    out, err = capsys.readouterr()
    assert err == "" and "wheeled_slope all: feasible up to" in out and "compiled model (MjSpec)" in out
    refused = make_robots.path_of("weak_motors")
    done = run_with_hang_guard([sys.executable, "-m", "tecvp_jax.cli", "robot", refused])
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith(f"tecvp: error: {refused}: {make_robots.EXPECTED['weak_motors']}"), done.stderr
    assert "change motors." in done.stderr and "tripod: INFEASIBLE" in done.stdout


# ---------------------------------------------------------------------------------------- drawn robots

@DRAWN
@given(raw=tt.robot_designs())
def test_a_drawn_robot_passes_its_flat_plans_or_is_refused_for_a_named_reason(raw):
    outcome, detail = verdict(raw)
    if outcome == "accepted":
        assert_joint_margins(detail)


# ---------------------------------------------------------------------- what the design space found

def test_the_knee_lift_is_lowered_where_lifting_the_foot_swings_the_knee_wheel_into_the_ground():
    """big_knee_wheel (a short shank, knee wheels of 0.35 of it, l0 near 0): lifting a folding leg's foot by a
    twentieth of the leg swings its knee down, its knee wheel 5 mm into the ground; the derived lift is lower
    and clears it. The paper robot keeps its 0.03 m."""
    raw = tt.design_robot(make_robots.DESIGNS["big_knee_wheel"][1])
    robot = Robot.from_file(robot_file.validate_robot(raw))
    first = postures.leg_length_m(robot) / postures.KNEE_LIFT_LEG_DIVISOR
    derived = postures.switching_knee_lift_m(robot)
    assert 0 <= derived < first
    check = plan_checks.scenario_check("switching", robot)
    assert check.refusal is None and np.nanmin(check.knee_wheel_clearance_m) >= plan_checks.MIN_CLEARANCE_M
    raw["posture"]["switching_knee_lift_m"] = first  # the first choice, stated: refused, naming the key
    stated = Robot.from_file(robot_file.validate_robot(raw))
    refusal = plan_checks.scenario_check("switching", stated).refusal
    assert refusal is not None and "lifted knee wheel into the ground" in refusal, refusal
    assert "posture.switching_knee_lift_m" in refusal
    assert postures.switching_knee_lift_m(robot_lib.paper_robot()) == 0.03


def test_a_retracted_leg_folded_above_its_hip_joint_is_walked_at_its_own_angle():
    """large_l0: the end legs' retracted pose folds the foot above the hip joint; the walk read that pose's hip a
    turn off (-274.5 deg for 85.5 deg) and refused the switching sequence (``kinematics.leg_inverse_kinematics``
    now answers in (-pi, pi])."""
    robot = Robot.from_file(robot_file.validate_robot(tt.design_robot(make_robots.DESIGNS["large_l0"][1])))
    retracted = postures.retracted_joints(robot)[1]  # MF's
    foot = np.asarray(kinematics.foot_position(retracted, robot.lengths_m))
    assert foot[1] > -robot.lengths_m[0]  # above the hip joint
    assert plan_checks.scenario_check("switching", robot).refusal is None
    config = scenarios.default_config("switching", robot)
    plan, _, _ = scenarios.scenario_plan("switching", robot.mass_kg * GRAVITY, None, None, None, config.params, robot)
    walked = plan_checks.walk(plan, robot, None, config.params.wheel_press_m)
    lifted = np.argmin(np.abs(walked.time_s - 3.0))  # the end of leg-to-wheel: MF retracted
    np.testing.assert_allclose(walked.joints_rad[lifted, 1], retracted, atol=1e-4)  # float32 references
