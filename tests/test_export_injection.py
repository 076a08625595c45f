"""Exported files carry data, never markup (`tecvp export`): whatever text a gains file or its name holds, each
of the three formats reads back, with a strict YAML or JSON loader and with ROS 2's own parameter-file rules, as
exactly one node (ros2) or the expected document, every string as it was and every gain bit for bit; what a
ROS 2 parameter file cannot hold is refused in one line. The payloads of the defect report stand as explicit
regression tests; a hypothesis test draws names, verdicts, provenance strings, file names and gains.

ROS 2's parameter-file reader (rcl_yaml_param_parser) is C and not installable here: ``rcl_parameters`` below
replays its rules on libyaml's events (PyYAML's C parser where it has one, the same libyaml that rcl links)."""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import os
import re
import sys
import tempfile

import jax
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tecvp_jax import cli
from tecvp_jax._fields import FLOAT32_MAX, FLOAT32_TINY, parse_yaml
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.store import gains_export, gains_io

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TUNED = os.path.join(ROOT, "sweeps", "mission_paper", "best_gains.json")  # a tune's file: verdict, versions
FORMATS = ("ros2", "json", "yaml")
NODE = "tecvp_controller"


# ---------------------------------------------------------------- ROS 2's parameter-file rules, replayed

_PARSER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's parser where PyYAML has it
_ASCII_ALNUM = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789")
_TRUE = {"Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"}
_FALSE = {"N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"}
_STRTOL = re.compile(r"[ \t\n]*[+-]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)")  # C strtol, base 0, whole text
_STRTOD = re.compile(r"[ \t\n]*[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf(inity)?|nan)", re.IGNORECASE)
_YAML_INF_NAN = {".nan", ".NaN", ".NAN", ".inf", ".Inf", ".INF", "+.inf", "+.Inf", "+.INF", "-.inf", "-.Inf",
                 "-.INF"}


class Rcl(AssertionError):
    """What rcl_yaml_param_parser refuses (or reads as something other than what was written)."""


def rmw_node_name_ok(name: str) -> bool:
    """rmw_validate_node_name: not empty, only ASCII alphanumerics and '_', not starting with a digit, at most
    RMW_NODE_NAME_MAX_NAME_LENGTH (255)."""
    return (0 < len(name) <= 255 and all(c in _ASCII_ALNUM or c == "_" for c in name)
            and not name[0].isdigit())


def rmw_namespace_ok(namespace: str) -> bool:
    """rmw_validate_namespace: '/', or the topic rules (absolute, no trailing or repeated '/', ASCII
    alphanumerics, '_' and '/', no token starting with a digit) and at most RMW_NAMESPACE_MAX_LENGTH
    (255 - 8 - 2)."""
    if namespace == "/":
        return True
    if not namespace.startswith("/") or namespace.endswith("/") or "//" in namespace:
        return False
    if not all(c in _ASCII_ALNUM or c in "_/" for c in namespace):
        return False
    if any(token[:1].isdigit() for token in namespace.split("/")):
        return False
    return len(namespace) <= 255 - 8 - 2


def rcl_name_ok(name: str) -> bool:
    """rcl_yaml_param_parser's __validate_name of a node key: '/**'; else split at the last '/': the namespace
    (made absolute) '/**' or valid, the node name '*' or valid."""
    if name == "/**":
        return True
    if "/" not in name:
        return name == "*" or rmw_node_name_ok(name)
    namespace, node = name[:name.rindex("/")], name[name.rindex("/") + 1:]
    namespace = namespace if namespace.startswith("/") else "/" + namespace
    return (namespace == "/**" or rmw_namespace_ok(namespace)) and (node == "*" or rmw_node_name_ok(node))


