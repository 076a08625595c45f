"""Nothing mixed, nothing lost: a resume that would mix two runs is refused (robot, inputs, code, an edited
manifest, a checkpoint holding numbers no tune writes); tecvp replaces only files it wrote, unchanged since, and
never removes a folder it did not create; a swap killed at any point is finished by the next command, which says
so. None of these tests runs a rollout: each refusal comes before any work."""

from __future__ import annotations

import glob
import hashlib
import json
import os
import sys

import numpy as np
import pytest
from _progress import run_with_hang_guard

from tecvp_jax import cli
from tecvp_jax.store import chunk_store, outputs
from tecvp_jax.tuning import experiment, sweep, tune_checkpoint, tuners

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY_SWEEP = os.path.join(ROOT, "tests", "data", "tiny_sweep.yaml")
COMPACT = os.path.join(ROOT, "configs", "robots", "compact_hexapod.yaml")
PAPER = os.path.join(ROOT, "configs", "robots", "paper_hexapod.yaml")
GAINS = os.path.join(ROOT, "sweeps", "tripod_grid", "best_gains.json")


def run(argv, capsys):
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.err


def tree(folder) -> dict:
    """{relative path: sha256 or "dir"} of everything under ``folder``."""
    found = {}
    for root, dirs, files in os.walk(folder):
        for name in files:
            path = os.path.join(root, name)
            found[os.path.relpath(path, folder)] = hashlib.sha256(open(path, "rb").read()).hexdigest()
        for name in dirs:
            found[os.path.relpath(os.path.join(root, name), folder) + "/"] = "dir"
    return found


def _partial_of(out, robot=None):
    """An interrupted tiny sweep's partial folder for ``out`` (on ``robot``), with one saved chunk."""
    exp, sha = experiment.load_config(TINY_SWEEP, robot_path=robot)
    store = chunk_store.ChunkFolder.create(chunk_store.partial_folder(out), sweep.manifest(exp, sha))
    rows = np.arange(4)
    store.save(0, 0, rows, {"objective": np.zeros(4)}, 40)
    store.close()
    return exp, sha, store


# ---------------------------------------------------------------- a resume checks what it mixes


def test_a_sweep_resumed_on_another_robot_is_refused(tmp_path, capsys):
    out = str(tmp_path / "x")
    _partial_of(out)
    code, err = run(["sweep", TINY_SWEEP, "--out", out, "--resume", "--robot", COMPACT, "--quiet"], capsys)
    assert code == 2, err
    assert "it ran on another robot (robot_sha256" in err and err.count("\n") == 1, err
    assert len(os.listdir(os.path.join(chunk_store.partial_folder(out), "chunks"))) == 1  # nothing changed


def test_a_chunk_under_an_edited_manifest_is_recomputed_not_mixed(tmp_path, capsys):
    """The manifest's robot_sha256 edited to the compact robot's: the manifest matches, but each chunk carries
    the digest of the run that computed it, so the paper robot's chunk is not read into the compact's run."""
    out = str(tmp_path / "x")
    exp, sha, store = _partial_of(out)
    partial = chunk_store.partial_folder(out)
    compact, compact_sha = experiment.load_config(TINY_SWEEP, robot_path=COMPACT)
    wanted = sweep.manifest(compact, compact_sha)
    doc = json.load(open(os.path.join(partial, chunk_store.MANIFEST)))
    for key in ("robot_sha256", "inputs_sha256"):
        doc[key] = wanted[key]
    json.dump(doc, open(os.path.join(partial, chunk_store.MANIFEST), "w"))
    reopened = chunk_store.ChunkFolder.reopen(partial, wanted)
    try:
        assert reopened.load(0, 0, np.arange(4)) is None
    finally:
        reopened.close()
    assert "was computed by another run" in capsys.readouterr().err


def test_a_chunk_of_the_same_run_is_read_back(tmp_path):
    out = str(tmp_path / "x")
    exp, sha, _ = _partial_of(out)
    reopened = chunk_store.ChunkFolder.reopen(chunk_store.partial_folder(out), sweep.manifest(exp, sha))
    try:
        metrics, steps = reopened.load(0, 0, np.arange(4))
    finally:
        reopened.close()
    assert steps == 40 and np.array_equal(metrics["objective"], np.zeros(4))


