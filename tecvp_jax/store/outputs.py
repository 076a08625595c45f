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
- A folder is ours only as far as its record goes: a sub-folder that holds no file of the record (an empty one
  the user made, say) is named as foreign like a file, so no command removes it.
- A replaced folder is swapped, not emptied: the new outputs are written beside it (``atomic_folder``), the old
  one is renamed aside, the new one renamed into place, and only then is the old one (checked ours again)
  removed. A run killed at any point of the swap leaves its folders under names of tecvp's own
  (``.tecvp-tmp-*``, ``.tecvp-old-*``, each locked by the process while it runs); the next command on the same
  folder puts the old outputs back where the run had moved them aside, removes what the dead run left, and
  says so on stderr (``recover_interrupted``).
- A single output file (``--json``, ``--mjcf``, ``--video``, a recorded log, an exported gains file) is written
  by ``output_file``, which records its sha256 in the record of the folder it lies in (the folder's marker when
  the folder is ours, else ``FILES_RECORD``, a record of single files that does not make the folder ours). One
  that exists already is replaced only with ``--overwrite``, only when the record lists it with its present
  digest (tecvp wrote it and nobody changed it since), and never when it is one of the inputs.

Modes of ``check_folder``: ``"replace"`` (a command that publishes a whole folder: simulate, sweep, robustness,
identify), ``"add"`` (``compare --out``: adds its own files to a folder, for example a sweep's), ``"tune"`` (a
folder written in place across ``--resume``), ``"resume"`` (``tune --resume``: the location checks only; the
checkpoint it reads proves the folder is the tune's).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import itertools
import os
import shutil
import sys
import tempfile

from tecvp_jax._errors import TecvpError
from tecvp_jax._files import parse_json, read_input_bytes, short_list
from tecvp_jax.store.atomic import atomic_file, atomic_json, write_json
from tecvp_jax.store.provenance import FOLDER_SCHEMA, PROVENANCE

__all__ = ["FILES_RECORD", "MARKER", "OutputError", "atomic_folder", "check_file", "check_folder", "claim",
           "foreign_files", "is_ours", "output_file", "output_text", "recover_interrupted",
           "written_unchanged"]

MARKER = ".tecvp-outputs.json"
SCHEMA = "tecvp-outputs/1"
FILES_RECORD = ".tecvp-files.json"  # single files tecvp wrote into a folder that is not its own
FILES_SCHEMA = "tecvp-files/1"
TMP_PREFIX = ".tecvp-tmp-"  # a folder being written by ``atomic_folder``
OLD_PREFIX = ".tecvp-old-"  # the replaced folder, moved aside during the swap
_OLD_TARGET = "target"  # in an OLD_PREFIX folder: the name of the folder it was moved from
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


def _regular(path: str) -> bool:
    """Whether ``path`` is a regular file, not a link (a FIFO or a device is never opened: reading it could block
    or never end)."""
    return os.path.isfile(path) and not os.path.islink(path)


def _real_folder(path: str) -> bool:
    """Whether ``path`` is a folder, not a link to one."""
    return os.path.isdir(path) and not os.path.islink(path)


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
    if not _regular(path):
        return None
    try:
        doc = parse_json(read_input_bytes(path, "tecvp record", OutputError, _MARKER_MAX_BYTES), path, OutputError)
    except OutputError:
        return None
    return doc if isinstance(doc, dict) and doc.get("schema") == schema else None


def _digest_map(doc, key: str) -> dict:
    """``doc[key]`` when it is ``{name: sha256}`` (strings), else ``{}``."""
    value = doc.get(key) if isinstance(doc, dict) else None
    ok = isinstance(value, dict) and all(isinstance(k, str) and isinstance(v, str) for k, v in value.items())
    return dict(value) if ok else {}


def _marker_doc(folder: str) -> dict | None:
    """``folder``'s marker document (``files``, and ``pending`` and ``folders`` where written), or None if it has
    none (or an unreadable one)."""
    doc = _record_of(folder, MARKER, SCHEMA)
    if doc is None or not isinstance(doc.get("files"), dict) or _digest_map(doc, "files") != doc["files"]:
        return None
    return doc


def _recorded_folders(doc: dict) -> list[str]:
    """The sub-folders a marker records as tecvp's (``folders``; none when it has no such list)."""
    folders = doc.get("folders")
    return [d for d in folders if isinstance(d, str)] if isinstance(folders, list) else []


def _accepted(doc: dict) -> dict:
    """``{relative path: {sha256, ...}}``: the digests a record accepts for each file, its ``files`` and the
    ``pending`` digest of a file whose replacement was under way (``output_file``)."""
    accepted = {name: {digest} for name, digest in _digest_map(doc, "files").items()}
    for name, digest in _digest_map(doc, "pending").items():
        accepted.setdefault(name, set()).add(digest)
    return accepted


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
        if _real_folder(sub):
            inner = _legacy_listed(sub)
            if inner is not None:
                listed.update(os.path.join(name, n) for n in inner)
    return listed


def _leftover_of(name: str, written) -> bool:
    """True for ``X.tmp-PID[...]``, the temporary file of an atomic write of ``X`` (a listed file or the marker)
    that a killed process left behind (``store.atomic.atomic_file``)."""
    stem, sep, rest = name.rpartition(".tmp-")
    return bool(sep) and rest[:1].isdigit() and (stem == MARKER or stem in written)


def _folders(folder: str) -> list[str]:
    """Every sub-folder under ``folder`` (links not followed), as sorted relative paths."""
    found = []
    for root, dirs, _ in os.walk(folder, followlinks=False):
        dirs[:] = [d for d in dirs if not os.path.islink(os.path.join(root, d))]
        rel = os.path.relpath(root, folder)
        found.extend(d if rel == "." else os.path.join(rel, d) for d in dirs)
    return sorted(found)


def _unrecorded_folders(folder: str, names, recorded=()) -> list[str]:
    """The sub-folders of ``folder`` (``"sub/"``) that hold no file of ``names`` and are not in ``recorded``: a
    folder the user made there (an empty one included), which no replacement may remove."""
    prefixes = {os.path.dirname(name) for name in names}
    holding = set()
    for prefix in prefixes:
        while prefix:
            holding.add(prefix)
            prefix = os.path.dirname(prefix)
    return [d + "/" for d in _folders(folder) if d not in holding and d not in set(recorded)]


def foreign_files(folder: str) -> list[str] | None:
    """The entries of ``folder`` this package did not write, or that changed since it wrote them (relative
    paths; a sub-folder that holds none of its files as ``"sub/"``); ``[]`` for a folder that is ours, ``None``
    for one with no record of ours at all. The temporary file of an atomic write that a killed run left beside
    a file of ours counts as ours."""
    entries = [e for e in _entries(folder) if e != MARKER]
    doc = _marker_doc(folder)
    if doc is not None:
        written = _accepted(doc)
        recorded = _recorded_folders(doc)
        files = [e for e in entries if not _leftover_of(e, written) and (
            e not in written or not _regular(os.path.join(folder, e))
            or _sha256(os.path.join(folder, e)) not in written[e])]
        return sorted(files + _unrecorded_folders(folder, written, recorded))
    listed = _legacy_listed(folder)
    if listed is None:
        return None if entries or _folders(folder) else []
    files = [e for e in entries if e not in listed or os.path.islink(os.path.join(folder, e))]
    return sorted(files + _unrecorded_folders(folder, [e for e in entries if e in listed]))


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
    if not os.path.islink(out):
        recover_interrupted(os.path.dirname(os.path.abspath(out)) or ".", flag)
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
        one of the ``inputs``, exists without ``overwrite``, or exists and is not a file tecvp wrote, unchanged
        since (``written_unchanged``), with ``overwrite``.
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
    if os.path.lexists(path) and not os.path.isfile(path):
        raise OutputError(f"{flag}: {path} is not a regular file; give a file name")
    if os.path.exists(path) and not overwrite:
        raise OutputError(f"{flag}: {path} exists; pass --overwrite to replace it, or give another file name")
    if os.path.exists(path) and not written_unchanged(path):
        raise OutputError(f"{flag}: {path} was not written by tecvp, or was changed since; --overwrite replaces only "
                          "files tecvp wrote, unchanged since: move it away or give another file name")


def _write_marker(folder: str, files: dict, folders=None, pending=None) -> None:
    doc = {"schema": SCHEMA, "files": dict(sorted(files.items()))}
    if folders:
        doc["folders"] = sorted(folders)
    if pending:
        doc["pending"] = dict(sorted(pending.items()))
    atomic_json(os.path.join(folder, MARKER), doc)


def claim(folder: str, names=None) -> None:
    """Record in ``folder``'s marker the current digest of ``names``, for a folder written in place
    (``tecvp tune``, ``compare --out``, ``tecvp report``).

    A folder without a marker whose ``provenance.json`` lists its files keeps them as ours: the new marker holds
    them too. A name that is no longer a regular file is dropped from the marker; a leftover temporary file
    of an atomic write is not recorded.

    Args:
      folder: the output folder.
      names: relative paths of the files to record (default: every file in it but the marker, and every
        sub-folder: the whole folder is tecvp's, as one ``atomic_folder`` is about to publish).
    """
    doc = _marker_doc(folder)
    if doc is not None:
        written = _digest_map(doc, "files")
        pending = _digest_map(doc, "pending")
        folders = _recorded_folders(doc)
    else:
        listed = _legacy_listed(folder) or set()
        written = {e: _sha256(os.path.join(folder, e)) for e in _entries(folder)
                   if e in listed and _regular(os.path.join(folder, e))}
        pending, folders = {}, []
    if names is None:
        names = [e for e in _entries(folder) if e != MARKER]
        folders = _folders(folder)
    for name in names:
        path = os.path.join(folder, name)
        if _leftover_of(name, written):
            continue
        pending.pop(name, None)
        if _regular(path):
            written[name] = _sha256(path)
        else:
            written.pop(name, None)
    _write_marker(folder, written, [d for d in folders if os.path.isdir(os.path.join(folder, d))], pending)


# ---------------------------------------------------------------- single files


@contextlib.contextmanager
def _folder_lock(folder: str):
    """Hold an exclusive ``flock`` on ``folder`` itself while its record is read and rewritten (two tecvp
    processes writing files into one folder never lose each other's entries)."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_dead_temporaries(folder: str, names) -> None:
    """Remove ``NAME.tmp-PID...`` of ``names`` in ``folder`` whose process has ended: what a killed atomic write
    of a file of ours left (``store.atomic.atomic_file``, nested ones included); a live process's is left alone."""
    try:
        entries = os.listdir(folder)
    except OSError:
        return
    for entry in entries:
        for name in names:
            if not entry.startswith(name + ".tmp-"):
                continue
            digits = "".join(itertools.takewhile(str.isdigit, entry[len(name) + len(".tmp-"):]))
            path = os.path.join(folder, entry)
            if digits and not _pid_alive(int(digits)) and _regular(path):
                os.remove(path)
            break


def _single_record(folder: str) -> tuple[str, dict]:
    """(the record file, its document) that lists the single files tecvp wrote into ``folder``: the folder's
    marker when the folder is ours, else ``FILES_RECORD`` (a new document when there is none)."""
    doc = _marker_doc(folder)
    if doc is not None:
        return MARKER, doc
    doc = _record_of(folder, FILES_RECORD, FILES_SCHEMA)
    return FILES_RECORD, doc if doc is not None else {"schema": FILES_SCHEMA, "files": {}}


def _update_single(folder: str, name: str, digest: str, final: bool) -> None:
    """Record ``digest`` for the file ``name`` of ``folder``: as ``pending`` beside its earlier digest before the
    file is renamed into place, as its only digest after (a kill in between leaves both accepted)."""
    with _folder_lock(folder):
        record, doc = _single_record(folder)
        files, pending = _digest_map(doc, "files"), _digest_map(doc, "pending")
        if final:
            files[name] = digest
            pending.pop(name, None)
        else:
            pending[name] = digest
        if record == FILES_RECORD:  # entries of files that are gone no longer protect anything
            files = {k: v for k, v in files.items() if os.path.isfile(os.path.join(folder, k))}
            pending = {k: v for k, v in pending.items() if k == name or os.path.isfile(os.path.join(folder, k))}
        doc = {**doc, "files": dict(sorted(files.items()))}
        doc.pop("pending", None)
        if pending:
            doc["pending"] = dict(sorted(pending.items()))
        atomic_json(os.path.join(folder, record), doc)
        _remove_dead_temporaries(folder, [record])


def written_unchanged(path: str) -> bool:
    """Whether ``path`` is a regular file that tecvp wrote and nobody changed since: the record of its folder
    (the marker, or ``FILES_RECORD``) lists it with its present sha256."""
    if not _regular(path):
        return False
    folder, name = os.path.split(os.path.abspath(path))
    for record, schema in ((MARKER, SCHEMA), (FILES_RECORD, FILES_SCHEMA)):
        doc = _record_of(folder, record, schema)
        if doc is not None and name in _accepted(doc):
            return _sha256(path) in _accepted(doc)[name]
    return False


@contextlib.contextmanager
def output_file(path: str, suffix: str = ""):
    """Write the single output file ``path`` whole or not at all, and record it as tecvp's.

    Args:
      path: the file (``check_file`` refused it already if it may not be written).
      suffix: the temporary name's ending, for writers that pick their format by the extension (".gif").

    Yields:
      A temporary name beside ``path`` (``<path>.tmp-<pid><suffix>``) for the block to create. On a normal exit
      the file is flushed, its sha256 recorded as pending in its folder's record, renamed to ``path`` and then
      recorded as the file's digest; it never outlives the block, however the block ends. Temporary files of
      ``path`` that a killed process left are removed first.
    """
    folder, name = os.path.split(os.path.abspath(path))
    _remove_dead_temporaries(folder, [name])
    digest = []

    def record_pending(tmp):
        digest.append(_sha256(tmp))
        _update_single(folder, name, digest[0], final=False)

    with atomic_file(path, suffix, before_replace=record_pending) as tmp:
        yield tmp
    _update_single(folder, name, digest[0], final=True)


def output_text(path: str, text: str) -> None:
    """``text`` (UTF-8) as the single output file ``path`` (``output_file``)."""
    with output_file(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(text)


def output_json(path: str, doc, **dump_options) -> None:
    """``doc`` as indented JSON in the single output file ``path`` (``output_file``; ``atomic.write_json``)."""
    with output_file(path) as tmp:
        write_json(tmp, doc, **dump_options)


def _lock_dir(path: str) -> int:
    """An open descriptor of the folder ``path`` with an exclusive ``flock`` held on it: the folder is this
    process's while it lives (the kernel drops the lock when the process ends, however it ends)."""
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


def _abandoned(path: str) -> bool:
    """Whether the folder ``path`` (one of ``atomic_folder``'s) has no live process holding its lock."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    finally:
        os.close(fd)
    return True


def _say(text: str) -> None:
    print(f"tecvp: {text}", file=sys.stderr, flush=True)


def _old_target(old: str) -> str | None:
    """The name of the folder an ``OLD_PREFIX`` folder was moved aside from (its ``target`` file), or None."""
    path = os.path.join(old, _OLD_TARGET)
    if not _regular(path):
        return None
    name = read_input_bytes(path, "tecvp record", OutputError, 4096).decode("utf-8", "replace")
    return name if name and os.sep not in name and name not in (".", "..") else None


def recover_interrupted(parent: str, flag: str = "--out") -> None:
    """Finish what killed ``atomic_folder`` swaps left in ``parent``, and say each step on stderr.

    - an old folder moved aside (``.tecvp-old-*/folder``) whose place is empty is put back where it was;
    - one whose place holds the new outputs (the kill came after the swap) is removed if it is still wholly
      ours, else left where it is and named;
    - a folder of new outputs that was never published (``.tecvp-tmp-*``) is removed.
    A folder a live process still holds (its lock) is left alone.

    Args:
      parent: the folder holding the output folder.
      flag: the option that named the output, for messages.
    """
    if not os.path.isdir(parent):
        return
    with _folder_lock(parent):  # atomic_folder creates and locks its folders under this lock: none is seen unlocked
        for entry in sorted(os.listdir(parent)):
            _recover_one(parent, entry, flag)


def _recover_one(parent: str, entry: str, flag: str) -> None:
    """``recover_interrupted`` for the entry ``entry`` of ``parent``."""
    path = os.path.join(parent, entry)
    if not entry.startswith((TMP_PREFIX, OLD_PREFIX)) or not _real_folder(path) or not _abandoned(path):
        return
    if entry.startswith(TMP_PREFIX):
        shutil.rmtree(path)
        _say(f"{flag}: removed {path}, the unfinished outputs of an interrupted run")
        return
    target, inner = _old_target(path), os.path.join(path, "folder")
    if target is None:
        if not os.listdir(path):  # killed before it recorded its target: nothing was moved into it
            os.rmdir(path)
        return  # else not one of ours: never touched
    destination = os.path.join(parent, target)
    if _real_folder(inner) and not os.path.lexists(destination):
        os.replace(inner, destination)
        _say(f"{flag}: put {destination} back: an interrupted run had moved it aside to {path}")
    elif _real_folder(inner):
        if foreign_files(inner) != []:
            _say(f"{flag}: {inner} holds the earlier outputs of {destination} that an interrupted run replaced, "
                 "with files tecvp did not write; it is left there for you")
            return
        shutil.rmtree(inner)
        _say(f"{flag}: removed {inner}, the earlier outputs of {destination} that an interrupted run had "
             "already replaced")
    if os.path.lexists(inner):
        return
    os.remove(os.path.join(path, _OLD_TARGET))
    if not os.listdir(path):
        os.rmdir(path)


@contextlib.contextmanager
def atomic_folder(path, flag: str = "--out"):
    """Publish a whole output folder at ``path``, or nothing.

    Args:
      path: the output folder (an existing one must be empty or ours, ``check_folder``).
      flag: the option that named it, for messages.

    Yields:
      A new empty folder beside ``path`` (``.tecvp-tmp-*``, the usual permissions, locked by this process) to
      write the outputs into. On a normal exit every file in it is recorded (``MARKER``) and it is swapped into
      place of ``path``; the old folder is removed only after the swap. When the block raises (Ctrl-C and
      SIGTERM included) the new folder is deleted and ``path`` is left as it was. A kill at any point leaves
      folders that the next command on ``path`` finishes (``recover_interrupted``).

    Raises:
      OutputError: ``path`` became a link or a file, or gained files tecvp did not write, during the run
        (nothing is replaced).
    """
    parent = os.path.dirname(os.path.abspath(path)) or "."
    os.makedirs(parent, exist_ok=True)
    recover_interrupted(parent, flag)
    with _folder_lock(parent):  # made and locked at once: another command's recovery never sees it unlocked
        tmp = tempfile.mkdtemp(prefix=TMP_PREFIX, dir=parent)
        locks = [_lock_dir(tmp)]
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
                with _folder_lock(parent):
                    old = tempfile.mkdtemp(prefix=OLD_PREFIX, dir=parent)
                    locks.append(_lock_dir(old))
                with open(os.path.join(old, _OLD_TARGET), "w", encoding="utf-8") as handle:
                    handle.write(os.path.basename(os.path.abspath(path)))
                os.replace(path, os.path.join(old, "folder"))
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not os.path.lexists(path) and os.path.isdir(os.path.join(old, "folder")):
            os.replace(os.path.join(old, "folder"), path)  # put the old folder back
        if old is not None and not os.path.lexists(os.path.join(old, "folder")):
            shutil.rmtree(old, ignore_errors=True)
            old = None
        for fd in locks:
            os.close(fd)
        raise
    if old is not None:
        shutil.rmtree(old)
    for fd in locks:
        os.close(fd)
