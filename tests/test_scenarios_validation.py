"""Issue 18: a gain set's objective over several scenarios (entry weights, ``objective.scenario_aggregate``),
per-scenario success rates, CVaR tracking and min_success_rate, and sweep validation on fresh draws.

One small perturbed sweep on the ``mujoco`` backend (0.3 s of a tripod and of the wheeled slope drive at 0
and 8 degrees, 3 gain sets and the reference, 3 draws; validation: the top 2 on 2 draws of another seed) is
evaluated once per module; the rest is synthetic arrays with exact numbers."""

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
from tecvp_jax.tuning import config, experiment, risk, scoring, sweep
from tecvp_jax.tuning import evaluate as ev

PERTURBATIONS = {"samples": 3, "seed": 4, "payload_kg": {"low": 0, "high": 15},
                 "latency_steps": {"low": 0, "high": 2}, "friction": {"low": 0.5, "high": 1.0}}


def _raw(**update):
    raw = {"name": "multi", "backend": "mujoco",
           "scenarios": [{"name": "tripod", "periods": 1, "duration_s": 0.3},
                         {"name": "wheeled_slope", "variant": "all", "duration_s": 0.3, "weight": 2.0}],
           "slopes_deg": [0, 8],
           "gain_space": {"base": "tuned", "parameters": [{"gain": "K", "low": 5, "high": 1.0e4}]},
           "sampler": {"type": "grid", "points": 3}, "batch_size": 12,
           "objective": {"aggregate": {"method": "cvar", "alpha": 0.5}, "min_success_rate": 0.5},
           "perturbations": dict(PERTURBATIONS),
           "validation": {"top_k": 2, "samples": 2, "seed": 5}}
    raw.update(update)
    return raw


# ------------------------------------------------------------------ synthetic: exact numbers


def test_scenarios_combine_by_weighted_mean_or_worst():
    per = np.array([[1.0, 2.0, 4.0], [3.0, 1.0, 1.0], [0.5, np.inf, 0.5]])
    weights = [1.0, 1.0, 2.0]  # an entry's weight on each of its slopes (the last two: one entry on two slopes)
    mean = risk.combine_scenarios(per, weights, "mean")
    assert mean[0] == (1 + 2 + 2 * 4) / 4 and mean[1] == (3 + 1 + 2 * 1) / 4 and mean[2] == np.inf
    assert list(risk.combine_scenarios(per, weights, "worst")) == [4.0, 3.0, np.inf]
    assert risk.combine_scenarios([[1.0, np.nan]], [1.0, 1.0], "worst")[0] == np.inf  # non-finite is worst
    values = np.array([[0.1, 0.7, 0.3, 0.9, 0.13]])  # unit weights: the bits of the plain mean of before
    assert risk.combine_scenarios(values, np.ones(5), "mean")[0] == np.mean(list(values[0]))
    with pytest.raises(ValueError, match="scenario_aggregate"):
        risk.combine_scenarios(per, weights, "median")


def test_per_scenario_aggregates_success_rates_and_cvar():
    # 2 gain sets x 2 scenarios x 4 draws, rows shuffled: the groups do not depend on the row order
    gain_set = np.repeat([0, 1], 8)
    entry = np.tile(np.repeat([0, 1], 4), 2)
    slope = np.where(entry == 1, 8.0, 0.0)
    objective = np.array([1, 5, 2, 9, 0, 0, 0, 4, 3, 3, 3, 3, 8, 1, 1, 2], float)
    status = np.array([0, 0, 3, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 3, 3, 3])
    perm = np.random.default_rng(0).permutation(16)
    gain_set, entry, slope, objective, status = (a[perm] for a in (gain_set, entry, slope, objective, status))
    ids, first = risk.scenario_ids(entry, slope)
    assert [(entry[i], slope[i]) for i in first] == [(0, 0.0), (1, 8.0)]
    j = risk.scenario_objectives(objective, gain_set, ids, 2, 2, "cvar", 0.5)  # the mean of the worst 2 draws
    assert j.tolist() == [[7.0, 2.0], [3.0, 5.0]]
    assert risk.scenario_objectives(objective, gain_set, ids, 2, 2, "worst", 0.5).tolist() == [[9, 4], [3, 8]]
    assert risk.scenario_success_rates(status, gain_set, ids, 2, 2).tolist() == [[0.75, 1.0], [0.75, 0.25]]
    assert risk.scenario_cvars(objective, gain_set, ids, 2, 2, 0.25).tolist() == [[9, 4], [3, 8]]
    assert risk.combine_scenarios(j, [1.0, 3.0], "mean").tolist() == [(7 + 6) / 4, (3 + 15) / 4]


