"""Robust gains for any robot from one command (issue 28): the mission recipe and its resolution for a robot
file, bounds relative to the base, feasibility-first ranking, successive halving over draws, IPOP restarts of
the cmaes package, early-stopped rollouts, and a tiny tune with all of them that resumes to the same result."""

from __future__ import annotations

import filecmp
import json
import os

import numpy as np
import pytest

from tecvp_jax import cli
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.store import gains_io
from tecvp_jax.tuning import config, experiment, halving, selection, tune, tune_checkpoint, tuners
from tecvp_jax.tuning import evaluate as ev

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMPACT = os.path.join(ROOT, "configs", "robots", "compact_hexapod.yaml")
MISSION = os.path.join(ROOT, "configs", "mission.yaml")


def _write(path, text):
    path.write_text(text)
    return str(path)


# ------------------------------------------------------------------------------------- the recipe

def test_the_shipped_mission_config_is_the_recipe_and_names_no_robot():
    assert filecmp.cmp(MISSION, config.recipe_path("mission"), shallow=False)
    raw, _ = config.read_config_file(MISSION)
    assert "robot" not in raw and raw["perturbations"]["scale_with_robot"] is True
    assert all(set(p) & {"span", "factors"} and not set(p) & {"low", "high"} for p in raw["gain_space"]["parameters"])
    assert {s["name"] for s in raw["scenarios"]} == {"tripod", "switching", "wheeled_slope"}
    assert raw["slopes_deg"] == [0, 4, 8, 12]
    assert raw["tune"]["constraints"] == {"min_success_rate": 0.95, "min_delay_margin_ms": 4, "min_routh_margin": 1.0,
                                         "delay_margin_on": "nominal"}


def test_the_recipe_resolves_for_a_robot_file_scaled_to_it():
    """The one command's config (the recipe, --robot): bounds around that robot's carried-over tuned set,
    the perturbation ranges and force targets scaled with its weight and size."""
    paper, _ = experiment.load_config(config.recipe_path("mission"), need_tune=True)
    compact, _ = experiment.load_config(config.recipe_path("mission"), need_tune=True, robot_path=COMPACT)
    robot = compact.robot_value
    assert robot.name == "compact_hexapod" and paper.robot_value.name == "paper_hexapod"
    tuned = compact.space.layout.flatten(gains_lib.named_gain_set("tecvp", "tuned", robot)[0])
    spans = {p.gain: p.span for p in compact.config.gain_space.parameters}
    for d in compact.space.dimensions:
        base = tuned[d.indices[0]]
        assert d.relative == "span"
        np.testing.assert_allclose([d.low, d.high], [base / spans[d.gain], base * spans[d.gain]], rtol=1e-12)
    kd_paper = next(d for d in paper.space.dimensions if d.gain == "Kd")
    kd_compact = next(d for d in compact.space.dimensions if d.gain == "Kd")
    np.testing.assert_allclose(kd_compact.high / kd_paper.high, robot.weight_scale, rtol=1e-6)  # N s/m x weight
    ranges_p, ranges_c = dict(paper.perturbation_spec.ranges), dict(compact.perturbation_spec.ranges)
    np.testing.assert_allclose(ranges_c["payload_kg"].high, 15.0 * robot.weight_scale)
    np.testing.assert_allclose(ranges_c["push.force_n"].high, 100.0 * robot.weight_scale)
    np.testing.assert_allclose(ranges_c["payload_offset_m"].high, 0.1 * robot.size_scale)
    assert ranges_c["friction"] == ranges_p["friction"] and ranges_p["payload_kg"].high == 15.0
    np.testing.assert_allclose(compact.config.objective.active_wheel_min_force_n, 50.0 * robot.weight_scale)


def test_extends_changes_parts_of_the_recipe(tmp_path):
    path = _write(tmp_path / "mine.yaml", "extends: mission\nslopes_deg: [0, 12]\ntune: {iterations: 3}\n")
    exp, sha = experiment.load_config(path, need_tune=True, robot_path=COMPACT)
    cfg = exp.config
    assert cfg.name == "mine" and cfg.slopes_deg == [0.0, 12.0] and cfg.tune.iterations == 3
    assert cfg.tune.method == "cmaes" and cfg.tune.ranking == "feasibility_first"  # the rest is the recipe's
    assert cfg.tune.validation.samples == 16 and cfg.perturbations.scale_with_robot
    _, recipe_sha = config.read_config_file(config.recipe_path("mission"))
    _, file_sha = config.read_config_file(path)
    assert sha not in (recipe_sha, file_sha)  # a checkpoint of one never resumes the other
    bad = _write(tmp_path / "bad.yaml", "extends: everything\n")
    with pytest.raises(config.ConfigError, match=r"^extends: .*allowed: mission"):
        experiment.load_config(bad, need_tune=True)