def _rcl_value(event) -> tuple[str, object]:
    """(type, value) of a scalar as rcl's get_value types it: a quoted scalar is a string; a plain one a bool
    word, else an int (strtol base 0, in int64), else a double (strtod; errno ERANGE makes it a string), else
    a string. A C string ends at its first NUL."""
    text = event.value
    if event.style in ("'", '"'):
        return "string", text.split("\0")[0]
    if text == "":
        raise Rcl(f"line {event.start_mark.line + 1}: no value")
    if text in _TRUE or text in _FALSE:
        return "bool", text in _TRUE
    if _STRTOL.fullmatch(text):
        octal = re.fullmatch(r"\s*[+-]?0[0-7]+", text)  # C's leading 0; Python's int(.., 0) refuses it
        value = int(text.strip(), 8 if octal else 0)
        if -(2 ** 63) <= value < 2 ** 63:
            return "integer", value
    if text in _YAML_INF_NAN or _STRTOD.fullmatch(text):
        value = float(text.replace(".", "", 1) if text in _YAML_INF_NAN else text)
        digits = re.sub(r"[eE].*", "", text)
        range_error = (abs(value) == float("inf") and "inf" not in text.lower()) or \
            (0 < abs(value) < sys.float_info.min) or (value == 0 and re.search(r"[1-9]", digits))
        if not range_error:
            return "double", value
    return "string", text.split("\0")[0]


def rcl_parameters(text: str) -> dict:
    """``text`` read by ROS 2's parameter-file rules (rcl_yaml_param_parser's parse_file_events, replayed).

    Returns:
      ``{node key: {parameter name: (type, value)}}``; a nested mapping's keys joined by '.', a list as
      ("double[]", [...]) and so on.

    Raises:
      Rcl: what rcl refuses: an alias, a sequence as a key, a value before ``ros__parameters``, a node key
        that is not a ROS 2 name, an empty or mixed list, a nested list, an empty value; and what it would read
        otherwise than written here: a second document, a node or parameter given twice, a tag or an anchor.
    """
    events = iter(yaml.parse(text, Loader=_PARSER))
    assert isinstance(next(events), yaml.StreamStartEvent)
    out, documents = {}, 0

    def step():
        event = next(events)
        if isinstance(event, yaml.AliasEvent):
            raise Rcl(f"line {event.start_mark.line + 1}: an alias (rcl: will not support aliasing)")
        if getattr(event, "anchor", None) is not None or getattr(event, "tag", None) not in (None, "!"):
            raise Rcl(f"line {event.start_mark.line + 1}: a tag or an anchor ({event.tag}, {event.anchor})")
        return event

    def params(prefix: list, into: dict):
        while not isinstance(event := step(), yaml.MappingEndEvent):
            if not isinstance(event, yaml.ScalarEvent) or event.value == "":
                raise Rcl(f"line {event.start_mark.line + 1}: a parameter key must be a non-empty scalar")
            name = ".".join([*prefix, event.value])
            value = step()
            if isinstance(value, yaml.MappingStartEvent):
                params([*prefix, event.value], into)
                continue
            if name in into:
                raise Rcl(f"parameter {name!r} given twice (rcl keeps the last)")
            if isinstance(value, yaml.ScalarEvent):
                into[name] = _rcl_value(value)
            elif isinstance(value, yaml.SequenceStartEvent):
                items = []
                while not isinstance(item := step(), yaml.SequenceEndEvent):
                    if not isinstance(item, yaml.ScalarEvent):
                        raise Rcl(f"parameter {name!r}: a list of lists or mappings")
                    items.append(_rcl_value(item))
                kinds = {kind for kind, _ in items}
                if len(kinds) != 1:
                    raise Rcl(f"parameter {name!r}: a list must hold values of one type, got {sorted(kinds)}")
                into[name] = (kinds.pop() + "[]", [v for _, v in items])

    def nodes(namespace: list):
        while not isinstance(event := step(), yaml.MappingEndEvent):
            if not isinstance(event, yaml.ScalarEvent) or event.value == "":
                raise Rcl(f"line {event.start_mark.line + 1}: a node key must be a non-empty scalar")
            if not isinstance(step(), yaml.MappingStartEvent):
                raise Rcl(f"line {event.start_mark.line + 1}: a value before ros__parameters")
            if event.value.startswith("ros__parameters"):  # rcl compares the key's first 15 characters
                if not namespace:
                    raise Rcl("no node name before ros__parameters")
                name = "/".join(namespace)
                if not rcl_name_ok(name):
                    raise Rcl(f"node key {name!r} is not a ROS 2 node name")
                if name in out:
                    raise Rcl(f"node {name!r} given twice (rcl merges them)")
                params([], out.setdefault(name, {}))
            else:
                nodes([*namespace, event.value])

    while not isinstance(event := step(), yaml.StreamEndEvent):
        if isinstance(event, yaml.DocumentStartEvent):
            documents += 1
            if documents > 1:
                raise Rcl("a second YAML document (rcl reads it too)")
        elif isinstance(event, yaml.MappingStartEvent):
            nodes([])
        elif not isinstance(event, yaml.DocumentEndEvent):
            raise Rcl(f"the file is not a mapping of nodes ({type(event).__name__})")
    return out


