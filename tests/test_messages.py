"""Words that say what is wrong and what to do: each refusal names the file (and the line, column or key) and
what the user can do, and no page or message names a folder the user never gave. None of these runs a
rollout: they use the committed runs (sweeps/, tests/data/report_runs) and stand-ins for the parts that would."""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import threading
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from tecvp_jax import cli
from tecvp_jax.store import chunk_store, outputs
from tecvp_jax.tuning import compare, experiment, html_reports, robustness, scoring, selection, sweep, tune_report

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PERTURBED_RUN = os.path.join(ROOT, "sweeps", "robust_tripod_es", "best_gains.json")  # a perturbed tune's file
REPORT_RUNS = os.path.join(ROOT, "tests", "data", "report_runs")
TINY_SWEEP = os.path.join(ROOT, "tests", "data", "tiny_sweep.yaml")


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("tecvp: error: "), err
    return err


# ---------------------------------------------------------------- compare


def test_compare_takes_a_perturbed_runs_own_file_on_the_draws_it_records():
    """A perturbed run's best_gains.json is compared on the draws it records (its samples, seed and ranges) with
    its own risk settings (objective.aggregate, min_success_rate), not refused for want of a perturbations
    section the user never wrote."""
    with open(PERTURBED_RUN, encoding="utf-8") as handle:
        doc = json.load(handle)
    setup = compare.comparison_setup(PERTURBED_RUN)
    assert scoring.perturbation_summary(setup.exp.perturbation_spec) == doc["perturbations"]
    assert setup.exp.config.objective.as_spec() == doc["objective"]["spec"]
    assert doc["objective"]["spec"]["aggregate"] == {"method": "cvar", "alpha": 0.25}


def test_a_malformed_recorded_perturbations_block_names_the_gains_file(tmp_path):
    with open(PERTURBED_RUN, encoding="utf-8") as handle:
        doc = json.load(handle)
    doc["perturbations"] = {"samples": 3, "seed": 0}  # no ranges
    path = tmp_path / "best_gains.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(compare.CompareError) as refusal:
        compare.comparison_setup(str(path))
    assert str(refusal.value).startswith(f"{path}: perturbations.ranges: must be a mapping")
    assert "--perturbations" not in str(refusal.value)


# ---------------------------------------------------------------- pages name no temporary folder


def test_a_robustness_page_written_through_the_temporary_folder_names_the_gains_not_that_folder(tmp_path):
    """`tecvp robustness` builds its folder as .tecvp-tmp-* and renames it: report.html (its title and its
    summary table) names the gains file's label, as report.md and robustness.png do, never the temporary folder."""
    with open(os.path.join(REPORT_RUNS, "comparison", "table3", "robustness.json"), encoding="utf-8") as handle:
        doc = json.load(handle)
    out = str(tmp_path / "published")
    with outputs.atomic_folder(out) as tmp:
        robustness.write_outputs(tmp, [doc], [doc["gains_file"]])
    for name in ("report.html", "report.md"):
        with open(os.path.join(out, name), encoding="utf-8") as handle:
            text = handle.read()
        assert ".tecvp-tmp" not in text, name
    with open(os.path.join(out, "report.html"), encoding="utf-8") as handle:
        title = re.search(r"<title>(.*?)</title>", handle.read(), re.S).group(1)
    assert title.startswith(f"Robustness of {doc['label']} ("), title


# ---------------------------------------------------------------- gains files that are no JSON object


GAINS_READERS = [  # (command line with GAINS for the file, what precedes the file's name in the message)
    (["simulate", "tripod", "--gains", "GAINS"], "--gains "),
    (["record", "tripod", "--gains", "GAINS", "--out", "OUT/log.npz"], "--gains "),
    (["compare", "GAINS"], ""),
    (["robustness", "GAINS", "--out", "OUT/robustness"], ""),
    (["export", "GAINS", "--out", "OUT/params.yaml"], ""),
]
NOT_AN_OBJECT = {  # file content -> what the message says it reads as
    "root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n": "reads as plain text",
    "": "reads as nothing",
    "- 1\n- 2\n": "reads as a list",
    "[1, 2]": "a JSON array",
}


