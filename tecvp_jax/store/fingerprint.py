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


def _canonical(value, out: list) -> None:
    """Append a type-tagged, unambiguous byte form of ``value`` to ``out`` (``value_digest``)."""
    import numpy as np  # lazy: keeps this module's import light (the CLI's parser imports it)

    if value is None or isinstance(value, (bool, int, str)):
        out.append(f"{type(value).__name__}:{value!r};".encode())
    elif isinstance(value, slice):
        out.append(f"slice:{value.start!r}:{value.stop!r}:{value.step!r};".encode())
    elif isinstance(value, float):
        out.append(f"float:{float(value).hex()};".encode())  # every bit, NaN and the sign of zero included
    elif isinstance(value, (np.ndarray, np.generic)) or type(value).__module__.startswith(("jax", "jaxlib")):
        array = np.ascontiguousarray(np.asarray(value))
        out.append(f"array:{array.dtype.str}:{array.shape}:".encode() + array.tobytes() + b";")
    elif isinstance(value, dict):
        out.append(f"dict:{len(value)}(".encode())
        for key in sorted(value, key=repr):
            _canonical(key, out)
            _canonical(value[key], out)
        out.append(b")")
    elif isinstance(value, (tuple, list)):
        out.append(f"{type(value).__name__}:{len(value)}(".encode())
        for item in value:
            _canonical(item, out)
        out.append(b")")
    elif hasattr(value, "__dict__"):  # a plain object of data (gain_space.GainSpace): its attributes
        out.append(f"object:{type(value).__name__}(".encode())
        _canonical(vars(value), out)
        out.append(b")")
    else:
        raise TypeError(f"value_digest: cannot digest a {type(value).__name__}")


def value_digest(value) -> str:
    """sha256 (hex) of a tree of plain data, bit for bit: the same tree gives the same digest in any process.

    Args:
      value: None, bools, ints, floats (by their bits), strings, numpy or JAX arrays (dtype, shape and bytes),
        and dicts, lists, tuples (NamedTuples with their type's name: its fields in order) or objects with a
        ``__dict__`` of those.

    Returns:
      The hex digest.

    Raises:
      TypeError: a leaf of another type.
    """
    out: list[bytes] = []
    _canonical(value, out)
    return hashlib.sha256(b"".join(out)).hexdigest()
