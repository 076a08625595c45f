"""``identified.json``, what ``tecvp identify`` fits (its document: ``identify/fit.py``), written and read back.

Written as strict JSON (``write_identified``: non-finite numbers as null); read as a file from others
(``read_identified``: a regular file of bounded size, strict JSON, then ``check_identified``: every field a config
reads from it checked before use, anything else one line).
"""

from __future__ import annotations

import math

from tecvp_jax._fields import FLOAT32_MAX, field_path, value_text
from tecvp_jax._files import parse_json, read_input_bytes
from tecvp_jax.sim import perturbation_keys
from tecvp_jax.store.atomic import atomic_json

SCHEMA = "tecvp-identified/1"


def finite_json(value):
    """``value`` (parsed-JSON types) with every non-finite float replaced by ``None`` (JSON null).

    Args:
      value: a float, dict, list, tuple or any other JSON value.

    Returns:
      A copy (tuples as lists); other values as they are.
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_json(v) for v in value]
    return value


def write_identified(path: str, doc: dict) -> None:
    """Write an identified.json document, atomically.

    Args:
      path: the file.
      doc: the document (``schema``: ``SCHEMA``); its non-finite numbers are written as null, so the file is strict
        JSON that every JSON parser (and ``read_identified``) accepts.
    """
    atomic_json(path, finite_json(doc), allow_nan=False)


def _number(entry: dict, name: str, field: str, where: str, error: type[Exception]) -> float:
    """``entry[field]`` of parameter ``name``: a number float32 can hold, else one ``error`` line."""
    value = entry.get(field)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or abs(value) > FLOAT32_MAX:
        raise error(f"{where}: parameters.{field_path([name, field])}: must be a number of at most "
                    f"{FLOAT32_MAX:.6g} in magnitude, got {value_text(value)}")
    return float(value)


def check_identified(doc, where: str, error: type[Exception]) -> dict:
    """A parsed identified.json checked for what a config reads of it.

    Args:
      doc: the parsed JSON.
      where: the start of every refusal (the file, and where it was named).
      error: the exception class raised.

    Returns:
      ``doc``: ``schema`` is ``SCHEMA``, ``parameters`` a mapping of entries, each identified entry's key (before a
      ``.<leg>``) a key of a config's ``perturbations:`` section (``perturbation_keys.KEYS``, the push's aside) with
      a number ``value`` and ``half_width95`` >= 0 (``low95`` and ``high95`` for ``latency_steps``).

    Raises:
      error: anything else, one line starting with ``where`` and naming the key.
    """
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise error(f"{where}: schema must be {SCHEMA!r} (tecvp identify's identified.json)")
    parameters = doc.get("parameters", {})
    if not isinstance(parameters, dict):
        raise error(f"{where}: parameters: must be a mapping of key: {{value, half_width95, identifiable}}, "
                    f"got {value_text(parameters)}")
    keys = [name for name, k in perturbation_keys.KEYS.items() if k.group != "push"]
    for name, entry in parameters.items():
        if not isinstance(entry, dict):
            raise error(f"{where}: parameters.{field_path([name])}: must be a mapping "
                        f"{{value, half_width95, identifiable}}, got {value_text(entry)}")
        identifiable = entry.get("identifiable", False)
        if not isinstance(identifiable, bool):
            raise error(f"{where}: parameters.{field_path([name, 'identifiable'])}: must be true or false, "
                        f"got {value_text(identifiable)}")
        if not identifiable:
            continue
        key = name.split(".")[0]
        if key not in keys:
            raise error(f"{where}: parameters.{field_path([name])}: unknown key; allowed: the keys of a "
                        "config's perturbations section (tecvp identify --params)")
        for field in ("value", "low95", "high95") if key == "latency_steps" else ("value", "half_width95"):
            _number(entry, name, field, where, error)
        if key != "latency_steps" and entry["half_width95"] < 0:
            raise error(f"{where}: parameters.{field_path([name, 'half_width95'])}: must be >= 0, got "
                        f"{value_text(entry['half_width95'])}")
    return doc


def read_identified(path: str, where: str, error: type[Exception], max_bytes: int) -> dict:
    """Read an identified.json from others with a bounded cost.

    Args:
      path: the file.
      where: what named it, the start of every refusal (``perturbations.from``).
      error: the exception class raised.
      max_bytes: the largest file accepted [bytes].

    Returns:
      The parsed document of a regular file of at most ``max_bytes`` (``_files.read_input_bytes``), strict JSON
      (``_files.parse_json``), checked (``check_identified``).

    Raises:
      error: one line starting with ``where`` and naming ``path`` (and the key).
    """
    try:
        doc = parse_json(read_input_bytes(path, f"{SCHEMA} file", error, max_bytes), path, error)
    except error as refusal:
        raise error(f"{where}: {refusal}") from None
    return check_identified(doc, f"{where}: {path}", error)