def _synthetic_scored(exp, statuses, objectives):
    """A Scored of hand-made rollouts: ``statuses`` and ``objectives`` (G, S, draws) in rollout_rows order."""
    cfg = exp.config
    samples = exp.perturbation_spec.samples
    rows = ev.rollout_rows(len(statuses), cfg.scenarios, cfg.slopes_deg, samples)
    r = len(rows)
    status = np.array([statuses[g][k][d] for g, k, d in _scenario_rows(rows, exp)])
    x = np.array([objectives[g][k][d] for g, k, d in _scenario_rows(rows, exp)]) / 100.0  # x_rmse_m weight 100
    zeros = np.zeros(r)
    metrics = {"x_rmse_m": x, "z_rmse_m": zeros, "roll_max_abs_rad": zeros, "pitch_max_abs_rad": zeros,
               "torque_rms_nm": zeros, "active_wheel_min_fz_n": np.full(r, 1e3), "active_wheel_contact_fraction":
               np.ones(r), "passive_wheel_fz_min_n": np.full(r, 100.0), "passive_wheel_fz_max_n": np.full(r, 100.0),
               "fell": np.zeros(r, bool), "nonfinite": np.zeros(r, bool), "survival_fraction": np.ones(r),
               "status": status}
    evaluation = ev.Evaluation(np.array([q[0] for q in rows]), np.array([q[1] for q in rows]),
                               np.array([q[2] for q in rows]), metrics, 0, 0, 0, 0, 0, np.array([q[3] for q in rows]))
    flat = np.repeat(exp.space.base[None], len(statuses), axis=0)
    return scoring.Scored(exp, flat, evaluation)


def _scenario_rows(rows, exp):
    """(gain set, scenario index, draw) of each rollout row (scenarios by entry, then slope)."""
    cfg = exp.config
    scen = [(s, slope) for s, spec in enumerate(cfg.scenarios) for slope in
            (sorted(cfg.slopes_deg) if ev.uses_slopes(spec) else [0.0])]
    return [(g, scen.index((s, slope)), d) for g, s, slope, d in rows]


def test_min_success_rate_holds_on_every_scenario():
    """Both sets end ok on 10 of their 12 draws (0.83 >= 0.75 overall). Set 0, the better objective, ends ok
    on only 2 of 4 on the 8-degree slope; set 1 on at least 3 of 4 on every scenario: set 1 ranks first."""
    exp = experiment.validate(_raw(perturbations={**PERTURBATIONS, "samples": 4},
                               objective={"aggregate": {"method": "mean"}, "min_success_rate": 0.75}), "multi")
    cfg = exp.config
    ok, bad = 0, 3
    statuses = [[[ok] * 4, [ok] * 4, [ok, ok, bad, bad]],  # 10 of 12 ok overall; 0.5 on the 8-degree slope
                [[ok, ok, ok, bad], [ok] * 4, [ok, ok, ok, bad]]]  # 10 of 12 ok; 0.75 on its worst scenario
    objectives = [[[1.0] * 4] * 3, [[2.0] * 4] * 3]
    scored = _synthetic_scored(exp, statuses, objectives)
    assert scored.success_rate.tolist() == [10 / 12, 10 / 12]
    assert scored.scenario_success_rate.tolist() == [[1.0, 1.0, 0.5], [0.75, 1.0, 0.75]]
    assert scored.worst_scenario_success_rate.tolist() == [0.5, 0.75]
    assert scored.objective == pytest.approx([1.0, 2.0], rel=1e-6)
    assert list(scored.order()) == [1, 0]  # the better set fails one scenario: it ranks after
    assert [scored.meets_success_rate(g) for g in range(2)] == [False, True]
    assert list(scored.rank_status) == [bad, 0]  # what the tuners rank by: set 1 counts as ok
    overall = risk.rank_order(scored.objective, scored.success_rate, 0.75)  # the old rule would keep 0 first
    assert list(overall) == [0, 1]
    table = scored.scenario_table(0)
    assert [(t["scenario"], t["slope_deg"], t["weight"], t["success_rate"]) for t in table] == [
        ("tripod", 0.0, 1.0, 1.0), ("wheeled_slope", 0.0, 2.0, 1.0), ("wheeled_slope", 8.0, 2.0, 0.5)]
    worst = _synthetic_scored(exp._replace(config=cfg.model_copy(update={"objective": cfg.objective.model_copy(
        update={"scenario_aggregate": "worst"})})), statuses, [[[1.0] * 4, [3.0] * 4, [2.0] * 4]] * 2)
    mean = _synthetic_scored(exp, statuses, [[[1.0] * 4, [3.0] * 4, [2.0] * 4]] * 2)
    assert worst.objective == pytest.approx([3.0, 3.0], rel=1e-6)
    assert mean.objective == pytest.approx([(1 + 2 * 3 + 2 * 2) / 5] * 2, rel=1e-6)  # weights 1, 2, 2


