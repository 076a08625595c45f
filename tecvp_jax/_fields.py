"""Typed fields and one-line refusals for the pydantic models of the files this package reads: the experiment
config (``tuning/config.py``) and the robot file (``model/robot_file.py``).

pydantic does the checking: ``Section`` forbids unknown keys (``extra="forbid"``), ``Number`` and ``Integer``
carry their bounds as ``Field`` constraints (also the JSON Schema's), ``Choice`` is a ``Literal``, ``Flag`` a
strict bool, and a ``{low, high}`` or ``{start, stop, count}`` is a ``Section`` of its own. ``one_line`` turns
pydantic's ``ValidationError`` into ``field.path: message`` through one mapping from pydantic's error types
(``MESSAGES``), reading the allowed keys, values and bounds off the model at the error's location (a union
of sections, tagged by the key that picks one, reads as one mapping with all their keys). A check
pydantic cannot express (across fields, say) raises ``refuse(message, *where)`` in a validator. A value is
shown in a refusal through ``value_text`` (numbers in 6 significant digits, long lists and strings cut short),
so a refusal stays one short line whatever the file holds.

``read_yaml_file`` reads a YAML file from others with a bounded cost: a regular file of at most ``max_bytes``
(``_files.read_input_bytes``), parsed by ``StrictLoader`` (``yaml.SafeLoader``: no Python tags) that also
refuses duplicate keys, aliases, nesting deeper than ``MAX_YAML_DEPTH`` and collections of more than
``MAX_YAML_ITEMS`` entries (``MAX_YAML_NODES`` values in all) while it composes, before the rest is read.
"""

from __future__ import annotations

import decimal
import functools
import hashlib
import math
import types
import typing
from typing import Annotated, Literal, Union

import annotated_types
import yaml
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, Strict, Tag, ValidationError
from pydantic.fields import FieldInfo

from tecvp_jax._errors import TecvpError
from tecvp_jax._files import read_input_bytes, short_list

FLOAT32_MAX = 3.4028234663852886e38  # the largest finite float32: the simulation (JAX) runs in float32
FLOAT32_TINY = 1.1754943508222875e-38  # the smallest positive normal float32: XLA on the CPU flushes smaller to 0

# ---------------------------------------------------------------- one-line errors

class Refusal(TecvpError, ValueError):
    """What a validator raises: ``message`` about the field it validates, or about its sub-field ``where``
    (keys and list indices below it). pydantic reports it as a ``value_error`` that carries it."""

    def __init__(self, message: str, where: tuple = ()):
        super().__init__(message)
        self.message, self.where = message, list(where)


def refuse(message: str, *where) -> Refusal:
    return Refusal(message, where)


def field_path(parts) -> str:
    """``("gain_space", "parameters", 0, "low")`` -> ``"gain_space.parameters[0].low"``."""
    text = ""
    for part in parts:
        if not isinstance(part, int) and not (str(part).isprintable() and str(part).strip() == str(part)):
            part = repr(part)  # a key with a newline or tab, or blank, shown quoted: the message stays one line
        if not isinstance(part, int) and len(str(part)) > 40:
            part = str(part)[:37] + "..."  # a key of a megabyte is still named in a short line
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def number_text(value) -> str:
    """A number as a refusal shows it: its repr when short (``0.0``, ``40``, ``1e-09``), else 6 significant
    digits (``1e+300``; ``1.00000e+400`` for an integer too large for a float)."""
    text = repr(value)
    if len(text) <= 16:
        return text
    return f"{decimal.Decimal(value):.6g}" if isinstance(value, int) else f"{value:.6g}"