# ---------------------------------------------------------------- strict loaders and the export itself

def strict_json(text: str):
    """JSON with duplicate keys and NaN / Infinity refused."""
    def pairs(items):
        keys = [k for k, _ in items]
        assert len(keys) == len(set(keys)), f"duplicate keys {keys}"
        return dict(items)

    def constant(name):
        raise AssertionError(f"non-standard JSON constant {name}")
    return json.loads(text, object_pairs_hook=pairs, parse_constant=constant)


def strict_load(text: str, fmt: str):
    """``text`` parsed strictly: JSON as ``strict_json``; YAML by the package's loader (SafeLoader's tags
    only, no duplicate key, no alias), and by SafeLoader again, which must agree."""
    if fmt == "json":
        return strict_json(text)
    doc = parse_yaml(text.encode("utf-8"), "export", AssertionError)
    assert yaml.load(text, Loader=_PARSER) == doc  # noqa: S506  (SafeLoader or CSafeLoader)
    return doc


def export(argv) -> tuple[int, str]:
    """(exit status, stderr) of ``tecvp export argv``."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["export", *argv])
    return code, err.getvalue()


def _hex(values) -> list[str]:
    return [float(v).hex() for v in values]


def _gains_doc(**changes) -> dict:
    """The tune's best_gains.json with some keys replaced (``robot_name``, ``verdict``, ``versions``, ...)."""
    doc = json.load(open(TUNED, encoding="utf-8"))
    for key, value in changes.items():
        if key == "robot_name":
            doc["robot"]["name"] = value
        elif key == "robot_sha256":
            doc["robot"]["sha256"] = value
        elif key == "verdict":
            doc["test"]["verdict"] = value
        elif key == "run_kind":
            doc["source"]["kind"] = value
        else:
            doc[key] = value
    return doc


def expected_provenance(doc: dict, path: str) -> dict:
    """What the exported file's provenance must be, read off the source document independently."""
    data = open(path, "rb").read()
    out = {"source_file": path, "source_sha256": hashlib.sha256(data).hexdigest(), "run_kind": doc["source"]["kind"],
           "config_sha256": doc["config_sha256"], "created": doc["created"], "seed": doc["seed"],
           "command": doc["command"], "constraints_met_on_test_draws": doc["test"]["constraints_met"],
           "verdict": doc["test"]["verdict"]}
    if doc["versions"]:
        out["versions"] = dict(sorted(doc["versions"].items()))
    return out


