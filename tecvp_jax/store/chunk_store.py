"""Resumable sweeps: every finished chunk of rollouts is saved at once, atomically, so a sweep that is
interrupted (Ctrl-C, SIGTERM, SIGKILL, a power cut) loses at most the chunk it was running.

``tecvp sweep CONFIG --out OUT`` keeps its work in ``OUT.partial/`` while it runs::

    OUT.partial/manifest.json           what is being computed (config sha256, backend, batch size, rollouts,
                                        the digest of the package source and library versions)
    OUT.partial/chunks/sSS-cCCCCC.npz   the metrics of chunk CCCCC of scenario SS, the rows it holds and
                                        its env steps
    OUT.partial/lock                    held (``flock``) by the process running the sweep, with its pid; the
                                        kernel releases it when that process ends, however it ends

Each chunk file is written to a temporary name, flushed to disk and renamed into place, so a chunk file
is either whole or absent. ``--resume`` reopens the folder, checks that the manifest matches the run
asked for (the same config, backend, batch size and code: anything else could not give the results of an
uninterrupted run), loads every finished chunk instead of running it, and runs the rest. Chunks are
computed in a fixed order, each by the same compiled program from the same inputs, so the resumed
results are bit for bit those of an uninterrupted run. When the sweep has written its outputs to ``OUT``
the partial folder is removed. While a sweep runs, another ``--resume`` of its folder is refused (the lock),
so two processes never compute the same chunks.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil

import numpy as np

from tecvp_jax.store.atomic import atomic_json, atomic_write

MANIFEST = "manifest.json"
LOCK = "lock"
SCHEMA = "tecvp-sweep-partial/1"
_MATCHED = ("config_sha256", "backend", "batch_size", "rollouts", "source_digest")


class ResumeError(ValueError):
    """A partial folder that cannot be resumed (missing, of another run, unreadable)."""


def partial_folder(out: str) -> str:
    """Where the sweep writing ``out`` keeps its finished chunks."""
    return os.path.normpath(os.path.abspath(out)) + ".partial"


def _take_lock(folder: str):
    """The file descriptor of ``folder``'s lock, now held by this process; ``None`` if another holds it."""
    fd = os.open(os.path.join(folder, LOCK), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    os.ftruncate(fd, 0)
    os.write(fd, str(os.getpid()).encode())
    return fd


def _release_lock(fd) -> None:
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)


def _holder(folder: str) -> str:
    try:
        with open(os.path.join(folder, LOCK), encoding="utf-8") as handle:
            return handle.read().strip() or "?"
    except OSError:
        return "?"


def running_pid(folder: str) -> str | None:
    """The pid of the process running the sweep of ``folder`` now, or ``None`` if none is."""
    fd = _take_lock(folder)
    if fd is None:
        return _holder(folder)
    _release_lock(fd)
    return None


def _check_manifest(folder: str, manifest: dict) -> None:
    """``ResumeError`` unless ``folder``'s manifest is of the run described by ``manifest``."""
    path = os.path.join(folder, MANIFEST)
    try:
        with open(path, encoding="utf-8") as handle:
            saved = json.load(handle)
    except (OSError, ValueError):
        raise ResumeError(f"--resume: {path} is missing or unreadable; delete {folder} and run without "
                          "--resume") from None
    if not isinstance(saved, dict) or saved.get("schema") != SCHEMA:
        raise ResumeError(f"--resume: {path} is not a tecvp sweep manifest (schema {SCHEMA})")
    for key in _MATCHED:
        if saved.get(key) != manifest[key]:
            what = {"config_sha256": "the config file has changed",
                    "backend": "it ran on another backend",
                    "batch_size": "it ran with another batch size",
                    "rollouts": "it had another number of rollouts",
                    "source_digest": "the package code or a library version has changed"}[key]
            raise ResumeError(f"--resume: the interrupted sweep in {folder} cannot be continued: {what} "
                              f"({key} {str(saved.get(key))[:16]} vs {str(manifest[key])[:16]}); delete it "
                              "or run without --resume into another --out")