# ------------------------------------------------------------------ config refusals


@pytest.mark.parametrize("update, expected", [
    ({"validation": {"top_k": 2, "seed": 4}},
     "validation.seed: must differ from perturbations.seed (4): validation needs draws the sweep did not rank on"),
    ({"perturbations": None, "objective": {}, "validation": {"seed": 5}},
     "validation: needs a perturbations section"),
    ({"validation": {"top_k": 2}}, "validation.seed: is missing"),
    ({"validation": {"seed": 5, "top_k": 0}}, "validation.top_k: must be >= 1 and <= 1000, got 0"),
    ({"scenarios": [{"name": "tripod", "weight": 0}]}, "scenarios[0].weight: must be > 0, got 0.0"),
    ({"objective": {"scenario_aggregate": "median"}},
     "objective.scenario_aggregate: unknown value 'median'; allowed: mean, worst"),
])
def test_bad_validation_and_weights_are_refused_in_one_line(update, expected):
    raw = {k: v for k, v in {**_raw(), **update}.items() if v is not None}
    with pytest.raises(config.ConfigError) as error:
        experiment.validate(raw, "multi")
    assert str(error.value).startswith(expected) and "\n" not in str(error.value), str(error.value)


def test_autodiff_and_tune_refuse_what_they_would_ignore():
    tune = {"method": "autodiff", "start": {"gain_set": "tuned"}}
    raw = {**_raw(backend="mjx", tune=tune), "validation": None}
    raw = {k: v for k, v in raw.items() if v is not None}
    with pytest.raises(config.ConfigError, match=r"^scenarios\[1\]\.weight: tune.method autodiff differentiates"):
        experiment.validate(raw, "multi")
    with pytest.raises(config.ConfigError, match=r"^validation: applies to `tecvp sweep` only"):
        experiment.validate(_raw(), "multi", need_tune=True)


def test_the_cli_refuses_an_equal_seed_and_writes_nothing(tmp_path):
    path = tmp_path / "multi.yaml"
    path.write_text(yaml.safe_dump(_raw(validation={"seed": 4})))
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    assert code == cli.EXIT_BAD_INPUT and len(err.getvalue().strip().splitlines()) == 1, err.getvalue()
    assert "validation.seed: must differ from perturbations.seed (4)" in err.getvalue()
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ one small sweep, end to end


@pytest.fixture(scope="module")
def multi_run():
    exp = experiment.validate(_raw(), "multi")
    return exp, sweep.evaluate_sweep(exp, show_progress=False)


@pytest.fixture(scope="module")
def multi_out(multi_run, tmp_path_factory):
    exp, run = multi_run
    out = str(tmp_path_factory.mktemp("multi"))
    sweep.write_sweep(exp, "0" * 64, out, run)
    return out


def _rows(path):
    return list(csv.DictReader(open(path, encoding="utf-8")))


