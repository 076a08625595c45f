"""What produced an output: the config's digest, the seed, the backend, the command line and the package
versions. Every JSON output carries this block (``record``), and every output folder has it as
``provenance.json`` beside its CSV files and plots (``write_folder_record``).

What "the config" is depends on the command: ``sweep`` and ``tune``, the YAML file (its sha256 is the
``experiment.load_config`` digest); ``compare``, the gains file read; ``simulate`` and ``bench``, which read no
file, the canonical JSON of their resolved inputs (scenario, gains, ... or the benchmark plan). ``seed``
is ``None`` for the commands that draw no random numbers (simulate, compare, bench)."""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import platform
import sys

from tecvp_jax.model.robot import resolve
from tecvp_jax.store.atomic import atomic_json
from tecvp_jax.store.fingerprint import source_digest, versions


def command_line(argv=None) -> str:
    """The command as one line: ``"tecvp " + " ".join(argv)`` (default argv: ``sys.argv[1:]``)."""
    argv = sys.argv[1:] if argv is None else argv
    return " ".join(["tecvp", *argv])


def timestamp() -> str:
    """The current UTC time in ISO 8601, to the second (``2024-01-31T12:00:00+00:00``)."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def record(config_sha256: str, seed, backend: str = "mjx", argv=None, executor: dict | None = None,
           robot=None) -> dict:
    """The provenance block written into every output.

    Args:
      config_sha256: the digest of the command's config (module docstring).
      seed: the run's seed, or None for a command that draws no random numbers.
      backend: the simulation backend ("mjx", "mujoco", ...).
      argv: the command's arguments (default: ``sys.argv[1:]``).
      executor: where the chunks ran, when not in this process (a Ray cluster: its address, nodes and workers,
        ``tuning.executor.RayExecutor.record``); None for a local run, and then the key is absent.
      robot: the ``model.robot.Robot`` simulated (default: the paper's), or its ``{name, sha256}`` record.

    Returns:
      ``{config_sha256, seed, backend, robot, versions, source_sha256, command, machine, created[, executor]}``;
      ``created`` is the only field that varies between two identical runs.
    """
    robot_record = robot if isinstance(robot, dict) else resolve(robot).record
    return {"config_sha256": config_sha256, "seed": seed, "backend": backend, "robot": robot_record,
            "versions": versions(),
            "source_sha256": source_digest(),  # this package's modules and MJCF, exactly
            "command": command_line(argv), "machine": platform.machine(), "created": timestamp(),
            **({"executor": executor} if executor is not None else {})}


def digest(inputs) -> str:
    """sha256 of the canonical JSON text of ``inputs`` (sorted keys, no spaces)."""
    text = json.dumps(inputs, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()


def file_digest(path) -> str:
    """sha256 (hex) of the bytes of the file ``path``."""
    with open(path, "rb") as handle:
        return hashlib.sha256(handle.read()).hexdigest()


FOLDER_SCHEMA = "tecvp-provenance/1"
PROVENANCE = "provenance.json"  # the file name of a folder's record


def write_folder_record(folder: str, block: dict, outputs: list, **extra) -> None:
    """Add to ``folder/provenance.json`` (written atomically) the record of the command that wrote ``outputs``.

    A folder can hold the outputs of several commands (``tecvp compare --out`` into a sweep's folder): each
    keeps its record, and a new record replaces those that name any of the files it rewrites. A missing or
    unreadable ``provenance.json`` (or one of another schema) is started afresh.

    Args:
      folder: the output folder.
      block: the provenance block (``record``).
      outputs: the file names, relative to ``folder``, that the command wrote.
      **extra: further JSON-ready keys of the record (``config=...``, ``inputs=...``).
    """
    path = os.path.join(folder, PROVENANCE)
    records = []
    try:
        with open(path, encoding="utf-8") as handle:
            doc = json.load(handle)
        if isinstance(doc, dict) and doc.get("schema") == FOLDER_SCHEMA and isinstance(doc.get("records"), list):
            records = [r for r in doc["records"] if isinstance(r, dict) and not set(r.get("outputs", [])) & set(outputs)]
    except (OSError, ValueError):
        pass  # none yet (or not ours): start afresh
    records.append({"outputs": list(outputs), **block, **extra})
    atomic_json(path, {"schema": FOLDER_SCHEMA, "records": records}, default=float)


def folder_records(folder: str) -> dict:
    """``{output file name: its record}`` from ``folder/provenance.json``."""
    with open(os.path.join(folder, PROVENANCE), encoding="utf-8") as handle:
        doc = json.load(handle)
    return {name: r for r in doc["records"] for name in r["outputs"]}
