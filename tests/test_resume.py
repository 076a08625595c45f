"""Interrupted sweeps lose nothing: a sweep killed mid-run (SIGKILL, SIGINT) keeps every finished chunk in
``OUT.partial/``; ``--resume`` recomputes none of them and writes the same results as an uninterrupted
run, compared file by file.

The interrupted runs are child processes of the tiny test sweep (3 chunks of 4 rollouts). The child says when
each chunk starts and holds before each chunk after the first until it is killed, so the test kills it before
the second chunk, once the first chunk's file has appeared, however slow the machine; the resumed runs are in
this process and reuse its compiled program."""

from __future__ import annotations

import json
import os
import re
import signal
import sys

import pytest
from _progress import IDLE_S, Child

from tecvp_jax import cli
from tecvp_jax.sim.metrics import STATUSES
from tecvp_jax.store import chunk_store, outputs
from tecvp_jax.tuning import sweep

DATA = os.path.join(os.path.dirname(__file__), "data")
TINY_SWEEP = os.path.join(DATA, "tiny_sweep.yaml")
CHUNKS = 3  # 9 gain sets + the reference, batch 4

# A sweep that prints a line as each chunk starts and pauses before each chunk after the first (argv: out folder,
# pause in seconds, config, extra CLI arguments).
SLOW_SWEEP = """
import signal, sys, time
# Ctrl-C as a terminal delivers it, even where this test runs in the background of a script (which starts
# its children with SIGINT ignored, and Python keeps it ignored): a KeyboardInterrupt, as Python's default
signal.signal(signal.SIGINT, signal.default_int_handler)
from tecvp_jax import cli
from tecvp_jax.tuning import evaluate as ev

original = ev.program
started = []

def slow_program(key, backend="mjx", perturbations=None, cache=None):
    prog = original(key, backend, perturbations, cache)

    def batched(*args):
        if started:
            time.sleep(float(sys.argv[2]))
        started.append(1)
        print("chunk", len(started), "starts", flush=True)  # progress for the test's hang guard
        return prog.batched(*args)

    return prog._replace(batched=batched)

ev.program = slow_program
sys.exit(cli.main(["sweep", sys.argv[3], "--out", sys.argv[1], "--quiet", *sys.argv[4:]]))
"""


def _start_slow_sweep(out, pause_s=IDLE_S, extra=()) -> Child:
    """The slow sweep into ``out`` as a ``_progress.Child`` (use it in a ``with`` block); the default pause holds
    the sweep before its second chunk for as long as the test may take to kill it."""
    return Child([sys.executable, "-c", SLOW_SWEEP, out, str(pause_s), TINY_SWEEP, *extra])


def _wait_for_chunks(child, partial, count):
    """Wait until ``count`` chunk files are saved in ``partial`` (no time limit while the sweep prints)."""
    chunks = os.path.join(partial, "chunks")

    def saved():
        return os.path.isdir(chunks) and sum(n.endswith(".npz") for n in os.listdir(chunks)) >= count

    if not child.until(saved, f"waiting for chunk file {count} in {chunks}"):
        raise AssertionError(f"the sweep ended (rc {child.returncode}) before chunk {count}: {child.output()[1]}")


def _chunk_files(partial):
    folder = os.path.join(partial, "chunks")
    return sorted(os.listdir(folder))


def _resume_counting_saves(monkeypatch, out, extra=()):
    """``tecvp sweep --resume`` in this process; returns the (scenario, chunk) pairs it computed."""
    saved = []
    original = chunk_store.ChunkFolder.save

    def save(self, scenario, chunk, *args, **kwargs):
        saved.append((scenario, chunk))
        return original(self, scenario, chunk, *args, **kwargs)

    monkeypatch.setattr(chunk_store.ChunkFolder, "save", save)
    assert cli.main(["sweep", TINY_SWEEP, "--out", out, "--resume", "--quiet", *extra]) == 0
    monkeypatch.undo()
    return saved


def _without(doc, drop):
    return {k: v for k, v in doc.items() if k not in drop}


