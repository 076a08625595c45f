"""Gain files: JSON with ``"schema": "tecvp-gains/1"``.

    {"schema": "tecvp-gains/1",
     "controller": "tecvp",                     # or "vmc"
     "stance":  {"K": [4], "Kd": [2], "Kk": [2]},          # tecvp only
     "swing":   {"Kdf": [2], "Kkf": [2]},                  # both controllers
     "wheeled": {"Ks": [2], "Kds": [1], "Kks": [1]},       # tecvp only
     "vmc":     {"Kvmck": [4], "Kvmcd": [4]},              # vmc only
     ...any further keys are kept but not read}

A ``best_gains.json`` written by ``tecvp sweep`` or ``tecvp tune`` adds (tuning/scoring.py gains_document):
``objective`` {value, status, terms, spec}, ``metrics`` (one entry per scenario and slope it was scored
on), ``scenarios``, ``slopes_deg``, ``held_out_slopes_deg``, ``source`` {kind, config, ...}, ``batch_size``,
``config_sha256``, ``seed``, ``versions`` (package versions), ``command`` and ``created`` (UTC timestamp,
the only field that differs between two runs of the same command); a tuning run adds ``held_out``.

Every gain must be a finite positive number the float32 simulation can hold (``FLOAT32_TINY`` to ``FLOAT32_MAX``). The
file is read with a bounded cost: a regular file of at most ``MAX_GAINS_BYTES``, strict JSON (no duplicate keys,
no NaN, nested at most ``MAX_GAINS_DEPTH`` deep; ``_files.parse_json``). A file of another schema, or with a
missing or malformed key, is refused with a one-line ``GainsFileError`` naming the file and the key.

``robot`` {name, sha256}: the robot the gains were tuned for (``model.robot.Robot.record``; written by every
command that writes a gains file). Reading a file for a run of another robot is refused in one line unless
the command says ``--any-robot``; a file without the record counts as tuned for the paper's robot, with a
one-line note on stderr.
"""

from __future__ import annotations

import json
import math
import os
import sys

import jax
import numpy as np

from tecvp_jax._errors import TecvpError
from tecvp_jax._fields import FLOAT32_MAX, FLOAT32_TINY, parse_yaml, value_text
from tecvp_jax._files import parse_json, read_input_bytes
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.model.robot import paper_robot, resolve
from tecvp_jax.store import gains_export

SCHEMA = gains_export.GAINS_SCHEMA
MAX_GAINS_BYTES = 64 << 20  # a gains file; a best_gains.json carries every rollout's metrics of its gain set
MAX_GAINS_DEPTH = 32  # the deepest nesting of a gains file's objects and arrays


def _shapes() -> dict[str, dict[str, int]]:
    shapes: dict[str, dict[str, int]] = {}
    for controller in gains_lib.GAIN_TEMPLATES:
        for field in gains_lib.gain_fields(controller):
            shapes.setdefault(field.section, {})[field.name] = field.length
    return shapes


# section -> {vector: length} and controller -> its sections, both read off the gain pytrees (gains.gain_fields)
SHAPES = _shapes()
SECTIONS = {controller: tuple(dict.fromkeys(f.section for f in gains_lib.gain_fields(controller)))
            for controller in gains_lib.GAIN_TEMPLATES}


class GainsFileError(TecvpError, ValueError):
    """A gains file that is refused: one line naming the file and the key."""

    pass


def _vector(doc, section, key, length, path):
    """The list ``doc[section][key]`` of ``length`` gains, each finite, positive, within float32's normal numbers
    (``FLOAT32_TINY`` to ``FLOAT32_MAX``: a smaller gain would be 0 in the simulation)."""
    field = f"{path}: {section}.{key}"
    value = doc[section].get(key) if isinstance(doc.get(section), dict) else None
    if value is None:
        raise GainsFileError(f"{field} is missing (expected a list of {length} positive numbers)")
    if not isinstance(value, list) or len(value) != length:
        raise GainsFileError(f"{field} must be a list of {length} positive numbers, got {value_text(value)}")
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise GainsFileError(f"{field} must hold finite positive numbers, got {value_text(v)}")
        if v > FLOAT32_MAX:
            raise GainsFileError(f"{field}[{i}] must be at most {FLOAT32_MAX:.6g} (the simulation runs in float32), "
                                 f"got {value_text(v)}")
        if v < FLOAT32_TINY:
            raise GainsFileError(f"{field}[{i}] must be at least {FLOAT32_TINY:.6g} (a smaller gain is 0 in the "
                                 f"float32 simulation), got {value_text(v)}")
    return value


