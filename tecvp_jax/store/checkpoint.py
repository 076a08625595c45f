"""Checkpoints that load without running anyone's code: one ``.npz`` file of plain numeric arrays plus one
JSON document stored in it as text (``META_KEY``), read back with ``allow_pickle=False``.

A pickle runs whatever its writer put in it when it is loaded, so resuming from a folder someone else wrote
would run their code; an ``.npz`` of numeric arrays and a JSON text holds data only. The file is written
atomically (``atomic.atomic_write``): it is whole or absent.

``load`` reads a file from anyone with a bounded cost: a regular file of at most ``MAX_CHECKPOINT_BYTES``
(``_files.check_input_file``), whose zip members hold at most that many bytes unpacked (a small deflated
member could unpack without bound), numeric arrays, and a metadata text that is a JSON object without
duplicate keys (``NaN`` and ``Infinity`` allowed: the tuning history records non-finite objectives as Python's
``json`` writes them). Anything else is one ``CheckpointError`` line.
"""

from __future__ import annotations

import json
import zipfile

import numpy as np

from tecvp_jax._errors import TecvpError
from tecvp_jax._files import check_input_file, parse_json
from tecvp_jax.store.atomic import atomic_write

META_KEY = "meta.json"
MAX_CHECKPOINT_BYTES = 256 << 20  # a checkpoint, packed and unpacked (a tuner's state and pools: kilobytes)


class CheckpointError(TecvpError, ValueError):
    """A checkpoint that cannot be read back (one line)."""


def save(path: str, meta: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write a checkpoint to the ``.npz`` file ``path``, atomically (``atomic.atomic_write``).

    Args:
      path: the file (written as given: no ``.npz`` is appended).
      meta: a JSON-ready mapping, stored as text under ``META_KEY``.
      arrays: ``{name: array}``, each of a bool, integer or float dtype.

    Raises:
      ValueError: an array is named ``META_KEY`` or is not numeric.
    """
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


def _check_members(path: str) -> None:
    """Refuse a zip whose members would unpack to more than ``MAX_CHECKPOINT_BYTES`` in all (before any is read)."""
    with zipfile.ZipFile(path) as archive:
        unpacked = sum(info.file_size for info in archive.infolist())
    if unpacked > MAX_CHECKPOINT_BYTES:
        raise CheckpointError(f"{path}: its arrays unpack to {unpacked} bytes; a checkpoint may hold at most "
                              f"{MAX_CHECKPOINT_BYTES}")


def _meta(text: str, path: str):
    """The metadata ``text`` as JSON values (``_files.parse_json``: duplicate keys and deep nesting refused; the
    history's NaN and Infinity kept)."""
    return parse_json(text, f"{path}: its {META_KEY}", CheckpointError, allow_nan=True)


def load(path: str) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of a file written by ``save``; pickled objects are refused, not loaded.

    Args:
      path: the ``.npz`` file.

    Returns:
      (the metadata, a JSON object; {name: numeric array}).

    Raises:
      CheckpointError: one line naming ``path``: not a regular file, larger than ``MAX_CHECKPOINT_BYTES`` packed
        or unpacked, not an ``.npz``, an array that is not numeric, no metadata, or metadata that is not a JSON
        object.
    """
    check_input_file(path, "checkpoint", CheckpointError, MAX_CHECKPOINT_BYTES)
    try:
        _check_members(path)
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except CheckpointError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError, NotImplementedError, RuntimeError,
            MemoryError) as error:
        detail = str(error).splitlines()[0][:120] if str(error) else "no detail"
        raise CheckpointError(f"{path} is not a readable checkpoint ({type(error).__name__}: {detail})") from None
    if META_KEY not in arrays or arrays[META_KEY].dtype.kind != "U" or arrays[META_KEY].ndim != 0:
        raise CheckpointError(f"{path} is not a tecvp checkpoint (no {META_KEY})")
    for name, value in arrays.items():
        if name != META_KEY and value.dtype.kind not in "biuf":
            raise CheckpointError(f"{path}: array {name[:60]} must be numeric, got dtype {value.dtype}")
    meta = _meta(str(arrays.pop(META_KEY)), path)
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: its {META_KEY} must be a JSON object, got {type(meta).__name__}")
    return meta, arrays
