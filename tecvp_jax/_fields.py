"""Typed fields and one-line refusals for the pydantic models of the files this package reads: the experiment
config (``tuning/config.py``) and the robot file (``model/robot_file.py``).

pydantic does the checking: ``Section`` forbids unknown keys (``extra="forbid"``), ``Number`` and ``Integer``
carry their bounds as ``Field`` constraints (also the JSON Schema's), ``Choice`` is a ``Literal``, ``Flag`` a
strict bool, and a ``{low, high}`` or ``{start, stop, count}`` is a ``Section`` of its own. ``one_line`` turns
pydantic's ``ValidationError`` into ``field.path: message`` through one mapping from pydantic's error types
(``MESSAGES``), reading the allowed keys, values and bounds off the model at the error's location. A check
pydantic cannot express (across fields, say) raises ``refuse(message, *where)`` in a validator.
"""

from __future__ import annotations

import hashlib
import math
import os
import types
import typing
from typing import Annotated, Literal, Union

import annotated_types
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, Strict, Tag, ValidationError
from pydantic.fields import FieldInfo

# ---------------------------------------------------------------- one-line errors

class Refusal(ValueError):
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
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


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


def _keys(model) -> str:
    return ", ".join(model.model_fields) if model is not None else "?"


def _got(value) -> str:
    return f"got {value!r}"


def _integer(value):
    finite = not isinstance(value, float) or math.isfinite(value)
    return f"must be {'an integer' if finite else 'finite'}, {_got(value)}"


def _bounded(tp, meta, value):
    low_open = _constraint(meta, "gt") is not None
    low = _constraint(meta, "gt") if low_open else _constraint(meta, "ge")
    shown = float(value) if tp is float and isinstance(value, int) and not isinstance(value, bool) else value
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
    return f"must be a {'non-empty ' if size == 1 else ''}list{named}, {_got(value)}"


def _forms(tp, value):
    """A tagged union's members are named by their tags (``number``, ``{low, high}``): the forms allowed."""
    tags = [_tag(m) for m in _members(tp) if _tag(m) is not None]
    return f"must be a {', '.join(tags[:-1])} or {tags[-1]}, {_got(value)}" if len(tags) > 1 else _got(value)


def _literal(tp, value):
    return f"unknown value {value!r}; allowed: {', '.join(map(str, typing.get_args(tp)))}"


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
    loc = list(first["loc"])
    if first["type"] == "invalid_key":  # a key that is not a string (YAML's 1: 2) is a key, not an index
        loc[-1] = str(loc[-1])
    shown, tp, meta, owner = _walk(model, loc)
    if first["type"] in ("extra_forbidden", "invalid_key"):
        owner = _walk(model, loc[:-1])[1]
    refusal = (first.get("ctx") or {}).get("error")
    if isinstance(refusal, Refusal):
        shown += refusal.where
        message = refusal.message
    elif first["type"] in MESSAGES:
        message = MESSAGES[first["type"]](tp, meta, owner, first.get("input"))
    else:  # a pydantic check the mapping does not know (kept as one line, with the value)
        message = f"{first['msg'][0].lower()}{first['msg'][1:]}, {_got(first.get('input'))}"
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


def Number(low=None, high=None, low_open=False, optional=False):  # noqa: N802  (a type)
    """A finite float (not a bool, not a string) within bounds (``low_open``: strictly above ``low``)."""
    bounds = {} if low is None else ({"gt": low} if low_open else {"ge": low})
    bounds.update({} if high is None else {"le": high})
    return _optional(Annotated[float, Strict(), Field(allow_inf_nan=False, **bounds), BeforeValidator(_yaml_number)],
                     optional)


def Integer(low, high, optional=False):  # noqa: N802  (a type)
    """An integer (``4.0`` reads as 4; not a bool, not a string) within [low, high]."""
    return _optional(Annotated[int, Strict(), Field(ge=low, le=high), BeforeValidator(_whole_float)], optional)


def Choice(allowed, optional=False):  # noqa: N802  (a type)
    return _optional(Literal[tuple(allowed)], optional)


Flag = Annotated[bool, Strict()]


class Section(BaseModel):
    """A mapping of known keys: anything else (or a value that is not a mapping) is one line."""

    model_config = ConfigDict(extra="forbid", validate_default=False)


def read_yaml_file(path: str, what: str, error: type[Exception], max_bytes: int | None = None):
    """(parsed YAML, sha256 of the file's bytes) of ``path`` (``yaml.safe_load``); a file larger than
    ``max_bytes``, unreadable or not YAML raises one line of ``error`` naming ``what`` (with a YAML error's line)."""
    import yaml

    try:
        if max_bytes is not None and os.path.getsize(path) > max_bytes:
            raise error(f"{path}: larger than {max_bytes} bytes; not a {what}")
        with open(path, "rb") as handle:
            data = handle.read()
    except OSError as problem:
        raise error(f"{path}: cannot read {what} ({problem.strerror})") from None
    try:
        raw = yaml.safe_load(data.decode("utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as problem:
        mark = getattr(problem, "problem_mark", None)
        raise error(f"{path}: not valid YAML{f' at line {mark.line + 1}' if mark is not None else ''}") from None
    return raw, hashlib.sha256(data).hexdigest()