def check_round_trip(doc: dict, path: str, out_dir: str, node: str = NODE) -> None:
    """Export ``path`` (holding ``doc``) in each format and read each back: the strict loader gives the expected
    document (one node for ros2), ROS 2's rules give one node with the same strings and doubles, the package's
    reader the same gains bit for bit; a string ROS 2 cannot hold (NUL) is refused in one line, nothing
    written; a file export wrote exports again with its provenance carried on."""
    provenance = expected_provenance(doc, path)
    has_nul = any("\0" in s for s in (doc["robot"]["name"], doc["robot"]["sha256"], *provenance.values(),
                                      *provenance.get("versions", {}).values()) if isinstance(s, str))
    sections = {f.section: {} for f in gains_lib.gain_fields("tecvp")}
    for f in gains_lib.gain_fields("tecvp"):
        sections[f.section][f.name] = doc[f.section][f.name]
    source_gains = gains_io.load_gains(path, "tecvp", any_robot=True)
    for fmt in FORMATS:
        out = os.path.join(out_dir, f"out.{fmt}")
        code, err = export([path, "--format", fmt, "--node", node, "--out", out])
        if fmt == "ros2" and has_nul:
            assert code == 2 and len(err.strip().splitlines()) == 1 and "NUL" in err, err
            assert not os.path.exists(out)
            continue
        assert code == 0, err
        text = open(out, encoding="utf-8").read()
        loaded = strict_load(text, fmt)
        robot = {"name": doc["robot"]["name"], "sha256": doc["robot"]["sha256"]}
        if fmt == "ros2":
            assert list(loaded) == [node] and list(loaded[node]) == ["ros__parameters"]
            params = loaded[node]["ros__parameters"]
            assert params["robot_name"] == robot["name"] and params["robot_sha256"] == robot["sha256"]
            assert params["provenance"] == provenance
            header = [ln for ln in text.splitlines() if ln.startswith("#")]
            assert text.splitlines()[:len(header)] == header and len(header) == 4  # comments stay comments
            rcl = rcl_parameters(text)
            assert list(rcl) == [node]
            got = rcl[node]
            assert got["robot_name"] == ("string", robot["name"]) and got["robot_sha256"] == ("string", robot["sha256"])
            for key, value in provenance.items():
                if key == "versions":
                    for name, version in value.items():
                        assert got[f"provenance.versions.{name}"] == ("string", version)
                else:
                    kind = {str: "string", bool: "bool", int: "integer"}[type(value)]
                    assert got[f"provenance.{key}"] == (kind, value), key
            for section, gain, name, a, b in gains_export.parameter_names("tecvp"):
                kind, values = got[f"{section}.{name}"]
                assert kind == "double[]" and _hex(values) == _hex(sections[section][gain][a:b]), name
            expected_names = {f"{s}.{n}" for s, _, n, _, _ in gains_export.parameter_names("tecvp")}
            expected_names |= {"schema", "controller", "robot_name", "robot_sha256"}
            expected_names |= {f"provenance.{k}" for k in provenance if k != "versions"}
            expected_names |= {f"provenance.versions.{k}" for k in provenance.get("versions", {})}
            assert set(got) == expected_names
        else:
            assert loaded == {"schema": gains_io.SCHEMA, "controller": "tecvp", **sections, "robot": robot,
                              "provenance": provenance}
            for section, values in sections.items():
                for gain, vector in values.items():
                    assert _hex(loaded[section][gain]) == _hex(vector)
        back = gains_io.gains_document(out)
        for section, values in sections.items():
            for gain, vector in values.items():
                assert _hex(back[section][gain]) == _hex(vector), (fmt, gain)
        assert back["robot"] == robot and back["provenance"] == provenance
        assert all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(source_gains),
                                                        jax.tree.leaves(gains_io.load_gains(out, "tecvp",
                                                                                             any_robot=True))))
    for fmt in FORMATS:  # a file export wrote: its run's record travels on
        first, carried = os.path.join(out_dir, f"out.{fmt}"), os.path.join(out_dir, f"again-{fmt}.json")
        if not os.path.exists(first):
            continue
        code, err = export([first, "--format", "json", "--out", carried])
        assert code == 0, err
        again = strict_json(open(carried, encoding="utf-8").read())["provenance"]
        assert {k: v for k, v in again.items() if not k.startswith("source_")} == \
            {k: v for k, v in provenance.items() if not k.startswith("source_")}
        assert again["source_file"] == first


