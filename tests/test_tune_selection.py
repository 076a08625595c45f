"""``tecvp tune`` with CMA-ES first-class, fresh draws every iteration, validation and test draws and hard
constraints (issue 18), on 0.3 s tripod rollouts on the ``mujoco`` backend with 2 draws per gain set."""

from __future__ import annotations

import contextlib
import io
import json
import os

import numpy as np
import pytest
import yaml

from tecvp_jax import cli
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.tuning import config, experiment, failures, risk, tune, tune_checkpoint, tune_report, tuners
from tecvp_jax.tuning import selection as selection_lib

DATA = os.path.join(os.path.dirname(__file__), "data")
TINY_ES = os.path.join(DATA, "tiny_tune_mujoco.yaml")
TINY_ES_HISTORY = os.path.join(DATA, "tiny_tune_mujoco_es_history.csv")
TINY_CMAES = os.path.join(DATA, "tiny_tune_cmaes.yaml")
HISTORIES = ("history.csv", "es_history.csv")


def _read(path):
    return open(path, encoding="utf-8").read()


def _doc(folder):
    doc = json.load(open(os.path.join(folder, "best_gains.json")))
    return {k: v for k, v in doc.items() if k not in ("created", "command")}


@pytest.mark.locked
def test_es_history_is_the_one_before_the_tuner_became_a_value(tmp_path):
    """The ES of tuners.py gives the history.csv, byte for byte, that the in-place ES of commit d1dd0f4 wrote
    for the same config (tests/data/tiny_tune_mujoco_es_history.csv; rewritten for issue 19 by d1dd0f4's
    code with ``mj_setConst`` added after its per-draw models, the one physics change since)."""
    out = str(tmp_path / "es")
    assert cli.main(["tune", TINY_ES, "--out", out, "--quiet"]) == 0
    assert _read(os.path.join(out, "history.csv")) == _read(TINY_ES_HISTORY)
    doc = json.load(open(os.path.join(out, "best_gains.json")))
    assert doc["source"]["method"] == "es" and "validation" not in doc and "candidate" not in doc["source"]


@pytest.fixture(scope="module")
def cmaes_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("cmaes") / "run")
    assert cli.main(["tune", TINY_CMAES, "--out", out, "--quiet"]) == 0
    return out


def test_cmaes_method_writes_every_output_with_the_es_budget(cmaes_run):
    rows = _read(os.path.join(cmaes_run, "history.csv")).splitlines()
    assert rows[0] == "method,iteration,rollouts_used,objective,status,best_objective,grad_norm,Kd,K"
    assert [r.split(",")[:3] for r in rows[1:]] == [["cmaes", "1", "10"], ["cmaes", "2", "20"], ["cmaes", "3", "30"]]
    es_rows = _read(os.path.join(cmaes_run, "es_history.csv")).splitlines()
    assert es_rows[-1].split(",")[:3] == ["es", "3", "30"]  # the same budget: 5 gain sets x 2 draws an iteration
    doc = json.load(open(os.path.join(cmaes_run, "best_gains.json")))
    assert doc["source"]["method"] in ("es", "cmaes") and doc["source"]["selected_by"] == "validation"
    assert doc["source"]["candidate"] == doc["validation"]["chosen"]
    assert doc["source"]["candidate"].startswith(doc["source"]["method"] + " ")
    report = _read(os.path.join(cmaes_run, "report.md"))
    for section in ("## Selection", "## Constraints", "## Test", "## Tuners compared"):
        assert section in report, section
    assert f"Exported: the {tune_report.TUNER_NAMES[doc['source']['method']]} candidate (by validation)" in report


