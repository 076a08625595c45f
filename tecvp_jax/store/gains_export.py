"""Gains handed to the robot's software: a ROS 2 parameter file, or the plain gains file as JSON or YAML.

A ROS 2 parameter file (``--format ros2``; ``rcl_yaml_param_parser``'s layout, read by ``--params-file``)::

    # header comments: the source file and its sha256, the robot, the units, the tune's verdict
    tecvp_controller:                       # --node
      ros__parameters:
        schema: "tecvp-gains-ros2/1"
        controller: "tecvp"
        robot_name: "paper_hexapod"
        robot_sha256: "..."
        stance:
          K_per_s: [25.0, 25.0, 25.0, 25.0]
          Kd_n_s_per_m: [2000.0, 2000.0]
          ...
        provenance:                         # what the source file records of its run
          config_sha256: "..."
          ...

Every gain is a double with its SI unit in its name (``control.gains.GAIN_UNITS``); a vector whose elements
have different units (VMC's [x, z, roll, pitch]) is one parameter per unit, in element order. Floats are
written so that both ROS 2's parser and YAML 1.1 read them as doubles (always a point, an exponent with its
sign), and ``repr``'s digits, so a file reads back into the same gains bit for bit (``gains_io.load_gains``
takes all three forms).

Text from the input is data, never markup: every string value is double-quoted with every character that is
not printable escaped (``quoted``), so it is one line that YAML 1.1 and 1.2 readers and ROS 2's (libyaml) read
back as exactly that string; a key is plain only where it is a name no reader takes for anything else, else
quoted too, and a key from the input is a package name (``VERSION_KEY``) or a field name (``FIELD_KEY``) or
refused; a header comment escapes line breaks (``comment_text``). The node key follows ROS 2's name rules
(``check_node``). What a ROS 2 parameter cannot hold (a NUL in a string, an integer beyond 64 bits, a mixed
list) is refused in one line naming the field, not written as something else (``_check_values``).
"""

from __future__ import annotations

import hashlib
import math
import numbers
import re
import sys

from tecvp_jax._errors import TecvpError

GAINS_SCHEMA = "tecvp-gains/1"  # a gains file (store/gains_io.py), declared here: the CLI reads it without jax
ROS2_SCHEMA = "tecvp-gains-ros2/1"
FORMATS = ("ros2", "json", "yaml")
DEFAULT_NODE = "tecvp_controller"
PARAMETERS = "ros__parameters"
# ROS 2's name rules (rmw validate_node_name / validate_namespace, which rcl_yaml_param_parser applies to each
# node key of a parameter file): a node name is 1 to NODE_NAME_MAX letters, digits and '_', not starting with a
# digit; a namespace is absolute ('/' leads; rcl adds it to a relative one), parts of the same alphabet joined
# by single '/', no trailing '/', at most NAMESPACE_MAX characters (RMW_TOPIC_MAX_NAME_LENGTH 255 - 8, less 2);
# '/**' is every namespace (and, alone, every node).
NODE_NAME_MAX = 255
NAMESPACE_MAX = 255 - 8 - 2
ALL_NODES = "/**"
NAME_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
NODE_FORM = (f"a ROS 2 node name (1 to {NODE_NAME_MAX} letters, digits and '_', not starting with a digit), "
             f"optionally in a namespace (/ns/name: parts of the same form, the namespace at most {NAMESPACE_MAX} "
             f"characters), {ALL_NODES} (every node) or {ALL_NODES}/name")
# A mapping key the writers take from data (a package name in ``versions``, a provenance field of a file of
# this command) must match one of these; any key that is not a plain YAML word is written double-quoted.
KEY_MAX = 100
VERSION_KEY = re.compile(rf"[A-Za-z0-9][A-Za-z0-9._+-]{{0,{KEY_MAX - 1}}}")
VERSION_KEY_FORM = f"1 to {KEY_MAX} letters, digits, '.', '_', '+' and '-', starting with a letter or digit"
FIELD_KEY = re.compile(rf"[A-Za-z_][A-Za-z0-9_-]{{0,{KEY_MAX - 1}}}")
FIELD_KEY_FORM = f"1 to {KEY_MAX} letters, digits, '_' and '-', starting with a letter or '_'"
_PLAIN_KEY = re.compile(r"[A-Za-z_/][A-Za-z0-9_/*-]*")
_YAML_WORDS = frozenset({"y", "n", "yes", "no", "on", "off", "true", "false", "null"})  # YAML 1.1: not strings
# What ``provenance_of`` writes: each field and its type (``versions``: package name -> version text).
PROVENANCE_FIELDS = {"source_file": str, "source_sha256": str, "run_kind": str, "config_sha256": str,
                     "created": str, "seed": int, "command": str, "constraints_met_on_test_draws": bool,
                     "verdict": str, "versions": dict}
