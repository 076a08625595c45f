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
def atomic_file(path, suffix: str = "", before_replace=None):
    """Write ``path`` whole or not at all: a temporary file beside it, flushed and renamed into place.

    Args:
      path: the file to write.
      suffix: the temporary name's ending, for writers that pick their format by the extension (".png").
      before_replace: called with the temporary name once the file is flushed, before it is renamed (a record
        of what is about to be published, ``store.outputs.output_file``), or None.

    Yields:
      The temporary file name (``<path>.tmp-<pid><suffix>``), for the block to create. When the block ends
      normally that file is flushed to disk (``fsync``) and renamed to ``path`` (``os.replace``); it never
      outlives the block, however the block ends.
    """
    tmp = f"{path}.tmp-{os.getpid()}{suffix}"
    try:
        yield tmp
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        if before_replace is not None:
            before_replace(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def atomic_write(path, write) -> None:
    """Write ``path`` atomically (``atomic_file``) by ``write``.

    Args:
      path: the file to write.
      write: called once with the temporary file name, which it must create.
    """
    with atomic_file(path) as tmp:
        write(tmp)


def write_json(path, doc, **dump_options) -> None:
    """``doc`` as JSON, indented by 2, with a final newline, in the file ``path`` (not atomic: see ``atomic_json``).

    Args:
      path: the file to write (replaced if it exists).
      doc: a JSON-ready value.
      **dump_options: further keyword arguments of ``json.dump`` (``default=float``, ``sort_keys=True``).
    """
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(doc, handle, indent=2, **dump_options)
        handle.write("\n")


def atomic_json(path, doc, **dump_options) -> None:
    """``write_json(path, doc, **dump_options)``, atomically (``atomic_write``)."""
    atomic_write(path, lambda tmp: write_json(tmp, doc, **dump_options))


def atomic_text(path, text: str) -> None:
    """``text`` (UTF-8) as the file ``path``, atomically."""
    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(text)
    atomic_write(path, write)