@pytest.mark.parametrize("argv,prefix", GAINS_READERS, ids=[a[0] for a, _ in GAINS_READERS])
@pytest.mark.parametrize("content", list(NOT_AN_OBJECT), ids=["passwd", "empty", "yaml_list", "json_array"])
def test_a_gains_file_that_is_no_json_object_is_said_to_be_so(tmp_path, capsys, argv, prefix, content):
    """Every command that reads a gains file says a file that is not a JSON object (an /etc/passwd, an empty
    file, a list) is not a gains file, and what it reads as, instead of "schema must be ..., got 'str'"."""
    path = tmp_path / "gains.json"
    path.write_text(content)
    (tmp_path / "out").mkdir()
    args = [str(path) if a == "GAINS" else a.replace("OUT", str(tmp_path / "out")) for a in argv]
    assert cli.main(args) == 2
    err = _one_line_error(capsys)
    assert f"tecvp: error: {prefix}{path}: " in err, err
    assert NOT_AN_OBJECT[content] in err and "schema must be" not in err, err
    if content.startswith("root"):
        assert "not valid JSON" in err
    assert os.listdir(tmp_path / "out") == []


# ---------------------------------------------------------------- tecvp report on damaged folders


def _sweep_copy(tmp_path) -> str:
    folder = str(tmp_path / "sweep")
    shutil.copytree(os.path.join(REPORT_RUNS, "sweep"), folder)
    for page in ("report.html", "compare.html"):  # what report would write: it must not appear
        os.remove(os.path.join(folder, page))
    return folder


def _report_refused(folder, capsys, arg=None) -> str:
    assert cli.main(["report", arg or folder]) == 2
    err = _one_line_error(capsys)
    assert not os.path.exists(os.path.join(folder, "report.html"))
    return err