INT64 = (-(2 ** 63), 2 ** 63 - 1)  # a ROS 2 integer parameter (rcl reads a larger one as a double)


class ExportError(TecvpError, ValueError):
    """A gain set that cannot be exported, or a ROS 2 parameter file that cannot be read back (one line)."""

    pass


def _gains_lib():
    """``control.gains`` (JAX), imported when a file is written or read, not when the command line is built."""
    from tecvp_jax.control import gains  # lazy: keeps `import tecvp_jax.cli` light (cli imports this module at its top)

    return gains


def _text(value) -> str:
    from tecvp_jax._fields import value_text  # lazy: keeps `import tecvp_jax.cli` light (cli imports this at its top)

    return value_text(value)


def parameter_names(controller: str) -> list[tuple[str, str, str, int, int]]:
    """Each gain parameter of ``controller``: (section, gain, parameter name, first element, end element).

    Args:
      controller: "tecvp" or "vmc".

    Returns:
      In the pytree's leaf order; one entry per run of elements that share a unit (``GAIN_UNITS``).
    """
    gains_lib, out = _gains_lib(), []
    for field in gains_lib.gain_fields(controller):
        units = gains_lib.GAIN_UNITS[controller][field.name]
        units = (units,) * field.length if isinstance(units, str) else tuple(units)
        start = 0
        for end in range(1, field.length + 1):
            if end == field.length or units[end] != units[start]:
                out.append((field.section, field.name, f"{field.name}_{units[start]}", start, end))
                start = end
    return out


def gain_parameters(sections: dict, controller: str) -> dict:
    """The ROS 2 parameters of a gain set.

    Args:
      sections: ``{section: {gain: [values]}}`` (``gains_io.gains_to_dict``).
      controller: "tecvp" or "vmc".

    Returns:
      ``{section: {parameter name: [floats]}}``, one parameter per run of elements that share a unit
      (``parameter_names``).
    """
    out: dict = {}
    for section, gain, name, a, b in parameter_names(controller):
        out.setdefault(section, {})[name] = [float(v) for v in sections[section][gain][a:b]]
    return out


def sections_of_parameters(params: dict, controller: str, where: str) -> dict:
    """The gains document's sections of ROS 2 gain parameters (the inverse of ``gain_parameters``).

    Args:
      params: a node's ``ros__parameters`` mapping.
      controller: "tecvp" or "vmc".
      where: the file, for the message.

    Returns:
      ``{section: {gain: [values]}}``; each parameter is checked for presence and length only (``gains_io``
      checks the values).

    Raises:
      ExportError: a parameter is missing or not a list of the right length (named).
    """
    out: dict = {}
    for section, gain, name, a, b in parameter_names(controller):
        block = params.get(section)
        value = block.get(name) if isinstance(block, dict) else None
        if not isinstance(value, list) or len(value) != b - a:
            raise ExportError(f"{where}: {PARAMETERS}.{section}.{name} must be a list of {b - a} numbers, got "
                              f"{_text(value)}")
        out.setdefault(section, {}).setdefault(gain, []).extend(value)
    return out


def ros2_nodes(doc) -> list:
    """The top-level keys of a parsed document whose mapping holds ``ros__parameters`` (its nodes, where it
    is a ROS 2 parameter file)."""
    if not isinstance(doc, dict):
        return []
    return [key for key, value in doc.items() if isinstance(value, dict) and PARAMETERS in value]


def is_ros2(doc) -> bool:
    """Whether a parsed document is a ROS 2 parameter file: one node whose mapping holds ``ros__parameters``."""
    return isinstance(doc, dict) and len(doc) == 1 and len(ros2_nodes(doc)) == 1


def check_one_node(doc, where: str) -> None:
    """Refuse a ROS 2 parameter file of more than one node (tecvp reads the gains of one).

    Raises:
      ExportError: ``doc`` has top-level keys besides a node's, naming them.
    """
    nodes = ros2_nodes(doc)
    if nodes and len(doc) > 1:
        raise ExportError(f"{where}: a ROS 2 parameter file of {len(doc)} top-level keys "
                          f"({', '.join(_text(k) for k in list(doc)[:4])}{', ...' if len(doc) > 4 else ''}); "
                          "tecvp reads the gains of one node: keep that node's block alone")


