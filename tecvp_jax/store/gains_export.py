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
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import re

from tecvp_jax._errors import TecvpError

ROS2_SCHEMA = "tecvp-gains-ros2/1"
FORMATS = ("ros2", "json", "yaml")
DEFAULT_NODE = "tecvp_controller"
NODE_PATTERN = re.compile(r"/\*\*|/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")
NODE_FORM = "a ROS 2 node name (letters, digits, '_', not starting with a digit), optionally in a namespace (/ns/name), or /**"
PARAMETERS = "ros__parameters"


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


def is_ros2(doc) -> bool:
    """Whether a parsed document is a ROS 2 parameter file: one node whose mapping holds ``ros__parameters``."""
    return (isinstance(doc, dict) and len(doc) == 1
            and isinstance(next(iter(doc.values())), dict) and PARAMETERS in next(iter(doc.values())))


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


def provenance_of(doc: dict, source: str, data: bytes) -> dict:
    """What a gains document records of the run that wrote it, as flat JSON scalars (and one ``versions``
    mapping), with the source file and its sha256.

    Args:
      doc: the gains document (a ``best_gains.json`` or any ``tecvp-gains/1`` file).
      source: the file's name as the user gave it.
      data: the file's bytes (hashed).

    Returns:
      ``{source_file, source_sha256}`` and, where the document has them with the right type, ``run_kind``,
      ``config_sha256``, ``created``, ``seed``, ``command`` (one string), ``constraints_met_on_test_draws``,
      ``verdict`` and ``versions`` (strings).
    """
    out = {"source_file": source, "source_sha256": hashlib.sha256(data).hexdigest()}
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
        out["versions"] = {str(k): str(v) for k, v in sorted(versions.items()) if isinstance(v, (str, int, float))}
    return out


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


def _scalar(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return float_text(value)
    return json.dumps(str(value), ensure_ascii=False)  # a double-quoted YAML string: never read as a number


def yaml_lines(mapping: dict, indent: int = 0) -> list[str]:
    """Block-style YAML of a mapping of strings, numbers, booleans, lists of numbers and nested mappings.

    Args:
      mapping: the mapping; keys are written as they are (they must be plain YAML keys).
      indent: spaces before the top-level keys.

    Returns:
      The lines, without line endings (nested mappings indented by 2 more; floats by ``float_text``, strings
      double-quoted).

    Raises:
      ExportError: a float is not finite.
    """
    pad, out = " " * indent, []
    for key, value in mapping.items():
        if isinstance(value, dict):
            out.append(f"{pad}{key}:")
            out.extend(yaml_lines(value, indent + 2))
        elif isinstance(value, (list, tuple)):
            out.append(f"{pad}{key}: [{', '.join(_scalar(v) for v in value)}]")
        else:
            out.append(f"{pad}{key}: {_scalar(value)}")
    return out


def _robot_parameters(robot: dict | None) -> dict:
    return {} if robot is None else {"robot_name": robot["name"], "robot_sha256": robot["sha256"]}


def ros2_text(sections: dict, controller: str, robot: dict | None, provenance: dict, node: str) -> str:
    """The ROS 2 parameter file of a gain set.

    Args:
      sections: ``{section: {gain: [values]}}`` (``gains_io.gains_to_dict``).
      controller: "tecvp" or "vmc".
      robot: the gains' robot record ``{name, sha256}`` (None: none recorded).
      provenance: ``provenance_of``'s mapping.
      node: the node the parameters are for (``NODE_PATTERN``).

    Returns:
      The file's text: header comments, then ``node: ros__parameters: ...``.
    """
    gains_lib = _gains_lib()
    units = sorted({u for v in gains_lib.GAIN_UNITS[controller].values() for u in ((v,) if isinstance(v, str) else v)})
    header = [f"# ROS 2 parameters of node {node}: the {controller} gains, written by `tecvp export` from "
              f"{provenance['source_file']} (sha256 {provenance['source_sha256']}).",
              "# Units in the names: " + ", ".join(f"{u} = {gains_lib.UNIT_TEXT[u]}" for u in units) + "."]
    if robot is not None:
        header.append(f"# Tuned for robot {robot['name']} (sha256 {robot['sha256']}).")
    if "verdict" in provenance:
        header.append(f"# {provenance['verdict']}")
    params = {"schema": ROS2_SCHEMA, "controller": controller, **_robot_parameters(robot),
              **gain_parameters(sections, controller), "provenance": provenance}
    return "\n".join(header + yaml_lines({node: {PARAMETERS: params}})) + "\n"


def plain_document(sections: dict, controller: str, robot: dict | None, provenance: dict, schema: str) -> dict:
    """The plain gains document (``schema``: ``gains_io.SCHEMA``): the gains, the robot record, the
    provenance; none of the run's per-rollout metrics."""
    doc = {"schema": schema, "controller": controller, **sections}
    if robot is not None:
        doc["robot"] = dict(robot)
    doc["provenance"] = provenance
    return doc


def check_node(node: str) -> str:
    """``node`` if it is a ROS 2 node name ``--node`` may take (``NODE_PATTERN``).

    Raises:
      ExportError: it is not (one line saying what is allowed).
    """
    if not isinstance(node, str) or not NODE_PATTERN.fullmatch(node):
        raise ExportError(f"--node: must be {NODE_FORM}, got {_text(node)}")
    return node