@pytest.mark.parametrize("stop_phase,stop_at", [("cmaes", 2), ("es", 1)])
def test_cmaes_and_es_resume_to_the_uninterrupted_result(cmaes_run, tmp_path, stop_phase, stop_at):
    exp, sha = experiment.load_config(TINY_CMAES)
    out = str(tmp_path / "interrupted")

    def stop(phase, iteration):
        if (phase, iteration) == (stop_phase, stop_at):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune.run_tune(exp, sha, out, show_progress=False, on_iteration=stop)
    assert not os.path.exists(os.path.join(out, "best_gains.json"))
    assert cli.main(["tune", TINY_CMAES, "--out", out, "--resume", "--quiet"]) == 0
    for name in HISTORIES:
        assert _read(os.path.join(out, name)) == _read(os.path.join(cmaes_run, name)), name
    assert _doc(out) == _doc(cmaes_run)


def test_resampled_draws_are_seeded_disjoint_and_reproducible(cmaes_run, tmp_path, monkeypatch):
    """Every iteration of each tuner evaluates its whole population on its own draws [(i - 1) x 2, i x 2) of
    the perturbations' seed; validation and test draws come from their own seeds; a second run of the same
    config gives the same histories and best gains."""
    calls = []
    original = tune.ev.evaluate

    def recording(*args, **kwargs):
        evaluation = original(*args, **kwargs)
        spec = kwargs["draw_spec"] or kwargs["perturbations"]
        calls.append((len(args[3]), spec.seed, tuple(sorted(set(evaluation.draw.tolist())))))
        return evaluation

    monkeypatch.setattr(tune.ev, "evaluate", recording)
    exp, sha = experiment.load_config(TINY_CMAES)
    out = str(tmp_path / "again")
    tune.run_tune(exp, sha, out, show_progress=False)
    monkeypatch.undo()
    for name in HISTORIES:
        assert _read(os.path.join(out, name)) == _read(os.path.join(cmaes_run, name)), name
    assert _doc(out) == _doc(cmaes_run)
    tuning = calls[:6]  # cmaes iterations 1-3, then es iterations 1-3, 5 gain sets each
    assert [c[0] for c in tuning] == [5] * 6
    assert [c[1:] for c in tuning] == [(0, (0, 1)), (0, (2, 3)), (0, (4, 5))] * 2
    validation, final, test = calls[6], calls[7], calls[8]
    assert validation[1:] == (1, (0, 1)) and final[1:] == (0, (0, 1)) and test[1:] == (2, (0, 1))
    # and the draws themselves differ: each iteration's payloads, the validation's and the test's
    spec = exp.perturbation_spec
    payloads = [float(pert.draw(spec._replace(seed=seed), d).payload_kg) for seed, draws in
                [(0, range(6)), (1, range(2)), (2, range(2))] for d in draws]
    assert len(set(payloads)) == len(payloads)


def _raw():
    return yaml.safe_load(open(TINY_CMAES))


