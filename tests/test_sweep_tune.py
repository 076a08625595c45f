"""Sweeps, tuning, export and comparison end to end through the CLI, on 0.3 s tripod rollouts.

Every test here uses the same scenario and batch size, so one compiled rollout program serves them all
(evaluate.DEFAULT_CACHE); the autodiff test compiles its gradient program once."""

from __future__ import annotations

import csv
import json
import os
import pickle
import shutil

import numpy as np
import pytest
from conftest import assert_provenance

from tecvp_jax import cli
from tecvp_jax.control import gains
from tecvp_jax.store import outputs, provenance
from tecvp_jax.store.gains_io import load_gains
from tecvp_jax.tuning import config, evaluate, experiment, gain_space, tune, tune_checkpoint

DATA = os.path.join(os.path.dirname(__file__), "data")
TINY_SWEEP = os.path.join(DATA, "tiny_sweep.yaml")
TINY_TUNE = os.path.join(DATA, "tiny_tune.yaml")


def _without_time(doc):
    return {k: v for k, v in doc.items() if k not in ("created",)}


def _read_csv(path):
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def _run_cli(tmp_path_factory, command, config):
    """Run ``tecvp COMMAND CONFIG`` into a fresh folder; return the folder."""
    out = str(tmp_path_factory.mktemp(command) / "run")
    assert cli.main([command, config, "--out", out, "--quiet"]) == 0
    return out


def test_sweep_writes_every_output_with_one_compilation(tiny_sweep):
    for name in ("results.csv", "summary.json", "best_gains.json", "report.md", "slices.png", "pareto.png"):
        assert os.path.getsize(os.path.join(tiny_sweep, name)) > 0, name
    summary = json.load(open(os.path.join(tiny_sweep, "summary.json")))
    assert summary["gain_sets"] == 9 and summary["rollouts"] == 10  # 3 x 3 grid + the Table 3 reference
    assert summary["chunks"] == 3  # 4 + 4 + 2 (padded to 4)
    assert summary["compilations"] == {"tripod": 1}  # the rollout program compiled for one shape only
    rows = _read_csv(os.path.join(tiny_sweep, "results.csv"))
    assert len(rows) == 10 and {r["reference"] for r in rows} == {"0", "1"}
    assert "| paper | `table3` |" in open(os.path.join(tiny_sweep, "report.md")).read()


def test_sweep_ranks_divergent_gain_sets_last(tiny_sweep):
    rows = [r for r in _read_csv(os.path.join(tiny_sweep, "results.csv")) if r["reference"] == "0"]
    rows.sort(key=lambda r: int(r["rank"]))
    statuses = [r["gain_set_status"] for r in rows]
    assert "ok" in statuses and any(s != "ok" for s in statuses)  # the grid's corners fall
    first_bad = next(i for i, s in enumerate(statuses) if s != "ok")
    assert all(s != "ok" for s in statuses[first_bad:])
    ok_objectives = [float(r["gain_set_objective"]) for r in rows[:first_bad]]
    assert ok_objectives == sorted(ok_objectives)
    summary = json.load(open(os.path.join(tiny_sweep, "summary.json")))
    assert summary["status_counts"]["ok"] == first_bad
    # the grid's Kd = 1e6 row saturates its torques, two low-Kd sets fall: more than half are not ok, each
    # with its status decided in the compiled program, ranked by severity, and counted in the summary
    from tecvp_jax.sim.metrics import STATUSES

    counts = summary["status_counts"]
    assert list(counts) == list(STATUSES) and sum(counts.values()) == 9
    assert counts["torque_saturated"] >= 2 and counts["fell"] >= 1 and counts["ok"] <= 4
    codes = [STATUSES.index(s) for s in statuses]
    assert codes == sorted(codes)
    assert "joint_limit_steps" in rows[0] and "torque_saturated_fraction" in rows[0]


