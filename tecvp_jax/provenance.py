"""What produced an output: the config's digest, the seed, the command line and the package versions."""

from __future__ import annotations

import datetime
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
    return {"config_sha256": config_sha256, "seed": seed, "backend": backend, "versions": versions(),
            "command": command_line(argv), "machine": platform.machine(), "created": timestamp()}