def test_a_manifest_with_another_robot_digest_is_refused(tmp_path):
    out = str(tmp_path / "x")
    exp, sha, _ = _partial_of(out)
    partial = chunk_store.partial_folder(out)
    doc = json.load(open(os.path.join(partial, chunk_store.MANIFEST)))
    doc["robot_sha256"] = "0" * 64
    json.dump(doc, open(os.path.join(partial, chunk_store.MANIFEST), "w"))
    with pytest.raises(chunk_store.ResumeError, match="it ran on another robot"):
        chunk_store.ChunkFolder.reopen(partial, sweep.manifest(exp, sha))


def test_a_chunk_name_that_is_a_folder_is_refused_not_replaced(tmp_path):
    out = str(tmp_path / "x")
    exp, sha, _ = _partial_of(out)
    partial = chunk_store.partial_folder(out)
    mine = os.path.join(partial, "chunks", "s00-c00001.npz")
    os.makedirs(os.path.join(mine, "inside"))
    with pytest.raises(chunk_store.ResumeError, match=r"s00-c00001.npz is a folder, not a chunk tecvp wrote"):
        chunk_store.ChunkFolder.reopen(partial, sweep.manifest(exp, sha))
    assert os.path.isdir(os.path.join(mine, "inside"))


@pytest.mark.parametrize("resume", [False, True])
def test_a_partial_folder_that_is_a_link_writes_nothing_through_it(tmp_path, capsys, resume):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine\n")
    before = tree(mine)
    out = str(tmp_path / "x")
    os.symlink(mine, chunk_store.partial_folder(out))
    code, err = run(["sweep", TINY_SWEEP, "--out", out, "--quiet", *(["--resume"] if resume else [])], capsys)
    assert code == 2 and "is a symbolic link" in err and err.count("\n") == 1, err
    assert tree(mine) == before  # no lock file, no chunk


def _es_phase(theta=(0.1, -2.5)):
    import optax

    settings = tuners.EsSettings(optax.adam(0.1), 4, 0.1, 0.1, 2, "centered_ranks", True, 0, np.full(2, -5.0),
                                 np.full(2, 5.0))
    es = tuners.make_es(settings)
    state = es.init(np.array(theta))
    thetas = es.ask(state)
    fitness = tuners.Fitness(np.array([1.0, 0.5, 2.0, np.nan, 1 / 3]), np.array([0, 0, 1, 2, 0]))
    state = es.step(state, fitness)
    pool = tune_checkpoint.pooled(tune_checkpoint.empty_pool(2), thetas, fitness, 1, 3)
    return es, tune_checkpoint.Phase("es", state, 10, (), False, pool)


def _restore(phase, es, bounds=(np.full(2, -5.0), np.full(2, 5.0))):
    meta, arrays = tune_checkpoint.checkpoint_contents("ab" * 32, {"es": phase})
    return tune_checkpoint.restored_phase("es", meta, arrays, es.init(np.array([0.1, -2.5])), bounds)


def test_a_checkpoint_holding_nan_or_points_outside_the_space_is_refused():
    es, phase = _es_phase()
    assert _restore(phase, es).iteration == 1  # as written: restored (a NaN objective in the pool is data)
    bad = phase._replace(state=phase.state._replace(theta=np.array([np.nan, 0.0])))
    with pytest.raises(tune_checkpoint.ResumeError, match=r"es phase holds a value that is not finite in theta"):
        _restore(bad, es)
    far = phase._replace(pool=phase.pool._replace(thetas=phase.pool.thetas + 100.0))
    with pytest.raises(tune_checkpoint.ResumeError, match=r"outside the gain space's bounds in pool.thetas"):
        _restore(far, es)
    status = phase._replace(pool=phase.pool._replace(status=np.array([0, 7, 0])))
    with pytest.raises(tune_checkpoint.ResumeError, match=r"the status 7 \(statuses are 0-4\)"):
        _restore(status, es)


