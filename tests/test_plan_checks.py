"""Poses from the robot's own leg (control/postures.py) and whole plans walked under ideal tracking
(sim/plan_checks.py): the paper's poses kept, other shapes given poses that fit, and every plan a robot cannot
take refused in one line that names the scenario, the leg, the time and the key to change."""

from __future__ import annotations

import copy
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from tecvp_jax.control import planners, postures
from tecvp_jax.model import kinematics, robot, robot_file
from tecvp_jax.sim import plan_checks, scenarios

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAPER = os.path.join(ROOT, "configs", "robots", "paper_hexapod.yaml")


def _paper_doc() -> dict:
    return yaml.safe_load(open(PAPER))


def _robot(doc: dict) -> robot.Robot:
    return robot.Robot.from_file(robot_file.validate_robot(doc))


def _reshaped(thigh_m, shank_m, half_width_m=0.245, torso_kg=40.0, **posture) -> dict:
    """The paper's robot with another thigh, shank and side hips' half-width (a designer's variation)."""
    doc = copy.deepcopy(_paper_doc())
    doc["name"] = "reshaped"
    doc["legs"]["thigh_m"], doc["legs"]["shank_m"] = thigh_m, shank_m
    for leg in ("LF", "RF", "LR", "RR"):
        x, y = doc["hips"]["xy_in_c_m"][leg]
        doc["hips"]["xy_in_c_m"][leg] = [x, half_width_m if y > 0 else -half_width_m]
    doc["torso"]["mass_kg"] = torso_kg
    doc["posture"].update(posture)
    return doc


LONG_SHANK = _reshaped(0.26, 0.351, half_width_m=0.19, torso_kg=18.0)  # shank/thigh 1.35, narrow hips
SHORT_SHANK = _reshaped(0.36, 0.248, half_width_m=0.30, torso_kg=28.0)  # shank/thigh 0.69, wide hips


def test_the_paper_robots_poses_are_its_own_lengths_and_its_plans_unchanged():
    """The paper's numbers (a 0.12 m step, a 0.06 m lift, a 0.03 m knee lift, the end feet at [0.10, -0.20] m in
    H) are the derivation's first choices on its 0.60 m leg, and they fit, so they stay."""
    paper = robot.paper_robot()
    assert postures.tripod_step(paper) == (0.12, 0.06)
    assert postures.switching_knee_lift_m(paper) == 0.03
    feet = kinematics.foot_position(postures.retracted_joints(paper), paper.lengths_m)
    np.testing.assert_allclose(feet[[1, 4]], [[0.10, -0.20], [-0.10, -0.20]], atol=1e-12)
    plan = planners.switching_plan(500.0, 0.001, robot=paper)
    lifted = np.unique(plan.lift[plan.lift > 0])
    np.testing.assert_array_equal(lifted, np.float32([0.03]))  # no swing path needed a higher lift


def test_a_long_shank_gets_a_retracted_pose_inside_its_joint_ranges():
    """The old rule (the paper's foot point times the size) puts the long shank's end hips past their stop; the
    derived pose keeps every joint postures.COMFORT_MARGIN_RAD away and the foot a knee-wheel radius up."""
    long_shank = _robot(LONG_SHANK)
    old_rule = np.array([0.10, -0.20]) * long_shank.size_scale
    old = kinematics.leg_inverse_kinematics(old_rule, True, long_shank.lengths_m)
    assert abs(old[0]) > long_shank.hip_range_rad  # the joint stop at t = 0
    joints = postures.retracted_joints(long_shank)
    for leg in (1, 4):
        assert postures.joint_margins_rad(long_shank, joints[leg]).min() >= postures.COMFORT_MARGIN_RAD - 1e-9
        foot = kinematics.foot_position(joints[leg], long_shank.lengths_m)
        assert postures.wheeled_h_height_m(long_shank) + foot[1] - long_shank.foot_radius_m >= \
            long_shank.knee_wheel_radius_m - 1e-9
    np.testing.assert_allclose(joints[4], -joints[1])  # the rear end leg mirrors the front one


@pytest.mark.parametrize("doc", [LONG_SHANK, SHORT_SHANK], ids=["long_shank", "short_shank"])
def test_other_shapes_have_every_flat_plan_feasible(doc):
    shaped = _robot(doc)
    for name, variant, slope in (("tripod", None, None), ("switching", None, None), ("wheeled_slope", "all", 0.0)):
        check = plan_checks.scenario_check(name, shaped, variant, slope)
        assert check.refusal is None, check.refusal
        assert np.nanmin(check.joint_margin_rad) >= plan_checks.MIN_JOINT_MARGIN_RAD


