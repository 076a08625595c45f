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

Every gain must be a finite positive number. A file of another schema, or with a missing or malformed key,
is refused with a one-line ``GainsFileError`` naming the key.
"""

from __future__ import annotations

import json
import math

import jax
import numpy as np

from tecvp_jax.control import gains as gains_lib

SCHEMA = "tecvp-gains/1"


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


class GainsFileError(ValueError):
    pass


def _vector(doc, section, key, length, path):
    field = f"{path}: {section}.{key}"
    value = doc[section].get(key) if isinstance(doc.get(section), dict) else None
    if value is None:
        raise GainsFileError(f"{field} is missing (expected a list of {length} positive numbers)")
    if not isinstance(value, list) or len(value) != length:
        raise GainsFileError(f"{field} must be a list of {length} positive numbers, got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise GainsFileError(f"{field} must hold finite positive numbers, got {v!r}")
    return value


def gains_to_dict(gains) -> dict:
    """The gain sections of a file for ``gains`` (TecvpGains or VmcGains), in the pytree's order."""
    controller = gains_lib.controller_of(gains)
    out = {"controller": controller}
    for field, leaf in zip(gains_lib.gain_fields(controller), jax.tree.leaves(gains)):
        out.setdefault(field.section, {})[field.name] = [float(x) for x in np.asarray(leaf).reshape(-1)]
    return out


def read_document(path: str):
    """The parsed JSON of a gains file (any schema), or a one-line ``GainsFileError``."""
    try:
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    except OSError as error:
        raise GainsFileError(f"{path}: cannot read gains file ({error.strerror})") from None
    except json.JSONDecodeError as error:
        raise GainsFileError(f"{path}: not valid JSON (line {error.lineno}: {error.msg})") from None


def load_gains(path: str, controller: str):
    doc = read_document(path)
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        found = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        raise GainsFileError(f"{path}: schema must be {SCHEMA!r}, got {found!r}")
    if doc.get("controller", controller) != controller:
        raise GainsFileError(f"{path}: controller is {doc.get('controller')!r} but {controller!r} was asked for")
    for section in SECTIONS[controller]:
        if not isinstance(doc.get(section), dict):
            raise GainsFileError(f"{path}: {section} is missing (expected keys {sorted(SHAPES[section])})")
    return gains_lib.gains_from_leaves(controller, [gains_lib.gain_vector(_vector(doc, f.section, f.name, f.length, path))
                                                    for f in gains_lib.gain_fields(controller)])


def save_gains(path: str, gains, **extra) -> None:
    doc = {"schema": SCHEMA, **gains_to_dict(gains), **extra}
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(doc, handle, indent=2, sort_keys=False)
        handle.write("\n")
