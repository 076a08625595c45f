"""Reading files that others wrote (configs, robot files, gains, logs, identified.json, checkpoints) with a
bound on the work: one place for the checks that come before any parsing.

- ``read_input_bytes(path, what, error, max_bytes)``: the bytes of a regular file of at most ``max_bytes``;
  device files, FIFOs, sockets and folders are refused without being opened for reading (``/dev/zero``
  reports a size of 0, so a size check alone would read it without end), and at most ``max_bytes + 1``
  bytes are ever read (a file that grows while it is read is still bounded).
- ``check_input_file(path, what, error, max_bytes)``: the same checks without reading (for readers that take
  a path, such as ``numpy.load``).
- ``parse_json(text, where, error, max_depth)``: strict JSON: duplicate keys, ``NaN``/``Infinity`` and
  nesting deeper than ``max_depth`` are refused in one line (Python's parser would take the last of two keys,
  accept ``NaN``, and raise ``RecursionError`` on deep nesting).

Every refusal is one line of ``error`` that names the path (and, for the file checks, ``what`` it should be).
"""

from __future__ import annotations

import errno
import json
import os
import stat

__all__ = ["check_input_file", "read_input_bytes", "parse_json", "short_list"]


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def check_input_file(path, what: str, error: type[Exception], max_bytes: int) -> int:
    """Refuse ``path`` unless it is a regular file (symbolic links followed) of at most ``max_bytes``.

    Args:
      path: the file named by the user.
      what: what the file should be, for the message ("robot file", "log").
      error: the exception class raised, with one line.
      max_bytes: the largest size accepted [bytes].

    Returns:
      The file's size [bytes].

    Raises:
      error: one line naming ``path``: it cannot be stat'ed, is not a regular file (a folder, a device, a FIFO,
        a socket), or is larger than ``max_bytes``.
    """
    try:
        info = os.stat(path)
    except OSError as problem:
        raise error(f"{path}: cannot read {what} ({problem.strerror})") from None
    if not stat.S_ISREG(info.st_mode):
        raise error(f"{path}: {_kind(info.st_mode)}, not a {what}")
    if info.st_size > max_bytes:
        raise error(f"{path}: {info.st_size} bytes; a {what} may have at most {max_bytes}")
    return info.st_size


def read_input_bytes(path, what: str, error: type[Exception], max_bytes: int) -> bytes:
    """The bytes of ``path`` after ``check_input_file``; never more than ``max_bytes + 1`` are read.

    Args:
      path: the file named by the user.
      what: what the file should be, for the message ("robot file", "log").
      error: the exception class raised, with one line.
      max_bytes: the largest size accepted [bytes].

    Returns:
      The file's content (``len <= max_bytes``).

    Raises:
      error: one line naming ``path``: refused by ``check_input_file``, unreadable, or grown past ``max_bytes``
        while it was read.
    """
    check_input_file(path, what, error, max_bytes)
    try:
        with open(path, "rb") as handle:
            data = handle.read(max_bytes + 1)
    except OSError as problem:
        raise error(f"{path}: cannot read {what} ({problem.strerror})") from None
    if len(data) > max_bytes:
        raise error(f"{path}: more than {max_bytes} bytes; a {what} may have at most {max_bytes}")
    return data


def _depth(value, limit: int) -> int:
    """Nesting depth of parsed JSON ``value``, counted without recursion; stops once past ``limit``."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, (dict, list)):
            deepest = max(deepest, level)
            if deepest > limit:
                return deepest
            stack.extend((child, level + 1) for child in (item.values() if isinstance(item, dict) else item))
    return deepest


def parse_json(text, where: str, error: type[Exception], max_depth: int = 32, allow_nan: bool = False):
    """Strict JSON ``text`` (str or bytes) as Python values.

    Args:
      text: the document.
      where: the file (or field) it came from, for the message.
      error: the exception class raised, with one line.
      max_depth: the deepest nesting of objects and arrays accepted.
      allow_nan: accept ``NaN`` and ``Infinity`` (files this package wrote for itself, such as a tune
        checkpoint's history; never a file meant for other tools).

    Returns:
      The parsed value (dicts, lists, str, int, float, bool, None).

    Raises:
      error: one line naming ``where``: bytes that are not UTF-8, invalid JSON (with its line), a duplicate key
        (named), ``NaN``/``Infinity`` (unless ``allow_nan``), nesting deeper than ``max_depth``.
    """
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise error(f"{where}: not UTF-8 text (a binary file?)") from None
    # Bracket count first: the parser itself recurses once per level and would raise RecursionError.
    opened = depth = 0
    in_string = escaped = False
    for char in text:
        if in_string:
            escaped, in_string = (False, True) if escaped else (char == "\\", char != '"')
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            opened = max(opened, depth)
            if opened > max_depth:
                raise error(f"{where}: nested deeper than {max_depth} levels")
        elif char in "]}":
            depth -= 1

    def pairs(items):
        seen = {}
        for key, value in items:
            if key in seen:
                raise error(f"{where}: duplicate key {key[:60]!r}")
            seen[key] = value
        return seen

    def constant(name):
        raise error(f"{where}: {name} is not a number JSON allows")

    try:
        value = json.loads(text, object_pairs_hook=pairs, **({} if allow_nan else {"parse_constant": constant}))
    except json.JSONDecodeError as problem:
        raise error(f"{where}: not valid JSON (line {problem.lineno}: {problem.msg})") from None
    except RecursionError:  # pragma: no cover - the bracket count above stops it first
        raise error(f"{where}: nested deeper than {max_depth} levels") from None
    if _depth(value, max_depth) > max_depth:
        raise error(f"{where}: nested deeper than {max_depth} levels")
    return value


def short_list(items, limit: int = 6) -> str:
    """``items`` as one short line for a refusal, whatever the input holds.

    Args:
      items: any iterable; each item is shown as ``str(item)`` cut to 80 characters.
      limit: the most items shown.

    Returns:
      The items joined by ", "; after a longer list, the first ``limit`` of them and "... (N in all)".
    """
    items = [str(item)[:80] for item in items]
    if len(items) <= limit:
        return ", ".join(items)
    return ", ".join(items[:limit]) + f", ... ({len(items)} in all)"


DISK_FULL = (errno.ENOSPC, errno.EDQUOT)  # the errnos of a full disk or quota


def os_error_text(error: OSError) -> str:
    """One line for a failed file operation.

    Args:
      error: the ``OSError``.

    Returns:
      What failed ("the disk is full", or its lower-cased strerror) and, when it names one, the file.
    """
    what = "the disk is full" if error.errno in DISK_FULL else (error.strerror or type(error).__name__).lower()
    where = f": {error.filename}" if error.filename else ""
    return f"{what}{where}"