def test_best_gains_file_is_complete_and_loads(tiny_sweep):
    doc = json.load(open(os.path.join(tiny_sweep, "best_gains.json")))
    assert doc["schema"] == "tecvp-gains/1"
    assert set(doc["stance"]) == {"K", "Kd", "Kk"} and set(doc["swing"]) == {"Kdf", "Kkf"}
    assert set(doc["wheeled"]) == {"Ks", "Kds", "Kks"}
    for key in ("objective", "metrics", "scenarios", "slopes_deg", "config_sha256", "seed", "versions"):
        assert key in doc, key
    assert doc["config_sha256"] == experiment.load_config(TINY_SWEEP)[1]
    summary = json.load(open(os.path.join(tiny_sweep, "summary.json")))
    assert doc["objective"]["value"] == pytest.approx(summary["best"]["objective"])
    loaded = load_gains(os.path.join(tiny_sweep, "best_gains.json"), "tecvp")
    assert float(loaded.stance.Kd[0]) == pytest.approx(summary["best"]["values"]["Kd"], rel=1e-6)


def test_sweep_is_deterministic(tiny_sweep, tmp_path):
    """Same config, same seed, same command: the same best_gains.json (apart from its timestamp) and the
    same results.csv, bit for bit."""
    first = str(tmp_path / "first")
    shutil.copytree(tiny_sweep, first)
    shutil.rmtree(tiny_sweep)  # the same command again (an existing folder would need --overwrite)
    assert cli.main(["sweep", TINY_SWEEP, "--out", tiny_sweep, "--quiet"]) == 0
    a = json.load(open(os.path.join(first, "best_gains.json")))
    b = json.load(open(os.path.join(tiny_sweep, "best_gains.json")))
    assert _without_time(a) == _without_time(b)
    assert open(os.path.join(first, "results.csv")).read() == open(os.path.join(tiny_sweep, "results.csv")).read()


def test_mujoco_backend_sweep_ranks_like_mjx(tiny_sweep, tiny_sweep_mujoco):
    """The same sweep on C MuJoCo: the same gain sets are ok as on MJX, with the same ranks (the best set
    first on both), the others are not ok on either, and the outputs say which backend made them. (Among
    the failing sets, whose saturated, bang-bang torques make the two engines' small differences grow, the
    kind of failure and the order may differ: gain set 8 ends torque_saturated on one, joint_limit on the
    other.)"""
    out = tiny_sweep_mujoco

    def ranking(folder):
        rows = [r for r in _read_csv(os.path.join(folder, "results.csv")) if r["reference"] == "0"]
        return {r["gain_set"]: (int(r["rank"]), r["gain_set_status"]) for r in rows}

    mine, theirs = ranking(out), ranking(tiny_sweep)
    assert {g: s == "ok" for g, (_, s) in mine.items()} == {g: s == "ok" for g, (_, s) in theirs.items()}
    assert sum(s != "ok" for _, s in mine.values()) >= 4  # the comparison includes the failing corners
    assert {g: r for g, (r, s) in mine.items() if s == "ok"} == {g: r for g, (r, s) in theirs.items() if s == "ok"}
    assert min(mine, key=lambda g: mine[g][0]) == min(theirs, key=lambda g: theirs[g][0])
    summary = json.load(open(os.path.join(out, "summary.json")))
    assert summary["backend"] == "mujoco" and summary["provenance"]["backend"] == "mujoco"
    assert json.load(open(os.path.join(tiny_sweep, "summary.json")))["backend"] == "mjx"
    assert json.load(open(os.path.join(out, "best_gains.json")))["backend"] == "mujoco"


def test_compare_against_table3(tiny_sweep, capsys):
    path = os.path.join(tiny_sweep, "best_gains.json")
    assert cli.main(["compare", path, "--markdown", "--batch-size", "4"]) == 0
    text = capsys.readouterr().out
    assert "| K0 |" in text and "| 1000 |" in text  # each element beside Table 3's value
    doc = json.load(open(path))
    mine = doc["metrics"][0]["objective"]
    assert f"objective {mine:.4g}" in text  # re-simulated: the same objective as the sweep scored


