"""Files that are either whole or absent: written to a temporary name beside the target, flushed to disk,
then renamed into place (``os.replace`` is atomic on POSIX), so an interrupted or killed process never
leaves a half-written output, checkpoint or chunk."""

from __future__ import annotations

import json
import os


def atomic_write(path, write) -> None:
    """``write(tmp)`` a file beside ``path``, flush it to disk, then rename it into place."""
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        write(tmp)
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_json(path, doc, **dump_options) -> None:
    """``doc`` as indented JSON with a final newline (not atomic: see ``atomic_json``)."""
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(doc, handle, indent=2, **dump_options)
        handle.write("\n")


def atomic_json(path, doc, **dump_options) -> None:
    atomic_write(path, lambda tmp: write_json(tmp, doc, **dump_options))
