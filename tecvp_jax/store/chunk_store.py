"""Resumable sweeps: every finished chunk of rollouts is saved at once, atomically, so a sweep that is
interrupted (Ctrl-C, SIGTERM, SIGKILL, a power cut) loses at most the chunk it was running.

``tecvp sweep CONFIG --out OUT`` keeps its work in ``OUT.partial/`` while it runs::

    OUT.partial/manifest.json           what is being computed (config sha256, robot sha256, the digest of
                                        the other resolved inputs, backend, batch size, rollouts, the digest
                                        of the package source, the versions that shape the numbers) and the
                                        sha256 of every chunk file, recorded when it was written
    OUT.partial/chunks/sSS-cCCCCC.npz   the metrics of chunk CCCCC of scenario SS, the rows it holds, its
                                        env steps and the digest of the run it belongs to (``run_sha256``)
    OUT.partial/lock                    held (``flock``) by the process running the sweep, with its pid; the
                                        kernel releases it when that process ends, however it ends

Each chunk file is written to a temporary name, flushed to disk and renamed into place, so a chunk file
is either whole or absent. ``--resume`` reopens the folder, checks that the manifest matches the run
asked for, entry by entry (the same config, robot, inputs, backend, batch size and code: anything else could
not give the results of an uninterrupted run; a change of jax, jaxlib, mujoco, mujoco-mjx, numpy or the XLA
flags is named), loads every finished chunk whose bytes match the digest recorded for it and whose own run
digest is this run's instead of running it, and runs the rest: a chunk that does not match (rewritten,
truncated, without a recorded digest: each digest is recorded before its chunk file appears, or of another
run under an edited manifest) is recomputed, and said so in one line. A partial folder that is a link or a
file, or a chunk name that is a folder or a link, is refused: tecvp writes nothing through a link and
replaces nothing it did not write. Chunks are
computed in a fixed order, each by the same compiled program from the same inputs, so the resumed
results are bit for bit those of an uninterrupted run. When the sweep has written its outputs to ``OUT``
the partial folder is removed. While a sweep runs, another ``--resume`` of its folder is refused (the lock),
so two processes never compute the same chunks.
"""

from __future__ import annotations

import fcntl
import hashlib
import io
import os
import shutil
import sys

import numpy as np

from tecvp_jax._errors import TecvpError
from tecvp_jax._files import parse_json, read_input_bytes
from tecvp_jax.store import fingerprint
from tecvp_jax.store.atomic import atomic_json, atomic_write

MANIFEST = "manifest.json"
LOCK = "lock"
SCHEMA = "tecvp-sweep-partial/3"
MAX_MANIFEST_BYTES = 64 << 20
MAX_CHUNK_BYTES = 1 << 30


class ResumeError(TecvpError, ValueError):
    """A partial folder that cannot be resumed (missing, of another run, unreadable)."""


def partial_folder(out: str) -> str:
    """Where the sweep writing ``out`` keeps its finished chunks: the absolute, normalised ``out`` + ``.partial``."""
    return os.path.normpath(os.path.abspath(out)) + ".partial"