def _recompute(rows, alpha, weights, min_rate):
    """From a results.csv's rows: per gain set, {(scenario, variant, slope): (success rate, cvar objective,
    cvar x, cvar z)}, its weighted objective and its worst scenario's success rate."""
    out = {}
    for g in sorted({int(r["gain_set"]) for r in rows}):
        mine = [r for r in rows if int(r["gain_set"]) == g]
        groups = {}
        for r in mine:
            groups.setdefault((r["scenario"], r["variant"], float(r["slope_deg"])), []).append(r)
        per = {key: (np.mean([r["status"] == "ok" for r in rs]),
                     risk.cvar([float(r["objective"]) for r in rs], alpha),
                     risk.cvar([float(r["x_rmse_m"]) for r in rs], alpha),
                     risk.cvar([float(r["z_rmse_m"]) for r in rs], alpha)) for key, rs in groups.items()}
        w = [weights[key[0]] for key in per]
        objective = np.sum([wi * v[1] for wi, v in zip(w, per.values())]) / np.sum(w)
        worst = min(v[0] for v in per.values())
        out[g] = (per, objective, worst, worst >= min_rate)
    return out


def test_per_scenario_columns_and_summary_match_the_rows(multi_run, multi_out):
    exp, _ = multi_run
    rows = _rows(os.path.join(multi_out, "results.csv"))
    header = list(rows[0])
    assert header[-4:] == list(sweep.SCENARIO_COLUMNS) and header[-7:-4] == ["gain_set_success_rate",
                                                                         *scoring.MARGIN_COLUMNS]
    expect = _recompute(rows, 0.5, {"tripod": 1.0, "wheeled_slope": 2.0}, 0.5)
    for r in rows:
        per, objective, _, _ = expect[int(r["gain_set"])]
        rate, j, cx, cz = per[(r["scenario"], r["variant"], float(r["slope_deg"]))]
        assert float(r["scenario_success_rate"]) == pytest.approx(rate, rel=1e-5)
        assert float(r["scenario_objective"]) == pytest.approx(j, rel=1e-5)
        assert float(r["scenario_cvar_x_rmse_m"]) == pytest.approx(cx, rel=1e-5)
        assert float(r["scenario_cvar_z_rmse_m"]) == pytest.approx(cz, rel=1e-5)
        assert float(r["gain_set_objective"]) == pytest.approx(objective, rel=1e-5)
    # the physics: K = 1e4 falls or saturates on the tripod under some draw but drives every wheeled draw
    # (the wheeled gains are not searched), so it fails one scenario only
    k_high = max(expect, key=lambda g: float(next(r["K"] for r in rows if int(r["gain_set"]) == g)))
    rates = {key: v[0] for key, v in expect[k_high][0].items()}
    assert rates[("tripod", "", 0.0)] < 0.5 and rates[("wheeled_slope", "all", 8.0)] == 1.0
    summary = json.load(open(os.path.join(multi_out, "summary.json")))
    assert summary["gain_sets_meeting_min_success_rate"] == sum(v[3] for g, v in expect.items() if g < 3)
    for entry in [*summary["top"], summary["reference"]]:
        per, objective, worst, _ = expect[entry["gain_set"]]
        assert entry["worst_scenario_success_rate"] == pytest.approx(worst)
        assert entry["objective"] == pytest.approx(objective, rel=1e-5)
        assert [(e["scenario"], e["variant"] or "", e["slope_deg"]) for e in entry["scenarios"]] == list(per)
        for e in entry["scenarios"]:
            rate, j, cx, cz = per[(e["scenario"], e["variant"] or "", e["slope_deg"])]
            assert e["weight"] == (2.0 if e["scenario"] == "wheeled_slope" else 1.0)
            assert (e["success_rate"], e["objective"], e["cvar_x_rmse_m"], e["cvar_z_rmse_m"]) == pytest.approx(
                (rate, j, cx, cz), rel=1e-5)
    meets = [e["worst_scenario_success_rate"] >= 0.5 for e in summary["top"]]
    assert meets == sorted(meets, reverse=True)  # every set that passes on each scenario ranks first
    report = open(os.path.join(multi_out, "report.md"), encoding="utf-8").read()
    assert "| rank 1 | wheeled_slope (all) | 8 | 2 |" in report and "## Validation" in report


