"""Output folders and files that never cost the user a file: what a command may write where, checked before any
work, and a record in each folder of exactly what this package wrote there.

The rules (each refusal is one line of ``OutputError`` naming the option):
- ``--out`` is never a symbolic link, the working directory or a folder above it, nor a folder holding one of
  the command's inputs (a config, robot file, gains file, log) when the command would replace that folder.
- A folder this package wrote carries ``.tecvp-outputs.json`` (``MARKER``): the relative path and sha256 of
  every file written into it. A folder is *ours* when every file in it is listed there with the same digest
  (a folder without a marker is ours when its ``provenance.json`` names every file in it).
- A new run into an existing folder that is not empty is refused; ``--overwrite`` lets it replace a folder that
  is ours, and only one that is ours: a file the user added or changed is named and the run refused.
- A replaced folder is swapped, not emptied: the new outputs are written beside it (``atomic_folder``), the old
  one is renamed aside, the new one renamed into place, and only then is the old one (checked ours again)
  removed. An interrupted run leaves the old folder as it was.
- A single output file (``--json``, ``--mjcf``, a recorded log) that exists already is replaced only with
  ``--overwrite``, and never when it is one of the inputs.

Modes of ``check_folder``: ``"replace"`` (a command that publishes a whole folder: simulate, sweep, robustness,
identify), ``"add"`` (``compare --out``: adds its own files to a folder, for example a sweep's), ``"tune"`` (a
folder written in place across ``--resume``), ``"resume"`` (``tune --resume``: the location checks only; the
checkpoint it reads proves the folder is the tune's).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import tempfile

from tecvp_jax._errors import TecvpError
from tecvp_jax._files import parse_json, read_input_bytes, short_list
from tecvp_jax.store.atomic import atomic_json
from tecvp_jax.store.provenance import FOLDER_SCHEMA, PROVENANCE

__all__ = ["MARKER", "OutputError", "atomic_folder", "check_file", "check_folder", "claim", "clear_folder",
           "is_ours", "foreign_files"]

MARKER = ".tecvp-outputs.json"
SCHEMA = "tecvp-outputs/1"
_MARKER_MAX_BYTES = 16 << 20
_TUNE_WORKING_FILES = ("checkpoint.npz",)  # written by tecvp tune before its provenance record


class OutputError(TecvpError, ValueError):
    """An output location that would cost the user a file: one line naming the option."""


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _entries(folder: str) -> list[str]:
    """Every file, link and other non-folder entry under ``folder``, as sorted relative paths (links not
    followed)."""
    found = []
    for root, dirs, files in os.walk(folder, followlinks=False):
        rel = os.path.relpath(root, folder)
        for name in dirs:
            if os.path.islink(os.path.join(root, name)):
                files.append(name)  # a link to a folder counts as a file: never entered, never ours
        dirs[:] = [d for d in dirs if not os.path.islink(os.path.join(root, d))]
        for name in files:
            found.append(name if rel == "." else os.path.join(rel, name))
    return sorted(found)


def _record_of(folder: str, name: str, schema: str) -> dict | None:
    """The JSON document ``folder/name`` when it is a regular file (not a link) of ``schema``, else None."""
    path = os.path.join(folder, name)
    if not os.path.isfile(path) or os.path.islink(path):
        return None
    try:
        doc = parse_json(read_input_bytes(path, "tecvp record", OutputError, _MARKER_MAX_BYTES), path, OutputError)
    except OutputError:
        return None
    return doc if isinstance(doc, dict) and doc.get("schema") == schema else None


def _read_marker(folder: str) -> dict | None:
    """``{relative path: sha256}`` of ``folder``'s marker, or None if it has none (or an unreadable one)."""
    doc = _record_of(folder, MARKER, SCHEMA)
    files = doc.get("files") if doc is not None else None
    if not isinstance(files, dict) or not all(isinstance(v, str) for v in files.values()):
        return None
    return files


def _legacy_listed(folder: str) -> set | None:
    """The files a ``provenance.json`` of this package names in ``folder`` (sub-folders with their own record
    included), or None if the folder has no such record."""
    doc = _record_of(folder, PROVENANCE, FOLDER_SCHEMA)
    if doc is None or not isinstance(doc.get("records"), list):
        return None
    listed = {PROVENANCE}
    for record in doc["records"]:
        if not isinstance(record, dict):
            continue
        listed.update(name for name in record.get("outputs", []) if isinstance(name, str))
        if str(record.get("command", "")).startswith("tecvp tune"):
            listed.update(_TUNE_WORKING_FILES)
    for name in os.listdir(folder):
        sub = os.path.join(folder, name)
        if os.path.isdir(sub) and not os.path.islink(sub):
            inner = _legacy_listed(sub)
            if inner is not None:
                listed.update(os.path.join(name, n) for n in inner)
    return listed