def test_a_foot_point_out_of_reach_is_searched_not_a_traceback():
    """The issue's short shank asked inverse kinematics for a point out of reach (a ValueError through the CLI);
    a leg too short for the first choice gets a searched pose."""
    shaped = _robot(_reshaped(0.40, 0.24))  # shank/thigh 0.6: the first choice lies inside the inner reach
    first = np.array([shaped.stance_foot_offset_m, -(shaped.lengths_m[1] + shaped.lengths_m[2]) / 3])
    with pytest.raises(ValueError, match="reach"):
        kinematics.leg_inverse_kinematics(first, True, shaped.lengths_m)
    joints = postures.retracted_joints(shaped)
    assert np.isfinite(joints).all()
    assert postures.joint_margins_rad(shaped, joints[1]).min() > 0


def test_the_walk_keeps_stance_feet_where_they_were_set_down():
    """Under ideal tracking a stance foot does not move in the world: the walked joints at the end of a tripod
    phase are those the planner lifts the leg off with in the next one (its inverse kinematics of the foot the
    torso has passed by half a step)."""
    paper = robot.paper_robot()
    plan = planners.tripod_plan(500.0, periods=1, robot=paper)
    walked = plan_checks.walk(plan, paper)
    end_of_first_phase = int(round(float(plan.start_time[2]) / paper.control_dt_s)) - 1
    stance = list(robot.GROUP_B)
    np.testing.assert_allclose(walked.joints_rad[end_of_first_phase, stance], plan.joints_start[2, stance], atol=2e-3)
    assert np.nanmax(np.abs(np.diff(walked.joints_rad[:, stance], axis=0))) < 0.01  # no jump: a continuous path


def test_the_walk_rolls_knee_wheels_on_the_ground():
    """In the wheeled drive on flat ground the knee wheels roll at the planner's wheeled pose; on a ramp under
    one side the left knee wheels climb it: their hips turn more than twice as far as the right ones' (which
    follow only the torso's roll)."""
    paper = robot.paper_robot()
    flat = plan_checks.walk(planners.wheeled_plan(press_m=0.001, robot=paper), paper)
    rows = np.flatnonzero(flat.mode[:, 0] == 2)
    np.testing.assert_allclose(flat.joints_rad[rows][:, [0, 2, 3, 5]],
                               np.broadcast_to(planners.wheeled_joints(planners.wheeled_com_height(0.001, paper),
                                                                       paper)[[0, 2, 3, 5]],
                                               (rows.size, 4, 2)), atol=1e-5)
    plan, terrain, follow = scenarios.scenario_plan("wheeled_slope", 500.0, "one_side", 10.0, robot=paper)
    sloped = plan_checks.walk(plan, paper, terrain, 0.001, follow)
    assert np.ptp(sloped.joints_rad[:, 0, 0]) > 2 * np.ptp(sloped.joints_rad[:, 2, 0]) > 0


def test_a_plan_that_puts_a_lifted_foot_into_a_ramp_is_refused_naming_it():
    check = plan_checks.scenario_check("wheeled_slope", None, "all", 20.0)
    assert check.refusal.startswith("the wheeled_slope all 20 deg plan puts MF's lifted foot into the ground from t ")
    assert "posture.retracted_foot_in_h_m" in check.refusal and "\n" not in check.refusal
    assert check.foot_clearance_m[1] < 0 < check.foot_clearance_m[4]  # MF meets the ramp, MR behind does not
    assert plan_checks.scenario_check("wheeled_slope", None, "all", 10.0).refusal is None


def test_a_joint_range_too_small_for_a_plan_is_refused_naming_the_joint_time_and_key():
    """The static checks pass (the wheeled fold's 160 deg is inside a 161.5 deg knee range), the plans do not: they
    keep plan_checks.MIN_JOINT_MARGIN_RAD (2 deg) from each stop."""
    doc = _paper_doc()
    doc["joints"]["knee_range_rad"] = float(np.deg2rad(161.5))
    doc["posture"]["wheeled_knee_fold_rad"] = float(np.deg2rad(160.0))
    tight = _robot(doc)
    refusal = plan_checks.robot_refusal(plan_checks.robot_plans(tight, slopes_deg=(0.0,)))
    assert refusal is not None and "knee at" in refusal and "at t " in refusal and "joints.knee_range_rad" in refusal


