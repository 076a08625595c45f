"""Checkpoints that load without running anyone's code: one ``.npz`` file of plain numeric arrays plus one
JSON document stored in it as text (``META_KEY``), read back with ``allow_pickle=False``.

A pickle runs whatever its writer put in it when it is loaded, so resuming from a folder someone else wrote
would run their code; an ``.npz`` of numeric arrays and a JSON text holds data only. The file is written
atomically (``atomic.atomic_write``): it is whole or absent.
"""

from __future__ import annotations

import json
import zipfile

import numpy as np

from tecvp_jax.store.atomic import atomic_write

META_KEY = "meta.json"


class CheckpointError(ValueError):
    """A checkpoint that cannot be read back (one line)."""


def save(path: str, meta: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write ``meta`` (JSON-ready) and ``arrays`` (numeric) to the ``.npz`` file ``path``, atomically."""
    if META_KEY in arrays:
        raise ValueError(f"{META_KEY} is reserved for the metadata")
    payload = {name: np.asarray(value) for name, value in arrays.items()}
    for name, value in payload.items():
        if value.dtype.kind not in "biuf":
            raise ValueError(f"checkpoint array {name} must be numeric, got dtype {value.dtype}")
    payload[META_KEY] = np.array(json.dumps(meta, sort_keys=True))

    def write(tmp):
        with open(tmp, "wb") as handle:  # a file object: np.savez would append ".npz" to a name
            np.savez(handle, **payload)

    atomic_write(path, write)


def load(path: str) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of a file written by ``save``; pickled objects are refused, not loaded."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise CheckpointError(f"{path} is not a readable checkpoint ({type(error).__name__}: "
                              f"{str(error).splitlines()[0] if str(error) else 'no detail'})") from None
    if META_KEY not in arrays or arrays[META_KEY].dtype.kind != "U":
        raise CheckpointError(f"{path} is not a tecvp checkpoint (no {META_KEY})")
    try:
        meta = json.loads(str(arrays.pop(META_KEY)))
    except ValueError:
        raise CheckpointError(f"{path}: its {META_KEY} is not valid JSON") from None
    return meta, arrays
