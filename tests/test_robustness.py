"""``tecvp robustness``: margins that separate a fragile optimum from a robust gain set, and a deterministic
report (the same config and seed give the same numbers)."""

from __future__ import annotations

import contextlib
import io
import json
import os

import pytest
import yaml

from tecvp_jax import cli
from tecvp_jax.control import gains
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.store import gains_io

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FRAGILE = os.path.join(ROOT, "sweeps", "tripod_grid", "best_gains.json")  # K = 5000: the nominal sweep's best
CONFIG = {"backend": "mujoco", "scenarios": [{"name": "tripod", "periods": 1, "duration_s": 1.5}], "batch_size": 64,
          "objective": {"aggregate": {"method": "cvar", "alpha": 0.25}},
          "perturbations": {"samples": 4, "seed": 3, "latency_steps": {"low": 0, "high": 1},
                            "payload_kg": {"low": 0, "high": 10}, "joint_angle_noise_rad": 1.0e-4}}


def _robustness(tmp_path, gains_file, out, extra=()):
    config = tmp_path / "robust.yaml"
    config.write_text(yaml.safe_dump(CONFIG))
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert cli.main(["robustness", str(gains_file), *extra, "--config", str(config), "--out", str(out)]) == 0
    if not os.path.exists(os.path.join(out, "robustness.json")):
        return None  # several files: a folder each
    return json.load(open(os.path.join(out, "robustness.json")))


def _robot_with_period(folder, period_s):
    """The paper robot's file with ``control.period_s`` set to ``period_s``, written into ``folder``, loaded."""
    from tecvp_jax.model import robot as robot_lib

    raw = yaml.safe_load(open(os.path.join(ROOT, "configs", "robots", "paper_hexapod.yaml"), encoding="utf-8"))
    raw["name"], raw["control"]["period_s"] = f"paper_hexapod_{period_s * 1e3:g}ms", period_s
    path = os.path.join(folder, f"robot_{period_s * 1e3:g}ms.yaml")
    with open(path, "w", encoding="utf-8") as handle:
        yaml.safe_dump(raw, handle)
    return robot_lib.Robot.load(path)


@pytest.fixture(scope="module")
def tuned_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("gains") / "tuned.json"
    gains_io.save_gains(str(path), gains.tuned_gains())
    return path


@pytest.mark.slow
def test_margins_tell_the_fragile_optimum_from_the_tuned_gains(tmp_path, tuned_file):
    """The nominal sweep's K = 5000 falls with 1 ms of delay (delay margin 0) where `tuned` (K = 25) stands
    several ms; both survive the nominal robot and some range of the stance-gain factor around 1."""
    tuned = _robustness(tmp_path, tuned_file, tmp_path / "tuned", ["--json", str(tmp_path / "copy.json")])
    fragile = _robustness(tmp_path, FRAGILE, tmp_path / "fragile")
    for doc in (tuned, fragile):
        assert doc["schema"] == "tecvp-robustness/1" and doc["samples"] == 4 and doc["nominal_status"] == "ok"
        assert {"success_rate", "delay_margin_ms", "gain_margin_low", "gain_margin_high", "metrics",
                "per_axis"} <= set(doc)
        assert set(doc["metrics"]["x_rmse_m"]) == {"mean", "cvar", "worst"}
        assert doc["metrics"]["x_rmse_m"]["mean"] <= doc["metrics"]["x_rmse_m"]["cvar"] <= doc["metrics"]["x_rmse_m"]["worst"]
        assert doc["gain_margin_low"] <= 1.0 <= doc["gain_margin_high"]
        assert doc["compilations"] == {"tripod": 1}
        assert set(doc["per_axis"]) == {"latency_steps", "latency_steps@low", "payload_kg", "payload_kg@low",
                                        "joint_angle_noise_rad"}
    assert fragile["delay_margin_ms"] == 0.0 and fragile["per_axis"]["latency_steps"]["success_rate"] == 0.0
    assert tuned["delay_margin_ms"] >= 2.0 and tuned["per_axis"]["latency_steps"]["success_rate"] == 1.0
    assert tuned["success_rate"] > fragile["success_rate"]
    assert tuned["analytic"]["delay_margin_tripod_ms"] > 5 > 0.5 > fragile["analytic"]["delay_margin_tripod_ms"]
    assert json.load(open(tmp_path / "copy.json")) == tuned
    assert {"report.md", "robustness.png", "provenance.json"} <= set(os.listdir(tmp_path / "tuned"))