def test_validation_names_the_best_of_the_fresh_draws(multi_run, multi_out):
    exp, run = multi_run
    summary = json.load(open(os.path.join(multi_out, "summary.json")))
    v = summary["validation"]
    assert (v["top_k"], v["samples"], v["seed"]) == (2, 2, 5) and v["perturbations"]["seed"] == 5
    rows = _rows(os.path.join(multi_out, "validation.csv"))
    assert list(rows[0]) == list(_rows(os.path.join(multi_out, "results.csv"))[0])  # the same columns
    assert sorted({int(r["draw"]) for r in rows}) == [0, 1] and len(rows) == 3 * 3 * 2
    top = [e["gain_set"] for e in summary["top"][:2]]
    assert sorted({int(r["gain_set"]) for r in rows}) == sorted([*top, 3])  # the top 2 and the reference
    expect = _recompute(rows, 0.5, {"tripod": 1.0, "wheeled_slope": 2.0}, 0.5)
    ranked = sorted(top, key=lambda g: (not expect[g][3], expect[g][1]))
    assert [e["gain_set"] for e in v["ranking"]] == ranked and v["validated_best"] == ranked[0]
    assert v["sweep_best"] == top[0] and v["best_changed"] == (ranked[0] != top[0])
    for e in v["ranking"]:
        assert e["objective"] == pytest.approx(expect[e["gain_set"]][1], rel=1e-5)
        assert e["sweep_objective"] == summary["top"][top.index(e["gain_set"])]["objective"]
    doc = json.load(open(os.path.join(multi_out, "best_gains.json")))
    assert doc["source"]["selected_by"] == "validation" and doc["source"]["gain_set"] == ranked[0]
    assert doc["perturbations"]["seed"] == 5 and doc["objective"]["value"] == pytest.approx(expect[ranked[0]][1],
                                                                                            rel=1e-5)
    best_k = float(next(r["K0"] for r in rows if int(r["gain_set"]) == ranked[0]))
    assert doc["stance"]["K"][0] == pytest.approx(best_k, rel=1e-5)
    assert summary["best"]["gain_set"] == ranked[0] and summary["best"]["selected_by"] == "validation"


def test_a_set_that_fails_the_validation_draws_loses_the_title(multi_run, tmp_path):
    """The sweep's rank 1 falls on the tripod's validation draws (its metrics replaced): the validated best is
    the sweep's rank 2, and best_gains.json holds its gains."""
    exp, run = multi_run
    cfg = exp.config
    val = run.validation
    first, second = (int(g) for g in val.gain_sets)
    metrics = {k: np.array(v) for k, v in val.evaluation.metrics.items()}
    e = val.evaluation
    hit = (e.gain_set == 0) & (e.scenario == 0)  # row 0 of the validation (the sweep's rank 1) on the tripod
    metrics["status"][hit], metrics["fell"][hit] = 3, True
    changed = val._replace(evaluation=val.evaluation._replace(metrics=metrics))
    scored = scoring.Scored(exp._replace(perturbation_spec=cfg.validation_spec), val.flat, val.evaluation)
    assert scored.worst_scenario_success_rate[1] >= 0.5  # the premise: rank 2 passes its validation draws
    sweep.write_sweep(exp, "0" * 64, str(tmp_path), run._replace(validation=changed))
    summary = json.load(open(tmp_path / "summary.json"))
    assert summary["validation"]["sweep_best"] == first and summary["validation"]["validated_best"] == second
    assert summary["validation"]["best_changed"] and summary["best"]["gain_set"] == second
    doc = json.load(open(tmp_path / "best_gains.json"))
    assert doc["source"]["gain_set"] == second and doc["source"]["rank"] == 2
    assert doc["stance"]["K"] == pytest.approx(list(run.all_flat[second][:4]), rel=1e-6)
    assert "(a different set)" in (tmp_path / "report.md").read_text()


def test_validation_is_deterministic(multi_run, multi_out, tmp_path):
    """The same config and seeds: the validation's rollouts and choice again, bit for bit."""
    exp, run = multi_run
    again = sweep.evaluate_validation(exp, run.all_flat, run.evaluation, show_progress=False)
    sweep.write_sweep(exp, "0" * 64, str(tmp_path), run._replace(validation=again))
    for name in ("results.csv", "validation.csv"):
        assert (tmp_path / name).read_bytes() == open(os.path.join(multi_out, name), "rb").read(), name