def test_a_tune_checkpoint_of_another_robot_or_backend_is_refused_naming_it(tmp_path):
    identity = {"config_sha256": "a" * 64, "robot_sha256": "b" * 64, "inputs_sha256": "c" * 64, "backend": "mjx",
                "batch_size": 4, "source_digest": "d" * 64}
    from tecvp_jax.store import checkpoint

    checkpoint.save(str(tmp_path / tune_checkpoint.CHECKPOINT), *tune_checkpoint.checkpoint_contents(identity, {}))
    assert tune_checkpoint.load_checkpoint(str(tmp_path), identity)[0]["identity"] == identity
    for key, words in (("robot_sha256", "another robot"), ("backend", "another backend"),
                       ("inputs_sha256", "other inputs"), ("source_digest", "another version of the package code")):
        with pytest.raises(tune_checkpoint.ResumeError, match=f"belongs to a tune of {words} \\({key} "):
            tune_checkpoint.load_checkpoint(str(tmp_path), {**identity, key: "e" * 64 if key != "backend" else "mujoco"})


def test_the_inputs_digest_tells_robots_and_gains_apart(tmp_path):
    paper, _ = experiment.load_config(TINY_SWEEP)
    compact, _ = experiment.load_config(TINY_SWEEP, robot_path=COMPACT)
    assert paper.inputs_sha256 == experiment.load_config(TINY_SWEEP)[0].inputs_sha256
    assert paper.inputs_sha256 != compact.inputs_sha256


# ---------------------------------------------------------------- single files: only what tecvp wrote


