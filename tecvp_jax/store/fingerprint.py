"""What code produced a result: the versions of the libraries and a digest of this package's source.

One module owns both, so the program cache (which keys traced programs by them) and the provenance
records (which print them) import it and not each other."""

from __future__ import annotations

import hashlib
import os
import platform
from importlib import metadata

from tecvp_jax.model import robot

PACKAGES = ("tecvp-jax", "jax", "jaxlib", "mujoco", "mujoco-mjx", "optax", "numpy", "scipy")
PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the tecvp_jax folder

_DIGEST: dict = {}


def versions() -> dict:
    """``{"python": ..., package name: its installed version or None}`` for ``PACKAGES``."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def source_files() -> list[str]:
    """Every module of this package (sub-packages included), as paths relative to the package, sorted."""
    found = []
    for folder, dirs, files in os.walk(PACKAGE_ROOT):
        dirs[:] = sorted(d for d in dirs if not d.startswith((".", "__")))
        rel = os.path.relpath(folder, PACKAGE_ROOT)
        for name in files:
            if name.endswith(".py"):
                found.append(name if rel == "." else f"{rel.replace(os.sep, '/')}/{name}")
    return sorted(found)


def source_digest() -> str:
    """sha256 over this package's modules, its MJCF and the versions of the libraries that trace it."""
    if "source" not in _DIGEST:
        h = hashlib.sha256()
        for name in source_files() + [robot.MJCF_PATH, robot.PAPER_ROBOT_PATH]:
            path = name if os.path.isabs(name) else os.path.join(PACKAGE_ROOT, name)
            h.update(name.encode() + b"\0")
            with open(path, "rb") as handle:
                h.update(handle.read())
        found = versions()
        for pkg in ("jax", "jaxlib", "mujoco", "mujoco-mjx"):
            h.update(f"{pkg}={found.get(pkg)}\0".encode())
        _DIGEST["source"] = h.hexdigest()
    return _DIGEST["source"]