def test_report_on_a_truncated_results_csv_names_the_file_the_line_and_the_column(tmp_path, capsys):
    folder = _sweep_copy(tmp_path)
    results = os.path.join(folder, "results.csv")
    with open(results, encoding="utf-8") as handle:
        lines = handle.read().splitlines(keepends=True)
    header = lines[0].rstrip("\n").split(",")
    cut = "".join(lines[:4]) + lines[4][:len(lines[4]) // 2]  # line 5 ends half-way
    with open(results, "w", encoding="utf-8") as handle:
        handle.write(cut)
    cells = len(lines[4][:len(lines[4]) // 2].split(","))
    err = _report_refused(folder, capsys)
    assert f"{results}: line 5: the row ends at column {cells} of {len(header)}: no cell for column " \
           f"{header[cells]!r}" in err, err
    with open(results, "w", encoding="utf-8") as handle:  # cut at the end of a line: fewer rows than it ran
        handle.write("".join(lines[:4]))
    err = _report_refused(folder, capsys)
    assert f"{results}: 3 rollout rows, where summary.json counts {len(lines) - 1}" in err, err
    rank = header.index("rank")
    bad = lines[1].split(",")
    bad[rank] = "first"
    with open(results, "w", encoding="utf-8") as handle:
        handle.write("".join([lines[0], ",".join(bad), *lines[2:]]))
    err = _report_refused(folder, capsys)
    assert f"{results}: line 2, column 'rank': must be an integer, got 'first'" in err, err


def test_report_on_a_truncated_tune_history_names_the_file_and_line(tmp_path, capsys):
    folder = str(tmp_path / "tune")
    shutil.copytree(os.path.join(REPORT_RUNS, "tune"), folder)
    os.remove(os.path.join(folder, "report.html"))
    history = os.path.join(folder, "es_history.csv")
    with open(history, encoding="utf-8") as handle:
        text = handle.read()
    with open(history, "w", encoding="utf-8") as handle:
        handle.write(text[:text.index("\n", text.index("\n") + 1) + 8])  # line 3 cut after 8 characters
    err = _report_refused(folder, capsys)
    assert f"{history}: line 3: the row ends at column " in err, err


@pytest.mark.parametrize("kind", ["fifo", "dev_zero_link"])
def test_report_names_an_input_that_is_no_regular_file(tmp_path, capsys, kind):
    """results.csv as a FIFO or a link to /dev/zero: refused naming the file and what it is (it was "holds no
    finished run"), never opened (a FIFO would block, /dev/zero never ends)."""
    folder = _sweep_copy(tmp_path)
    results = os.path.join(folder, "results.csv")
    os.remove(results)
    if kind == "fifo":
        os.mkfifo(results)
        what = "a FIFO, not a regular file"
        # a writer that ends a reader's wait at once: a report that opened the FIFO fails here instead of hanging
        writer = threading.Thread(target=lambda: os.close(os.open(results, os.O_WRONLY)), daemon=True)
        writer.start()
    else:
        os.symlink("/dev/zero", results)
        what = "a symbolic link to /dev/zero, a character device, not a regular file"
    err = _report_refused(folder, capsys)
    assert f"DIR: {results}: {what}" in err and "holds no finished run" not in err, err
    if kind == "fifo":
        assert writer.is_alive()  # nobody opened the FIFO for reading
        os.close(os.open(results, os.O_RDONLY | os.O_NONBLOCK))  # let the writer go
        writer.join(10)


def test_report_refuses_a_link_to_a_run_folder_as_a_link(tmp_path, capsys):
    """report DIR writes report.html into DIR: a symbolic link is refused as one (as every output folder is),
    naming its target, not called "not a folder"."""
    folder = _sweep_copy(tmp_path)
    link = str(tmp_path / "link")
    os.symlink(folder, link)
    for arg in (link, link + "/"):
        err = _report_refused(folder, capsys, arg)
        assert f"DIR: {arg} is a symbolic link (to {folder})" in err and "not a folder" not in err, err


# ---------------------------------------------------------------- a sweep's saved chunks


def test_a_full_disk_while_the_outputs_are_written_says_every_chunk_is_saved(tmp_path, capsys, monkeypatch):
    """The chunks all ran (a stand-in here), then the disk fills while the outputs are written: one line saying
    that every chunk is saved and that --resume finishes; the chunks stay, no output folder and no leftover."""
    out = str(tmp_path / "out")
    partial = chunk_store.partial_folder(out)

    def no_space(exp, sha, out_dir, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", os.path.join(out_dir, "results.csv"))

    monkeypatch.setattr(sweep, "evaluate_sweep", lambda exp, **kwargs: object())  # every chunk "saved"
    monkeypatch.setattr(sweep, "write_sweep", no_space)
    assert cli.main(["sweep", TINY_SWEEP, "--out", out, "--quiet"]) == 2
    err = _one_line_error(capsys)
    assert err.startswith("tecvp: error: the disk is full: "), err
    assert f"all 3 chunks are saved in {partial}" in err and "--resume" in err, err
    assert os.path.isdir(partial) and not os.path.exists(out)
    assert sorted(os.listdir(tmp_path)) == ["out.partial"]


@pytest.mark.parametrize("resume", [False, True], ids=["new", "resume"])
def test_an_out_partial_that_is_a_file_is_named_and_kept(tmp_path, capsys, resume):
    """OUT.partial as a plain file: with or without --resume, one line saying it is a file and not tecvp's folder
    of saved chunks (it was "does not exist" and "holds the saved chunks"); the file is left as it was."""
    out = str(tmp_path / "out")
    partial = chunk_store.partial_folder(out)
    with open(partial, "w", encoding="utf-8") as handle:
        handle.write("my notes\n")
    assert cli.main(["sweep", TINY_SWEEP, "--out", out, "--quiet", *(["--resume"] if resume else [])]) == 2
    err = _one_line_error(capsys)
    assert f"{partial} is a file, not tecvp's folder of saved chunks; move it away" in err, err
    with open(partial, encoding="utf-8") as handle:
        assert handle.read() == "my notes\n"
    assert sorted(os.listdir(tmp_path)) == ["out.partial"]


# ---------------------------------------------------------------- margins that do not exist, in words


def _no_margins(doc: dict) -> dict:
    """A robustness document whose nominal robot fails everywhere: no delay margin, no gain margin."""
    doc = json.loads(json.dumps(doc))
    doc["delay_margin_ms"] = doc["gain_margin_low"] = doc["gain_margin_high"] = None
    for row in doc["per_scenario"]:
        row["delay_margin_ms"] = row["gain_margin_low"] = row["gain_margin_high"] = None
    return doc


def test_a_missing_margin_says_what_it_means_in_every_robustness_output(tmp_path, capsys, monkeypatch):
    """No delay margin (fails even without delay) and no gain margin (fails at 1x) are said in words in report.md,
    comparison.md, report.html and the printed line: never "Nonex-Nonex" or "- ms"."""
    with open(os.path.join(REPORT_RUNS, "comparison", "table3", "robustness.json"), encoding="utf-8") as handle:
        doc = _no_margins(json.load(handle))
    doc.update(control_period_ms=1.0, label="table3")
    twin = {**doc, "label": "table3-2"}
    monkeypatch.setattr(robustness, "run_gains_files", lambda files, labels, *args, **kwargs: [doc, twin][:len(files)])
    for names, out in ((["table3"], tmp_path / "one"), (["table3", "tuned"], tmp_path / "two")):
        assert cli.main(["robustness", *names, "--out", str(out)]) == 0
        printed = capsys.readouterr().out
        assert ("delay margin none (fails even without delay); gain margin none (no factor passes: fails at 1x)"
                in printed), printed
        texts = [(out / "report.md") if len(names) == 1 else (out / "comparison.md"), out / "report.html"]
        texts += [out / "table3" / "report.md"] if len(names) > 1 else []
        for path in texts:
            text = path.read_text(encoding="utf-8")
            assert "none (fails even without delay)" in text and "none (no factor passes: fails at 1x)" in text, path
            assert "Nonex" not in text and "- ms" not in text and "-x--x" not in text, path
    assert "**delay margin none (fails even without delay)**" in (tmp_path / "one" / "report.md").read_text()


def test_a_nominal_delay_margin_that_does_not_exist_is_said_in_the_verdict_and_its_tables():
    """The tune's verdict and its test table on a scenario that fails at 0 ms of delay: "fails even without
    delay", never "- ms"."""
    with open(os.path.join(ROOT, "tests", "data", "tiny_tune_cmaes.yaml"), encoding="utf-8") as handle:
        raw = yaml.safe_load(handle)
    raw["tune"]["constraints"] = {"min_success_rate": 0.5, "min_delay_margin_ms": 2, "delay_margin_on": "nominal"}
    exp = experiment.validate(raw, "t", os.path.join(ROOT, "tests", "data"), need_tune=True)
    test = SimpleNamespace(rollout_status=np.zeros(6, np.int64), scenario_of_rollout=np.zeros(6, np.int64),
                           evaluation=SimpleNamespace(gain_set=np.repeat(np.arange(3), 2)),
                           scenarios=[scoring.ScenarioRef(0, "tripod", None, 0.0, 1.0)],
                           margins={"routh_margin_tripod": np.full(3, 2.0)}, objective=np.ones(3),
                           status=np.zeros(3, np.int64), worst_scenario_success_rate=np.ones(3))
    verdict = selection.test_verdict(exp, test, [None])
    assert "a nominal delay margin below 2 ms on 1 of 1 scenarios (tripod fails even without delay)" in verdict.sentence
    assert "- ms" not in verdict.sentence
    lines = "\n".join(tune_report._test_lines(exp, test, scoring.fmt, verdict))
    assert "| tripod | 2/2 | 1 | [0.342, 1] | yes | none (fails even without delay) | no |" in lines, lines


# ---------------------------------------------------------------- which success rate


def test_the_tune_page_says_which_success_rate_each_table_shows(tmp_path):
    """report.html of a tune: the Result's share is over all rollouts, the candidates', constraints' and test's the
    worst scenario's (the one min_success_rate is held against); no bare "success rate" headline."""
    _, sections = html_reports.tune_sections(os.path.join(REPORT_RUNS, "tune"))
    by_title = {s.title: s.body for s in sections}
    assert "<th>success rate (all rollouts)</th>" in by_title["Result"]
    assert "<th>worst scenario&#x27;s success rate</th>" in by_title["Candidates"]
    assert "worst scenario&#x27;s success rate" in by_title["Constraints"]
    assert "worst scenario's success rate 1" in by_title["Test"]
    assert "<th>success rate</th>" not in by_title["Result"] + by_title["Candidates"] + by_title["Constraints"]


# ---------------------------------------------------------------- a named gain set given as a file


@pytest.mark.parametrize("argv,hint", [
    (["--gains", "tuned"], "--gains: tuned is not a file; did you mean --gain-set tuned?"),
    (["--gains", "table4"], "--gains: table4 is not a file; did you mean --gain-set table4 --controller vmc?"),
    (["--gains", "table4", "--controller", "vmc"], "--gains: table4 is not a file; did you mean --gain-set table4?"),
], ids=["tuned", "vmc_set", "vmc"])
def test_gains_naming_a_gain_set_says_gain_set_was_meant(tmp_path, capsys, monkeypatch, argv, hint):
    monkeypatch.chdir(tmp_path)  # no file of that name here
    assert cli.main(["simulate", "tripod", *argv, "--out", str(tmp_path / "out")]) == 2
    assert _one_line_error(capsys) == f"tecvp: error: {hint}"
    assert not (tmp_path / "out").exists()


def test_gains_naming_neither_a_file_nor_a_gain_set_still_says_it_cannot_be_read(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["simulate", "tripod", "--gains", "tuned.json", "--out", str(tmp_path / "out")]) == 2
    assert "--gains tuned.json: cannot read gains file" in _one_line_error(capsys)
    (tmp_path / "tuned").write_text("{}")  # a file named like a gain set is read as the file it is
    assert cli.main(["simulate", "tripod", "--gains", "tuned", "--out", str(tmp_path / "out")]) == 2
    assert "--gains tuned: schema must be 'tecvp-gains/1'" in _one_line_error(capsys)