def test_motors_too_weak_for_a_plan_are_refused():
    """25 N m hips hold the balanced tripod stance (checks: 21.8 N m), not the tripod gait's planned loads, a third
    of the weight on each stance foot as it passes from +step/4 to -step/2 (30.2 N m)."""
    doc = _paper_doc()
    doc["motors"]["hip_torque_nm"] = 25.0
    weak = _robot(doc)
    refusal = plan_checks.scenario_check("tripod", weak).refusal
    assert refusal is not None and refusal.startswith("the tripod plan needs ")
    assert "over the motor's 25 N m; change motors.hip_torque_nm" in refusal


def test_a_config_asking_for_an_infeasible_slope_is_refused_before_any_compile(tmp_path):
    from tecvp_jax.tuning import experiment
    from tecvp_jax.tuning.config import ConfigError

    path = tmp_path / "steep.yaml"
    path.write_text("scenarios: [{name: tripod}, {name: wheeled_slope, variant: all}]\nslopes_deg: [10, 20]\n"
                    "gain_space: {base: tuned, parameters: [{gain: Ks, low: 100, high: 2000}]}\n"
                    "sampler: {type: grid, points: 2}\n")
    with pytest.raises(ConfigError, match=r"^scenarios\[1\]: the wheeled_slope all 20 deg plan puts MF's lifted"):
        experiment.load_config(str(path))


def _tecvp(*args, cwd):
    return subprocess.run([sys.executable, "-m", "tecvp_jax.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)  # hang guard: a robot check and one refusal, seconds on a busy host


def test_cli_robot_and_simulate_refuse_an_infeasible_plan_in_one_line(tmp_path):
    doc = _paper_doc()
    doc["joints"]["knee_range_rad"] = float(np.deg2rad(161.5))
    path = tmp_path / "tight.yaml"
    path.write_text(yaml.safe_dump(doc))
    done = _tecvp("robot", str(path), cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "knee" in done.stderr and "joints.knee_range_rad" in done.stderr
    assert "wheeled drive on flat ground: INFEASIBLE" in done.stdout
    done = _tecvp("simulate", "wheeled_slope", "--slope-deg", "20", "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.startswith("tecvp: error: the paper robot: the wheeled_slope all 20")
    assert done.stderr.count("\n") == 1 and not (tmp_path / "out").exists()
    done = _tecvp("robot", PAPER, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "wheeled_slope all: feasible up to 15 deg" in done.stdout


def test_the_cli_error_path_takes_any_message():
    from tecvp_jax.cli import _option_error

    assert _option_error(ValueError("slope_deg: 40 is outside")) == "--slope-deg: 40 is outside"
    assert _option_error(ValueError("foot position [0.1, -0.2] is out of the leg's reach")) == \
        "foot position [0.1, -0.2] is out of the leg's reach"
    assert _option_error(ValueError("")) == "ValueError"
    assert _option_error(ValueError("two\nlines: here")) == "two lines: here"


RECIPE = os.path.join(ROOT, "tecvp_jax", "tuning", "recipes", "mission.yaml")
ROBOTS = os.path.join(ROOT, "tests", "data", "robots")


@pytest.mark.parametrize("name", ["long_shank", "short_shank_wide", "period_2ms"])
def test_the_one_commands_robots_take_every_plan_of_the_recipe(name):
    """The robots of other proportions that the mission recipe is run on (tests/data/robots/make_robots.py,
    MISSION_ROBOTS) pass its preflight: every scenario at every slope up to 12 deg."""
    from tecvp_jax.tuning import experiment

    exp, _ = experiment.load_config(RECIPE, need_tune=True, robot_path=os.path.join(ROBOTS, f"{name}.yaml"))
    assert exp.robot.name == name and max(exp.config.slopes_deg) == 12.0
    # the recipe's delays are the paper robot's in ms: the mix's 0-2 ms, the tuning draws' 0-4, the 4 ms bound
    periods = 1e-3 / exp.robot_value.control_dt_s
    assert exp.perturbation_spec.get("latency_steps").high == 2 * periods
    assert exp.tuning_perturbation_spec.get("latency_steps").high == 4 * periods
    assert experiment.delay_bound_steps(exp) == 4 * periods


def test_the_recipe_refuses_a_robot_whose_one_sided_drive_cannot_take_its_slopes():
    from tecvp_jax.tuning import experiment
    from tecvp_jax.tuning.config import ConfigError

    with pytest.raises(ConfigError) as refused:
        experiment.load_config(RECIPE, need_tune=True,
                               robot_path=os.path.join(ROBOTS, "long_shank_paper_thigh.yaml"))
    text = str(refused.value)
    assert "the wheeled_slope one_side_active 12 deg plan cannot keep LR's knee wheel on the ground" in text
    assert "extends: mission" in text and "\n" not in text
