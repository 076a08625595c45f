"""The robot as one value (issue 20): the paper robot's ``Robot`` is the package's old constants number for number
(so its results do not move), a robot of another size and weight carries its own numbers through every layer, the
program cache and every output tell robots apart, gains tuned for another robot are refused unless asked, and
the compact robot of configs/robots stands and drives in a sweep on CI's time."""

from __future__ import annotations

import csv
import json
import os

import jax
import numpy as np
import pytest

from tecvp_jax import cli
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.control import planners
from tecvp_jax.model import robot
from tecvp_jax.sim import scenarios
from tecvp_jax.store.gains_io import GainsFileError, load_gains, save_gains
from tecvp_jax.tuning import config as config_lib
from tecvp_jax.tuning import defaults, experiment
from tecvp_jax.tuning import evaluate as ev

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMPACT = os.path.join(ROOT, "configs", "robots", "compact_hexapod.yaml")


@pytest.fixture(scope="module")
def compact():
    return robot.Robot.load(COMPACT)


def test_the_paper_robot_is_the_old_constants_number_for_number():
    """The values the module constants had before robots were files, as literals: bit for bit, so that every
    committed result of the paper's robot regenerates byte-identical."""
    p = robot.paper_robot()
    assert p.name == "paper_hexapod" and p == robot.Robot.load(os.path.join(ROOT, "configs/robots/paper_hexapod.yaml"))
    assert (p.size_scale, p.weight_scale, p.height_scale) == (1.0, 1.0, 1.0)
    assert p.lengths_m == (0.12, 0.31, 0.29) and p.knee_wheel_x_m == 0.504
    np.testing.assert_array_equal(p.hip_in_com_m[:, 2], np.full(6, -0.04 - -0.03))
    assert p.wheel_contact_com_height_m == -(-0.30) + 0.12 + -0.03
    assert p.wheel_drop_m == -0.03 - -0.30
    assert (p.hip_range_rad, p.knee_range_rad) == (np.deg2rad(150.0), np.deg2rad(165.0))
    assert p.control_dt_s == 0.001 and p.mass_kg == pytest.approx(57.8, abs=1e-12)
    np.testing.assert_array_equal(p.torque_limits_nm, [150.0] * 12 + [60.0])
    # the numbers that scale with a robot are the paper's own for it
    assert gains_lib.default_params(p) == gains_lib.ControlParams()
    tuned, _ = gains_lib.named_gain_set("tecvp", "tuned", p)
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(tuned), jax.tree.leaves(gains_lib.tuned_gains())))
    section = defaults.default_robustness_config()["perturbations"]
    assert defaults.scaled_perturbations(section, p) == section


def test_a_robot_of_another_size_and_weight_carries_its_own_numbers(compact):
    """0.6 of the size, 21.3 kg: the plans stand it at its own heights with its own feet on the ground, the gait's
    step and the wheel press scale with its size, forces and force gains with its weight."""
    assert compact.size_scale == pytest.approx(0.6) and compact.weight_scale == pytest.approx(21.3 / 57.8)
    tripod = scenarios.make_scenario("tripod", robot=compact)
    plan = tripod.setup.plan
    assert plan.torso_start[0][1] == pytest.approx(0.33)  # legged CoM height
    assert float(plan.torso_end[-1][0] - plan.torso_start[0][0]) == pytest.approx(2 * 0.12 * 0.6, rel=1e-6)
    assert tripod.setup.robot == compact
    switching = scenarios.make_scenario("switching", robot=compact)
    assert switching.setup.press_m == pytest.approx(0.001 * 0.6)
    low = float(np.min(switching.setup.plan.torso_end[:, 1]))
    assert low == pytest.approx(compact.wheel_contact_com_height_m - 0.0006, abs=1e-6)
    assert float(np.max(switching.setup.plan.contact_force)) == pytest.approx(90.0 * compact.weight_scale, rel=1e-6)
    tuned, _ = gains_lib.named_gain_set("tecvp", "tuned", compact)
    assert float(tuned.stance.Kd[0]) == pytest.approx(2000.0 * compact.weight_scale, rel=1e-6)
    assert float(tuned.stance.K[0]) == 25.0  # a rate (1/s): the same closed-loop bandwidth
    # the wheeled ramp is placed where this robot's front knee wheels reach it at 1.4 s
    x_knee = scenarios.ramp_start_for_wheeled(robot=compact) - (0.6 * 0.6 * 0.25 + 0.6 * 0.6 * 0.9)
    assert x_knee == pytest.approx(compact.knee_wheel_x_m)
    # its joints put the feet on the ground of its own model (MuJoCo's sites at the plan's first pose)
    import mujoco

    model = robot.load_mj_model(compact)
    data = mujoco.MjData(model)
    from tecvp_jax.sim import rollout

    data.qpos[:] = rollout.initial_qpos(model, plan, compact)
    mujoco.mj_kinematics(model, data)
    feet = [data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{n}_foot")][2]
            for n in robot.LEG_NAMES]
    np.testing.assert_allclose(feet, compact.foot_radius_m, atol=1e-7)  # the plan is float32
    np.testing.assert_allclose(planners.stance_joints(0.33, robot=compact), plan.joints_start[0], atol=1e-6)


def test_the_program_cache_tells_robots_apart(compact):
    """Two robots on the same scenario get two programs: their keys differ by the robot's digest."""
    spec = config_lib.Scenario(name="tripod", periods=1, duration_s=0.01)
    paper_key, compact_key = ev.scenario_key("tecvp", spec), ev.scenario_key("tecvp", spec, compact)
    assert paper_key != compact_key and paper_key.robot is None and compact_key.robot == compact
    assert robot.paper_robot().sha256 in paper_key.cache_name() and compact.sha256 in compact_key.cache_name()
    a, b = ev.program(paper_key), ev.program(compact_key)  # built, not compiled
    assert a is not b and a.batched.key != b.batched.key and compact.sha256 in b.batched.key
    assert a.scenario.setup.index.total_mass == pytest.approx(57.8) and \
        b.scenario.setup.index.total_mass == pytest.approx(21.3)