def _write(path: str, doc: dict) -> str:
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(doc, handle)
    return path


# ---------------------------------------------------------------- the defect report's payloads

EVIL_NAME = "paper_hexapod\nevil_node:\n  ros__parameters:\n    evil: 1\n#"
EVIL_VERDICT = ('x"\ntecvp_controller:\n  ros__parameters:\n    stance:\n      K_per_s: [1.0, 1.0, 1.0, 1.0]\n'
                "#")


@pytest.mark.parametrize("changes", [
    {"robot_name": EVIL_NAME},  # configured a second node
    {"verdict": EVIL_VERDICT},  # placed a tecvp_controller block with other gains ahead of the real one
    {"verdict": "ok\r# \x85evil: 1\u2028\u2029\x00"},  # every YAML line break, and a NUL
    {"robot_name": '!!python/object/apply:os.system ["echo hi"]', "command": "&a [1]", "created": "*a"},
    {"versions": {"on": "1", "null": "2", "1.5": "3", "y": "4", "mujoco-mjx": "5"}},  # keys YAML reads as others
    {"run_kind": "- a\n- b", "config_sha256": "{a: 1}", "seed": -(2 ** 63)},
])
def test_the_reported_payloads_read_back_as_the_same_strings_in_every_format(tmp_path, changes):
    doc = _gains_doc(**changes)
    check_round_trip(doc, _write(str(tmp_path / "gains.json"), doc), str(tmp_path))


def test_a_newline_in_the_input_file_name_stays_in_its_string(tmp_path):
    doc = _gains_doc()
    path = _write(str(tmp_path / "new\nline: 1 #.json"), doc)
    check_round_trip(doc, path, str(tmp_path))
    text = (tmp_path / "out.ros2").read_text(encoding="utf-8")
    assert "from " + str(tmp_path).replace("\\", "\\\\") + "/new\\nline: 1 #.json (sha256" in text.splitlines()[0]


def test_a_parameter_file_of_two_nodes_is_refused_naming_them_not_read_as_none(tmp_path):
    """What the unquoted robot name made of the file: a second node; reading it said "schema ... got None"."""
    out = tmp_path / "p.yaml"
    assert export([TUNED, "--out", str(out)])[0] == 0
    text = out.read_text()
    two = tmp_path / "two.yaml"
    two.write_text(text + "evil_node:\n  ros__parameters:\n    evil: 1\n")
    with pytest.raises(gains_io.GainsFileError) as refused:
        gains_io.load_gains(str(two), "tecvp")
    message = str(refused.value)
    assert "a ROS 2 parameter file of 2 top-level keys ('tecvp_controller', 'evil_node')" in message, message
    assert "\n" not in message
    code, err = export([str(two), "--format", "json", "--out", str(tmp_path / "o.json")])
    assert code == 2 and "of 2 top-level keys" in err and len(err.strip().splitlines()) == 1


def test_a_version_key_that_is_markup_is_refused_in_one_line_in_every_format(tmp_path):
    path = _write(str(tmp_path / "gains.json"), _gains_doc(versions={"jax": "1", "a: b\nevil: 1\n#": "x"}))
    for fmt in FORMATS:
        out = tmp_path / f"out.{fmt}"
        code, err = export([path, "--format", fmt, "--out", str(out)])
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert "provenance.versions: 'a: b\\nevil: 1\\n#' is not a package name" in err
        assert not out.exists()


