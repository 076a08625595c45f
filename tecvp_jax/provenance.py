"""What produced an output: the config's digest, the seed, the backend, the command line and the package
versions. Every JSON output carries this block (``record``), and every output folder has it as
``provenance.json`` beside its CSV files and plots (``write_folder_record``).

What "the config" is depends on the command: ``sweep`` and ``tune``, the YAML file (its sha256 is the
``config.load_config`` digest); ``compare``, the gains file read; ``simulate`` and ``bench``, which read no
file, the canonical JSON of their resolved inputs (scenario, gains, ... or the benchmark plan). ``seed``
is ``None`` for the commands that draw no random numbers (simulate, compare, bench)."""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import platform
import sys
from importlib import metadata

PACKAGES = ("tecvp-jax", "jax", "jaxlib", "mujoco", "mujoco-mjx", "optax", "numpy", "scipy")


def versions() -> dict:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def command_line(argv=None) -> str:
    argv = sys.argv[1:] if argv is None else argv
    return " ".join(["tecvp", *argv])


def timestamp() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def record(config_sha256: str, seed, backend: str = "mjx", argv=None) -> dict:
    """The provenance block written into every output (``created`` is the only field that varies between
    two identical runs)."""
    from tecvp_jax import program_cache

    return {"config_sha256": config_sha256, "seed": seed, "backend": backend, "versions": versions(),
            "source_sha256": program_cache.source_digest(),  # this package's modules and MJCF, exactly
            "command": command_line(argv), "machine": platform.machine(), "created": timestamp()}


def digest(inputs) -> str:
    """sha256 of the canonical JSON text of ``inputs`` (sorted keys, no spaces)."""
    text = json.dumps(inputs, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()


def file_digest(path) -> str:
    with open(path, "rb") as handle:
        return hashlib.sha256(handle.read()).hexdigest()


def write_folder_record(folder: str, block: dict, **extra) -> None:
    """``folder/provenance.json``: ``block`` (from ``record``) and ``extra``, written atomically."""
    from tecvp_jax.atomic import atomic_json

    atomic_json(os.path.join(folder, "provenance.json"), {"schema": "tecvp-provenance/1", **block, **extra},
                default=float)