def _gains_file(path, record=None):
    save_gains(str(path), gains_lib.tuned_gains(), **({} if record is None else {"robot": record}))
    return str(path)


def test_gains_tuned_for_another_robot_are_refused_unless_any_robot(compact, tmp_path, capsys):
    mine = _gains_file(tmp_path / "compact.json", compact.record)
    old = _gains_file(tmp_path / "old.json")  # written before robots were files: the paper robot's
    with pytest.raises(GainsFileError, match=r"tuned for robot compact_hexapod .* not for paper_hexapod .* "
                                             r"pass --any-robot"):
        load_gains(mine, "tecvp")
    assert load_gains(mine, "tecvp", robot=compact) is not None
    assert load_gains(mine, "tecvp", any_robot=True) is not None
    capsys.readouterr()
    assert load_gains(old, "tecvp") is not None
    assert capsys.readouterr().err.strip() == (f"note: {old} records no robot; taken as tuned for the paper's "
                                               "robot (paper_hexapod)")
    with pytest.raises(GainsFileError, match="tuned for robot paper_hexapod"):
        load_gains(old, "tecvp", robot=compact)
    # a config names its robot relative to itself; the command line's --robot wins
    cfg_path = tmp_path / "c.yaml"
    cfg_path.write_text(f"robot: {COMPACT}\ngain_space: {{base: compact.json}}\n")
    exp, _ = experiment.load_config(str(cfg_path))
    assert exp.robot_value == compact
    with pytest.raises(config_lib.ConfigError, match=r"^gain_space\.base: .*tuned for robot compact_hexapod"):
        experiment.load_config(str(cfg_path), robot_path=os.path.join(ROOT, "configs/robots/paper_hexapod.yaml"))
    exp, _ = experiment.load_config(str(cfg_path), robot_path=os.path.join(ROOT, "configs/robots/paper_hexapod.yaml"),
                                    any_robot=True)
    assert exp.robot_value == robot.paper_robot()


@pytest.mark.parametrize("command", [["sweep"], ["simulate", "tripod"], ["robustness", "tuned"]])
def test_a_bad_robot_file_is_refused_in_one_line_before_anything_runs(command, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(open(COMPACT).read().replace("thigh_m: 0.186", "thigh_m: 0.0"))
    out = tmp_path / "out"
    assert cli.main([*command, "--robot", str(bad), "--out", str(out)]) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--robot" in err[0] and "robot.legs.thigh_m: must be >= 0.001 and <= 10, got 0.0" in err[0], err
    assert not out.exists()


def test_a_sweep_on_the_compact_robot_stands_and_drives(compact, tmp_path):
    """The compact robot on the mujoco backend, short horizons: the tripod stance holds its own 0.33 m and the
    wheeled drive onto a 12 deg slope its own 0.234 m, every rollout ok; its outputs record the robot."""
    cfg = tmp_path / "compact.yaml"
    cfg.write_text(f"""name: compact_ci
robot: {COMPACT}
backend: mujoco
scenarios:
  - {{name: tripod, periods: 1, duration_s: 0.4}}
  - {{name: wheeled_slope, variant: one_side, duration_s: 0.4}}
slopes_deg: [12]
gain_space: {{base: tuned, parameters: [{{gain: Kd, low: 400, high: 1500}}]}}
sampler: {{type: grid, points: 2}}
batch_size: 3
""")
    out = tmp_path / "out"
    assert cli.main(["sweep", str(cfg), "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows), [(r["scenario"], r["status"]) for r in rows]
    swept = [r for r in rows if r["reference"] in ("0", "False", "false")]  # Table 3 (the reference) sags
    assert len(swept) == 4 and all(float(r["z_rmse_m"]) < 0.005 for r in swept), \
        [(r["scenario"], r["z_rmse_m"]) for r in rows]  # the torso held its own height within 5 mm
    summary = json.load(open(out / "summary.json"))
    best = json.load(open(out / "best_gains.json"))
    assert best["robot"] == compact.record and summary["provenance"]["robot"] == compact.record
    # the best gains are the compact robot's: the paper's run refuses them, --robot accepts them
    with pytest.raises(GainsFileError):
        load_gains(str(out / "best_gains.json"), "tecvp")
    assert load_gains(str(out / "best_gains.json"), "tecvp", robot=compact) is not None


def test_tecvp_record_logs_the_robot_it_is_given(compact, tmp_path):
    """``tecvp record --robot``: the log is the compact robot's (its torso frame stands 0.348 m up, its CoM at
    0.33 m), and it names the robot file; the paper robot's gains file is refused for it."""
    from tecvp_jax.identify import log as log_lib

    out = tmp_path / "compact.npz"
    assert cli.main(["record", "tripod", "--robot", COMPACT, "--duration", "0.2", "--out", str(out)]) == 0
    log = log_lib.read_npz(str(out))
    assert log.metadata["robot"] == COMPACT
    np.testing.assert_allclose(log.pos_m[:, 2], 0.33 - compact.torso_com_in_c_m[2], atol=0.005)
    paper_gains = _gains_file(tmp_path / "paper.json", robot.paper_robot().record)
    assert cli.main(["record", "tripod", "--robot", COMPACT, "--gains", paper_gains, "--duration", "0.2",
                     "--out", str(tmp_path / "refused.npz")]) == cli.EXIT_BAD_INPUT
    assert not (tmp_path / "refused.npz").exists()