def test_the_held_out_config_is_the_recipes_mix_on_draws_no_tune_saw():
    """configs/mission_heldout.yaml, as `tecvp robustness` reads it: the recipe's scenarios and ranges scaled to
    the robot, 64 draws of seed 4000."""
    from tecvp_jax.tuning import robustness

    held, _ = robustness.load_setup(os.path.join(ROOT, "configs", "mission_heldout.yaml"), None, None, COMPACT)
    recipe, _ = experiment.load_config(config.recipe_path("mission"), need_tune=True, robot_path=COMPACT)
    assert held.config.backend == "mujoco"
    assert [s.name for s in held.config.scenarios] == [s.name for s in recipe.config.scenarios]
    assert held.config.slopes_deg == recipe.config.slopes_deg
    assert held.perturbation_spec.ranges == recipe.perturbation_spec.ranges
    assert (held.perturbation_spec.samples, held.perturbation_spec.seed) == (64, 4000)
    assert 4000 not in (recipe.config.perturbations.seed, recipe.config.tune.validation.seed, recipe.config.tune.test.seed)


def test_tune_without_a_config_refuses_a_users_folder_before_any_work(tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    assert cli.main(["tune", "--robot", COMPACT, "--out", str(folder), "--quiet"]) == 2
    assert "tecvp did not write" in capsys.readouterr().err
    assert os.listdir(folder) == ["notes.txt"]


# ------------------------------------------------------------------------------------- relative bounds

BOUNDS = """name: rel
backend: mujoco
gain_space:
  base: tuned
  parameters:
    - {{gain: K, {k}}}
    - {{gain: Kks, factors: [0.5, 100]}}
    - {{gain: Kd, low: 100, high: 3000}}
"""


def test_relative_bounds_travel_with_the_base_and_absolute_ones_stay(tmp_path):
    path = _write(tmp_path / "rel.yaml", BOUNDS.format(k="span: 10"))
    for robot in (None, COMPACT):
        exp, _ = experiment.load_config(path, robot_path=robot)
        base = exp.space.base
        k, kks, kd = exp.space.dimensions
        np.testing.assert_allclose([k.low, k.high], [base[k.indices[0]] / 10, base[k.indices[0]] * 10])
        np.testing.assert_allclose([kks.low, kks.high], [base[kks.indices[0]] * 0.5, base[kks.indices[0]] * 100])
        assert (kd.low, kd.high, kd.relative) == (100.0, 3000.0, None)
    note = tune.gs.bound_note(tune.gs.bound_hits(exp.space, np.array([k.high, kks.low, 200.0])))
    assert "gain_space.parameters[0].span" in note and "gain_space.parameters[1].factors" in note


@pytest.mark.parametrize("k,message", [
    ("span: 10, low: 1", "give the bounds one way"),
    ("low: 1", r"parameters\[0\]\.high: give both low and high"),
    ("factors: [2, 1]", r"factors: \[a, b\] needs a < b"),
    ("span: 0.5", r"span: must be > 1"),
])
def test_bounds_given_two_ways_or_half_are_refused_in_one_line(tmp_path, k, message):
    path = _write(tmp_path / "rel.yaml", BOUNDS.format(k=k))
    with pytest.raises(config.ConfigError, match=message) as error:
        experiment.load_config(path)
    assert "\n" not in str(error.value)


# ------------------------------------------------------------------------------------- stages

STAGES = """extends: mission
tune:
  stages: [{stage}]
"""


def test_the_recipes_stages_screen_each_family_alone_on_its_scenarios():
    exp, _ = experiment.load_config(MISSION, need_tune=True, robot_path=COMPACT)
    cfg = exp.config
    exp = exp._replace(space=tune.tuning_space(exp))
    cfg = exp.config
    legged, wheeled = cfg.tune.stages  # the legged gains first: the wheeled stage's switching runs on them
    theta0 = tune.start_theta(exp)
    thetas = tune.stage_thetas(exp, wheeled, theta0)
    idx = tune.stage_dimensions(exp, wheeled)
    assert [exp.space.labels[j] for j in idx] == ["Ks", "Kds", "Kks"] and len(thetas) == wheeled.count + 1
    np.testing.assert_array_equal(thetas[0], theta0)
    others = np.setdiff1d(np.arange(exp.space.ndim), idx)
    np.testing.assert_array_equal(thetas[:, others], np.repeat(theta0[None, others], len(thetas), 0))
    assert (thetas[1:, idx] >= exp.space.log_low[idx]).all() and (thetas[1:, idx] <= exp.space.log_high[idx]).all()
    assert len(np.unique(thetas[1:, idx], axis=0)) == wheeled.count  # distinct points of the family's box
    assert [s.name for s in tune.stage_config(exp, wheeled).config.scenarios] == ["switching"] + ["wheeled_slope"] * 3
    assert [s.name for s in tune.stage_config(exp, legged).config.scenarios] == ["tripod", "switching"]
    offsets = [tune.stage_draw_offset(exp, k) for k in range(2)]  # after every iteration's and the screen's draws
    assert offsets == [(cfg.tune.iterations + 1) * 4, (cfg.tune.iterations + 2) * 4]


@pytest.mark.parametrize("stage,message", [
    ("{name: w, gains: [Kvmck], scenarios: [tripod], count: 3, first_samples: 1}", r"stages\[0\]\.gains: names Kvmck, not in gain_space\.parameters \(allowed: K, Kd"),
    ("{name: w, gains: [Ks], scenarios: [tripod], count: 3, first_samples: 9}",
     r"stages\[0\]\.first_samples: must be at most perturbations\.samples \(4\)"),
    ("{name: w, gains: [Ks, Ks], scenarios: [tripod], count: 3, first_samples: 1}", r"gains: lists a name twice"),
    ("{name: w, gains: [Ks], scenarios: [tripod], count: 3, first_samples: 1}, "
     "{name: w, gains: [K], scenarios: [tripod], count: 3, first_samples: 1}", r"repeats the stage name 'w'"),
])
def test_a_stage_that_names_what_the_config_does_not_search_or_run_is_refused_in_one_line(tmp_path, stage, message):
    path = _write(tmp_path / "stages.yaml", STAGES.format(stage=stage))
    with pytest.raises(config.ConfigError, match=message) as error:
        experiment.load_config(path, need_tune=True)
    assert "\n" not in str(error.value)


def test_a_stage_on_a_scenario_the_config_does_not_run_names_the_allowed_ones(tmp_path):
    path = _write(tmp_path / "stages.yaml", STAGES.format(stage="{name: w, gains: [Ks], scenarios: [tripod], "
                                                                 "count: 3, first_samples: 1}")
                  + "scenarios: [{name: switching}]\n")
    with pytest.raises(config.ConfigError, match=r"scenarios: names tripod, not in scenarios \(allowed: switching\)"):
        experiment.load_config(path, need_tune=True)



def test_feasibility_first_ranks_by_shortfall_then_status_then_objective():
    objective = np.array([0.1, 5.0, 1.0, np.nan, 2.0])
    shortfall = np.array([0.5, 0.0, 0.0, 0.0, 0.25])
    status = np.array([0, 0, 0, 0, 3])
    order = np.argsort(halving.rank_values(objective, shortfall, status), kind="stable")
    assert order.tolist() == [2, 1, 3, 4, 0]  # feasible by objective (nan last), then the least short


def test_the_rungs_double_the_draws_and_halve_the_sets():
    assert halving.plan(16, 2, 8) == [halving.Rung(2, 16), halving.Rung(4, 8), halving.Rung(8, 4)]
    assert halving.plan(5, 1, 3) == [halving.Rung(1, 5), halving.Rung(2, 3), halving.Rung(3, 2)]
    assert halving.plan(7, 4, 4) == [halving.Rung(4, 7)]


class _Scored:
    """What ``race`` reads of a ``Scored``: a gain set's objective is the mean of its draws' values, its
    success rate their share of values below 1."""

    def __init__(self, rows, evaluation):
        values = evaluation.metrics["value"]
        self.objective = np.array([values[evaluation.gain_set == g].mean() for g in range(len(rows))])
        ok = np.array([(values[evaluation.gain_set == g] < 1.0).mean() for g in range(len(rows))])
        self.worst_scenario_success_rate = ok
        self.rank_status = np.where(ok >= 0.75, 0, 3)


def _fake_race(quality, rungs, calls):
    """Race gain sets whose draw d scores ``quality + noise(d)``; ``calls`` records (rows, first, count)."""

    def evaluate(rows, first, count):
        calls.append((len(rows), first, count))
        g = np.repeat(np.arange(len(rows)), count)
        d = np.tile(np.arange(first, first + count), len(rows))
        value = rows[g, 0] + 0.1 * np.sin(3.0 * d)
        return ev.Evaluation(g, np.zeros(len(g), np.int64), np.zeros(len(g)), {"value": value}, len(g), 1, len(g),
                             len(g), 0, d)

    return halving.race(np.asarray(quality, np.float64)[:, None], rungs, evaluate, _Scored, 0.75)


def test_a_race_keeps_the_better_half_on_new_draws_only_and_ranks_the_finalists_first():
    quality = np.array([0.9, 0.1, 1.5, 0.5, 0.2, 2.0, 0.7, 0.3])
    calls = []
    raced = _fake_race(quality, halving.plan(8, 1, 4), calls)
    assert calls == [(8, 0, 1), (4, 1, 1), (2, 2, 2)]  # each rung only the draws its survivors have not seen
    assert raced.rollouts == 8 + 4 + 4
    assert raced.order[:2].tolist() == [1, 4] and sorted(raced.order.tolist()) == list(range(8))
    assert raced.full.tolist() == [i in (1, 4) for i in range(8)]
    assert raced.draws.tolist() == [1, 4, 1, 2, 4, 1, 1, 2]
    np.testing.assert_allclose(raced.objective[1], 0.1 + 0.1 * np.sin(3.0 * np.arange(4)).mean())
    assert raced.shortfall[5] == 0.75 and raced.status[5] == 3  # 2.0 fails its draw
    again = _fake_race(quality, halving.plan(8, 1, 4), [])
    for a, b in zip(raced[:6], again[:6]):
        np.testing.assert_array_equal(a, b)


# ----------------------------------------------------------------------------------- IPOP restarts

def _ipop(restarts, iterations=40):
    d = 3
    s = tuners.IpopSettings(4, 0.5, 7, np.full(d, -5.0), np.full(d, 5.0), iterations, restarts, False)
    return tuners.make_ipop(s), s


def _sphere(thetas):
    return tuners.Fitness(np.sum((thetas - 1.0) ** 2, axis=1), np.zeros(len(thetas), np.int64))


def test_ipop_restarts_double_the_population_and_the_state_is_a_checkpoint():
    """On a plateau (every point the same value) the library's run stops (its tolfun) and IPOP restarts it
    from the best point with twice the population; on the sphere it converges without a restart."""
    tuner, s = _ipop(restarts=2, iterations=60)
    state = tuner.init(np.zeros(3))
    sizes = []
    for _ in range(s.iterations):
        thetas = tuner.ask(state)
        assert np.array_equal(thetas, tuner.ask(state))  # ask is a pure function of the state
        sizes.append(len(thetas))
        flat = tuners.Fitness(np.ones(len(thetas)), np.zeros(len(thetas), np.int64))
        state = tuner.step(state, flat)
    assert state.restart >= 1 and sizes[0] == 4 and 8 in sizes and state.run_start > 0
    stored = tuners.leaves(state)
    back = tuners.from_leaves(tuner.init(np.zeros(3)), stored)
    assert np.array_equal(tuner.ask(back), tuner.ask(state))
    other, s = _ipop(restarts=2, iterations=40)
    sphere = other.init(np.zeros(3))
    for _ in range(s.iterations):
        sphere = other.step(sphere, _sphere(other.ask(sphere)))
    assert sphere.restart == 0 and sphere.best.objective < 1e-3
    stored = tuners.leaves(state)
    back = tuners.from_leaves(tuner.init(np.zeros(3)), stored)
    assert np.array_equal(tuner.ask(back), tuner.ask(state))


def test_the_library_follows_the_order_it_is_given():
    """With ``Fitness.order`` (a race, feasibility ranking) CMA-ES ranks by that order, not by objective."""
    tuner, _ = _ipop(restarts=0)
    state = tuner.init(np.zeros(3))
    thetas = tuner.ask(state)
    fitness = _sphere(thetas)
    reverse = fitness._replace(order=np.argsort(-fitness.objective))
    assert not np.allclose(tuner.step(state, fitness).mean, tuner.step(state, reverse).mean)
    by_order = fitness._replace(order=np.argsort(fitness.objective))
    np.testing.assert_array_equal(tuner.step(state, fitness).mean, tuner.step(state, by_order).mean)


# ----------------------------------------------------------------------------------- early stop

def test_early_stopped_rollouts_report_what_the_full_ones_do():
    """Table 3 falls in the tripod, tuned stands: stepping the fallen ones no more changes no status and no
    criterion (only progress_ratio, measured where the robot fell)."""
    exp, _ = experiment.load_config(config.recipe_path("mission"), need_tune=True)
    layout = exp.space.layout
    flat = np.stack([layout.flatten(gains_lib.tuned_gains()), layout.flatten(gains_lib.table3_gains())] * 2)
    spec = exp.perturbation_spec
    scen = [config.Scenario(name="tripod", periods=1, duration_s=1.6)]
    runs = [ev.evaluate("tecvp", scen, [0.0], flat, 8, backend="mujoco", perturbations=spec,
                        draw_spec=spec._replace(samples=2), stop_fallen=stop).metrics for stop in (False, True)]
    assert runs[0]["status"].tolist() == runs[1]["status"].tolist()
    assert runs[0]["fell"].tolist() == [False, False, True, True] * 2
    for key in runs[0]:
        if key != "progress_ratio":
            np.testing.assert_array_equal(runs[0][key], runs[1][key], err_msg=key)


# ------------------------------------------------------------------- a tiny tune with all of it

TINY = """extends: mission
scenarios:
  - {name: tripod, periods: 1, duration_s: 0.3}
slopes_deg: [0]
gain_space:
  parameters:
    - {gain: K, span: 30}
    - {gain: Kd, factors: [0.1, 3]}
perturbations: {samples: 2}
batch_size: 8
tune:
  iterations: 2
  es: {population: 3}
  cmaes: {restarts: 1}
  halving: {first_samples: 1}
  screen: {count: 3, first_samples: 1}
  stages: [{name: stance, gains: [K], scenarios: [tripod], count: 3, first_samples: 1}]
  validation: {samples: 2, candidates: 2, finalists: 1, max_delay_ms: 2}
  test: {samples: 2}
  constraints: {min_success_rate: 0.5, min_delay_margin_ms: 1, min_routh_margin: 0.01}
  at_delay_bound: false   # the recipe tunes at the bound too; the counts below are the mix's draws alone
"""


@pytest.fixture(scope="module")
def tiny_mission(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mission")
    path = _write(folder / "tiny_mission.yaml", TINY)
    out = str(folder / "run")
    assert cli.main(["tune", path, "--out", out, "--quiet"]) == 0
    return path, out


def test_a_tiny_mission_tune_screens_races_and_says_whether_it_met_the_constraints(tiny_mission):
    _, out = tiny_mission
    doc = json.load(open(os.path.join(out, "best_gains.json")))
    rows = open(os.path.join(out, "history.csv")).read().splitlines()
    assert [r.split(",")[:3] for r in rows[1:]] == [["cmaes", "1", "6"], ["cmaes", "2", "12"]]  # 4 + 2 rollouts
    verdict = doc["test"]["verdict"]
    assert isinstance(doc["test"]["constraints_met"], bool) and len(doc["test"]["scenarios"]) == 1
    assert verdict.startswith("The exported gains met every" if doc["test"]["constraints_met"]
                              else "The exported gains did NOT meet")
    row = doc["test"]["scenarios"][0]
    assert row["trials"] == 2 and 0.0 <= row["wilson_low"] <= row["success_rate"] <= row["wilson_high"] <= 1.0
    report = open(os.path.join(out, "report.md")).read()
    assert report.splitlines()[2] == f"**{verdict}**" and "screen of 3 Sobol points" in report
    assert any(c["label"].startswith("screen") for c in doc["validation"]["candidates"])


def test_the_tiny_tunes_stage_screens_its_gain_alone_and_hands_its_best_to_the_screen(tiny_mission):
    path, out = tiny_mission
    meta, arrays = tune_checkpoint.load_checkpoint(out, experiment.load_config(path, need_tune=True)[1])
    stage, screen = meta["phases"]["stage_stance"], meta["phases"]["screen"]
    assert stage["finished"] and screen["finished"]
    assert stage["rollouts_used"] == 4 + 2  # 4 points on draw 0, the better 2 on draw 1 too
    report = open(os.path.join(out, "report.md")).read()
    assert "stage stance: K screened alone on tripod (3 Sobol points" in report
    assert f"{stage['rollouts_used']} in the stage stance" in report and f"{screen['rollouts_used']} in the screen" in report
    exp = experiment.load_config(path, need_tune=True)[0]
    cfg = exp.config
    exp = exp._replace(space=tune.tuning_space(exp))
    cfg = exp.config
    points = np.exp(tune.stage_thetas(exp, cfg.tune.stages[0], tune.start_theta(exp)))
    row = stage["history"][0]  # the stage's reported row: one of its points, Kd held at the start
    assert np.isclose(points[:, 0], row["K"], rtol=1e-5).any() and np.isclose(row["Kd"], points[0, 1], rtol=1e-5)
    doc = json.load(open(os.path.join(out, "best_gains.json")))
    assert not any(c["label"].startswith("stage") for c in doc["validation"]["candidates"])  # never a candidate


def test_the_nominal_delay_margin_is_the_one_tecvp_robustness_measures(tiny_mission):
    """The recipe's delay margin (constraints.delay_margin_on: nominal) on the nominal robot: every delay up to
    it ends ok, the next does not; the verdict's per-scenario scan agrees with the selection's search."""
    path, out = tiny_mission
    exp, _ = experiment.load_config(path, need_tune=True)
    exp = exp._replace(space=tune.tuning_space(exp))
    doc = json.load(open(os.path.join(out, "best_gains.json")))
    assert doc["constraints"]["delay_margin_on"] == "nominal" and "delay_margin_on" not in doc["constraints"]["bounds"]
    exported = exp.space.layout.flatten(gains_io.load_gains(os.path.join(out, "best_gains.json"), "tecvp"))
    start = exp.space.to_flat(np.exp(tune.start_theta(exp)))  # tuned: the tripod stands to 9 ms, falls at 10
    scan = selection.nominal_delay_scan(exp, np.asarray(start), 20)
    assert scan[0] is not None and 0 < scan[0] < 20  # stands without delay, falls before 20 ms
    stiff = selection.nominal_delay_scan(exp, np.asarray(start) * 10, 2)  # ten times every gain: falls at once
    assert stiff == [None] and selection.nominal_delay_scan(exp, np.asarray(start), 2) == [2]  # a scan stops at its bound
    margins = selection.delay_margins(exp, np.stack([start, start * 10, exported]), None, 0.95, 20, nominal=True)
    assert margins[:2] == [float(scan[0]), None]  # 1 ms steps: the selection's search agrees
    ours = selection.nominal_delay_scan(exp, np.asarray(exported), 1)[0]
    row = doc["test"]["scenarios"][0]  # the verdict's scan up to the bound (1 ms) agrees too
    assert row["nominal_delay_margin_ms"] == (None if ours is None else float(ours))
    assert row["delay_met"] == (ours is not None and ours >= 1)
    assert doc["constraints"]["values"]["delay_margin_ms"] == (None if margins[2] is None else min(margins[2], 2.0))


def test_the_tiny_mission_tune_resumes_to_the_same_result(tiny_mission, tmp_path):
    path, done = tiny_mission
    exp, sha = experiment.load_config(path, need_tune=True)
    out = str(tmp_path / "interrupted")

    def stop(phase, iteration):
        if iteration == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune.run_tune(exp, sha, out, show_progress=False, on_iteration=stop)
    assert cli.main(["tune", path, "--out", out, "--resume", "--quiet"]) == 0
    assert open(os.path.join(out, "history.csv")).read() == open(os.path.join(done, "history.csv")).read()
    mine, theirs = (json.load(open(os.path.join(f, "best_gains.json"))) for f in (out, done))
    for doc in (mine, theirs):
        doc.pop("created", None), doc.pop("command", None)
    assert mine == theirs


# ------------------------------------------------------------------------- tuning at the delay bound

def test_tuning_at_the_delay_bound_is_refused_without_a_bound_or_a_latency_that_reaches_it(tmp_path):
    path = _write(tmp_path / "no_bound.yaml", "extends: mission\ntune: {at_delay_bound: true, constraints: "
                                              "{min_delay_margin_ms: null}}\n")
    with pytest.raises(config.ConfigError, match=r"tune.at_delay_bound: needs tune.constraints.min_delay_margin_ms"):
        experiment.load_config(path, need_tune=True)
    path = _write(tmp_path / "short.yaml", "extends: mission\ntune: {at_delay_bound: true, tuning_perturbations: "
                                           "{latency_steps: {low: 0, high: 3}}}\n")
    with pytest.raises(config.ConfigError, match=r"^tune.at_delay_bound: the delay bound is 4 steps \(4 ms\), past the "
                                                 r"tuning draws' latency_steps \(up to 3\)"):
        experiment.load_config(path, need_tune=True)


def test_tuning_at_the_delay_bound_runs_the_nominal_robot_at_the_bound_second_among_the_draws(tiny_mission,
                                                                                              tmp_path):
    """Position 1 of the tuning draws is the nominal robot with the bound's delay: the status that tecvp
    robustness's delay scan finds there; the other positions are the mix's draws in order, bit for bit as
    without it; a race's first rung sees a draw of the mix, its second the bound."""
    path, out = tiny_mission
    bound = _write(tmp_path / "bound.yaml", open(path).read().replace("min_delay_margin_ms: 1", "min_delay_margin_ms: 4")
                   .replace("at_delay_bound: false", "at_delay_bound: true"))
    exp, _ = experiment.load_config(bound, need_tune=True)
    cfg = exp.config
    exp = exp._replace(space=tune.tuning_space(exp))
    cfg = exp.config
    plain = tune._Objective(exp._replace(config=cfg.model_copy(update={"tune": cfg.tune.model_copy(
        update={"at_delay_bound": False})})))
    objective = tune._Objective(exp)
    assert (objective.bound_steps, plain.bound_steps) == (4, None)
    assert (objective.rollouts_per_gain_set, objective.tuning_positions) == (3, 3)  # 1 scenario: 2 draws + bound
    start = exp.space.to_flat(np.exp(tune.start_theta(exp)))
    exported = exp.space.layout.flatten(gains_io.load_gains(os.path.join(out, "best_gains.json"), "tecvp"))
    flat = np.stack([start, start * 10, exported])
    every = objective.tuning_evaluation(flat, 2, 0, 3)  # draw 2, the bound, draw 3
    assert sorted(every.draw.tolist()) == sorted([2, tune.BOUND_DRAW, 3] * 3)
    at_bound = every.draw == tune.BOUND_DRAW
    failed_at_bound = [bool(s) for s in np.asarray(every.metrics["status"])[at_bound][np.argsort(every.gain_set[at_bound])] != 0]
    scans = selection.nominal_delay_scan(exp, flat, 4)
    assert failed_at_bound[1] and scans[1] == [None]  # ten times every gain fails at once, as the scan says
    assert not failed_at_bound[0] and scans[0] == [4]  # tuned stands there (and to 9 ms)
    assert failed_at_bound == [s[0] is None or s[0] < 4 for s in scans]
    mix = plain.tuning_evaluation(flat, 2, 0, 2)
    assert mix.draw.tolist() == [2, 3] * 3
    for draw in (2, 3):
        mine, theirs = every.draw == draw, mix.draw == draw
        for key in mix.metrics:
            np.testing.assert_array_equal(every.metrics[key][mine], mix.metrics[key][theirs], err_msg=key)
    assert objective.tuning_evaluation(flat, 2, 0, 1).draw.tolist() == [2] * 3  # first rung: the mix's draw
    assert objective.tuning_evaluation(flat, 2, 2, 1).draw.tolist() == [3] * 3  # after the bound: the next draw
    raced = objective.race(flat, 0, cfg.tune.halving)  # 3 sets on 1 draw, 2 on 2, 1 on 3
    assert raced.rollouts == 3 + 2 * 1 + 1 * 1 and raced.draws.max() == 3
    theta = tune.start_theta(exp)
    fitness, used = objective.fitness(np.stack([theta, theta + 1.0]), 1, None)  # no race: every row on all 3
    assert used == 2 * 3 and fitness.objective[0] == tune.scoring.Scored(
        exp, start[None], objective.tuning_evaluation(start[None], 0, 0, 3)).objective[0]