def gains_document_of_ros2(doc: dict, where: str, schema: str) -> dict:
    """The gains document of a parsed ROS 2 parameter file this module wrote.

    Args:
      doc: the parsed file (``is_ros2(doc)``).
      where: the file, for the message.
      schema: the gains document's schema (``gains_io.SCHEMA``).

    Returns:
      ``{schema, controller, <sections>, [robot: {name, sha256}], [provenance]}``.

    Raises:
      ExportError: the parameters' ``schema`` is not ``ROS2_SCHEMA``, the controller is unknown, or a gain
        parameter is missing or of the wrong length.
    """
    params = next(iter(doc.values()))[PARAMETERS]
    if not isinstance(params, dict) or params.get("schema") != ROS2_SCHEMA:
        found = params.get("schema") if isinstance(params, dict) else params
        raise ExportError(f"{where}: {PARAMETERS}.schema must be {ROS2_SCHEMA!r}, got {_text(found)}")
    controller, units = params.get("controller"), _gains_lib().GAIN_UNITS
    if controller not in units:
        raise ExportError(f"{where}: {PARAMETERS}.controller must be one of {sorted(units)}, got "
                          f"{_text(controller)}")
    out = {"schema": schema, "controller": controller, **sections_of_parameters(params, controller, where)}
    if "robot_name" in params or "robot_sha256" in params:
        out["robot"] = {"name": params.get("robot_name"), "sha256": params.get("robot_sha256")}
    if isinstance(params.get("provenance"), dict):
        out["provenance"] = params["provenance"]
    return out


def source_text(path: str) -> str:
    """A file's name as the files this module writes record it: the name itself where it is Unicode text, else
    its bytes with each one that is not UTF-8 as ``\\xNN`` (Python holds such bytes as lone surrogates)."""
    try:
        return path.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:
        return path.encode("utf-8", "backslashreplace").decode("utf-8")


def provenance_of(doc: dict, source: str, data: bytes) -> dict:
    """What a gains document records of the run that wrote it, as flat JSON scalars (and one ``versions``
    mapping), with the source file and its sha256.

    Args:
      doc: the gains document (a ``best_gains.json`` or any ``tecvp-gains/1`` file).
      source: the file's name as the user gave it (``source_text``).
      data: the file's bytes (hashed).

    Returns:
      ``{source_file, source_sha256}`` and, where the document has them with the right type, ``run_kind``,
      ``config_sha256``, ``created``, ``seed``, ``command`` (one string), ``constraints_met_on_test_draws``,
      ``verdict`` and ``versions`` (strings; left out when empty): the fields of ``PROVENANCE_FIELDS``. The
      writers check each again (``checked_provenance``).
    """
    out = {"source_file": source_text(source), "source_sha256": hashlib.sha256(data).hexdigest()}
    src = doc.get("source")
    if isinstance(src, dict) and isinstance(src.get("kind"), str):
        out["run_kind"] = src["kind"]
    for key in ("config_sha256", "created"):
        if isinstance(doc.get(key), str):
            out[key] = doc[key]
    if isinstance(doc.get("seed"), int) and not isinstance(doc.get("seed"), bool):
        out["seed"] = doc["seed"]
    command = doc.get("command")
    if isinstance(command, list) and all(isinstance(c, str) for c in command):
        command = " ".join(command)
    if isinstance(command, str):
        out["command"] = command
    test = doc.get("test")
    if isinstance(test, dict):
        if isinstance(test.get("constraints_met"), bool):
            out["constraints_met_on_test_draws"] = test["constraints_met"]
        if isinstance(test.get("verdict"), str):
            out["verdict"] = test["verdict"]
    versions = doc.get("versions")
    if isinstance(versions, dict):
        versions = {str(k): str(v) for k, v in sorted(versions.items(), key=lambda kv: str(kv[0]))
                    if isinstance(v, (str, int, float))}
        if versions:
            out["versions"] = versions
    return out


def _is_scalar(value) -> bool:
    return isinstance(value, (str, bool, int)) or (isinstance(value, float) and math.isfinite(value))