def value_text(value, limit: int = 60) -> str:
    """A value parsed from a file as a refusal shows it.

    Args:
      value: anything a YAML or JSON parser returns.
      limit: the longest text of a string or other value [characters].

    Returns:
      At most about ``limit`` characters (a list: its first six items, each at most 20, and its length):
      numbers through ``number_text``, a list through ``_files.short_list`` with nested lists and mappings as
      ``[...]`` and ``{...}``, a mapping of more than six keys as its first keys, any other value's repr cut
      at ``limit``.
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return number_text(value)
    if isinstance(value, (list, tuple)):
        def item(v):
            if isinstance(v, (list, tuple, dict)) and v:
                return "[...]" if isinstance(v, (list, tuple)) else "{...}"
            return value_text(v, 20)
        return "[" + short_list([item(v) for v in value]) + "]"
    if isinstance(value, str) and len(value) > limit:
        return repr(value[:limit]) + "..."
    if isinstance(value, dict) and len(value) > 6:
        return "{" + short_list([value_text(k, 20) for k in value]) + "}"
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def bounds_text(low=None, high=None, low_open=False) -> str:
    """``>= 1 and <= 4096``, ``> 0``, ``<= 30``: the allowed range as the refusals write it."""
    parts = ([f"{'>' if low_open else '>='} {low:g}"] if low is not None else []) + \
            ([f"<= {high:g}"] if high is not None else [])
    return " and ".join(parts)


def _members(tp) -> list:
    """The members of a union (``X | None``, a tagged union), else ``[tp]``."""
    origin = typing.get_origin(tp)
    return list(typing.get_args(tp)) if origin in (Union, types.UnionType) else [tp]


def _unwrap(tp):
    """(bare type, constraints and tags of its ``Annotated`` layers, ``None`` members of a union dropped)."""
    meta = []
    while True:
        if typing.get_origin(tp) is Annotated:
            tp, *extra = typing.get_args(tp)
            for item in extra:
                meta += [item, *item.metadata] if isinstance(item, FieldInfo) else [item]
            continue
        members = [m for m in _members(tp) if m is not type(None)]
        if len(members) == 1 and members[0] is not tp:
            tp = members[0]
            continue
        return tp, meta


def _tag(tp):
    return next((m.tag for m in _unwrap(tp)[1] if isinstance(m, Tag)), None)


def _walk(model, loc):
    """Follow pydantic's error location ``loc`` through ``model``'s annotations: (the path as the user wrote
    it, the type at the end with its constraints, the ``Section`` that holds the last key). The tags of a
    tagged union are pydantic's, not the user's: they are left out of the path."""
    tp, meta, shown, owner = model, [], [], None
    for part in loc:
        bare, extra = _unwrap(tp)
        members = _members(bare)
        if len(members) > 1:  # a tagged union: the part names the member
            match = [m for m in members if _tag(m) == part]
            if match:
                tp = match[0]
                continue
        shown.append(part)
        if isinstance(bare, type) and issubclass(bare, BaseModel):
            owner = bare
            field = bare.model_fields.get(part) if isinstance(part, str) else None
            tp, meta = (field.annotation, list(field.metadata)) if field is not None else (None, [])
        elif isinstance(part, int) and typing.get_origin(bare) in (list, tuple):
            args = [a for a in typing.get_args(bare) if a is not Ellipsis]
            tp, meta = (args[min(part, len(args) - 1)] if args else None), []
        else:
            tp, meta = None, []
    bare, extra = _unwrap(tp)
    return shown, bare, meta + extra, owner


def _constraint(meta, name):
    return next((getattr(m, name) for m in meta if hasattr(m, name) and getattr(m, name) is not None
                 and isinstance(m, (annotated_types.BaseMetadata, annotated_types.GroupedMetadata))), None)


def _sections(tp) -> list:
    """The sections of a union of sections (a mapping that is one of several models), else []."""
    members = [_unwrap(m)[0] for m in _members(tp)]
    models = [m for m in members if isinstance(m, type) and issubclass(m, BaseModel)]
    return models if len(members) > 1 and len(models) == len(members) else []


def _all_keys(model) -> list:
    """The keys of a section, or of every section of a union of sections, in order."""
    return list(dict.fromkeys(k for m in (_sections(model) or [model]) for k in m.model_fields))


def _keys(model) -> str:
    return ", ".join(_all_keys(model)) if model is not None else "?"


def _got(value) -> str:
    return f"got {value_text(value)}"


def _integer(value):
    finite = not isinstance(value, float) or math.isfinite(value)
    return f"must be {'an integer' if finite else 'finite'}, {_got(value)}"


def _bounded(tp, meta, value):
    low_open = _constraint(meta, "gt") is not None
    low = _constraint(meta, "gt") if low_open else _constraint(meta, "ge")
    shown = value
    if tp is float and isinstance(value, int) and not isinstance(value, bool) and abs(value) <= FLOAT32_MAX:
        shown = float(value)  # 40 written for a number reads as 40.0, as pydantic holds it
    return f"must be {bounds_text(low, _constraint(meta, 'le'), low_open)}, {_got(shown)}"


def _named_items(item) -> str:
    """`` of <name>s (a, b, c)`` for a list of sections whose ``name`` is a choice (the config's scenarios), else ''."""
    field = getattr(item, "model_fields", {}).get("name") if isinstance(item, type) else None
    if field is None or typing.get_origin(_unwrap(field.annotation)[0]) is not Literal:
        return ""
    names = ", ".join(map(str, typing.get_args(_unwrap(field.annotation)[0])))
    return f" of {item.__name__.lower()}s ({names})"


def _a_list(tp, meta, value):
    size, most = _constraint(meta, "min_length"), _constraint(meta, "max_length")
    items = [a for a in typing.get_args(tp) if a is not Ellipsis]
    noun = {float: "numbers", int: "integers"}.get(_unwrap(items[0])[0] if items else None, "items")
    if size is not None and size == most:
        return f"must be a list of {size} {noun}, {_got(value)}"
    named = _named_items(_unwrap(items[0])[0]) if items else ""
    if most is not None and isinstance(value, (list, tuple)) and len(value) > most:
        return f"must be a list of at most {most} {noun}{named}, {_got(value)}"
    return f"must be a {'non-empty ' if size == 1 else ''}list{named}, {_got(value)}"


def _forms(tp, value):
    """A tagged union's members are named by their tags (``number``, ``{low, high}``): the forms allowed. A
    union of sections tagged by the key it gives (``gain_set`` or ``file``) is a mapping with one of them."""
    tags = [_tag(m) for m in _members(tp) if _tag(m) is not None]
    if len(tags) < 2:
        return _got(value)
    tags = f"{', '.join(tags[:-1])} or {tags[-1]}"
    if _sections(tp):
        return f"give exactly one of {tags}" if isinstance(value, dict) else \
            f"must be a mapping with keys {_keys(tp)}; got {type(value).__name__}"
    return f"must be a {tags}, {_got(value)}"


def _literal(tp, value):
    return f"unknown value {value_text(value)}; allowed: {', '.join(map(str, typing.get_args(tp)))}"


# pydantic's error type -> (the type at the error, its constraints, the Section holding the key, the input)
# -> the message after "field.path: "
MESSAGES = {
    "missing": lambda tp, meta, owner, value: "is missing",
    "extra_forbidden": lambda tp, meta, owner, value: f"unknown key; allowed: {_keys(owner)}",
    "invalid_key": lambda tp, meta, owner, value: f"unknown key; allowed: {_keys(owner)}",
    "model_type": lambda tp, meta, owner, value: f"must be a mapping with keys {_keys(tp)}; got "
                                                 f"{type(value).__name__}",
    "float_type": lambda tp, meta, owner, value: f"must be a number, {_got(value)}",
    "float_parsing": lambda tp, meta, owner, value: f"must be a number, {_got(value)}",
    "int_type": lambda tp, meta, owner, value: _integer(value),
    "int_parsing": lambda tp, meta, owner, value: _integer(value),
    "int_from_float": lambda tp, meta, owner, value: _integer(value),
    "finite_number": lambda tp, meta, owner, value: f"must be finite, {_got(value)}",
    "greater_than": lambda tp, meta, owner, value: _bounded(tp, meta, value),
    "greater_than_equal": lambda tp, meta, owner, value: _bounded(tp, meta, value),
    "less_than_equal": lambda tp, meta, owner, value: _bounded(tp, meta, value),
    "union_tag_not_found": lambda tp, meta, owner, value: _forms(tp, value),
    "union_tag_invalid": lambda tp, meta, owner, value: _forms(tp, value),
    "string_type": lambda tp, meta, owner, value: f"must be a string, {_got(value)}",
    "literal_error": lambda tp, meta, owner, value: _literal(tp, value),
    "bool_type": lambda tp, meta, owner, value: f"must be true or false, {_got(value)}",
    "list_type": lambda tp, meta, owner, value: _a_list(tp, meta, value),
    "tuple_type": lambda tp, meta, owner, value: _a_list(tp, meta, value),
    "too_short": lambda tp, meta, owner, value: _a_list(tp, meta, value),
    "too_long": lambda tp, meta, owner, value: _a_list(tp, meta, value),
}
FIRST = ("extra_forbidden", "invalid_key")  # an unknown key first: a misspelt key also reads as a missing one


def one_line(error: ValidationError, model: type[BaseModel]) -> str:
    """The first error of ``error`` (of validating ``model``; an unknown key before the rest) as
    ``field: message`` (``the config`` for the top level)."""
    errors = error.errors(include_url=False)
    first = min(errors, key=lambda e: e["type"] not in FIRST)  # min keeps the first of equals
    kind, loc, value = first["type"], list(first["loc"]), first.get("input")
    if kind == "union_tag_not_found" and isinstance(value, dict):  # no section picked: a key none of them has first
        union = _walk(model, loc)[1]
        key = next((k for k in value if k not in _all_keys(union)), None) if _sections(union) else None
        if key is not None:
            kind, loc = "extra_forbidden", [*loc, key]
    if kind in FIRST:  # a key that is not a string (YAML's 1: 2) is a key, not an index
        loc[-1] = str(loc[-1])
    shown, tp, meta, owner = _walk(model, loc)
    if kind in FIRST:
        owner = _walk(model, loc[:-1])[1]
    refusal = (first.get("ctx") or {}).get("error")
    if isinstance(refusal, Refusal):
        shown += refusal.where
        message = refusal.message
    elif kind in MESSAGES:
        message = MESSAGES[kind](tp, meta, owner, value)
    else:  # a pydantic check the mapping does not know (kept as one line, with the value)
        message = f"{first['msg'][0].lower()}{first['msg'][1:]}, {_got(value)}"
    return f"{field_path(shown) or 'the config'}: {message}"


# ---------------------------------------------------------------- field types

def _yaml_number(value):
    """PyYAML (YAML 1.1) reads ``1.0e5`` (no sign in the exponent) as a string: read it as the number it is."""
    if isinstance(value, str) and any(c.isdigit() for c in value):
        try:
            return float(value)
        except ValueError:
            pass
    return value


def _whole_float(value):
    """An integer written as ``4.0`` is the integer 4 (strict ints take ints only)."""
    return int(value) if isinstance(value, float) and value.is_integer() else value


def _optional(tp, optional):
    return tp | None if optional else tp


def _float32(value):
    """A number the float32 simulation can hold: refused when its magnitude is past ``FLOAT32_MAX``."""
    if abs(value) > FLOAT32_MAX:
        raise refuse(f"must be at most {FLOAT32_MAX:.6g} in magnitude (the simulation runs in float32), "
                     f"{_got(value)}")
    return value


def Number(low=None, high=None, low_open=False, optional=False):  # noqa: N802  (a type)
    """A finite float (not a bool, not a string) within bounds (``low_open``: strictly above ``low``); without
    one of the bounds, within float32's range (``FLOAT32_MAX``) all the same."""
    bounds = {} if low is None else ({"gt": low} if low_open else {"ge": low})
    bounds.update({} if high is None else {"le": high})
    number = Annotated[float, Strict(), Field(allow_inf_nan=False, **bounds), BeforeValidator(_yaml_number)]
    if low is None or high is None:
        number = Annotated[number, AfterValidator(_float32)]
    return _optional(number, optional)


def Integer(low, high, optional=False):  # noqa: N802  (a type)
    """An integer (``4.0`` reads as 4; not a bool, not a string) within [low, high]."""
    return _optional(Annotated[int, Strict(), Field(ge=low, le=high), BeforeValidator(_whole_float)], optional)


def Choice(allowed, optional=False):  # noqa: N802  (a type)
    return _optional(Literal[tuple(allowed)], optional)


Flag = Annotated[bool, Strict()]


class Section(BaseModel):
    """A mapping of known keys: anything else (or a value that is not a mapping) is one line. Frozen: a
    validated section is plain data (``model_copy(update=...)`` makes a changed copy)."""

    model_config = ConfigDict(extra="forbid", validate_default=False, frozen=True, defer_build=True)


MAX_YAML_DEPTH = 32  # the deepest nesting of lists and mappings in a YAML file we read
MAX_YAML_ITEMS = 10_000  # the most entries of one YAML list or mapping
MAX_YAML_NODES = 50_000  # the most values (scalars, lists, mappings) of one YAML file


class _Refused(TecvpError):
    """What ``StrictLoader`` raises: ``message`` (one line, with its line number) about the file it reads."""


def _where(path, line: int) -> str:
    """``line 7: torso.mass_kg: `` (the field only where the refusal is inside one)."""
    return f"line {line + 1}: " + (f"{field_path(path)}: " if path else "")


@functools.cache
def strict_loader():
    """The ``yaml.SafeLoader`` subclass every YAML file we read goes through (``read_yaml_file``): SafeLoader's
    tags only (``!!python/...`` refused), and refused while composing, before the rest of the file is read: a
    duplicate key at any depth (``yaml.safe_load`` keeps the last), an alias (``*name``: shared values that
    expand without bound), nesting deeper than ``MAX_YAML_DEPTH``, a list or mapping of more than
    ``MAX_YAML_ITEMS`` entries, more than ``MAX_YAML_NODES`` values in all. Each refusal names its line and
    the field it is in."""
    class StrictLoader(yaml.SafeLoader):
        def __init__(self, stream):
            super().__init__(stream)
            self._path, self._nodes, self._depth = [], 0, 0

        def compose_node(self, parent, index):
            event = self.peek_event()
            part = index.value if isinstance(index, yaml.ScalarNode) else index if isinstance(index, int) else None
            path = self._path + ([] if part is None else [part])
            if isinstance(event, yaml.AliasEvent):
                raise _Refused(f"{_where(path, event.start_mark.line)}an alias (*{event.anchor[:40]}) is not "
                               "accepted; write the value out")
            if parent is not None and len(parent.value) >= MAX_YAML_ITEMS:
                raise _Refused(f"{_where(self._path, event.start_mark.line)}more than {MAX_YAML_ITEMS} entries "
                               f"in one list or mapping; at most {MAX_YAML_ITEMS}")
            self._nodes += 1
            if self._nodes > MAX_YAML_NODES:
                raise _Refused(f"{_where(path, event.start_mark.line)}more than {MAX_YAML_NODES} values in the "
                               f"file; at most {MAX_YAML_NODES}")
            if self._depth >= MAX_YAML_DEPTH:
                raise _Refused(f"line {event.start_mark.line + 1}: nested deeper than {MAX_YAML_DEPTH} levels")
            outer, self._path = self._path, path
            self._depth += 1
            try:
                node = super().compose_node(parent, index)
            finally:
                self._path = outer
                self._depth -= 1
            node.tecvp_path = tuple(path)
            return node

        def construct_object(self, node, deep=False):
            try:
                return super().construct_object(node, deep=deep)
            except (ValueError, TypeError, AttributeError, OverflowError, IndexError, KeyError):
                # a tag SafeLoader knows on a value it cannot read (!!int abc, !!timestamp 40.0)
                raise _Refused(f"{_where(getattr(node, 'tecvp_path', ()), node.start_mark.line)}not a valid "
                               f"{node.tag.rsplit(':', 1)[-1][:40]} value") from None

        def construct_mapping(self, node, deep=False):
            if isinstance(node, yaml.MappingNode):
                seen = {}
                for key_node, _ in node.value:
                    if key_node.tag == "tag:yaml.org,2002:merge":
                        continue
                    key = self.construct_object(key_node, deep=True)
                    try:
                        first = seen.get(key)
                    except TypeError:  # an unhashable key: SafeLoader's own error follows
                        continue
                    if first is not None:
                        path = (*getattr(node, "tecvp_path", ()), key)
                        raise _Refused(f"{_where(path, key_node.start_mark.line)}duplicate key (first at line "
                                       f"{first + 1})")
                    seen[key] = key_node.start_mark.line
            return super().construct_mapping(node, deep=deep)

    return StrictLoader


def parse_yaml(data: bytes, where: str, error: type[Exception]):
    """``data`` as Python values, parsed by ``strict_loader()``.

    Args:
      data: the file's bytes (UTF-8 YAML).
      where: the file it came from, for the message.
      error: the exception class raised, with one line.

    Returns:
      The parsed document. Refused in one line of ``error`` starting with ``where``: not UTF-8, not YAML (with
      its line), a Python tag, a duplicate key, an alias, too deep, too many entries (``strict_loader``).
    """
    try:
        return yaml.load(data.decode("utf-8"), Loader=strict_loader())  # noqa: S506  (a SafeLoader subclass)
    except _Refused as problem:
        raise error(f"{where}: {problem}") from None
    except UnicodeDecodeError:
        raise error(f"{where}: not valid YAML (not UTF-8 text: a binary file?)") from None
    except (yaml.YAMLError, RecursionError) as problem:
        mark = getattr(problem, "problem_mark", None)
        raise error(f"{where}: not valid YAML{f' at line {mark.line + 1}' if mark is not None else ''}") from None


def read_yaml_file(path: str, what: str, error: type[Exception], max_bytes: int):
    """Read and parse a YAML file from others with a bounded cost.

    Args:
      path: the file named by the user.
      what: what the file should be, for the message ("config", "robot file").
      error: the exception class raised, with one line naming ``path``.
      max_bytes: the largest file accepted [bytes].

    Returns:
      (parsed YAML, sha256 hex digest of the file's bytes). The file must be a regular file of at most
      ``max_bytes`` (``_files.read_input_bytes``: no device, FIFO or folder), parsed by ``parse_yaml``.
    """
    data = read_input_bytes(path, what, error, max_bytes)
    return parse_yaml(data, path, error), hashlib.sha256(data).hexdigest()
