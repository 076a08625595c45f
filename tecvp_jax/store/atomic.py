"""Outputs that are either whole or absent, for every writer of this package (one place for the idea).

- ``atomic_file(path)``: a context that yields a temporary name beside ``path``; on a normal exit the file
  written there is flushed to disk and renamed into place (``os.replace`` is atomic on POSIX), on any
  exception (Ctrl-C included) it is removed. ``atomic_write``, ``atomic_json`` and ``atomic_text`` are its
  one-call forms (checkpoints, chunks, gain files, plots, videos, the program cache).
- A whole output folder is published by ``store.outputs.atomic_folder``, which also checks that it replaces
  only a folder this package wrote.

So an interrupted or killed process never leaves a half-written output, checkpoint or chunk. Temporary
files carry ``.tmp-`` in their names (``chunk_store`` skips them when it reads a folder back); temporary
folders start with ``.tecvp-tmp-``.
"""

from __future__ import annotations

import contextlib
import json
import os


@contextlib.contextmanager
def atomic_file(path, suffix: str = ""):
    """Yield a temporary file name beside ``path`` (ending in ``suffix``, for writers that pick their format
    by the extension); when the block ends normally, flush that file to disk and rename it to ``path``.
    The temporary file never outlives the block."""
    tmp = f"{path}.tmp-{os.getpid()}{suffix}"
    try:
        yield tmp
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def atomic_write(path, write) -> None:
    """``write(tmp)`` a file beside ``path``, flush it to disk, then rename it into place."""
    with atomic_file(path) as tmp:
        write(tmp)


def write_json(path, doc, **dump_options) -> None:
    """``doc`` as indented JSON with a final newline (not atomic: see ``atomic_json``)."""
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(doc, handle, indent=2, **dump_options)
        handle.write("\n")


def atomic_json(path, doc, **dump_options) -> None:
    atomic_write(path, lambda tmp: write_json(tmp, doc, **dump_options))


def atomic_text(path, text: str) -> None:
    """``text`` (UTF-8) as the file ``path``, atomically."""
    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(text)
    atomic_write(path, write)