def test_a_carried_provenance_is_checked_field_by_field(tmp_path):
    out = tmp_path / "p.json"
    assert export([TUNED, "--format", "json", "--out", str(out)])[0] == 0
    doc = json.loads(out.read_text())
    for provenance, message in [
        ({"seed": "0"}, "provenance.seed must be an integer, got '0'"),
        ({"verdict": ["a"]}, "provenance.verdict must be a string"),
        ({"versions": {"jax": 1}}, "provenance.versions.jax must be a string, got 1"),
        ({"a: b\nc": "x"}, "provenance: the field name 'a: b\\nc' is not"),
        ({"note": {"nested": 1}}, "provenance.note must be a string, a boolean, an integer or a finite number"),
    ]:
        edited = copy.deepcopy(doc)
        edited["provenance"].update(provenance)
        path = _write(str(tmp_path / "edited.json"), edited)
        code, err = export([path, "--format", "yaml", "--out", str(tmp_path / "o.yaml")])
        assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    edited = copy.deepcopy(doc)
    edited["provenance"]["note"] = "tuned on the bench, 3 May"  # a field of the user's own travels on
    path = _write(str(tmp_path / "edited.json"), edited)
    assert export([path, "--format", "ros2", "--out", str(tmp_path / "o.yaml")])[0] == 0
    assert rcl_parameters((tmp_path / "o.yaml").read_text())[NODE]["provenance.note"] == \
        ("string", "tuned on the bench, 3 May")


@pytest.mark.parametrize("changes,message", [
    ({"robot_name": "a\ud800b"}, "robot_name is not Unicode text (a lone surrogate \\ud800"),
    ({"seed": 2 ** 63}, "ros__parameters.provenance.seed must fit a ROS 2 integer (64 bits)"),
])
def test_what_a_ros2_parameter_cannot_hold_is_refused_in_one_line(tmp_path, changes, message):
    path = _write(str(tmp_path / "gains.json"), _gains_doc(**changes))
    out = tmp_path / "p.yaml"
    code, err = export([path, "--out", str(out)])
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_a_gain_below_float32s_smallest_normal_is_refused_before_any_format(tmp_path):
    """5e-324 (rcl's strtod would set ERANGE and read a string) and 1e-39 (a float32 subnormal, flushed to 0 by
    XLA) are refused where the gains file is read, in every format: the simulation would run a gain of 0."""
    for tiny in (5e-324, 1e-39):
        doc = _gains_doc()
        doc["stance"]["K"] = [tiny] * 4
        path = _write(str(tmp_path / "gains.json"), doc)
        for fmt in ("ros2", "json"):
            code, err = export([path, "--format", fmt, "--out", str(tmp_path / f"p.{fmt}")])
            assert code == 2 and "stance.K[0] must be at least 1.17549e-38" in err, err
            assert not (tmp_path / f"p.{fmt}").exists()


# ---------------------------------------------------------------- --node: ROS 2's name rules

@pytest.mark.parametrize("node,why", [
    ("a" * 100_000, "the node name is 100000 characters long"),
    ("a" * 256, "the node name is 256 characters long"),
    ("/" + "n" * 245 + "/a", "the namespace is 246 characters long"),
    ("evil\nnode", "the node name 'evil\\nnode' is not"),
    ("1node", "the node name '1node' is not"),
    ("/a//b", "the namespace '/a/' is not"),
    ("/a/", "the node name '' is not"),
    ("ros__parameters_node", "is read as the parameters"),
    ("/ns/caf\u00e9", "is not letters, digits"),
    ("", "it is empty"),
])
def test_a_node_outside_ros2s_rules_is_refused_in_one_line_naming_node(tmp_path, node, why):
    out = tmp_path / "p.yaml"
    code, err = export([TUNED, "--node", node, "--out", str(out)])
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("tecvp: error: --node: must be a ROS 2 node name") and why in err and len(err) < 600
    assert not out.exists()


@pytest.mark.parametrize("node", ["a" * 255, "/" + "n" * 243 + "/" + "a" * 255, "/**", "/**/ctrl", "/arm/ctrl",
                                  "arm/ctrl", "/ctrl", "on", "null", "y", "True", "_"])