def gains_to_dict(gains) -> dict:
    """The gain sections of a file for ``gains`` (TecvpGains or VmcGains), in the pytree's order.

    Returns:
      ``{"controller": name, section: {gain: [floats]}, ...}`` (no ``schema``).
    """
    controller = gains_lib.controller_of(gains)
    out = {"controller": controller}
    for field, leaf in zip(gains_lib.gain_fields(controller), jax.tree.leaves(gains)):
        out.setdefault(field.section, {})[field.name] = [float(x) for x in np.asarray(leaf).reshape(-1)]
    return out


def _reads_as(value) -> str:
    """What a parsed document that is no mapping is, in words ("plain text", "a list", ...)."""
    if value is None:
        return "nothing (the file is empty or only comments)"
    if isinstance(value, str):
        return "plain text"
    if isinstance(value, list):
        return "a list"
    return "true or false" if isinstance(value, bool) else f"a single {type(value).__name__} value"


def _parsed(data: bytes, path: str) -> dict:
    """A gains file's bytes parsed: strict JSON (``_files.parse_json``) when they start with ``{`` or ``[``, else
    strict YAML (``_fields.parse_yaml``: the YAML and ROS 2 forms ``tecvp export`` writes); either must give a
    mapping (a JSON object), which is refused in one line naming ``path`` and what the file reads as."""
    if data.lstrip()[:1] in (b"{", b"["):
        doc = parse_json(data, path, GainsFileError, MAX_GAINS_DEPTH)
        if not isinstance(doc, dict):
            raise GainsFileError(f"{path}: not a gains file: a JSON array, where a gains file is a JSON object "
                                 f'{{"schema": "{SCHEMA}", ...}}')
        return doc
    doc = parse_yaml(data, path, GainsFileError)
    if not isinstance(doc, dict):
        raise GainsFileError(f"{path}: not valid JSON, nor the YAML of a gains file: it reads as {_reads_as(doc)}, "
                             f'where a gains file is a JSON object {{"schema": "{SCHEMA}", ...}}')
    return doc


def read_document(path: str):
    """The parsed document of the gains file ``path`` (any schema): JSON or YAML (``_parsed``).

    Raises:
      GainsFileError: one line naming ``path``: not a regular file, larger than ``MAX_GAINS_BYTES``, not
        strict JSON or YAML, or not a mapping (a JSON object).
    """
    return _parsed(read_input_bytes(path, "gains file", GainsFileError, MAX_GAINS_BYTES), path)


def read_gains_file(path: str) -> tuple:
    """The ``tecvp-gains/1`` document of the gains file ``path`` and the file's bytes.

    Returns:
      (the document as written, or made from a ROS 2 parameter file of ``tecvp export``
      (``gains_export.gains_document_of_ros2``); the file's bytes). The document's keys are not checked here
      (``checked_gains``).

    Raises:
      GainsFileError: the file is refused (``read_document``'s reasons, a ROS 2 file of more than one node,
        or one that ``gains_export`` cannot read back).
    """
    data = read_input_bytes(path, "gains file", GainsFileError, MAX_GAINS_BYTES)
    doc = _parsed(data, path)
    try:
        gains_export.check_one_node(doc, path)
        if gains_export.is_ros2(doc):
            doc = gains_export.gains_document_of_ros2(doc, path, SCHEMA)
    except gains_export.ExportError as error:
        raise GainsFileError(str(error)) from None
    return doc, data


def gains_document(path: str) -> dict:
    """The ``tecvp-gains/1`` document of the gains file ``path`` (``read_gains_file``)."""
    return read_gains_file(path)[0]


def robot_record(doc: dict, path: str) -> dict:
    """The file's ``robot`` record, checked; the paper robot's (with a note on stderr) when it has none.

    Returns:
      ``{"name", "sha256"}``.

    Raises:
      GainsFileError: ``robot`` is not ``{name, sha256}`` with a 64-character sha256.
    """
    record = doc.get("robot")
    if record is None:
        paper = paper_robot()
        print(f"note: {path} records no robot; taken as tuned for the paper's robot ({paper.name})", file=sys.stderr)
        return paper.record
    if (not isinstance(record, dict) or not isinstance(record.get("name"), str)
            or not isinstance(record.get("sha256"), str) or len(record["sha256"]) != 64):
        raise GainsFileError(f"{path}: robot must be {{name, sha256}} (a name and a 64-digit sha256), got "
                             f"{value_text(record)}")
    return {"name": record["name"], "sha256": record["sha256"]}