def test_overwrite_never_replaces_a_users_single_file(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name, argv in (("my_model.xml", ["robot", PAPER, "--mjcf", "my_model.xml", "--overwrite"]),
                       ("my_log.npz", ["record", "tripod", "--out", "my_log.npz", "--overwrite"]),
                       ("my.json", ["robustness", GAINS, "--out", "check", "--json", "my.json", "--overwrite"]),
                       ("params.yaml", ["export", GAINS, "--format", "ros2", "--out", "params.yaml", "--overwrite"])):
        (tmp_path / name).write_bytes(b"mine\n")
        code, err = run(argv, capsys)
        assert code == 2 and f"{name} was not written by tecvp, or was changed since" in err, (name, err)
        assert (tmp_path / name).read_bytes() == b"mine\n"
    assert not os.path.exists(tmp_path / "check")


def test_export_overwrite_keeps_a_users_hand_edits(tmp_path, capsys):
    params = tmp_path / "params.yaml"
    argv = ["export", GAINS, "--format", "ros2", "--out", str(params)]
    assert run(argv, capsys)[0] == 0
    assert run([*argv, "--overwrite"], capsys)[0] == 0  # its own file, unchanged: replaced
    edited = params.read_text().replace("K_per_s: [", "K_per_s: [1.0, ") + "# tuned by hand\n"
    params.write_text(edited)
    code, err = run([*argv, "--overwrite"], capsys)
    assert code == 2 and "params.yaml was not written by tecvp, or was changed since" in err
    assert params.read_text() == edited
    assert sorted(os.listdir(tmp_path)) == [outputs.FILES_RECORD, "params.yaml"]  # no temporary file left


def test_a_file_whose_replacement_was_killed_is_still_ours(tmp_path):
    """A kill between recording the new digest and renaming the file into place leaves either file ours."""
    target = str(tmp_path / "r.json")
    outputs.output_json(target, {"a": 1})
    record = json.load(open(tmp_path / outputs.FILES_RECORD))
    record["pending"] = {"r.json": "f" * 64}
    json.dump(record, open(tmp_path / outputs.FILES_RECORD, "w"))
    assert outputs.written_unchanged(target)
    (tmp_path / "r.json.tmp-999999999").write_text("half")  # the dead writer's temporary file
    outputs.output_json(target, {"a": 2})
    assert sorted(os.listdir(tmp_path)) == [outputs.FILES_RECORD, "r.json"]
    assert "pending" not in json.load(open(tmp_path / outputs.FILES_RECORD))


def test_a_users_empty_folder_inside_a_tecvp_folder_is_never_removed(tmp_path, capsys):
    out = tmp_path / "out"
    with outputs.atomic_folder(str(out)) as tmp:
        os.makedirs(os.path.join(tmp, "plots"))  # a folder of tecvp's own, empty
        open(os.path.join(tmp, "results.csv"), "w").write("a\n1\n")
    assert outputs.is_ours(str(out))
    (out / "mine").mkdir()
    (out / "deep" / "er").mkdir(parents=True)
    assert outputs.foreign_files(str(out)) == ["deep/", "deep/er/", "mine/"]
    with pytest.raises(outputs.OutputError, match=r"holds deep/, deep/er/, mine/, which tecvp did not write"):
        outputs.check_folder(str(out), overwrite=True)
    assert (out / "mine").is_dir() and (out / "deep" / "er").is_dir()


# ---------------------------------------------------------------- a swap killed at any point

KILLED_SWAP = """
import os, sys
from tecvp_jax.store import outputs

out, point = sys.argv[1], sys.argv[2]
real_replace, real_rmtree, real_mkdtemp = os.replace, outputs.shutil.rmtree, outputs.tempfile.mkdtemp

def replace(src, dst):
    if point == "aside" and os.path.basename(os.path.dirname(dst)).startswith(outputs.OLD_PREFIX):
        real_replace(src, dst)
        os._exit(9)  # the old folder moved aside, the new one not yet in place
    real_replace(src, dst)

def rmtree(path, *args, **kwargs):
    if point == "after-swap":
        os._exit(9)  # the new folder in place, the old one not yet removed
    real_rmtree(path, *args, **kwargs)

outputs.os.replace = replace
outputs.shutil.rmtree = rmtree
with outputs.atomic_folder(out) as tmp:
    open(os.path.join(tmp, "results.csv"), "w").write("new\\n")
    if point == "writing":
        os._exit(9)  # the new outputs half written
"""


@pytest.mark.parametrize("point", ["writing", "aside", "after-swap"])
def test_a_swap_killed_at_any_point_is_finished_by_the_next_command(tmp_path, capsys, point):
    out = str(tmp_path / "out")
    with outputs.atomic_folder(out) as tmp:
        open(os.path.join(tmp, "results.csv"), "w").write("old\n")
    old = tree(out)
    done = run_with_hang_guard([sys.executable, "-c", KILLED_SWAP, out, point])
    assert done.returncode == 9, done.stderr
    hidden = [n for n in os.listdir(tmp_path) if n.startswith(".tecvp-")]
    assert hidden  # what the kill left
    if point == "aside":
        assert not os.path.exists(out)  # the old folder is only under .tecvp-old-*/folder
    outputs.check_folder(out, overwrite=True)  # the next command, before any work
    err = capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["out"], os.listdir(tmp_path)  # no hidden leftover
    if point == "after-swap":
        assert open(os.path.join(out, "results.csv")).read() == "new\n" and outputs.is_ours(out)
    else:
        assert tree(out) == old
    said = {"writing": ["removed " + os.path.join(str(tmp_path), outputs.TMP_PREFIX)],
            "aside": [f"put {out} back: an interrupted run had moved it aside",
                      "removed " + os.path.join(str(tmp_path), outputs.TMP_PREFIX)],
            "after-swap": ["the earlier outputs of " + out + " that an interrupted run had already replaced"]}[point]
    lines = err.splitlines()
    assert len(lines) == len(said) and all(line.startswith("tecvp: --out: ") for line in lines), err
    assert all(any(words in line for line in lines) for words in said), err


def test_a_running_swap_is_left_alone(tmp_path, capsys):
    out = str(tmp_path / "out")
    with outputs.atomic_folder(out) as tmp:
        outputs.recover_interrupted(str(tmp_path))  # another command meanwhile: this run's folder is locked
        assert os.path.isdir(tmp)
        open(os.path.join(tmp, "a.txt"), "w").write("a\n")
    assert capsys.readouterr().err == ""
    assert sorted(os.listdir(tmp_path)) == ["out"] and not glob.glob(str(tmp_path / ".tecvp-*"))