@pytest.mark.slow
def test_robustness_is_deterministic_and_compares_several_files_on_the_same_draws(tmp_path, tuned_file):
    """One file alone, then two side by side: the tuned file's numbers are the same bit for bit (same config
    and seed), and comparison.md sets both in one table."""
    alone = _robustness(tmp_path, tuned_file, tmp_path / "a")
    _robustness(tmp_path, tuned_file, tmp_path / "b", [FRAGILE])
    together = json.load(open(tmp_path / "b" / "tuned" / "robustness.json"))
    for doc in (alone, together):
        doc.pop("provenance")
    assert alone == together
    table = json.load(open(tmp_path / "b" / "comparison.json"))
    assert [r["label"] for r in table["rows"]] == ["tuned", "tripod_grid"]
    assert table["rows"][0]["delay_margin_ms"] == alone["delay_margin_ms"]
    text = (tmp_path / "b" / "comparison.md").read_text()
    assert "| tuned |" in text and "| tripod_grid |" in text and "| delay margin | gain margin |" in text
    lean = _robustness(tmp_path, tuned_file, tmp_path / "c", ["--axis-samples", "0"])
    assert lean["per_axis"] == {} and "left out (`--axis-samples 0`)" in (tmp_path / "c" / "report.md").read_text()
    lean.pop("provenance")
    for key in ("success_rate", "delay_margin_ms", "gain_margin_low", "gain_margin_high", "metrics", "scenarios"):
        assert lean[key] == alone[key], key


def test_robustness_refuses_bad_input_in_one_line(tmp_path, tuned_file):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**CONFIG, "perturbations": {"samples": 2, "latency_steps": -1}}))
    for argv, expected in ((["robustness", str(tuned_file), "--config", str(bad)], "perturbations.latency_steps"),
                           (["robustness", str(tuned_file), "--samples", "0"], "--samples: must be 1-10000"),
                           (["robustness", str(tuned_file), "--axis-samples", "-1"], "--axis-samples: must be 0-1000"),
                           (["robustness", str(tmp_path / "absent.json")], "absent.json")):
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = cli.main([*argv, "--out", str(tmp_path / "never")])
        lines = err.getvalue().strip().splitlines()
        assert code == cli.EXIT_BAD_INPUT and len(lines) == 1 and expected in lines[0], lines
        assert not (tmp_path / "never").exists()


def test_compare_under_perturbations_uses_the_same_draws_for_both(tmp_path):
    """`tecvp compare --perturbations`: the file's gains and Table 3 on the same draws, success rates side
    by side; Table 3's stance loop is unstable (Routh margin 0.03), so it fails on every draw."""
    pert_file = tmp_path / "pert.yaml"
    pert_file.write_text(yaml.safe_dump({"perturbations": CONFIG["perturbations"],
                                         "objective": {"aggregate": {"method": "worst"}}}))
    out = tmp_path / "cmp"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(io.StringIO()):
        assert cli.main(["compare", FRAGILE, "--perturbations", str(pert_file), "--backend", "mujoco",
                         "--out", str(out)]) == 0
    doc = json.load(open(out / "compare.json"))
    result = doc["results"][0]
    assert [r["draw"] for r in result["rollouts"][0]] == [r["draw"] for r in result["rollouts"][1]] == [0, 1, 2, 3]
    assert result["success_rate"][1] == 0.0 and doc["objective_spec"]["aggregate"]["method"] == "worst"
    assert result["objective"][0] == max(r["objective"] for r in result["rollouts"][0])
    assert "success rate" in printed.getvalue() and doc["perturbations"]["samples"] == 4


def test_wilson_interval_matches_the_textbook_values():
    from tecvp_jax.tuning import robustness

    low, high = robustness.wilson_interval(8, 10)  # Wilson (1927); e.g. Newcombe 1998, table I: 0.4902-0.9433
    assert abs(low - 0.4902) < 1e-4 and abs(high - 0.9433) < 1e-4
    low, high = robustness.wilson_interval(64, 64)
    assert high == 1.0 and abs(low - 0.9434) < 1e-4  # all ok still leaves 5.7 % of doubt
    assert robustness.wilson_interval(0, 5)[0] == 0.0


@pytest.mark.parametrize("period_s", [0.001, 0.002], ids=["1ms", "2ms"])
def test_per_scenario_rows_count_each_scenarios_draws_and_margins_alone(tmp_path, period_s):
    """Two scenarios: success, Wilson interval, CVaR and delay margin are each scenario's own (a scenario that
    fails from 3 steps on does not lower the other's margin); the margins are in ms, the steps times the robot's
    control period (a 2 ms robot's 6 steps are 12 ms)."""
    from tecvp_jax.tuning import config as config_lib
    from tecvp_jax.tuning import robustness

    robot = _robot_with_period(tmp_path, period_s)

    scenarios = [config_lib.Scenario(name="tripod"), config_lib.Scenario(name="wheeled_slope", variant="all")]
    parts = {"draws": [], "delay": [], "gain": [], "axis": []}
    for d in range(4):
        parts["draws"].append({"scenario": 0, "slope_deg": 0.0, "label": d, "status": 0, "x_rmse_m": 0.001 * (d + 1),
                               "z_rmse_m": 0.002})
        parts["draws"].append({"scenario": 1, "slope_deg": 8.0, "label": d, "status": 3 if d == 2 else 0,
                               "x_rmse_m": 0.01, "z_rmse_m": 0.001})
    for k in range(robustness.max_delay_steps(robot) + 1):
        parts["delay"].append({"scenario": 0, "slope_deg": 0.0, "label": k, "status": 0 if k < 7 else 1})
        parts["delay"].append({"scenario": 1, "slope_deg": 8.0, "label": k, "status": 0 if k < 3 else 2})
    rows = robustness._scenario_rows(scenarios, parts, alpha=0.25, robot=robot)
    assert [(r["scenario"], r["slope_deg"], r["ok"], r["draws"]) for r in rows] == [("tripod", 0.0, 4, 4),
                                                                                   ("wheeled_slope", 8.0, 3, 4)]
    assert rows[1]["success_rate"] == 0.75
    assert (rows[1]["success_rate_low95"], rows[1]["success_rate_high95"]) == robustness.wilson_interval(3, 4)
    assert rows[0]["x_rmse_m_cvar"] == 0.004  # the worst quarter of 1-4 mm
    period_ms = 1e3 * period_s
    assert rows[0]["delay_margin_ms"] == 6 * period_ms and rows[1]["delay_margin_ms"] == 2 * period_ms
    assert robustness.scenario_name(rows[1]) == "wheeled_slope/all 8 deg"


