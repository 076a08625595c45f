"""Outputs never cost the user a file (store/outputs.py): every command refuses, before any work, an output that
would delete or replace what tecvp did not write, and a folder tecvp wrote is replaced only with --overwrite."""

from __future__ import annotations

import hashlib
import os
import shutil

import pytest

from tecvp_jax import cli
from tecvp_jax.store import outputs

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TRIPOD_GRID = os.path.join(ROOT, "configs", "tripod_grid.yaml")
TUNE_CONFIG = os.path.join(ROOT, "configs", "tune_tripod_es.yaml")
GAINS = os.path.join(ROOT, "sweeps", "tripod_grid", "best_gains.json")


def tree_digest(folder) -> dict:
    """{relative path: sha256} of every file under ``folder`` (and its sorted folder names)."""
    found = {}
    for root, dirs, files in os.walk(folder):
        dirs.sort()
        for name in files:
            path = os.path.join(root, name)
            with open(path, "rb") as handle:
                found[os.path.relpath(path, folder)] = hashlib.sha256(handle.read()).hexdigest()
        for name in dirs:
            found[os.path.relpath(os.path.join(root, name), folder) + "/"] = "dir"
    return found


@pytest.fixture
def user_folder(tmp_path):
    """A folder of the user's: a config, a README, notes in a sub-folder."""
    folder = tmp_path / "proj"
    (folder / "notes").mkdir(parents=True)
    (folder / "cfg.yaml").write_text("name: mine\n")
    (folder / "README.md").write_text("my project\n")
    (folder / "notes" / "day1.txt").write_text("ran it\n")
    return folder


def run(argv, capsys):
    code = cli.main(argv)
    err = capsys.readouterr().err
    return code, err


def test_a_published_folder_is_ours_and_is_replaced_only_with_overwrite(tmp_path):
    out = tmp_path / "out"
    with outputs.atomic_folder(str(out)) as tmp:
        with open(os.path.join(tmp, "results.csv"), "w") as handle:
            handle.write("a,b\n1,2\n")
        os.makedirs(os.path.join(tmp, "sub"))
        with open(os.path.join(tmp, "sub", "x.json"), "w") as handle:
            handle.write("{}\n")
    assert outputs.is_ours(str(out))
    with pytest.raises(outputs.OutputError, match="--overwrite"):
        outputs.check_folder(str(out))
    outputs.check_folder(str(out), overwrite=True)
    with outputs.atomic_folder(str(out)) as tmp:
        with open(os.path.join(tmp, "results.csv"), "w") as handle:
            handle.write("a,b\n3,4\n")
    assert (out / "results.csv").read_text() == "a,b\n3,4\n"
    assert not (out / "sub").exists()
    assert [p for p in os.listdir(tmp_path) if p != "out"] == []  # no temporary folder left beside it


def test_a_changed_or_added_file_makes_the_folder_not_ours(tmp_path):
    out = tmp_path / "out"
    with outputs.atomic_folder(str(out)) as tmp:
        with open(os.path.join(tmp, "report.md"), "w") as handle:
            handle.write("ours\n")
    (out / "report.md").write_text("edited by the user\n")
    with pytest.raises(outputs.OutputError, match="report.md, which tecvp did not write"):
        outputs.check_folder(str(out), overwrite=True)
    (out / "report.md").write_text("ours\n")
    (out / "mine.txt").write_text("x\n")
    with pytest.raises(outputs.OutputError, match="mine.txt"):
        outputs.check_folder(str(out), overwrite=True)
    # a file added while a run was under way: the publish refuses and keeps the old folder whole
    os.remove(out / "mine.txt")
    with pytest.raises(outputs.OutputError, match="changed during the run"):
        with outputs.atomic_folder(str(out)) as tmp:
            (out / "late.txt").write_text("added meanwhile\n")
            with open(os.path.join(tmp, "report.md"), "w") as handle:
                handle.write("new\n")
    assert (out / "late.txt").exists() and (out / "report.md").read_text() == "ours\n"
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_a_committed_folder_written_before_the_marker_is_ours_by_its_provenance(tmp_path):
    """The sweeps committed before the marker existed can be regenerated with --overwrite: tripod_grid as it was
    committed then (its marker and report.html came with `tecvp report` later)."""
    folder = str(tmp_path / "tripod_grid")
    shutil.copytree(os.path.join(ROOT, "sweeps", "tripod_grid"), folder)
    for name in (outputs.MARKER, "report.html"):
        os.remove(os.path.join(folder, name))
    assert outputs.foreign_files(folder) == []
    assert outputs.foreign_files(os.path.join(ROOT, "sweeps", "identify_demo")) is None  # run.sh, configs: not ours


def test_out_never_the_working_directory_a_parent_or_a_link(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "keep.txt").write_text("x\n")
    for out in (".", "..", str(tmp_path)):
        code, err = run(["simulate", "tripod", "--out", out], capsys)
        assert code == 2 and "working directory" in err, err
    os.symlink(tmp_path / "target", tmp_path / "link")
    (tmp_path / "target").mkdir()
    code, err = run(["simulate", "tripod", "--out", "link"], capsys)
    assert code == 2 and "symbolic link" in err
    assert sorted(os.listdir(tmp_path)) == ["keep.txt", "link", "target"]