def test_gain_space_tied_and_untied_dimensions():
    layout = gain_space.GainLayout("tecvp")
    base = layout.flatten(gains.tuned_gains())
    exp = experiment.validate({"gain_space": {"parameters": [
        {"gain": "Ks", "elements": [0, 1], "tied": False, "low": 1, "high": 10},
        {"gain": "K", "elements": [0, 1], "low": 1, "high": 10}]}}, "t")
    space = exp.space
    assert space.labels == ["Ks0", "Ks1", "K[0,1]"]
    flat = space.to_flat(np.array([2.0, 3.0, 4.0]))
    g = layout.unflatten(flat)
    assert list(np.asarray(g.wheeled.Ks)) == [2.0, 3.0]
    assert list(np.asarray(g.stance.K)) == [4.0, 4.0, float(base[2]), float(base[3])]
    unit = gain_space.sample_unit("sobol", 3, 8, None, seed=1)
    assert unit.shape == (8, 3) and np.all((unit >= 0) & (unit <= 1))
    assert np.array_equal(unit, gain_space.sample_unit("sobol", 3, 8, None, seed=1))


@pytest.fixture(scope="module")
def tune_uninterrupted(tmp_path_factory):
    return _run_cli(tmp_path_factory, "tune", TINY_TUNE)


def test_tune_es_writes_history_and_compares_with_cmaes(tune_uninterrupted):
    rows = _read_csv(os.path.join(tune_uninterrupted, "history.csv"))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    assert [int(r["rollouts_used"]) for r in rows] == [5, 10, 15]  # population 4 + centre per iteration
    best = [float(r["best_objective"]) for r in rows]
    assert best == sorted(best, reverse=True)
    cma_rows = _read_csv(os.path.join(tune_uninterrupted, "cmaes_history.csv"))
    assert int(cma_rows[-1]["rollouts_used"]) == 15  # the same budget
    report = open(os.path.join(tune_uninterrupted, "report.md")).read()
    assert "CMA-ES" in report and os.path.getsize(os.path.join(tune_uninterrupted, "convergence.png")) > 0
    doc = json.load(open(os.path.join(tune_uninterrupted, "best_gains.json")))
    assert doc["source"]["kind"] == "tune" and doc["objective"]["value"] <= float(rows[0]["objective"])


def _assert_same_tuning(resumed, uninterrupted):
    """The same histories byte for byte and the same best gains file, apart from its command and time."""
    for name in ("history.csv", "cmaes_history.csv"):
        assert open(os.path.join(resumed, name)).read() == open(os.path.join(uninterrupted, name)).read(), name
    a = json.load(open(os.path.join(resumed, "best_gains.json")))
    b = json.load(open(os.path.join(uninterrupted, "best_gains.json")))
    drop = ("created", "command")
    assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}


@pytest.mark.parametrize("stop_phase", ["es", "cmaes"])
def test_tune_resume_gives_the_uninterrupted_result(tune_uninterrupted, tmp_path, stop_phase):
    """Interrupted in the ES phase (optax state restored from the checkpoint's arrays) or in the CMA-ES
    phase (its state's arrays), the resumed run ends as the uninterrupted one."""
    exp, sha = experiment.load_config(TINY_TUNE)
    out = str(tmp_path / "interrupted")

    def stop(phase, iteration):
        if phase == stop_phase and iteration == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune.run_tune(exp, sha, out, show_progress=False, on_iteration=stop)
    assert not os.path.exists(os.path.join(out, "best_gains.json"))
    assert cli.main(["tune", TINY_TUNE, "--out", out, "--quiet"]) == 2  # refuses to overwrite a checkpoint
    assert cli.main(["tune", TINY_TUNE, "--out", out, "--resume", "--quiet"]) == 0
    _assert_same_tuning(out, tune_uninterrupted)