def check_robot(doc: dict, path: str, robot=None, any_robot: bool = False) -> dict:
    """The file's robot record (``robot_record``), held against the robot of the run.

    Args:
      doc: the gains document.
      path: the file, for the message.
      robot: the run's ``Robot`` (None: the paper's).
      any_robot: accept gains tuned for another robot.

    Returns:
      ``{"name", "sha256"}`` of the file's robot.

    Raises:
      GainsFileError: the record is malformed, or names another robot and ``any_robot`` is False.
    """
    record, robot = robot_record(doc, path), resolve(robot)
    if record["sha256"] != robot.sha256 and not any_robot:
        raise GainsFileError(f"{path}: tuned for robot {record['name'][:64]} (sha256 {record['sha256'][:12]}), "
                             f"not for {robot.name} (sha256 {robot.sha256[:12]}); pass --any-robot to use them anyway")
    return record


def checked_gains(doc, path: str, controller: str, robot=None, any_robot: bool = False) -> tuple:
    """The gains of a gains document, every key and value checked, for a run of ``robot``.

    Args:
      doc: the document read from ``path`` (``gains_document``).
      path: the file, for the message.
      controller: "tecvp" or "vmc".
      robot: the run's ``Robot`` (None: the paper's).
      any_robot: accept gains tuned for another robot (``check_robot``).

    Returns:
      (the gain pytree of ``controller``, the file's robot record ``{name, sha256}``).

    Raises:
      GainsFileError: another schema or controller, a missing section or gain, a gain that is not a list of
        the right length of finite positive numbers at most ``FLOAT32_MAX``, or another robot's gains.
    """
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        found = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        raise GainsFileError(f"{path}: schema must be {SCHEMA!r}, got {value_text(found)}")
    if doc.get("controller", controller) != controller:
        raise GainsFileError(f"{path}: controller is {value_text(doc.get('controller'))} but {controller!r} was "
                             "asked for")
    for section in SECTIONS[controller]:
        if not isinstance(doc.get(section), dict):
            raise GainsFileError(f"{path}: {section} is missing (expected keys {sorted(SHAPES[section])})")
    gains = gains_lib.gains_from_leaves(controller, [gains_lib.gain_vector(_vector(doc, f.section, f.name, f.length,
                                                                                path))
                                                     for f in gains_lib.gain_fields(controller)])
    return gains, check_robot(doc, path, robot, any_robot)


def load_gains(path: str, controller: str, robot=None, any_robot: bool = False):
    """The gain pytree of ``controller`` in the gains file at ``path``, for a run of ``robot``.

    The file is JSON, or the YAML or ROS 2 parameter file of ``tecvp export`` (``gains_document``).

    Args:
      path: the gains file.
      controller: "tecvp" or "vmc".
      robot: the run's ``Robot`` (None: the paper's).
      any_robot: accept gains tuned for another robot (``check_robot``).

    Raises:
      GainsFileError: the file is refused (``read_gains_file``, ``checked_gains``), one line naming it.
    """
    return checked_gains(gains_document(path), path, controller, robot, any_robot)[0]


def gains_or_named_set(text: str, controller: str, robot=None, any_robot: bool = False, flag: str = "--gains"):
    """What an option that takes "a gains file or a named gain set" means: the gains file at ``text`` if one exists
    (``load_gains``), else the gain set of that name (``tuned``, ``table3``, ...), scaled to ``robot``.

    Returns:
      (the gain pytree of ``controller``, the file's absolute path or the set's name).

    Raises:
      GainsFileError: the file is refused (its one line, after ``flag`` where one is given), or ``text`` is neither
        a file nor a set.
    """
    if os.path.exists(text):
        try:
            return load_gains(text, controller, robot=robot, any_robot=any_robot), os.path.abspath(text)
        except GainsFileError as error:
            raise GainsFileError(f"{flag} {error}" if flag else str(error)) from None
    sets = gains_lib.TECVP_GAIN_SETS if controller == "tecvp" else gains_lib.VMC_GAIN_SETS
    if text in sets:
        return gains_lib.named_gain_set(controller, text, robot)[0], text
    raise GainsFileError(f"{flag + ': ' if flag else ''}{text} is neither a gains file nor a named gain set "
                         f"({', '.join(sorted(sets))})")


def save_gains(path: str, gains, **extra) -> None:
    """Write ``gains`` as a ``tecvp-gains/1`` JSON file at ``path`` (not atomic; replaced if it exists).

    Args:
      path: the file to write.
      gains: a TecvpGains or VmcGains.
      **extra: further JSON-ready top-level keys (``robot=...``, ``provenance=...``), kept after the gains.
    """
    doc = {"schema": SCHEMA, **gains_to_dict(gains), **extra}
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(doc, handle, indent=2, sort_keys=False)
        handle.write("\n")