@pytest.mark.parametrize("change,expected", [
    (lambda r: r["tune"]["validation"].update(seed=0),
     "tune.validation.seed: must differ from perturbations.seed (0)"),
    (lambda r: r["tune"]["test"].update(seed=1), "tune.test.seed: must differ from tune.validation.seed (1)"),
    (lambda r: r["tune"]["test"].update(seed=0), "tune.test.seed: must differ from perturbations.seed (0)"),
    (lambda r: r.pop("perturbations") and r.pop("objective"), "tune.resample: needs a perturbations section"),
    (lambda r: (r.pop("perturbations"), r.pop("objective"), r["tune"].pop("resample")),
     "tune.validation: needs a perturbations section"),
    (lambda r: r["tune"].pop("validation"), "tune.constraints: needs tune.validation"),
    (lambda r: r["tune"].update(compare_cmaes=True), "tune.compare_cmaes: needs method es"),
    (lambda r: r["tune"].update(method="es"), "tune.compare_es: needs method cmaes"),
    (lambda r: r["tune"].update(resample="always"), "tune.resample: unknown value 'always'; allowed: never, "
                                                    "every_iteration"),
    (lambda r: r["tune"]["validation"].pop("seed"), "tune.validation.seed: is missing"),
    (lambda r: r["tune"]["constraints"].update(min_delay_margin_ms=50), "tune.constraints.min_delay_margin_ms: "
                                                                        "must be >= 0 and <= 20"),
    (lambda r: (r.update(controller="vmc", reference="table4",
                         gain_space={"parameters": [{"gain": "Kvmck", "low": 1, "high": 10}]}),
                r["tune"]["start"].update(gain_set="table4")),
     "tune.constraints.min_routh_margin: applies to controller tecvp only"),
])
def test_overlapping_or_unusable_draw_sets_are_refused_in_one_line(change, expected):
    raw = _raw()
    change(raw)
    with pytest.raises(config.ConfigError) as info:
        experiment.validate(raw, "bad")
    assert expected in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_cli_refuses_overlapping_seeds_and_writes_nothing(tmp_path, capsys):
    raw = _raw()
    raw["tune"]["validation"]["seed"] = 0
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    out = tmp_path / "never"
    assert cli.main(["tune", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "tune.validation.seed: must differ from perturbations.seed" in err
    assert not out.exists()


# ----------------------------------------------------------------- selection on constructed validation numbers

class FakeScored:
    """What select reads of a ``scoring.Scored``, with chosen numbers."""

    perturbed = True

    def __init__(self, objective, success_rate, routh):
        self.objective, self.success_rate = np.asarray(objective, float), np.asarray(success_rate, float)
        self.worst_scenario_success_rate = self.success_rate  # one scenario
        self.status = np.zeros(len(self.objective), np.int64)
        self.margins = {"routh_margin_tripod": np.asarray(routh, float)}

    def order(self):
        return risk.rank_order(self.objective, self.success_rate, 1.0)


class FakeEvaluate:
    executor = None  # the tune's objective carries where its chunks run (None: this process)

    def __init__(self, scored):
        self.fake, self.specs = scored, []

    def scored(self, flats, draw_spec=None, **_):
        self.specs.append(draw_spec)
        return self.fake


def _with_tune(exp, **sections):
    """``exp`` with fields of its ``tune`` subsections changed (``validation={"finalists": 2}``)."""
    t = exp.config.tune
    t = t.model_copy(update={key: getattr(t, key).model_copy(update=fields) for key, fields in sections.items()})
    return exp._replace(config=exp.config.model_copy(update={"tune": t}))


def _phases(exp):
    """One ES phase whose pool holds 3 points (tuning objectives 1, 2, 3) and whose final centre is a 4th."""
    thetas = np.log(np.array([[1.0, 100.0], [2.0, 150.0], [3.0, 200.0]]))
    pool = tune_checkpoint.Pool(thetas, np.array([1.0, 2.0, 3.0]), np.zeros(3, np.int64), np.array([1, 2, 3]))
    best = tuners.Best(thetas[0], 1.0, 0, 1)
    state = tuners.EsState(3, np.log(np.array([4.0, 300.0])), None, best, 0.1)
    return {"es": tune_checkpoint.Phase("es", state, 30, (), True, pool)}


def _config(constraints=None):
    raw = _raw()
    raw["tune"].update(method="es", compare_es=False)
    raw["tune"]["validation"]["candidates"] = 3
    raw["tune"].pop("constraints")
    if constraints is not None:
        raw["tune"]["constraints"] = constraints
    exp = experiment.validate(raw, "t", DATA)
    return exp._replace(space=tune.tuning_space(exp))


def test_validation_picks_the_candidate_best_on_the_validation_draws_not_on_the_tuning_ones():
    exp = _config()
    fake = FakeEvaluate(FakeScored([0.9, 0.5, 0.7, 0.8], [1, 1, 1, 1], [2, 2, 2, 2]))
    selection = selection_lib.select(exp, fake, _phases(exp), {"es": _phases(exp)["es"].state.theta})
    assert [c.label for c in selection.candidates] == ["es best", "es #2", "es #3", "es final centre"]
    assert selection.best.label == "es #2" and selection.by == "validation"  # tuning objective 2, validation 0.5
    assert fake.specs[0].seed == 1 and fake.specs[0].samples == 2  # on the validation draws
    lines = "\n".join(tune_report._selection_lines(exp, selection, tune.scoring.fmt))
    assert "Chosen: **es #2**" in lines and "first on the validation draws" in lines
    assert "| validation objective | worst scenario's success rate | status |" in lines  # which share it is


def test_constraints_exclude_a_violating_candidate_and_say_so_when_none_meets_them():
    exp = _config({"min_success_rate": 0.9, "min_routh_margin": 1.5})
    # validation best (0.5) misses the success rate, the next (0.6) the Routh margin: the third (0.7) is chosen
    fake = FakeEvaluate(FakeScored([0.5, 0.6, 0.7, 0.8], [0.5, 1, 1, 1], [2, 1.2, 2, 2]))
    selection = selection_lib.select(exp, fake, _phases(exp), {"es": _phases(exp)["es"].state.theta})
    assert selection.best.label == "es #3" and selection.met is True
    assert list(selection.violation > 0) == [True, True, False, False]
    # none meets them: the least-violating one (Routh margin 1.4 of 1.5), and the report says so loudly
    fake = FakeEvaluate(FakeScored([0.5, 0.6, 0.7, 0.8], [0.5, 1, 1, 1], [2, 1.2, 1.0, 1.4]))
    selection = selection_lib.select(exp, fake, _phases(exp), {"es": _phases(exp)["es"].state.theta})
    assert selection.best.label == "es final centre" and selection.met is False
    text = "\n".join(tune_report._constraint_lines(exp, selection, tune.scoring.fmt))
    assert "NO CANDIDATE MET EVERY CONSTRAINT" in text and "| Routh margin (tripod) | >= 1.5 | 1.4 | no |" in text
    assert "| worst scenario's success rate (validation) | >= 0.9 | 1 | yes |" in text


def test_the_delay_margin_is_measured_for_the_finalists_only(monkeypatch):
    exp = _with_tune(_config({"min_delay_margin_ms": 3}), validation={"finalists": 2})
    measured = []

    def margins(cfg_, flats, spec, threshold, max_steps=None, nominal=False, executor=None):
        assert nominal is False  # the config's delay_margin_on: validation_draws (the default)
        measured.append((len(flats), spec.seed, threshold))
        return [1.0, 5.0]  # the validation best falls at 2 ms, the second holds to 5 ms

    monkeypatch.setattr(selection_lib, "delay_margins", margins)
    fake = FakeEvaluate(FakeScored([0.5, 0.6, 0.7, 0.8], [1, 1, 1, 1], [2, 2, 2, 2]))
    selection = selection_lib.select(exp, fake, _phases(exp), {"es": _phases(exp)["es"].state.theta})
    assert measured == [(2, 1, 1.0)] and selection.finalists == (0, 1)
    assert selection.best.label == "es #2" and selection.met is True
    assert "delay_margin_ms" not in selection.values[2]  # not a finalist: not measured, not eligible


def test_constraints_on_real_rollouts_exclude_the_validation_best_and_measure_delay_margins(cmaes_run, tmp_path):
    """On the tiny CMA-ES run: the exported set meets the constraints, and a candidate ranked above it on
    validation violated one (its Routh margin is below 0.01). With a delay constraint, the delay margins of
    the finalists are measured on the validation draws (whole ms in 0-20, ok at no delay)."""
    doc = json.load(open(os.path.join(cmaes_run, "best_gains.json")))
    rows = {r["label"]: r for r in doc["validation"]["candidates"]}
    chosen = rows[doc["validation"]["chosen"]]
    assert doc["constraints"]["met"] is True and chosen["violation"] == 0
    assert chosen["routh_margin_tripod"] >= 0.01 and chosen["success_rate"] >= 0.5
    above = [r for r in rows.values() if r["rank"] < chosen["rank"]]
    assert above and all(r["violation"] > 0 for r in above)
    assert min(rows.values(), key=lambda r: r["rank"]) in above  # the validation best was excluded
    exp, sha = experiment.load_config(TINY_CMAES)
    exp = _with_tune(exp, constraints={"min_delay_margin_ms": 2.0}, validation={"finalists": 2})
    out = str(tmp_path / "delay")
    tune.run_tune(exp, sha, out, show_progress=False)
    doc = json.load(open(os.path.join(out, "best_gains.json")))
    finalists = [r for r in doc["validation"]["candidates"] if r["finalist"]]
    assert len(finalists) == 2 and all("delay_margin_ms" in r for r in doc["validation"]["candidates"])
    for r in finalists:
        assert r["delay_margin_ms"] is not None and r["delay_margin_ms"] in [float(k) for k in range(21)]
    assert all(r["delay_margin_ms"] is None for r in doc["validation"]["candidates"] if not r["finalist"])
    assert doc["constraints"]["values"]["delay_margin_ms"] is not None
    report = _read(os.path.join(out, "report.md"))
    assert "delay margin [ms]" in report and "not measured" in report


# ----------------------------------------------------------------- why the failing scenarios fail (issue 44)

TINY_FAILING = os.path.join(DATA, "tiny_tune_failing.yaml")


@pytest.fixture(scope="module")
def failing_run(tmp_path_factory):
    """`tecvp tune tests/data/tiny_tune_failing.yaml`: every test draw of the exported set falls. Its printed lines."""
    out = str(tmp_path_factory.mktemp("failing") / "run")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert cli.main(["tune", TINY_FAILING, "--out", out]) == 0
    return out, printed.getvalue().splitlines()


def test_the_verdict_names_each_failing_scenarios_dominant_failure_its_first_event_and_replay(failing_run,
                                                                                            tmp_path, monkeypatch):
    """The tripod falls on both test draws: the verdict (report.md's top and Test section, report.html, the last
    line printed) says `fell`, when the first draw fell and the line that replays it; run in the tune's folder,
    that line ends the same way at the same step."""
    out, printed = failing_run
    doc = json.load(open(os.path.join(out, "best_gains.json")))
    test = doc["test"]
    assert test["constraints_met"] is False and [f["scenario"] for f in test["failures"]] == ["tripod"]
    failure = test["failures"][0]
    assert (failure["status"], failure["count"], failure["trials"], failure["replay_status"]) == ("fell", 2, 2, "fell")
    fall = next(e for e in failure["events"] if e["kind"] == "fall")
    assert 0 < fall["time_s"] < 0.3 and failure["events"][0] == fall  # it falls before any joint stop or slip
    command = failure["replay"]
    assert command == ("tecvp simulate tripod --periods 1 --duration-s 0.3 --gains best_gains.json --backend mujoco "
                       f"--perturbations {failures.TEST_DRAWS} --draw {failure['draw']}")
    why = f"tripod: fell on 2 of 2 test draws (draw {failure['draw']}: first the fall at {fall['time_s']:g} s; replay `{command}`)"
    assert printed[-1] == test["verdict"] and why in printed[-1]  # the last line printed
    report = _read(os.path.join(out, "report.md"))
    assert report.splitlines()[2] == f"**{test['verdict']}**" and f"- {why}" in report
    assert "| | objective (tuning slopes) | success rate (all rollouts) | status |" in report
    page = _read(os.path.join(out, "report.html"))
    assert "Why the failing scenarios fail" in page and f"the fall at {fall['time_s']:g} s" in page
    assert f'<code class="cmd">{command}</code>' in page
    replayed = tmp_path / "replay"
    argv = command.split()[1:] + ["--out", str(replayed)]
    monkeypatch.chdir(out)  # the line runs in the tune's folder
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(argv) == 0
    metrics = json.load(open(replayed / "metrics.json"))
    assert metrics["status"] == "fell"
    steps = round(0.3 / 1e-3)
    assert round(metrics["survival_fraction"] * steps) * 1e-3 == pytest.approx(fall["time_s"], abs=1e-9)


class _Scored:
    """What ``failures.failing_scenarios`` reads of a test ``Scored``: rollout statuses, gain sets, draws and scenarios."""

    def __init__(self, statuses):  # statuses: per scenario, the exported set's draws (then one ok row of another set)
        from tecvp_jax.tuning.scoring import ScenarioRef

        status, gain_set, scenario, draw = [], [], [], []
        for k, row in enumerate(statuses):
            for d, s in enumerate(row):
                status.append(s), gain_set.append(0), scenario.append(k), draw.append(d)
            status.append(4), gain_set.append(1), scenario.append(k), draw.append(0)  # another set's: never counted
        self.rollout_status, self.scenario_of_rollout = np.array(status), np.array(scenario)
        self.evaluation = type("E", (), {"gain_set": np.array(gain_set), "draw": np.array(draw)})()
        self.scenarios = [ScenarioRef(0, "tripod", None, 0.0, 1.0), ScenarioRef(1, "wheeled_slope", "all", 8.0, 1.0),
                          ScenarioRef(1, "wheeled_slope", "all", 12.0, 1.0)][:len(statuses)]


def test_the_dominant_failure_is_the_most_frequent_status_the_more_severe_on_a_tie_and_its_first_draw():
    statuses = [[0, 3, 2, 2, 3, 0], [2, 0, 0, 0, 0, 0], [1, 3, 1, 3, 0, 0]]  # fell 2 x / joint_limit 2 x: fell
    rows = [{"scenario": s, "success_met": met} for s, met in (("tripod", False), ("wheeled_slope/all 8 deg", True),
                                                              ("wheeled_slope/all 12 deg", False))]
    verdict = type("V", (), {"scenarios": rows})()
    found = failures.failing_scenarios(_Scored(statuses), verdict)
    assert [(f["scenario"], f["status"], f["count"], f["failing"], f["trials"], f["draw"]) for f in found] == [
        ("tripod", "fell", 2, 4, 6, 1), ("wheeled_slope/all 12 deg", "fell", 2, 4, 6, 1)]
    assert (found[1]["scenario_index"], found[1]["slope_deg"]) == (1, 12.0)
    statuses[0] = [0, 2, 2, 3, 0, 0]  # joint_limit more often: the first draw that ends so
    assert failures.failing_scenarios(_Scored(statuses), verdict)[0]["status"] == "joint_limit"
    assert failures.failing_scenarios(_Scored(statuses), verdict)[0]["draw"] == 1


def test_a_failures_words_name_its_first_event_then_the_one_its_status_names():
    events = {"push_s": None, "first_joint_stop_s": 0.5, "first_joint_stop_joint": "MF_hip", "first_slip_s": 0.2,
              "first_slip_contact": "LR_foot", "first_nonfinite_s": None}
    order = failures.first_events(events, fall_s=0.8)
    assert [e["kind"] for e in order] == ["slip", "joint_stop", "fall"]
    base = {"scenario": "switching", "count": 20, "trials": 32, "draw": 3, "replay": "tecvp simulate switching ..."}
    text = failures.failure_text({**base, "status": "joint_limit", "replay_status": "joint_limit", "events": order})
    assert text == ("switching: joint_limit on 20 of 32 test draws (draw 3: first a slip of LR_foot at 0.2 s, then the "
                    "joint stop of MF_hip at 0.5 s; replay `tecvp simulate switching ...`)")
    stop = failures.first_events({**events, "first_joint_stop_s": 0.0, "first_slip_s": None}, None)
    assert failures.failure_text({**base, "status": "joint_limit", "replay_status": "ok", "events": stop}) == (
        "switching: joint_limit on 20 of 32 test draws (draw 3: first the joint stop of MF_hip at 0 s; on C MuJoCo it "
        "ends ok; replay `tecvp simulate switching ...`)")
    assert "no joint stop, slip or fall" in failures.failure_text({**base, "status": "torque_saturated",
                                                                  "replay_status": "torque_saturated", "events": []})
    assert failures.failures_sentence([]) == ""