def _leftover_of(name: str, written) -> bool:
    """True for ``X.tmp-PID[...]``, the temporary file of an atomic write of ``X`` (a listed file or the marker)
    that a killed process left behind (``store.atomic.atomic_file``)."""
    stem, sep, rest = name.rpartition(".tmp-")
    return bool(sep) and rest[:1].isdigit() and (stem == MARKER or stem in written)


def foreign_files(folder: str) -> list[str] | None:
    """The entries of ``folder`` this package did not write, or that changed since it wrote them (relative
    paths); ``[]`` for a folder that is ours, ``None`` for one with no record of ours at all. The temporary
    file of an atomic write that a killed run left beside a file of ours counts as ours."""
    entries = [e for e in _entries(folder) if e != MARKER]
    written = _read_marker(folder)
    if written is not None:
        return [e for e in entries if not _leftover_of(e, written) and (
            e not in written or os.path.islink(os.path.join(folder, e))
            or _sha256(os.path.join(folder, e)) != written[e])]
    listed = _legacy_listed(folder)
    if listed is None:
        return None if entries else []
    return [e for e in entries if e not in listed or os.path.islink(os.path.join(folder, e))]


def is_ours(folder: str) -> bool:
    """True when every entry of ``folder`` is a file this package wrote there, unchanged."""
    return foreign_files(folder) == []


def _existing(paths) -> list[str]:
    """The ``paths`` that name something on disk (None and paths not there are no input to protect)."""
    return [p for p in paths if p is not None and os.path.exists(p)]


def _inside(path: str, folder: str) -> bool:
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def _check_location(out: str, flag: str, inputs) -> str:
    """The real path of ``out`` after the checks every mode shares: not a link, not a file, not the working
    directory or above it, no input inside it."""
    if os.path.islink(out):
        raise OutputError(f"{flag}: {out} is a symbolic link (to {os.readlink(out)}); give the folder itself or a "
                          "new folder name")
    if os.path.exists(out) and not os.path.isdir(out):
        raise OutputError(f"{flag}: {out} exists and is not a folder")
    real = os.path.realpath(out)
    if _inside(os.path.realpath(os.getcwd()), real):
        what = "the working directory" if real == os.path.realpath(os.getcwd()) else "a folder above the working directory"
        raise OutputError(f"{flag}: {out} is {what}; give a folder of its own (for example out/run)")
    for path in _existing(inputs):
        if _inside(os.path.realpath(path), real):
            raise OutputError(f"{flag}: {out} holds the input {path}; give an output folder that holds none of the "
                              "inputs")
    return real


def check_folder(out: str, *, flag: str = "--out", inputs=(), overwrite: bool = False, mode: str = "replace",
                 writes=()) -> None:
    """Refuse, before any work, an output folder that would cost the user a file (the module's rules).

    Args:
      out: the folder the command writes.
      flag: the option (or config key) that named it, for messages.
      inputs: paths of every file or folder the command reads (None, or a path not there, is skipped).
      overwrite: the user passed ``--overwrite``.
      mode: ``"replace"``, ``"add"``, ``"tune"`` or ``"resume"`` (module docstring).
      writes: in ``"add"`` mode, the names of the files the command writes into ``out``.

    Raises:
      OutputError: one line naming ``flag``: ``out`` is a link, a file, the working directory or above it, holds
        an input (or, in ``"add"`` mode, would replace one), holds files tecvp did not write, or holds an earlier
        run's outputs without ``overwrite`` (in ``"tune"`` mode that is left to the tune's own checks).
      ValueError: an unknown ``mode``.
    """
    if mode not in ("replace", "add", "tune", "resume"):
        raise ValueError(f"mode {mode!r}")
    if mode == "add":
        real = _check_location(out, flag, ())
        for name in writes:
            target = os.path.join(real, name)
            for path in _existing(inputs):
                if os.path.realpath(path) == target:
                    raise OutputError(f"{flag}: {out} would replace the input {path}; give another folder")
    else:
        real = _check_location(out, flag, inputs)
    if mode == "resume" or not os.path.isdir(real) or not os.listdir(real):
        return
    foreign = foreign_files(real)
    if foreign is None:
        raise OutputError(f"{flag}: {out} is a folder tecvp did not write (it holds "
                          f"{short_list(sorted(os.listdir(real)), 4)}); give a new or empty folder")
    if mode == "add":
        clash = [name for name in writes if os.path.lexists(os.path.join(real, name))]
        changed = [name for name in clash if name in foreign]
        if changed:
            raise OutputError(f"{flag}: {out}/{changed[0]} was not written by tecvp, or changed since; move it away "
                              "or give another folder")
        if clash and not overwrite:
            raise OutputError(f"{flag}: {out} holds {short_list(clash)} of an earlier run; pass --overwrite to "
                              "replace them, or give another folder")
        return
    if foreign:
        raise OutputError(f"{flag}: {out} holds {short_list(foreign, 4)}, which tecvp did not write (or which "
                          "changed since); move them away or give another folder")
    if not overwrite:
        if mode == "tune":
            return  # the tune's own rules follow: a checkpoint needs --resume, finished outputs --overwrite
        raise OutputError(f"{flag}: {out} holds the outputs of an earlier run; pass --overwrite to replace them, or "
                          "give another folder")


