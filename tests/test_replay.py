"""Watching a failing draw (issue 18): `tecvp simulate --perturbations FILE --draw N` replays a perturbed
sweep's rollout with its numbers, `--perturb` gives one draw by hand, the plots and metrics.json mark the
rollout's events, and the sweep and robustness reports list the failing draws by index. Everything on the
mujoco backend (no MJX compilation), 0.4-0.5 s horizons."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os

import numpy as np
import pytest
import yaml

from tecvp_jax import cli
from tecvp_jax.model import robot
from tecvp_jax.sim import events, rollout
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.tuning import replay

# a push of 0-800 N for 0.1 s at 0.1 s, payload, friction and sensor noise: some draws of the tuned gains end
# ok, some saturate their torques; the paper's Table 3 reaches a joint stop on every one
SWEEP = {"name": "replay_sweep", "backend": "mujoco", "scenarios": [{"name": "tripod", "periods": 1, "duration_s": 0.5}],
         "gain_space": {"base": "tuned", "parameters": []}, "batch_size": 8,
         "objective": {"aggregate": {"method": "cvar", "alpha": 0.5}, "min_success_rate": 0.5},
         "perturbations": {"samples": 4, "seed": 4, "payload_kg": {"low": 0, "high": 15},
                           "imu_rate_noise_rad_s": 5.0e-3, "torso_velocity_noise_m_s": 5.0e-3,
                           "friction": {"low": 0.5, "high": 1.0},
                           "push": {"force_n": {"low": 0, "high": 800}, "duration_s": 0.1, "time_s": 0.1}}}
REPLAY = ["simulate", "tripod", "--periods", "1", "--duration-s", "0.5", "--backend", "mujoco"]


def _quiet(argv):
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        return cli.main(argv)


@pytest.fixture(scope="module")
def perturbed_sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp("replay")
    config = folder / "replay_sweep.yaml"
    config.write_text(yaml.safe_dump(SWEEP))
    out = folder / "sweep"
    assert _quiet(["sweep", str(config), "--out", str(out), "--quiet"]) == 0
    return config, out


def _rows(out):
    return list(csv.DictReader(open(out / "results.csv")))


def test_a_replayed_draw_reproduces_its_sweep_row(perturbed_sweep, tmp_path):
    """Draw d of the sweep's results.csv, replayed from the config and from summary.json: the same status and
    metrics within the file's print precision (%.6g: 6 significant digits), the push where the config put it.
    (Not always the same 6 digits: the JAX step vectorises a chunk of 8 rollouts and a single one differently,
    and a float32 metric may move by an ulp across a rounding boundary of the 6th digit.)"""
    config, out = perturbed_sweep
    rows = _rows(out)
    best = next(r for r in rows if r["rank"] == "1")["gain_set"]
    failing = [r for r in rows if r["gain_set"] == best and r["status"] != "ok"]
    assert failing and any(r["status"] == "ok" for r in rows if r["gain_set"] == best)  # a mixed set of draws
    cases = [(failing[0], ["--gains", str(out / "best_gains.json"), "--perturbations", str(config)]),
             (next(r for r in rows if r["reference"] == "1" and r["draw"] == "2"),
              ["--gain-set", "table3", "--perturbations", str(out / "summary.json")])]
    for row, options in cases:
        folder = tmp_path / f"draw{row['gain_set']}_{row['draw']}"
        assert _quiet([*REPLAY, *options, "--draw", row["draw"], "--out", str(folder)]) == 0
        metrics = json.load(open(folder / "metrics.json"))
        assert metrics["status"] == row["status"] and metrics["perturbations"]["draw"] == int(row["draw"])
        for key in ("x_rmse_m", "z_rmse_m", "survival_fraction", "roll_max_abs_rad", "pitch_max_abs_rad",
                    "torque_rms_nm", "torque_saturated_fraction", "joint_limit_steps", "progress_ratio"):
            assert np.isclose(metrics[key], float(row[key]), rtol=1e-5, atol=1e-12), (key, metrics[key], row[key])
        assert metrics["events"]["push_s"] == [0.1, 0.2]
        assert metrics["draw"]["push_time_s"] == 0.1 and 0 <= metrics["draw"]["push_force_n"] <= 800
        assert metrics["provenance"]["seed"] == 4
    # the best set's failing draw is the 747 N shove: a stance foot slides under it, inside the push
    shoved = json.load(open(tmp_path / f"draw{best}_{failing[0]['draw']}" / "metrics.json"))
    assert shoved["draw"]["push_force_n"] > 600 and 0.1 <= shoved["events"]["first_slip_s"] <= 0.2, shoved["events"]
    # Table 3 reaches a joint stop on this draw (results.csv counts the steps there); the event is its first one
    reference = json.load(open(tmp_path / "draw1_2" / "metrics.json"))
    assert reference["joint_limit_steps"] >= 10 and reference["events"]["first_joint_stop_joint"] in \
        {f"{leg}_{joint}" for leg in robot.LEG_NAMES for joint in ("hip", "knee")}


def test_the_sweep_report_and_summary_list_the_failing_draws(perturbed_sweep):
    config, out = perturbed_sweep
    rows = _rows(out)
    summary = json.load(open(out / "summary.json"))
    report = (out / "report.md").read_text()
    for key, gain_set in (("best", summary["best"]["gain_set"]), ("reference", summary["reference"]["gain_set"])):
        expected = [(int(r["draw"]), r["status"]) for r in rows if int(r["gain_set"]) == gain_set and r["status"] != "ok"]
        listed = summary["failing_draws"][key]
        assert [(e["draw"], e["status"]) for e in listed] == expected and expected
        assert all(e["scenario"] == "tripod" and e["scenario_index"] == 0 for e in listed)
        assert f"failing draws: tripod: {', '.join(f'{d} ({s})' for d, s in expected)}" in report
    first = summary["failing_draws"]["best"][0]
    assert (f"tecvp simulate tripod --periods 1 --duration-s 0.5 --gains best_gains.json --backend mujoco "
            f"--perturbations summary.json --draw {first['draw']}") in report


def test_a_draw_by_hand_is_draw_0_of_a_spec_with_that_seed(tmp_path):
    """`--perturb` sets each key to its value; `--seed` decides the push direction: the draw the run took is
    draw 0 of that spec, and the torso is shoved along it (a physical outcome: x moves with cos(heading))."""
    out = tmp_path / "by_hand"
    assert _quiet(["simulate", "tripod", "--periods", "1", "--duration-s", "0.4", "--backend", "mujoco", "--perturb",
                   "payload_kg=8,push.force_n=500,push.duration_s=0.1,push.time_s=0.1", "--seed", "5",
                   "--out", str(out)]) == 0
    metrics = json.load(open(out / "metrics.json"))
    spec = pert.make_spec(1, 5, {"payload_kg": 8.0, "push": {"force_n": 500.0, "duration_s": 0.1, "time_s": 0.1}})
    expected = pert.draws(spec, [0])
    assert metrics["draw"]["payload_kg"] == 8.0 and metrics["draw"]["push_force_n"] == 500.0
    assert np.float32(metrics["draw"]["push_direction_rad"]) == expected.push_direction_rad[0]
    assert metrics["perturbations"]["seed"] == 5 and metrics["events"]["push_s"] == [0.1, 0.2]
    heading = float(expected.push_direction_rad[0])
    traj = np.load(out / "trajectory.npz")
    t, x = traj["time"], traj["torso_pose"][:, 0]
    moved = x[np.searchsorted(t, 0.25)] - x[np.searchsorted(t, 0.1)]
    assert abs(np.cos(heading)) > 0.3, heading  # seed 5 shoves it backwards, mostly along -x: the check below means something
    assert np.sign(moved) == np.sign(np.cos(heading)) and abs(moved) > 0.002, (moved, heading)


@pytest.mark.parametrize("options,fragment", [
    (["--perturb", "gravity=2"], "--perturb: unknown key 'gravity'; allowed: payload_kg, payload_offset_m"),
    (["--perturb", "payload_kg=-1"], "--perturb: payload_kg: must be >= 0 and <= 200, got -1"),
    (["--perturb", "payload_kg"], "--perturb: 'payload_kg' must be KEY=VALUE"),
    (["--perturb", "latency_steps=1.5"], "--perturb: latency_steps: must be an integer, got 1.5"),
    (["--perturb", "push.time_s=1"], "--perturb: push.force_n: is missing"),
    (["--perturb", "friction=1,friction=2"], "--perturb: friction is given twice"),
    (["--perturb", "payload_kg=1", "--seed", "-1"], "--seed: must be >= 0"),
    (["--seed", "3"], "--seed: applies to --perturb only"),
    (["--draw", "1"], "--draw: needs --perturbations"),
    (["--perturbations", "SWEEP"], "--perturbations: give --draw N, the draw to replay (0-3)"),
    (["--perturbations", "SWEEP", "--draw", "4"], "--draw: must be in [0, 4)"),
    (["--perturbations", "SWEEP", "--draw", "0", "--perturb", "payload_kg=1"], "not both"),
    (["--perturbations", "NONE", "--draw", "0"], "has no perturbations section"),
    (["--perturbations", "BAD", "--draw", "0"], "bad.yaml: perturbations.payload_kg: must be >= 0"),
    (["--perturbations", "missing.yaml", "--draw", "0"], "--perturbations: missing.yaml: cannot read"),
    (["--duration-s", "0"], "--duration-s: 0.0 must be in (0, 2.5] s"),
])
def test_bad_replay_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, monkeypatch, options, fragment):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sweep.yaml").write_text(yaml.safe_dump(SWEEP))
    (tmp_path / "none.yaml").write_text(yaml.safe_dump({"scenarios": [{"name": "tripod"}]}))
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump({"perturbations": {"samples": 2, "payload_kg": -1}}))
    names = {"SWEEP": "sweep.yaml", "NONE": "none.yaml", "BAD": "bad.yaml"}
    argv = ["simulate", "tripod", "--periods", "1", "--backend", "mujoco", *[names.get(o, o) for o in options],
            "--out", "out"]
    assert cli.main(argv) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and fragment in err, err
    assert not (tmp_path / "out").exists() and not any(p.name.startswith(".tecvp-tmp") for p in tmp_path.iterdir())


@pytest.mark.slow
def test_robustness_lists_failing_draws_that_replay_to_their_status(tmp_path):
    config = tmp_path / "rob.yaml"
    config.write_text(yaml.safe_dump({
        "backend": "mujoco", "scenarios": [{"name": "tripod", "periods": 1, "duration_s": 0.4}], "batch_size": 64,
        "perturbations": {"samples": 6, "seed": 2, "payload_kg": {"low": 0, "high": 15},
                          "imu_rate_noise_rad_s": 5.0e-3, "latency_steps": {"low": 0, "high": 2},
                          "push": {"force_n": {"low": 0, "high": 900}, "duration_s": 0.1, "time_s": 0.1}}}))
    out = tmp_path / "rob"
    assert _quiet(["robustness", "tuned", "--config", str(config), "--out", str(out)]) == 0
    doc = json.load(open(out / "robustness.json"))
    failing = doc["failing_draws"]
    assert len(failing) == doc["samples"] - doc["status_counts"]["ok"] > 0
    report = (out / "report.md").read_text()
    assert f"- failing draws: {replay.failing_text(failing)}" in report and "--perturbations robustness.json" in report
    ok_draw = next(d for d in range(doc["samples"]) if d not in {e["draw"] for e in failing})
    for draw, status in ((failing[0]["draw"], failing[0]["status"]), (ok_draw, "ok")):
        folder = tmp_path / f"draw{draw}"
        assert _quiet(["simulate", "tripod", "--periods", "1", "--duration-s", "0.4", "--gain-set", "tuned",
                       "--backend", "mujoco", "--perturbations", str(out / "robustness.json"), "--draw", str(draw),
                       "--out", str(folder)]) == 0
        assert json.load(open(folder / "metrics.json"))["status"] == status


def test_failing_text_groups_by_scenario_and_slope_and_caps():
    entries = [{"scenario_index": 1, "scenario": "wheeled_slope", "variant": "all", "slope_deg": 10.0, "draw": d,
                "status": "nonfinite" if d == 7 else "fell"} for d in (7, 12)]
    entries += [{"scenario_index": 0, "scenario": "tripod", "variant": None, "slope_deg": 0.0, "draw": d,
                 "status": "fell"} for d in range(20)]
    assert replay.failing_text(entries[:3]) == "wheeled_slope/all 10 deg: 7 (nonfinite), 12 (fell); tripod: 0 (fell)"
    assert replay.failing_text(entries).endswith("tripod: 0 (fell), 1 (fell), 2 (fell), 3 (fell), 4 (fell), 5 (fell), "
                                                 "6 (fell), 7 (fell), 8 (fell), 9 (fell) ... and 10 more")
    assert replay.failing_text([]) == "none"
    rows = [{**e, "status": s} for e, s in zip(entries[:3], (4, 0, "joint_limit"))]
    assert [(e["draw"], e["status"]) for e in replay.failing_draws(rows)] == [(7, "nonfinite"), (0, "joint_limit")]


def _trajectory(steps, nq=3, nv=3):
    zeros = lambda *shape: np.zeros((steps, *shape), np.float32)  # noqa: E731
    return rollout.StepRecord(np.arange(steps, dtype=np.float32) * 1e-3, zeros(4), zeros(4), zeros(6), zeros(6),
                              zeros(), zeros(6), zeros(6, 2), zeros(13), zeros(nq), zeros(13), zeros(nv))


def test_first_joint_stop_and_first_nonfinite_name_the_first_step():
    traj = _trajectory(50)
    hip, knee = robot.paper_robot().leg_joint_range_rad[0]
    traj.joint_angles[30, 4, 1] = -(knee - 0.005)  # MR knee 5 mm-rad from its stop: counts (within 0.01 rad)
    traj.joint_angles[20, 2, 0] = hip - 0.02  # RF hip 0.02 rad away: does not
    traj.joint_angles[40, 0, 0] = hip  # a later stop
    assert events.first_joint_stop(traj.joint_angles) == (30, "MR_knee")
    assert events.first_nonfinite(traj) is None
    traj.qvel[44, 1] = np.inf
    traj.torques[37, 0] = np.nan  # the controller's torques went NaN before the state did
    assert events.first_nonfinite(traj) == 37
    push = np.zeros((50, 3))
    push[12:17, 0] = 60.0
    assert events.push_interval(push) == [0.012, 0.017] and events.push_interval(np.zeros((50, 3))) is None


def test_a_replay_line_quotes_the_robot_files_path():
    """A robot file's path is the user's: in the replay line it stays one shell word, spaces and quotes included."""
    import shlex

    from tecvp_jax.tuning import replay

    path = "/tmp/my robots/it's.yaml"
    line = replay.replay_command({"slope_deg": 0.0, "draw": 3}, {"name": "tripod", "periods": 1}, "mujoco",
                                 "test_draws.json", "--gains best_gains.json", robot_file=path)
    words = shlex.split(line)
    assert words[words.index("--robot") + 1] == path


def test_a_replay_lines_robot_file_is_named_from_the_folder_it_runs_in(tmp_path, monkeypatch):
    """The line runs in the tune's folder: ``--robot`` is the robot file's path from there, not the path of the
    machine the tune ran on."""
    from tecvp_jax.tuning import failures

    monkeypatch.chdir(tmp_path)
    assert failures.replay_robot_path("tests/data/robots/long_shank.yaml", "sweeps/mission_long_shank") == \
        os.path.join("..", "..", "tests", "data", "robots", "long_shank.yaml")
    assert failures.replay_robot_path("robot.yaml", ".") == "robot.yaml"