class ChunkFolder:
    """The finished chunks of one sweep, in ``folder`` (see the module docstring). Holds the folder's lock
    until ``close()``."""

    def __init__(self, folder: str, lock_fd):
        self.folder, self._lock_fd = folder, lock_fd
        self.chunks_dir = os.path.join(folder, "chunks")

    def close(self) -> None:
        """Release the lock (the process's end releases it too)."""
        if self._lock_fd is not None:
            _release_lock(self._lock_fd)
            self._lock_fd = None

    def discard(self) -> None:
        """Release the lock and delete the folder: the sweep's outputs are written, its chunks no longer
        needed."""
        self.close()
        shutil.rmtree(self.folder, ignore_errors=True)

    @classmethod
    def create(cls, folder: str, manifest: dict) -> ChunkFolder:
        """A new, empty partial folder (``folder`` must not exist)."""
        try:
            os.makedirs(os.path.join(folder, "chunks"))
            fd = _take_lock(folder)
        except FileExistsError:
            fd = None
        if fd is None:  # another process created it in the same instant
            raise ResumeError(f"--out: another sweep into {folder} started at the same time")
        atomic_json(os.path.join(folder, MANIFEST), {"schema": SCHEMA, **manifest})
        return cls(folder, fd)

    @classmethod
    def reopen(cls, folder: str, manifest: dict) -> ChunkFolder:
        """The partial folder of an interrupted run of the same sweep; ``ResumeError`` names what differs."""
        if not os.path.isdir(folder):
            raise ResumeError(f"--resume: there is no interrupted sweep to resume ({folder} does not exist); "
                              "run without --resume")
        fd = _take_lock(folder)
        if fd is None:
            raise ResumeError(f"--resume: the sweep in {folder} is still running (process {_holder(folder)}); "
                              "wait for it to end, or stop it and then resume")
        try:
            _check_manifest(folder, manifest)
        except BaseException:
            _release_lock(fd)
            raise
        chunks_dir = os.path.join(folder, "chunks")
        os.makedirs(chunks_dir, exist_ok=True)
        for name in os.listdir(chunks_dir):  # temporary files of a chunk that was being written when killed
            if ".tmp-" in name:
                os.remove(os.path.join(chunks_dir, name))
        return cls(folder, fd)

    def _path(self, scenario: int, chunk: int) -> str:
        return os.path.join(self.chunks_dir, f"s{scenario:02d}-c{chunk:05d}.npz")

    def finished(self) -> int:
        """How many chunk files the folder holds."""
        return sum(name.endswith(".npz") for name in os.listdir(self.chunks_dir))

    def load(self, scenario: int, chunk: int, rows: np.ndarray):
        """(metrics {name: (len(rows),) array}, env steps) of a finished chunk, or ``None``."""
        path = self._path(scenario, chunk)
        if not os.path.exists(path):
            return None
        try:
            with np.load(path) as data:
                saved_rows = data["rows"]
                env_steps = int(data["env_steps"])
                metrics = {k[len("metric/"):]: data[k] for k in data.files if k.startswith("metric/")}
        except Exception as error:  # not a chunk this code wrote: refuse rather than guess
            raise ResumeError(f"--resume: {path} is unreadable ({type(error).__name__}); delete it and resume "
                              "again (the chunk will be recomputed)") from None
        if not np.array_equal(saved_rows, rows):
            raise ResumeError(f"--resume: {path} holds other rollouts than this sweep's chunk {chunk}")
        return metrics, env_steps

    def save(self, scenario: int, chunk: int, rows: np.ndarray, metrics: dict, env_steps: int) -> None:
        """Write a finished chunk: a temporary file, flushed, then renamed into place."""
        arrays = {"rows": np.asarray(rows, np.int64), "env_steps": np.int64(env_steps)}
        arrays.update({f"metric/{k}": np.asarray(v) for k, v in metrics.items()})

        def write(tmp):
            with open(tmp, "wb") as handle:
                np.savez(handle, **arrays)
        atomic_write(self._path(scenario, chunk), write)