def test_delays_convert_through_the_robots_control_period(tmp_path):
    """The delay search is declared once in ms (config.MAX_DELAY_MS) and run in control periods: 20 steps on
    the 1 ms paper robot, 10 on a 2 ms one; a bound rounds up (at least that delay), a search's end down."""
    from tecvp_jax.tuning import config as config_lib
    from tecvp_jax.tuning import experiment, robustness

    two = _robot_with_period(tmp_path, 0.002)
    assert experiment.control_period_ms(None) == 1.0 and experiment.control_period_ms(two) == 2.0
    assert robustness.max_delay_steps(None) == config_lib.MAX_DELAY_MS == 20 and robustness.max_delay_steps(two) == 10
    assert (experiment.delay_steps(3, two), experiment.delay_steps(3, two, whole="down")) == (2, 1)
    assert experiment.delay_steps(4, two) == experiment.delay_steps(4, two, whole="down") == 2
    assert robustness.delay_ms(3, two) == 6.0 and robustness.delay_ms(3, None) == 3.0
    assert robustness.search_spec(pert.make_spec(1, 0, {}), two).get("latency_steps").high == 10


def test_a_2_ms_robots_delay_margin_is_its_steps_times_2_ms(tmp_path, capsys):
    """`tecvp robustness` on the paper robot with a 2 ms control period: the delay scan runs 0-10 control periods,
    each labelled twice its steps in ms, and the margin [ms] is 2 x the last step of the ok run from 0 (it was the
    step count labelled ms); the tune's selection search on the same robot says the same margin. The run prints a
    line per phase as it goes (it printed nothing until the end)."""
    from tecvp_jax.tuning import robustness, selection

    robot = _robot_with_period(tmp_path, 0.002)
    robot_path = os.path.join(tmp_path, "robot_2ms.yaml")
    config = tmp_path / "robust.yaml"
    config.write_text(yaml.safe_dump({**CONFIG, "scenarios": [{"name": "tripod", "periods": 1, "duration_s": 0.6}],
                                      "perturbations": {"samples": 1, "seed": 3}}))
    out = tmp_path / "out"
    assert cli.main(["robustness", "tuned", "--config", str(config), "--robot", robot_path, "--axis-samples", "0",
                     "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    doc = json.load(open(out / "robustness.json"))
    assert doc["control_period_ms"] == 2.0
    assert [s["delay_steps"] for s in doc["delay_scan"]] == list(range(11))
    assert all(s["delay_ms"] == 2.0 * s["delay_steps"] for s in doc["delay_scan"])
    ok_run = next((k for k, s in enumerate(doc["delay_scan"]) if not s["ok"]), 11) - 1
    assert 0 < ok_run < 10  # stands without delay, fails within the search
    assert doc["delay_margin_ms"] == 2.0 * ok_run == doc["per_scenario"][0]["delay_margin_ms"]
    margin = f"{doc['delay_margin_ms']:g} ms"
    assert f"**delay margin {margin}**" in (out / "report.md").read_text()
    assert "searched 0-20 ms in steps of the 2 ms control period" in (out / "report.md").read_text()
    assert f"delay margin {margin};" in printed
    progress = [line for line in printed.splitlines() if line.startswith("robustness tuned ")]
    assert progress[0].startswith("robustness tuned 1 scenario run(s) on mujoco, each 1 draws, 11 delays (0-20 ms), "
                                  "21 gain factors, ")  # a line per phase, before the first rollout and after each
    assert progress[1].startswith("robustness tuned [1/1] tripod: 33 rollouts, 1/1 draws ok, ")
    assert all(line.endswith(" s") for line in progress) and len(progress) == 2
    exp, _ = robustness.load_setup(str(config), None, None, robot_path)
    assert exp.robot_value == robot
    flat = exp.space.layout.flatten(gains.scaled_gains(gains.tuned_gains(), robot))
    assert selection.delay_margins(exp, flat[None], None, 1.0, nominal=True) == [doc["delay_margin_ms"]]