def assert_same_outputs(resumed, uninterrupted):
    """File by file: the same files; results.csv and the plots byte for byte; the JSON files equal apart
    from what describes the run rather than its results (timings, the command line, the timestamp); the
    report equal apart from its two lines of timings and command."""
    names = sorted(os.listdir(resumed))
    assert names == sorted(os.listdir(uninterrupted))
    assert {"results.csv", "summary.json", "best_gains.json", "report.md", "slices.png", "pareto.png"} <= set(names)
    assert outputs.is_ours(resumed) and outputs.is_ours(uninterrupted)  # each record matches its own files
    for name in names:
        a, b = os.path.join(resumed, name), os.path.join(uninterrupted, name)
        if name == outputs.MARKER:
            continue
        if name.endswith(".json"):
            da, db = json.load(open(a)), json.load(open(b))
            for doc in (da, db):
                if "provenance" in doc:
                    doc["provenance"] = _without(doc["provenance"], ("created", "command"))
                if "records" in doc:  # provenance.json
                    doc["records"] = [_without(r, ("created", "command")) for r in doc["records"]]
            assert _without(da, (*sweep.RUN_FIELDS, "created", "command")) == \
                _without(db, (*sweep.RUN_FIELDS, "created", "command")), name
        elif name == "report.html":  # the same page but for its provenance table (the time, the command)
            def without_provenance(path):
                return re.sub(r'<h2 id="s\d+">Provenance</h2>.*?(?=\n<script)', "", open(path).read(), flags=re.S)
            assert without_provenance(a) == without_provenance(b)
        elif name == "report.md":
            def results_lines(path):
                return [line for line in open(path).read().splitlines()
                        if " s wall, of which " not in line and "command `" not in line]
            assert results_lines(a) == results_lines(b)
        else:
            assert open(a, "rb").read() == open(b, "rb").read(), name