def check_file(path: str, *, flag: str, inputs=(), overwrite: bool = False) -> None:
    """Refuse, before any work, an output file that would cost the user a file.

    Args:
      path: the file the command writes.
      flag: the option that named it, for messages.
      inputs: paths of the files the command reads (None, or a path not there, is skipped).
      overwrite: the user passed ``--overwrite``.

    Raises:
      OutputError: one line naming ``flag``: ``path``'s folder does not exist, ``path`` is a folder or a link, is
        one of the ``inputs``, or exists without ``overwrite``.
    """
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise OutputError(f"{flag}: folder {folder} does not exist")
    if os.path.isdir(path):
        raise OutputError(f"{flag}: {path} is a folder; give a file name")
    if os.path.islink(path):
        raise OutputError(f"{flag}: {path} is a symbolic link; give a file name")
    for source in _existing(inputs):
        if os.path.exists(path) and os.path.samefile(source, path):
            raise OutputError(f"{flag}: {path} is one of the inputs; give another file name")
    if os.path.exists(path) and not overwrite:
        raise OutputError(f"{flag}: {path} exists; pass --overwrite to replace it, or give another file name")


def _write_marker(folder: str, files: dict) -> None:
    atomic_json(os.path.join(folder, MARKER), {"schema": SCHEMA, "files": dict(sorted(files.items()))})


def claim(folder: str, names=None) -> None:
    """Record in ``folder``'s marker the current digest of ``names``, for a folder written in place
    (``tecvp tune``, ``compare --out``, ``tecvp report``).

    A folder without a marker whose ``provenance.json`` lists its files keeps them as ours: the new marker holds
    them too. A name that is no longer a regular file is dropped from the marker; a leftover temporary file
    of an atomic write is not recorded.

    Args:
      folder: the output folder.
      names: relative paths of the files to record (default: every file in it but the marker).
    """
    written = _read_marker(folder)
    if written is None:
        listed = _legacy_listed(folder) or set()
        written = {e: _sha256(os.path.join(folder, e)) for e in _entries(folder)
                   if e in listed and not os.path.islink(os.path.join(folder, e))}
    if names is None:
        names = [e for e in _entries(folder) if e != MARKER]
    for name in names:
        path = os.path.join(folder, name)
        if _leftover_of(name, written):
            continue
        if os.path.isfile(path) and not os.path.islink(path):
            written[name] = _sha256(path)
        else:
            written.pop(name, None)
    _write_marker(folder, written)


def clear_folder(folder: str, flag: str = "--out") -> None:
    """Delete ``folder``'s contents (the folder itself stays), after checking again that every file in it is ours.

    Raises:
      OutputError: ``folder`` holds files tecvp did not write or that changed (named; nothing is deleted).
    """
    foreign = foreign_files(folder)
    if foreign:
        raise OutputError(f"{flag}: {folder} holds {short_list(foreign, 4)}, which tecvp did not write (or which "
                          "changed since); nothing was deleted")
    for name in os.listdir(folder):
        path = os.path.join(folder, name)
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path)
        else:
            os.remove(path)


@contextlib.contextmanager
def atomic_folder(path, flag: str = "--out"):
    """Publish a whole output folder at ``path``, or nothing.

    Args:
      path: the output folder (an existing one must be empty or ours, ``check_folder``).
      flag: the option that named it, for messages.

    Yields:
      A new empty folder beside ``path`` (``.tecvp-tmp-*``, the usual permissions) to write the outputs into.
      On a normal exit every file in it is recorded (``MARKER``) and it is swapped into place of ``path``; the
      old folder is removed only after the swap. When the block raises (Ctrl-C and SIGTERM included) the new
      folder is deleted and ``path`` is left as it was.

    Raises:
      OutputError: ``path`` became a link or a file, or gained files tecvp did not write, during the run
        (nothing is replaced).
    """
    parent = os.path.dirname(os.path.abspath(path)) or "."
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".tecvp-tmp-", dir=parent)
    old = None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; the published folder gets the usual mode
        yield tmp
        claim(tmp)
        if os.path.lexists(path):
            if os.path.islink(path) or not os.path.isdir(path):
                raise OutputError(f"{flag}: {path} became a link or a file during the run; nothing was replaced")
            if os.listdir(path):
                foreign = foreign_files(path)
                if foreign != []:
                    raise OutputError(f"{flag}: {path} changed during the run (it holds "
                                      f"{short_list(foreign or os.listdir(path), 4)}, which tecvp did not write); "
                                      "nothing was replaced")
                old = tempfile.mkdtemp(prefix=".tecvp-old-", dir=parent)
                os.replace(path, os.path.join(old, "folder"))
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not os.path.lexists(path):  # put the old folder back
            os.replace(os.path.join(old, "folder"), path)
            os.rmdir(old)
            old = None
        raise
    if old is not None:
        shutil.rmtree(old)