def _take_lock(folder: str):
    """The file descriptor of ``folder``'s lock, now held by this process; ``None`` if another holds it."""
    fd = os.open(os.path.join(folder, LOCK), os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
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
    """The pid of the process running the sweep of ``folder`` now, or ``None`` if none is (nothing is written:
    a folder without a lock file has no sweep running)."""
    check_partial(folder)
    try:
        fd = os.open(os.path.join(folder, LOCK), os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return _holder(folder)
    finally:
        os.close(fd)
    return None


_WHAT_DIFFERS = {"config": "the config's name has changed",
                 "config_sha256": "the config file has changed",
                 "inputs_sha256": "an input it reads has changed (the robot file, a gains file, identified ranges)",
                 "robot_sha256": "it ran on another robot",
                 "backend": "it ran on another backend",
                 "batch_size": "it ran with another batch size",
                 "rollouts": "it had another number of rollouts",
                 "chunks": "it had another number of chunks",
                 "source_digest": "the package code or a library version has changed"}


def run_sha256(manifest: dict) -> str:
    """The digest of what a sweep computes: every entry of its manifest but the chunk digests (each chunk
    file carries it, so a chunk is never read into another run, whatever its manifest says)."""
    return fingerprint.value_digest({k: v for k, v in manifest.items() if k not in ("schema", "chunk_sha256")})


def _check_manifest(folder: str, manifest: dict) -> dict:
    """``folder``'s manifest, after a ``ResumeError`` unless it is of the run described by ``manifest``: every
    entry of ``manifest`` (the versions named package by package) must be the saved one."""
    path = os.path.join(folder, MANIFEST)
    try:
        saved = parse_json(read_input_bytes(path, "sweep manifest", ResumeError, MAX_MANIFEST_BYTES), path,
                           ResumeError)
    except ResumeError as error:
        raise ResumeError(f"--resume: {error}; delete {folder} and run without --resume") from None
    if not isinstance(saved, dict) or saved.get("schema") != SCHEMA:
        raise ResumeError(f"--resume: {path} is not a tecvp sweep manifest of this version (schema {SCHEMA}); delete "
                          f"{folder} and run without --resume")
    differences = fingerprint.version_differences(saved.get("versions"), manifest["versions"])
    if differences:
        raise ResumeError(f"--resume: the interrupted sweep in {folder} was computed with other versions "
                          f"({'; '.join(differences)}): its chunks would mix two versions' numbers; delete it, or "
                          "reinstall those versions and resume")
    for key, value in manifest.items():
        if key != "versions" and saved.get(key) != value:
            what = _WHAT_DIFFERS.get(key, f"its {key} has changed")
            raise ResumeError(f"--resume: the interrupted sweep in {folder} cannot be continued: {what} "
                              f"({key} {str(saved.get(key))[:16]} there, {str(value)[:16]} here): its chunks would "
                              "mix two runs; delete it or run without --resume into another --out")
    if not isinstance(saved.get("chunk_sha256"), dict):
        saved["chunk_sha256"] = {}
    return saved


def check_partial(folder: str) -> None:
    """Refuse a partial folder that is not a folder of tecvp's own: a symbolic link (tecvp would write its lock
    and chunks wherever it points), a file or another entry that is not a folder (left as it is).

    Raises:
      ResumeError: one line naming ``folder`` and what it is.
    """
    if os.path.islink(folder):
        raise ResumeError(f"--out: {folder} is a symbolic link (to {os.readlink(folder)}), not tecvp's folder of "
                          "saved chunks; nothing was written through it: remove the link or choose another --out")
    if os.path.lexists(folder) and not os.path.isdir(folder):
        what = "a file" if os.path.isfile(folder) else "not a folder"
        raise ResumeError(f"--out: {folder} is {what}, not tecvp's folder of saved chunks; move it away or choose "
                          "another --out")


def _check_chunks_dir(folder: str, chunks_dir: str) -> None:
    """Refuse a partial folder whose ``chunks`` holds an entry tecvp never writes there (a folder, a link, a
    device): recomputing a chunk would replace it.

    Raises:
      ResumeError: one line naming the entry.
    """
    if os.path.lexists(chunks_dir) and (os.path.islink(chunks_dir) or not os.path.isdir(chunks_dir)):
        raise ResumeError(f"--resume: {chunks_dir} is not tecvp's folder of chunks (a link or a file); move it away "
                          f"and resume, or delete {folder} to start again")
    if not os.path.isdir(chunks_dir):
        return
    for name in sorted(os.listdir(chunks_dir)):
        path = os.path.join(chunks_dir, name)
        if os.path.islink(path) or not os.path.isfile(path):
            kind = "a symbolic link" if os.path.islink(path) else "a folder" if os.path.isdir(path) else "not a file"
            raise ResumeError(f"--resume: {path} is {kind}, not a chunk tecvp wrote; move it away and resume (tecvp "
                              "does not replace what it did not write)")


class ChunkFolder:
    """The finished chunks of one sweep, in ``folder`` (see the module docstring). Holds the folder's lock
    until ``close()``."""

    def __init__(self, folder: str, lock_fd, manifest: dict):
        self.folder, self._lock_fd, self.manifest = folder, lock_fd, manifest
        self.run_sha256 = run_sha256(manifest)  # the chunk digests it gains later are not part of it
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
        """A new, empty partial folder, its lock held by this process.

        Args:
          folder: the partial folder (``partial_folder``); it must not exist.
          manifest: what the sweep computes (``config_sha256``, ``backend``, ``batch_size``, ``rollouts``,
            ``source_digest``, ``versions``), written as the folder's manifest.

        Raises:
          ResumeError: ``folder`` exists already or another process holds its lock.
        """
        check_partial(folder)
        try:
            os.makedirs(os.path.join(folder, "chunks"))
            fd = _take_lock(folder)
        except FileExistsError:
            fd = None
        if fd is None:  # another process created it in the same instant
            raise ResumeError(f"--out: another sweep into {folder} started at the same time")
        doc = {"schema": SCHEMA, **manifest, "chunk_sha256": {}}
        atomic_json(os.path.join(folder, MANIFEST), doc)
        return cls(folder, fd, doc)

    @classmethod
    def reopen(cls, folder: str, manifest: dict) -> ChunkFolder:
        """The partial folder of an interrupted run of the same sweep, its lock held by this process.

        Temporary files of a chunk that was being written when the run was killed are deleted.

        Args:
          folder: the partial folder (``partial_folder``).
          manifest: what the resumed sweep computes (as for ``create``), held against the saved manifest.

        Raises:
          ResumeError: no such folder, another process runs its sweep, its manifest is unreadable or of another
            schema, or it differs from ``manifest`` (the versions, config, backend, batch size, rollouts or code:
            named).
        """
        check_partial(folder)
        if not os.path.isdir(folder):
            raise ResumeError(f"--resume: there is no interrupted sweep to resume ({folder} does not exist); "
                              "run without --resume")
        fd = _take_lock(folder)
        if fd is None:
            raise ResumeError(f"--resume: the sweep in {folder} is still running (process {_holder(folder)}); "
                              "wait for it to end, or stop it and then resume")
        try:
            saved = _check_manifest(folder, manifest)
        except BaseException:
            _release_lock(fd)
            raise
        chunks_dir = os.path.join(folder, "chunks")
        try:
            _check_chunks_dir(folder, chunks_dir)
        except BaseException:
            _release_lock(fd)
            raise
        os.makedirs(chunks_dir, exist_ok=True)
        for name in os.listdir(chunks_dir):  # temporary files of a chunk that was being written when killed
            path = os.path.join(chunks_dir, name)
            if ".tmp-" in name and os.path.isfile(path) and not os.path.islink(path):
                os.remove(path)
        return cls(folder, fd, saved)

    def _path(self, scenario: int, chunk: int) -> str:
        return os.path.join(self.chunks_dir, f"s{scenario:02d}-c{chunk:05d}.npz")

    def finished(self) -> int:
        """How many chunk files the folder holds."""
        return sum(name.endswith(".npz") for name in os.listdir(self.chunks_dir))

    @staticmethod
    def _skip(name: str, why: str) -> None:
        print(f"tecvp: --resume: chunk {name} {why}; recomputing it", file=sys.stderr, flush=True)

    def load(self, scenario: int, chunk: int, rows: np.ndarray):
        """A finished chunk whose bytes match the digest recorded when it was written.

        Args:
          scenario: the scenario's number in the sweep.
          chunk: the chunk's number within the scenario.
          rows: (R,) the rollout rows the chunk must hold.

        Returns:
          (metrics ``{name: (R,) array}``, env steps), or ``None``: no chunk saved, or one that is unreadable,
          has no recorded digest, differs from it or holds other rows (said in one line on stderr; the caller
          recomputes it).
        """
        path = self._path(scenario, chunk)
        name = os.path.basename(path)
        if not os.path.lexists(path):
            return None
        recorded = self.manifest["chunk_sha256"].get(name)
        try:
            data = read_input_bytes(path, "chunk", ResumeError, MAX_CHUNK_BYTES)
        except ResumeError:
            self._skip(name, "is unreadable")
            return None
        if recorded is None:
            self._skip(name, "has no digest in the manifest (tecvp did not write it)")
            return None
        if hashlib.sha256(data).hexdigest() != recorded:
            self._skip(name, "differs from the digest recorded when it was written")
            return None
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as archive:
                saved_rows = archive["rows"]
                env_steps = int(archive["env_steps"])
                chunk_run = str(archive["run_sha256"]) if "run_sha256" in archive.files else None
                metrics = {k[len("metric/"):]: archive[k] for k in archive.files if k.startswith("metric/")}
        except Exception:  # noqa: BLE001 - bytes we wrote and recorded, yet unreadable: recompute, never guess
            self._skip(name, "is unreadable")
            return None
        if chunk_run != self.run_sha256:
            self._skip(name, "was computed by another run (its robot, config, inputs or code differ from this one's)")
            return None
        if not np.array_equal(saved_rows, rows) or any(np.shape(v) != np.shape(rows) for v in metrics.values()):
            self._skip(name, f"holds other rollouts than this sweep's chunk {chunk}")
            return None
        return metrics, env_steps

    def save(self, scenario: int, chunk: int, rows: np.ndarray, metrics: dict, env_steps: int) -> None:
        """Write a finished chunk: its digest into the manifest first, then the file (atomically).

        Args:
          scenario: the scenario's number in the sweep.
          chunk: the chunk's number within the scenario.
          rows: (R,) the rollout rows it holds.
          metrics: ``{name: (R,) array}``.
          env_steps: the env steps it ran.
        """
        arrays = {"rows": np.asarray(rows, np.int64), "env_steps": np.int64(env_steps),
                  "run_sha256": np.array(self.run_sha256)}
        arrays.update({f"metric/{k}": np.asarray(v) for k, v in metrics.items()})

        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        data = buffer.getvalue()

        def write(tmp):
            with open(tmp, "wb") as handle:
                handle.write(data)
        path = self._path(scenario, chunk)
        # the digest first, then the chunk: a chunk file that can be seen always has its digest recorded (a kill
        # between the two leaves a digest without its chunk, which is simply computed again)
        self.manifest["chunk_sha256"][os.path.basename(path)] = hashlib.sha256(data).hexdigest()
        atomic_json(os.path.join(self.folder, MANIFEST), self.manifest)
        atomic_write(path, write)