def checked_provenance(provenance: dict, where: str) -> dict:
    """The provenance a writer puts in its file: ``provenance_of``'s, or that of a file this command wrote,
    carried on.

    Args:
      provenance: the mapping.
      where: the source file, for the message.

    Returns:
      The fields of ``PROVENANCE_FIELDS`` of their type (``source_file`` through ``source_text``; an empty
      ``versions`` left out), and any other field whose name matches ``FIELD_KEY`` and whose value is a
      string, a boolean, an integer or a finite number, in their order.

    Raises:
      ExportError: a field of another type, a ``versions`` key that is not a package name (``VERSION_KEY``)
        or a version that is not a string, another name or value (one line naming the field).
    """
    out = {}
    for key, value in provenance.items():
        kind = PROVENANCE_FIELDS.get(key)
        if kind is None:
            if not isinstance(key, str) or not FIELD_KEY.fullmatch(key):
                raise ExportError(f"{where}: provenance: the field name {_text(key)} is not {FIELD_KEY_FORM}")
            if not _is_scalar(value):
                raise ExportError(f"{where}: provenance.{key} must be a string, a boolean, an integer or a "
                                  f"finite number, got {_text(value)}")
            out[key] = value
        elif kind is dict:
            if not isinstance(value, dict):
                raise ExportError(f"{where}: provenance.{key} must be a mapping of package names to versions, "
                                  f"got {_text(value)}")
            for name, version in value.items():
                if not isinstance(name, str) or not VERSION_KEY.fullmatch(name):
                    raise ExportError(f"{where}: provenance.{key}: {_text(name)} is not a package name "
                                      f"({VERSION_KEY_FORM})")
                if not isinstance(version, str):
                    raise ExportError(f"{where}: provenance.{key}.{name} must be a string, got {_text(version)}")
            if value:
                out[key] = dict(value)
        elif not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            names = {str: "a string", int: "an integer", bool: "true or false"}
            raise ExportError(f"{where}: provenance.{key} must be {names[kind]}, got {_text(value)}")
        else:
            out[key] = source_text(value) if key == "source_file" else value
    return out


def _check_values(value, path: str, ros2: bool, where: str) -> None:
    """Refuse what a writer cannot put in its file as data: a string that is not Unicode text (a lone
    surrogate), a number that is not finite; for ROS 2 also a string holding NUL (rcl's strings end at the
    first), an integer outside int64 or a double below ``sys.float_info.min`` (rcl reads either as another
    type), an empty or mixed list.

    Raises:
      ExportError: one line naming the field (``path``).
    """
    if isinstance(value, dict):
        for key, item in value.items():
            name = comment_text(key) if isinstance(key, str) else _text(key)
            if not isinstance(key, str):
                raise ExportError(f"{where}: {path}: the key {name} is not a string")
            _check_values(key, f"{path} (the key {name})" if path else f"the key {name}", ros2, where)
            _check_values(item, f"{path}.{name}" if path else name, ros2, where)
    elif isinstance(value, (list, tuple)):
        if ros2 and (not value or len({type(v) for v in value}) != 1):
            raise ExportError(f"{where}: {path}: a ROS 2 parameter list holds one or more values of one type, "
                              f"got {_text(list(value))}")
        for i, item in enumerate(value):
            _check_values(item, f"{path}[{i}]", ros2, where)
    elif isinstance(value, str):
        bad = re.search(r"[\ud800-\udfff]", value)
        if bad is not None:
            raise ExportError(f"{where}: {path} is not Unicode text (a lone surrogate "
                              f"{_escaped(bad.group(), False)} at character {bad.start()})")
        if ros2 and "\0" in value:
            raise ExportError(f"{where}: {path} holds a NUL character at character {value.index(chr(0))}: a ROS 2 "
                              "string parameter ends at the first one; --format json or yaml keeps it")
    elif isinstance(value, bool):
        pass
    elif isinstance(value, numbers.Integral):
        if ros2 and not INT64[0] <= value <= INT64[1]:
            raise ExportError(f"{where}: {path} must fit a ROS 2 integer (64 bits), got {_text(value)}")
    elif isinstance(value, numbers.Real):
        if not math.isfinite(value):
            raise ExportError(f"{where}: {path} must be finite, got {value!r}")
        if ros2 and value != 0 and abs(value) < sys.float_info.min:
            raise ExportError(f"{where}: {path} is {value!r}: ROS 2's parameter reader takes a number below "
                              f"{sys.float_info.min!r} for a string; --format json or yaml keeps it")
    else:
        raise ExportError(f"{where}: {path} must be a string, a number or a boolean, got {_text(value)}")


