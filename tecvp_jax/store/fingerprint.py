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
# what shapes the numbers of a rollout: a resumed sweep, a tune and a Ray worker must match the run on these
NUMERIC = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy", "xla_flags")
PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the tecvp_jax folder

_DIGEST: dict = {}


def versions() -> dict:
    """``{"python": ..., package name: its installed version or None, "xla_flags": XLA_FLAGS}`` for
    ``PACKAGES`` (the XLA flags as this process runs with them, ``tecvp_jax._xla``'s included)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["xla_flags"] = os.environ.get("XLA_FLAGS", "")
    return out


def numeric_versions() -> dict:
    """The entries of ``versions()`` that shape a rollout's numbers (``NUMERIC``)."""
    found = versions()
    return {name: found.get(name) for name in NUMERIC}


def version_differences(theirs: dict, mine: dict | None = None) -> list[str]:
    """The ``NUMERIC`` entries that differ between two version records, each in words.

    Args:
      theirs: a recorded ``numeric_versions()`` (a manifest's, a worker's); anything but a dict counts as empty.
      mine: the other record (default: this process's ``numeric_versions()``).

    Returns:
      ``["mujoco 4.0.1 there, 4.2.0 here", ...]`` in ``NUMERIC`` order (values cut to 60 characters; the XLA
      flags quoted); an entry missing from ``theirs`` counts as differing. Empty when they agree.
    """
    mine = numeric_versions() if mine is None else mine
    theirs = theirs if isinstance(theirs, dict) else {}
    out = []
    for name in NUMERIC:
        if theirs.get(name) != mine.get(name):
            a, b = (str(theirs.get(name, "not recorded"))[:60], str(mine.get(name))[:60])
            out.append(f"{name} {a!r} there, {b!r} here" if name == "xla_flags" else f"{name} {a} there, {b} here")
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
    """sha256 (hex) over this package's modules, its MJCF, the paper robot's file and the versions of jax,
    jaxlib, mujoco and mujoco-mjx; computed once per process."""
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