def test_tune_resume_never_unpickles(tmp_path, capsys):
    """A checkpoint is data only (issue 14 item 10): a pickle that would run code when loaded, left as the
    old checkpoint.pkl or smuggled into checkpoint.npz as an object array, is refused in one line (exit 2)
    and its code never runs."""
    import pickle

    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / tune_checkpoint.LEGACY_CHECKPOINT).write_bytes(pickle.dumps(Payload()))
    smuggled = tmp_path / "smuggled"
    smuggled.mkdir()
    with open(smuggled / tune_checkpoint.CHECKPOINT, "wb") as handle:
        np.savez(handle, **{"meta.json": np.array([Payload()], dtype=object)})
    for folder, expected in ((legacy, "is a pickle, which is never loaded"), (smuggled, "not a readable checkpoint")):
        assert cli.main(["tune", TINY_TUNE, "--out", str(folder), "--resume", "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and expected in err, err
        assert cli.main(["tune", TINY_TUNE, "--out", str(folder), "--quiet"]) == 2  # nor overwritten
        assert "is a folder tecvp did not write (it holds checkpoint" in capsys.readouterr().err
    assert not marker.exists()


def test_checkpoint_round_trip_keeps_every_bit(tmp_path):
    """The tuning state through checkpoint.npz and back: the ES state's arrays and scalars, the optax state's
    leaves and structure inside it, the pool, the JSON history (floats, inf and nan included)."""
    from tecvp_jax.store import checkpoint
    from tecvp_jax.tuning import tuners

    settings = tuners.EsSettings(tune.make_optimizer(config.Optimizer(), 5), 4, 0.3, 1.0, 5, "centered_ranks",
                                 True, 0, np.full(2, -5.0), np.full(2, 5.0))
    es = tuners.make_es(settings)
    theta = np.array([0.1, -2.5])
    state = es.init(theta)
    thetas = es.ask(state)
    fitness = tuners.Fitness(np.array([1.0, 0.5, 2.0, np.nan, 1 / 3]), np.array([0, 0, 1, 2, 0]))
    state = es.step(state, fitness)
    pool = tune_checkpoint.pooled(tune_checkpoint.empty_pool(2), thetas, fitness, 1, 3)
    history = ({"objective": 1 / 3, "best_objective": float("inf"), "grad_norm": float("nan"), "status": "ok"},)
    phase = tune_checkpoint.Phase("es", state, 10, history, False, pool)
    path = str(tmp_path / "c.npz")
    checkpoint.save(path, *tune_checkpoint.checkpoint_contents("ab" * 32, {"es": phase}))
    meta, arrays = checkpoint.load(path)
    back = tune_checkpoint.restored_phase("es", meta, arrays, es.init(theta))
    assert np.array_equal(back.state.theta, state.theta) and np.array_equal(back.best.theta, state.best.theta)
    assert back.best.objective == 1 / 3 and back.best.status == 0 and back.iteration == 1
    assert back.state.grad_norm == state.grad_norm and back.rollouts_used == 10
    assert back.history[0]["objective"] == 1 / 3 and back.history[0]["best_objective"] == float("inf")
    assert np.isnan(back.history[0]["grad_norm"])
    for a, b in zip(back.pool, pool):
        assert np.array_equal(a, b, equal_nan=True) and a.dtype == b.dtype
    import jax

    assert jax.tree.structure(back.state) == jax.tree.structure(state)
    for a, b in zip(jax.tree.leaves(back.state), jax.tree.leaves(state)):
        assert type(a) is type(b) and np.array_equal(np.asarray(a), np.asarray(b))
        assert np.asarray(a).dtype == np.asarray(b).dtype
    assert es.ask(back.state).tolist() == es.ask(state).tolist()  # the next iteration asks the same points


def test_tune_killed_with_sigkill_resumes_to_the_uninterrupted_result(tune_uninterrupted, tmp_path):
    """A tuning process killed (SIGKILL: nothing of it runs after the signal) after its first checkpoint
    resumes from that checkpoint and ends with the uninterrupted run's history and best gains. The child
    holds after each checkpoint until it is killed, so the kill lands before the next one on any machine; the
    wait for the first has no time limit while the child prints (``tests/_progress.py``)."""
    import signal
    import sys

    from _progress import IDLE_S, Child

    out = str(tmp_path / "killed")
    child = "\n".join([
        "import sys, time",
        "from tecvp_jax import cli",
        "from tecvp_jax.tuning import tune",
        "save = tune.save_checkpoint",
        "def slow_save(*args):",
        "    save(*args)",
        "    print('checkpoint saved', flush=True)",
        f"    time.sleep({IDLE_S})",
        "tune.save_checkpoint = slow_save",  # the name the loop calls
        "sys.exit(cli.main(['tune', sys.argv[1], '--out', sys.argv[2]]))",  # not --quiet: a line per iteration
    ])
    checkpoint = os.path.join(out, tune_checkpoint.CHECKPOINT)
    with Child([sys.executable, "-c", child, TINY_TUNE, out]) as proc:
        assert proc.until(lambda: os.path.exists(checkpoint), "waiting for the first checkpoint"), proc.output()
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL and os.path.exists(checkpoint)
    assert not os.path.exists(os.path.join(out, "best_gains.json"))
    # the checkpoint was renamed into place whole (the kill may land while the folder's record is written)
    assert not [n for n in os.listdir(out) if ".tmp-" in n and not n.startswith(outputs.MARKER)]
    assert cli.main(["tune", TINY_TUNE, "--out", out, "--resume", "--quiet"]) == 0
    _assert_same_tuning(out, tune_uninterrupted)
    assert outputs.is_ours(out)  # a leftover temporary file of its own record does not make it foreign


@pytest.mark.slow
def test_autodiff_tuning_lowers_the_objective(tmp_path):
    exp, sha = experiment.load_config(TINY_TUNE)
    tune_section = exp.config.tune.model_copy(update={"method": "autodiff", "iterations": 3, "compare_cmaes": False,
                                           "autodiff": config.Autodiff(horizon_steps=60, clip_norm=1.0)})
    exp = exp._replace(config=exp.config.model_copy(update={"tune": tune_section}))
    result = tune.run_tune(exp, sha, str(tmp_path / "ad"), show_progress=False)
    rows = _read_csv(str(tmp_path / "ad" / "history.csv"))
    assert all(np.isfinite(float(r["grad_norm"])) and float(r["grad_norm"]) > 0 for r in rows)
    assert result["best_objective"] < result["start_objective"]


def test_config_errors_name_the_field():
    cases = [
        ({"controller": "pid"}, "controller: unknown value 'pid'; allowed: tecvp, vmc"),
        ({"scenarios": []}, "scenarios: must be a non-empty list of scenarios (tripod, switching, wheeled_slope)"),
        ({"scenarios": [{"name": "hop"}]}, "scenarios[0].name: unknown value 'hop'"),
        ({"scenarios": [{"name": "wheeled_slope", "variant": "left"}]}, "scenarios[0].variant: unknown value"),
        ({"scenarios": [{"name": "tripod", "duration_s": 9.0}]}, "scenarios[0].duration_s: must be > 0 and <= 2.5"),
        ({"slopes_deg": []}, "slopes_deg: is empty"),
        ({"slopes_deg": [45]}, "slopes_deg[0]: must be >= 0 and <= 30"),
        ({"slopes_deg": {"start": 0, "stop": 10}}, "slopes_deg.count: is missing"),
        ({"gain_space": {"parameters": [{"gain": "Kx", "low": 1, "high": 2}]}}, "gain_space.parameters[0].gain"),
        ({"gain_space": {"parameters": [{"gain": "K", "low": 5, "high": 1}]}}, "low 5 must be below high 1"),
        ({"gain_space": {"parameters": [{"gain": "K", "low": -1, "high": 1}]}}, "parameters[0].low: must be > 0"),
        ({"gain_space": {"parameters": [{"gain": "Kd", "elements": [2], "low": 1, "high": 2}]}},
         "Kd has elements 0-1"),
        ({"sampler": {"type": "latin"}}, "sampler.type: unknown value 'latin'; allowed: grid, random, sobol"),
        ({"batch_size": 0}, "batch_size: must be >= 1"),
        ({"batch_size": 10**6}, "batch_size: must be >= 1 and <= 4096"),
        ({"objective": {"weights": {"speed": 1}}}, "objective.weights.speed: unknown key"),
        ({"objective": {"fall_penalty": float("nan")}}, "objective.fall_penalty: must be finite"),
        ({"reference": "table9"}, "reference: unknown gain set 'table9'"),
        ({"tune": {"method": "bfgs"}}, "tune.method: unknown value 'bfgs'; allowed: es, cmaes, autodiff"),
        ({"tune": {"es": {"population": 5}}}, "tune.es.population: must be even"),
        ({"colour": "red"}, "colour: unknown key"),
        ({"backend": "bullet"}, "backend: unknown value 'bullet'; allowed: mjx, mujoco"),
        ({"backend": "mujoco", "gain_space": {"parameters": [{"gain": "K", "low": 1, "high": 2}]},
          "tune": {"method": "autodiff"}}, "backend: tune.method autodiff needs backend mjx"),
    ]
    for raw, expected in cases:
        with pytest.raises(config.ConfigError) as info:
            experiment.validate(raw, "bad")
        message = str(info.value)
        assert expected in message, (raw, message)
        assert "\n" not in message


def test_bad_config_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenarios: [{name: tripod}]\nbatch_size: -3\n")
    out = tmp_path / "never"
    assert cli.main(["sweep", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "batch_size: must be >= 1" in err
    assert not out.exists() and os.listdir(tmp_path) == ["bad.yaml"]
    unreadable = tmp_path / "broken.yaml"
    unreadable.write_text("scenarios: [unclosed\n")
    assert cli.main(["sweep", str(unreadable), "--out", str(out)]) == 2
    assert "not valid YAML" in capsys.readouterr().err
    assert cli.main(["compare", str(tmp_path / "missing.json")]) == 2
    assert "cannot read gains file" in capsys.readouterr().err


def test_evaluate_programs_are_shared():
    key = evaluate.scenario_key("tecvp", config.Scenario(name="tripod", periods=1, duration_s=0.3))
    assert evaluate.program(key) is evaluate.program(key) is evaluate.DEFAULT_CACHE.program(key)
    own = evaluate.ProgramCache()  # a caller's own cache: its own programs and models, built once each
    mine = evaluate.program(key, cache=own)
    assert mine is own.program(key) and mine is not evaluate.program(key)
    assert evaluate.mj_model(cache=own) is own.model() and own.model() is not evaluate.mj_model()
    assert evaluate.compilations(key, cache=own) == 0  # built, not compiled
    assert pickle.loads(pickle.dumps(own)) is evaluate.DEFAULT_CACHE  # programs stay in their process
    own.clear()
    assert own.get(key) is None and evaluate.DEFAULT_CACHE.get(key) is not None


def test_every_output_records_config_seed_backend_versions_and_command(tiny_sweep, tune_uninterrupted, tmp_path):
    """sweep, tune and compare: every JSON output carries the provenance block, and every other output
    file has it in its folder's provenance.json; compare --out into a sweep's folder adds its own record
    and leaves the sweep's."""
    sweep_sha = experiment.load_config(TINY_SWEEP)[1]
    summary = json.load(open(os.path.join(tiny_sweep, "summary.json")))
    best = json.load(open(os.path.join(tiny_sweep, "best_gains.json")))
    records = provenance.folder_records(tiny_sweep)
    assert set(records) == {"results.csv", "summary.json", "best_gains.json", "report.md", "slices.png", "pareto.png",
                            "report.html"}
    for block in (summary["provenance"], best, *records.values()):
        assert_provenance(block, sweep_sha, "mjx", "tecvp sweep ")
        assert block["seed"] == 0
    tune_sha = experiment.load_config(TINY_TUNE)[1]
    records = provenance.folder_records(tune_uninterrupted)
    assert set(records) == {"best_gains.json", "history.csv", "cmaes_history.csv", "convergence.png", "report.md",
                            "checkpoint.npz", "population.csv", "report.html"}
    for block in (json.load(open(os.path.join(tune_uninterrupted, "best_gains.json"))), *records.values()):
        assert_provenance(block, tune_sha, "mjx", "tecvp tune ")
        assert block["seed"] == experiment.load_config(TINY_TUNE)[0].config.tune.seed
    report = open(os.path.join(tune_uninterrupted, "report.md")).read()
    assert tune_sha in report and "tecvp tune " in report
    folder = str(tmp_path / "sweep_and_compare")
    shutil.copytree(tiny_sweep, folder)
    gains_file = os.path.join(folder, "best_gains.json")
    assert cli.main(["compare", gains_file, "--batch-size", "4", "--out", folder]) == 0
    doc = json.load(open(os.path.join(folder, "compare.json")))
    records = provenance.folder_records(folder)
    for block in (doc["provenance"], records["compare.json"], records["compare.md"], records["compare.html"]):
        assert_provenance(block, provenance.file_digest(gains_file), "mjx", "tecvp compare ")
        assert block["seed"] == best["seed"]
    assert_provenance(records["results.csv"], sweep_sha, "mjx", "tecvp sweep ")