def float_text(x: float) -> str:
    """``x`` as a YAML double that ROS 2 and YAML 1.1 both read back exactly: ``repr`` with a point in the
    mantissa (``1e-05`` -> ``1.0e-05``).

    Raises:
      ExportError: ``x`` is not finite.
    """
    x = float(x)
    if not math.isfinite(x):
        raise ExportError(f"a gain must be finite, got {x!r}")
    text = repr(x)
    mantissa, _, exponent = text.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return mantissa + ("e" + exponent if exponent else "")


_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t", "\\": "\\\\", '"': '\\"'}


def _escape_char(match) -> str:
    c = match.group()
    if c in _ESCAPES:
        return _ESCAPES[c]
    if c.isprintable():
        return c
    return f"\\u{ord(c):04x}" if ord(c) < 0x10000 else f"\\U{ord(c):08x}"


def _escaped(text: str, quote: bool) -> str:
    """``text`` with ``\\``, every character that is not printable (``str.isprintable``: control and format
    characters, line and paragraph separators, spaces other than ' ', surrogates, unassigned) and, where
    ``quote``, ``"`` written as escapes: ``\\n``, ``\\r``, ``\\t``, ``\\\\``, ``\\"``, ``\\uXXXX``, ``\\UXXXXXXXX``
    (those of YAML's double-quoted strings, and JSON's but the last). The result is one line."""
    return re.sub(r'[^ !#-\[\]-~]' if quote else r'[^ -\[\]-~]', _escape_char, text)


def quoted(text: str) -> str:
    """``text`` as a YAML double-quoted scalar, read back as exactly ``text`` by YAML 1.1 and 1.2 readers and by
    ROS 2's (libyaml): every character that is not printable escaped (``_escaped``), so the scalar is one
    line of printable text that no reader takes for a number, a boolean, a tag, an anchor, an alias or
    structure."""
    return '"' + _escaped(text, True) + '"'


def comment_text(text: str) -> str:
    """``text`` as it may stand in a ``#`` comment: one line (``_escaped``: a line break is ``\\n``)."""
    return _escaped(text, False)


def _key(key: str) -> str:
    """A mapping key: plain where it is a name that every YAML reader takes for that string (letters, digits,
    '_', '-', '/', '*', not starting with a digit, '-' or '*', not a YAML 1.1 word such as ``on``), else
    ``quoted``."""
    if _PLAIN_KEY.fullmatch(key) and key.lower() not in _YAML_WORDS:
        return key
    return quoted(key)