def test_a_node_inside_ros2s_rules_is_the_one_node_of_the_file(tmp_path, node):
    out = tmp_path / "p.yaml"
    assert export([TUNED, "--node", node, "--out", str(out)])[0] == 0
    text = out.read_text()
    assert list(rcl_parameters(text)) == [node] and list(strict_load(text, "ros2")) == [node]
    assert list(gains_io.gains_document(str(out))) and gains_io.load_gains(str(out), "tecvp") is not None


_NODE_CHARS = "ab_Z09/*"


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet=_NODE_CHARS, max_size=12) | st.sampled_from(["/**", "/**/a", "*", "/a/*", "/*", "a/**"]))
def test_check_node_accepts_exactly_rcls_node_keys_without_wildcards_inside(node):
    """Over ROS 2's alphabet: ``check_node`` accepts a key iff rcl does, except the wildcard node name '*'
    (--node names one node, or /** all) and keys starting with ros__parameters."""
    accepted = gains_export.node_problem(node) is None
    wildcard = node.rpartition("/")[2] == "*"
    assert accepted == (rcl_name_ok(node) and not wildcard), node


# ---------------------------------------------------------------- drawn by hypothesis

_TOKENS = ["\n", "\r\n", "\r", '"', "'", "#", "# ", ": ", ":", "{", "}", "[", "]", "- ", ",", "!!python/object:os",
           "!!str", "&anchor", "*alias", "\x00", "\x85", "\u2028", "\u2029", "\\", "\\n", "\t", "\ufeff", "\x7f",
           "%YAML 1.1", "---", "...", "ros__parameters:", "tecvp_controller:", "  ", "null", "~", "yes", "1e5",
           "0x1F", "\U0001f600", "\u202e", "\ufffe", "\x1b[31m", "é", "\u00a0"]
TEXT = st.lists(st.one_of(st.text(max_size=6), st.sampled_from(_TOKENS)), max_size=6).map("".join)
GAIN_COUNT = sum(f.length for f in gains_lib.gain_fields("tecvp"))
GAIN = st.floats(min_value=FLOAT32_TINY, max_value=FLOAT32_MAX, allow_nan=False, allow_infinity=False)
VERSION_KEYS = st.sampled_from(["python", "jax", "mujoco-mjx", "tecvp-jax", "ruamel.yaml", "xla_flags", "on",
                                "null", "y", "1e5", "0", "c++"])


def _file_name(text: str) -> str:
    """``text`` as a file name this file system holds: no '/' or NUL, not '.' or '..', at most 200 bytes."""
    name = text.replace("/", "_").replace("\0", "_")
    while len(name.encode("utf-8")) > 200:
        name = name[:-1]
    return name if name not in ("", ".", "..") else "g" + name


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=TEXT, sha=TEXT, verdict=TEXT, command=TEXT, created=TEXT, kind=TEXT, config=TEXT, file_name=TEXT,
       versions=st.dictionaries(VERSION_KEYS, TEXT, max_size=4), seed=st.integers(-(2 ** 63), 2 ** 63 - 1),
       met=st.booleans(), gains=st.lists(GAIN, min_size=GAIN_COUNT, max_size=GAIN_COUNT),
       node=st.sampled_from([NODE, "/**", "/arm/ctrl", "on"]))
def test_any_text_in_a_gains_file_or_its_name_reads_back_as_the_same_strings(name, sha, verdict, command, created,
                                                                             kind, config, file_name, versions,
                                                                             seed, met, gains, node):
    doc = _gains_doc(robot_name=name, robot_sha256=(sha + "0" * 64)[:64], verdict=verdict, command=command,
                     created=created, run_kind=kind, config_sha256=config, versions=versions, seed=seed)
    doc["test"]["constraints_met"] = met
    values = iter(gains)
    for f in gains_lib.gain_fields("tecvp"):
        doc[f.section][f.name] = [next(values) for _ in range(f.length)]
    with tempfile.TemporaryDirectory() as folder:
        path = _write(os.path.join(folder, _file_name(file_name)), doc)
        check_round_trip(doc, path, folder, node=node)