def test_sigkill_mid_sweep_then_resume_recomputes_nothing_and_matches(tiny_sweep, tmp_path, monkeypatch, capsys):
    out = str(tmp_path / "killed")
    partial = chunk_store.partial_folder(out)
    with _start_slow_sweep(out) as proc:
        _wait_for_chunks(proc, partial, 1)
        # while it runs, its folder is locked: neither a resume nor a new run into the same --out may start
        for extra, message in ((["--resume"], f"--resume: the sweep in {partial} is still running (process {proc.pid})"),
                               ([], f"--out: a sweep into {out} is still running (process {proc.pid})")):
            capsys.readouterr()
            assert cli.main(["sweep", TINY_SWEEP, "--out", out, "--quiet", *extra]) == 2
            assert capsys.readouterr().err.startswith(f"tecvp: error: {message}")
        proc.send_signal(signal.SIGKILL)  # in the pause before the second chunk: nothing runs after this
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert _chunk_files(partial) == ["s00-c00000.npz"]  # the finished chunk, whole; no temporary file
    assert not os.path.exists(out)
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".tecvp-tmp-")]  # no half-written output
    manifest = json.load(open(os.path.join(partial, "manifest.json")))
    assert manifest["chunks"] == CHUNKS and manifest["backend"] == "mjx" and manifest["rollouts"] == 10
    stat = os.stat(os.path.join(partial, "chunks", "s00-c00000.npz"))

    # a leftover temporary file of a chunk that was being written is discarded on resume
    open(os.path.join(partial, "chunks", f"s00-c00001.npz.tmp-{proc.pid}"), "wb").write(b"half a chunk")
    original_load = chunk_store.ChunkFolder.load
    seen = []

    def load(self, scenario, chunk, rows):
        if (scenario, chunk) == (0, 0):  # the finished chunk is the file the killed run wrote, untouched
            now = os.stat(os.path.join(partial, "chunks", "s00-c00000.npz"))
            seen.append((now.st_ino, now.st_mtime_ns) == (stat.st_ino, stat.st_mtime_ns))
        return original_load(self, scenario, chunk, rows)

    monkeypatch.setattr(chunk_store.ChunkFolder, "load", load)
    saved = _resume_counting_saves(monkeypatch, out)
    assert seen == [True]
    assert saved == [(0, 1), (0, 2)]  # only the two unfinished chunks ran
    summary = json.load(open(os.path.join(out, "summary.json")))
    assert summary["resumed_chunks"] == 1 and summary["chunks"] == CHUNKS
    assert not os.path.exists(partial)  # finished: the partial folder is gone
    assert_same_outputs(out, tiny_sweep)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_sigint_or_sigterm_keeps_finished_chunks_and_resume_refusals(tiny_sweep, tmp_path, monkeypatch, capsys,
                                                                    signum):
    """Ctrl-C (or a SIGTERM, e.g. from a batch scheduler) ends the run with exit status 130 and one line
    saying what is saved and how to finish; the saved chunks survive every refused command."""
    out = str(tmp_path / "interrupted")
    partial = chunk_store.partial_folder(out)
    with _start_slow_sweep(out) as proc:
        _wait_for_chunks(proc, partial, 1)
        proc.send_signal(signum)
        _, _, stderr = proc.wait()
    assert proc.returncode == cli.EXIT_INTERRUPTED, stderr
    lines = stderr.strip().splitlines()
    assert lines[-1] == (f"tecvp: interrupted: 1 of {CHUNKS} chunks are saved in {partial}; run the same "
                         "command with --resume to finish the sweep")
    assert "Traceback" not in stderr
    assert _chunk_files(partial) == ["s00-c00000.npz"] and not os.path.exists(out)
    before = {n: open(os.path.join(partial, "chunks", n), "rb").read() for n in _chunk_files(partial)}

    # without --resume the saved work is not thrown away; a resume of another run is refused; each in one line
    capsys.readouterr()
    assert cli.main(["sweep", TINY_SWEEP, "--out", out, "--quiet"]) == 2
    assert "holds the saved chunks of an interrupted sweep; pass --resume" in capsys.readouterr().err
    assert cli.main(["sweep", TINY_SWEEP, "--out", out, "--resume", "--backend", "mujoco", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "cannot be continued: it ran on another backend" in err and len(err.strip().splitlines()) == 1
    changed = tmp_path / "changed.yaml"
    changed.write_text(open(TINY_SWEEP).read() + "top_k: 3\n")
    assert cli.main(["sweep", str(changed), "--out", out, "--resume", "--quiet"]) == 2
    assert "the config file has changed" in capsys.readouterr().err
    assert cli.main(["sweep", TINY_SWEEP, "--out", str(tmp_path / "never"), "--resume", "--quiet"]) == 2
    assert "there is no interrupted sweep to resume" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "never") and not os.path.exists(chunk_store.partial_folder(tmp_path / "never"))
    assert {n: open(os.path.join(partial, "chunks", n), "rb").read() for n in _chunk_files(partial)} == before

    assert _resume_counting_saves(monkeypatch, out) == [(0, 1), (0, 2)]
    assert_same_outputs(out, tiny_sweep)


def test_sweep_interrupted_twice_on_the_mujoco_backend_resumes_to_the_same_results(tiny_sweep_mujoco, tmp_path,
                                                                                  monkeypatch):
    """Ctrl-C at two chunk boundaries in turn (in this process), then a resume: the C MuJoCo backend's
    chunks are as reproducible as MJX's."""
    out = str(tmp_path / "twice")
    original = chunk_store.ChunkFolder.save

    def interrupt_after(count):
        def save(self, *args, **kwargs):
            original(self, *args, **kwargs)
            if self.finished() >= count:
                raise KeyboardInterrupt
        return save

    for count in (1, 2):
        monkeypatch.setattr(chunk_store.ChunkFolder, "save", interrupt_after(count))
        resume = ["--resume"] if count > 1 else []
        assert cli.main(["sweep", TINY_SWEEP, "--out", out, "--backend", "mujoco", "--quiet", *resume]) == 130
        assert len(_chunk_files(chunk_store.partial_folder(out))) == count
    monkeypatch.undo()
    assert _resume_counting_saves(monkeypatch, out, ["--backend", "mujoco"]) == [(0, 2)]
    assert_same_outputs(out, tiny_sweep_mujoco)
    summary = json.load(open(os.path.join(out, "summary.json")))
    assert summary["backend"] == "mujoco" and sum(summary["status_counts"].values()) == 9
    assert list(summary["status_counts"]) == list(STATUSES)


@pytest.mark.parametrize("bad", ["not json", json.dumps({"schema": "other/1"})])
def test_resume_refuses_an_unreadable_manifest(tmp_path, capsys, bad):
    out = tmp_path / "run"
    partial = chunk_store.partial_folder(out)
    os.makedirs(os.path.join(partial, "chunks"))
    open(os.path.join(partial, "manifest.json"), "w").write(bad)
    assert cli.main(["sweep", TINY_SWEEP, "--out", str(out), "--resume", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "manifest" in err and err.startswith("tecvp: error: --resume:")
    assert not os.path.exists(out)


def _interrupt_after(monkeypatch, count):
    """Make ``ChunkFolder.save`` raise Ctrl-C once ``count`` chunks are saved (in this process)."""
    original = chunk_store.ChunkFolder.save

    def save(self, *args, **kwargs):
        original(self, *args, **kwargs)
        if self.finished() >= count:
            raise KeyboardInterrupt
    monkeypatch.setattr(chunk_store.ChunkFolder, "save", save)


def test_resume_recomputes_a_rewritten_or_truncated_chunk_and_says_so(tiny_sweep, tmp_path, monkeypatch, capsys):
    """A chunk rewritten with the same rows but other metrics (well-formed, so the zip CRC passes) and a
    truncated one are recomputed, each said in one line; the results equal an uninterrupted run's."""
    import numpy as np

    out = str(tmp_path / "tampered")
    partial = chunk_store.partial_folder(out)
    _interrupt_after(monkeypatch, 2)
    assert cli.main(["sweep", TINY_SWEEP, "--out", out, "--quiet"]) == 130
    monkeypatch.undo()
    first = os.path.join(partial, "chunks", "s00-c00000.npz")
    with np.load(first) as data:
        arrays = {k: data[k] for k in data.files}
    for key in arrays:
        if key.startswith("metric/") and arrays[key].dtype.kind == "f":
            arrays[key] = arrays[key] * 2.0 + 1.0
    with open(first, "wb") as handle:
        np.savez(handle, **arrays)
    second = os.path.join(partial, "chunks", "s00-c00001.npz")
    data = open(second, "rb").read()
    open(second, "wb").write(data[: len(data) // 2])
    capsys.readouterr()
    assert _resume_counting_saves(monkeypatch, out) == [(0, 0), (0, 1), (0, 2)]
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["tecvp: --resume: chunk s00-c00000.npz differs from the digest recorded when it was written; "
                   "recomputing it",
                   "tecvp: --resume: chunk s00-c00001.npz differs from the digest recorded when it was written; "
                   "recomputing it"]
    assert_same_outputs(out, tiny_sweep)


def test_resume_across_a_version_change_is_refused_naming_the_package(tmp_path, capsys):
    """The partial folder records the versions that shape the numbers; a resume under others is refused."""
    from tecvp_jax.store import fingerprint
    from tecvp_jax.tuning.experiment import load_config

    out = tmp_path / "run"
    exp, sha = load_config(TINY_SWEEP)
    manifest = sweep.manifest(exp, sha)
    assert manifest["versions"] == fingerprint.numeric_versions()
    assert set(manifest["versions"]) == {"jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy", "xla_flags"}
    store = chunk_store.ChunkFolder.create(chunk_store.partial_folder(out), manifest)
    store.close()
    path = os.path.join(chunk_store.partial_folder(out), "manifest.json")
    doc = json.load(open(path))
    doc["versions"]["mujoco"] = "4.2.0" if doc["versions"]["mujoco"] != "4.2.0" else "4.0.1"
    json.dump(doc, open(path, "w"))
    assert cli.main(["sweep", TINY_SWEEP, "--out", str(out), "--resume", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"mujoco {doc['versions']['mujoco']} there, {manifest['versions']['mujoco']} here" in err


def test_a_full_disk_mid_sweep_is_one_line_and_resumes_to_the_same_results(tiny_sweep, tmp_path, monkeypatch, capsys):
    """ENOSPC while a chunk is written: one line, exit 2, the finished chunks kept, no half-written file; once
    there is space, --resume ends as an uninterrupted run."""
    import errno

    out = str(tmp_path / "full")
    partial = chunk_store.partial_folder(out)
    original = chunk_store.ChunkFolder.save

    def save(self, scenario, chunk, *args, **kwargs):
        if chunk == 1:
            raise OSError(errno.ENOSPC, "No space left on device", os.path.join(self.chunks_dir, "s00-c00001.npz"))
        return original(self, scenario, chunk, *args, **kwargs)

    monkeypatch.setattr(chunk_store.ChunkFolder, "save", save)
    capsys.readouterr()
    assert cli.main(["sweep", TINY_SWEEP, "--out", out, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("tecvp: error: the disk is full: ")
    assert f"1 of {CHUNKS} chunks are saved in {partial}" in err and "--resume" in err
    assert _chunk_files(partial) == ["s00-c00000.npz"] and not os.path.exists(out)
    monkeypatch.undo()
    assert _resume_counting_saves(monkeypatch, out) == [(0, 1), (0, 2)]
    assert_same_outputs(out, tiny_sweep)