def _scalar(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return float_text(value)
    if isinstance(value, str):
        return quoted(value)  # never read as a number, a boolean or markup
    raise ExportError(f"a value must be a string, a number or a boolean, got {_text(value)}")


def yaml_lines(mapping: dict, indent: int = 0) -> list[str]:
    """Block-style YAML of a mapping of strings, numbers, booleans, lists of those and nested mappings.

    Args:
      mapping: the mapping (string keys).
      indent: spaces before the top-level keys.

    Returns:
      The lines, without line endings: each key plain or double-quoted (``_key``), nested mappings indented
      by 2 more (an empty one as ``{}``), lists in flow style, floats by ``float_text``, strings by ``quoted``:
      no text from ``mapping`` becomes structure.

    Raises:
      ExportError: a float is not finite, or a value of another type.
    """
    pad, out = " " * indent, []
    for key, value in mapping.items():
        if isinstance(value, dict) and value:
            out.append(f"{pad}{_key(key)}:")
            out.extend(yaml_lines(value, indent + 2))
        elif isinstance(value, dict):
            out.append(f"{pad}{_key(key)}: {{}}")
        elif isinstance(value, (list, tuple)):
            out.append(f"{pad}{_key(key)}: [{', '.join(_scalar(v) for v in value)}]")
        else:
            out.append(f"{pad}{_key(key)}: {_scalar(value)}")
    return out


def _where(provenance: dict) -> str:
    """The source file as a message names it (one line)."""
    source = provenance.get("source_file")
    return comment_text(source_text(source)) if isinstance(source, str) else "export"


def _robot_parameters(robot: dict | None) -> dict:
    return {} if robot is None else {"robot_name": robot["name"], "robot_sha256": robot["sha256"]}


def ros2_text(sections: dict, controller: str, robot: dict | None, provenance: dict, node: str) -> str:
    """The ROS 2 parameter file of a gain set.

    Args:
      sections: ``{section: {gain: [values]}}`` (``gains_io.gains_to_dict``).
      controller: "tecvp" or "vmc".
      robot: the gains' robot record ``{name, sha256}`` (None: none recorded).
      provenance: ``provenance_of``'s mapping (``checked_provenance``).
      node: the node the parameters are for (``check_node``).

    Returns:
      The file's text: header comments (each one line: ``comment_text``), then ``node: ros__parameters:
      ...``, one node; every string double-quoted (``quoted``).

    Raises:
      ExportError: ``node`` is not a ROS 2 node name, or a field cannot be a ROS 2 parameter
        (``checked_provenance``, ``_check_values``): one line naming it.
    """
    check_node(node)
    where = _where(provenance)
    provenance = checked_provenance(provenance, where)
    gains_lib = _gains_lib()
    params = {"schema": ROS2_SCHEMA, "controller": controller, **_robot_parameters(robot),
              **gain_parameters(sections, controller), "provenance": provenance}
    _check_values(params, PARAMETERS, True, where)
    units = sorted({u for v in gains_lib.GAIN_UNITS[controller].values() for u in ((v,) if isinstance(v, str) else v)})
    header = [f"# ROS 2 parameters of node {node}: the {controller} gains, written by `tecvp export` from "
              f"{comment_text(provenance['source_file'])} (sha256 {comment_text(provenance['source_sha256'])}).",
              "# Units in the names: " + ", ".join(f"{u} = {gains_lib.UNIT_TEXT[u]}" for u in units) + "."]
    if robot is not None:
        header.append(f"# Tuned for robot {comment_text(robot['name'])} (sha256 {comment_text(robot['sha256'])}).")
    if "verdict" in provenance:
        header.append(f"# {comment_text(provenance['verdict'])}")
    return "\n".join(header + yaml_lines({node: {PARAMETERS: params}})) + "\n"


def plain_document(sections: dict, controller: str, robot: dict | None, provenance: dict, schema: str) -> dict:
    """The plain gains document (``schema``: ``gains_io.SCHEMA``): the gains, the robot record, the
    provenance (``checked_provenance``); none of the run's per-rollout metrics.

    Raises:
      ExportError: a field that a JSON or YAML file cannot hold as data (``_check_values``), one line.
    """
    where = _where(provenance)
    doc = {"schema": schema, "controller": controller, **sections}
    if robot is not None:
        doc["robot"] = dict(robot)
    doc["provenance"] = checked_provenance(provenance, where)
    _check_values(doc, "", False, where)
    return doc


def node_problem(node) -> str | None:
    """Why ``node`` is not a node key of a ROS 2 parameter file (rcl_yaml_param_parser's rules: see
    ``NODE_NAME_MAX``), or None.

    Returns:
      None for ``/**``, ``/**/name`` and ``[/]ns/.../name`` where ``name`` is a ROS 2 node name (not starting
      with ``ros__parameters``, which rcl takes for the parameters) and the namespace a ROS 2 namespace.
    """
    if not isinstance(node, str) or not node:
        return "it is empty"
    if node == ALL_NODES:
        return None
    namespace, slash, name = node.rpartition("/")
    if not NAME_TOKEN.fullmatch(name):
        return f"the node name {_text(name)} is not letters, digits and '_' starting with a letter or '_'"
    if len(name) > NODE_NAME_MAX:
        return f"the node name is {len(name)} characters long"
    if name.startswith(PARAMETERS):
        return f"a node name starting with {PARAMETERS} is read as the parameters"
    if slash:
        absolute = namespace if namespace.startswith("/") else "/" + namespace
        if absolute not in ("/", ALL_NODES):
            if not all(NAME_TOKEN.fullmatch(part) for part in absolute[1:].split("/")):
                return f"the namespace {_text(absolute)} is not names joined by single '/'"
            if len(absolute) > NAMESPACE_MAX:
                return f"the namespace is {len(absolute)} characters long"
    return None


def check_node(node: str) -> str:
    """``node`` if it is a node key ``--node`` may take (``node_problem``).

    Raises:
      ExportError: it is not (one line saying why and what is allowed).
    """
    problem = node_problem(node)
    if problem is not None:
        raise ExportError(f"--node: must be {NODE_FORM} ({problem}), got {_text(node)}")
    return node