def test_an_existing_folder_of_the_users_survives_every_command(user_folder, tmp_path, capsys):
    before = tree_digest(user_folder)
    out = str(user_folder)
    log = tmp_path / "log.npz"
    log.write_bytes(b"not read")
    commands = [
        ["simulate", "tripod", "--out", out],
        ["simulate", "tripod", "--out", out, "--overwrite"],
        ["sweep", TRIPOD_GRID, "--out", out],
        ["sweep", TRIPOD_GRID, "--out", out, "--overwrite"],
        ["sweep", str(user_folder / "cfg.yaml"), "--out", out, "--overwrite"],  # holds its own input
        ["tune", TUNE_CONFIG, "--out", out],
        ["tune", TUNE_CONFIG, "--out", out, "--overwrite"],
        ["compare", GAINS, "--out", out],
        ["robustness", GAINS, "--out", out, "--overwrite"],
        ["identify", str(log), "--params", "payload_kg", "--out", out, "--overwrite"],
        ["identify", str(user_folder / "README.md"), "--params", "payload_kg", "--out", str(tmp_path / "new")],
        ["record", "tripod", "--out", str(user_folder / "README.md")],
        ["robot", os.path.join(ROOT, "configs", "robots", "paper_hexapod.yaml"), "--mjcf", str(user_folder / "cfg.yaml")],
        ["bench", "--json", str(user_folder / "cfg.yaml")],
        ["robustness", GAINS, "--out", str(tmp_path / "r"), "--json", str(user_folder / "README.md")],
    ]
    for argv in commands:
        code, err = run(argv, capsys)
        assert code == 2, (argv, err)
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert tree_digest(user_folder) == before, argv
    assert not (tmp_path / "new").exists()


def test_identify_into_the_folder_of_its_log_is_refused(tmp_path, capsys):
    (tmp_path / "logs").mkdir()
    log = tmp_path / "logs" / "run.npz"
    log.write_bytes(b"x")
    code, err = run(["identify", str(log), "--params", "payload_kg", "--out", str(tmp_path / "logs"), "--overwrite"],
                    capsys)
    assert code == 2 and "holds the input" in err
    assert log.read_bytes() == b"x"


def test_a_configs_output_stays_beside_the_config(tmp_path, capsys):
    victim = tmp_path / "somewhere"
    victim.mkdir()
    (victim / "precious.txt").write_text("x\n")
    project = tmp_path / "project"
    project.mkdir()
    for given in ("../somewhere", str(victim), "."):
        cfg = project / "theirs.yaml"
        cfg.write_text(f"output: {given}\n")
        code, err = run(["sweep", str(cfg)], capsys)
        assert code == 2 and "output:" in err and "inside the config's folder" in err, err
    assert (victim / "precious.txt").read_text() == "x\n"
    cfg = project / "c.yaml"
    cfg.write_text("output: runs/c\n")
    args = cli._build_parser().parse_args(["sweep", str(cfg)])
    from tecvp_jax.tuning.experiment import load_config

    loaded, _ = load_config(str(cfg))
    out, flag = cli._config_out(args, loaded.config)
    assert out == str(project / "runs" / "c") and "output" in flag


def test_single_output_files_are_replaced_only_with_overwrite_and_only_when_tecvp_wrote_them(tmp_path):
    target = tmp_path / "bench.json"
    outputs.output_json(str(target), {"a": 1})
    assert outputs.written_unchanged(str(target))
    with pytest.raises(outputs.OutputError, match="--overwrite"):
        outputs.check_file(str(target), flag="--json")
    outputs.check_file(str(target), flag="--json", overwrite=True)
    with pytest.raises(outputs.OutputError, match="one of the inputs"):
        outputs.check_file(str(target), flag="--json", inputs=[str(target)], overwrite=True)
    # a file of the user's at that name: refused even with --overwrite; one of ours edited since: the same
    mine = tmp_path / "my.json"
    mine.write_text("{}\n")
    target.write_text('{"a": 2}\n')
    for path in (mine, target):
        with pytest.raises(outputs.OutputError, match=r"was not written by tecvp, or was changed since"):
            outputs.check_file(str(path), flag="--json", overwrite=True)
    # the record of single files does not make the folder tecvp's
    assert sorted(os.listdir(tmp_path)) == [outputs.FILES_RECORD, "bench.json", "my.json"]
    assert outputs.foreign_files(str(tmp_path)) is None


def test_a_temporary_file_left_by_a_killed_write_of_ours_is_ours(tmp_path):
    out = tmp_path / "out"
    with outputs.atomic_folder(str(out)) as tmp:
        with open(os.path.join(tmp, "checkpoint.npz"), "wb") as handle:
            handle.write(b"state")
    (out / "checkpoint.npz.tmp-4242").write_bytes(b"half")
    (out / (outputs.MARKER + ".tmp-4242")).write_bytes(b"half")
    assert outputs.is_ours(str(out))
    (out / "notes.txt.tmp-1").write_bytes(b"mine")  # not the temporary file of a file of ours
    assert outputs.foreign_files(str(out)) == ["notes.txt.tmp-1"]
