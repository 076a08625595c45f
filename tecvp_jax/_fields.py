"""Typed fields and one-line refusals for the pydantic models of the files this package reads: the experiment
config (``tuning/config.py``) and the robot file (``model/robot_file.py``).

A validator raises ``refuse(message, *where)``; ``one_line`` turns pydantic's ``ValidationError`` into
``field.path: message``. ``Number``, ``Integer``, ``Choice`` and ``Flag`` are annotated types whose validators
raise those messages and whose bounds go into the JSON Schema; ``Section`` is a model that refuses unknown keys
and a value that is not a mapping, in one line.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator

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


def one_line(error: ValidationError) -> str:
    """The first error of ``error`` as ``field: message`` (``the config`` for the top level)."""
    first = error.errors(include_url=False)[0]
    parts = [p for p in first["loc"]]
    refusal = (first.get("ctx") or {}).get("error")
    if isinstance(refusal, Refusal):
        parts += refusal.where
        message = refusal.message
    elif first["type"] == "missing":
        message = "is missing"
    else:  # a pydantic check without a validator of ours (kept as one line, with the value)
        message = f"{first['msg'][0].lower()}{first['msg'][1:]}, got {first.get('input')!r}"
    return f"{field_path(parts) or 'the config'}: {message}"


# ---------------------------------------------------------------- field types

def _as_number(value, integer: bool):
    if isinstance(value, str) and not integer:  # PyYAML reads 1.0e5 (no sign in the exponent) as a string
        try:
            value = float(value) if any(c.isdigit() for c in value) else value
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise refuse(f"must be {'an integer' if integer else 'a number'}, got {value!r}")
    if not math.isfinite(value):  # before the integer test: int(inf) raises
        raise refuse(f"must be finite, got {value!r}")
    if integer and int(value) != value:
        raise refuse(f"must be an integer, got {value!r}")
    return int(value) if integer else float(value)


def checked_number(value, low=None, high=None, low_open=False, integer=False):
    """``value`` as a float (an int if ``integer``) within the bounds, else a one-line refusal."""
    value = _as_number(value, integer)
    low_text = f"{'>' if low_open else '>='} {low:g}" if low is not None else ""
    if low is not None and (value <= low if low_open else value < low):
        raise refuse(f"must be {low_text}" + (f" and <= {high:g}" if high is not None else "") + f", got {value!r}")
    if high is not None and value > high:
        raise refuse(f"must be {low_text + ' and ' if low_text else ''}<= {high:g}, got {value!r}")
    return value


def _typed(inner, check, optional):
    """``inner`` (or None, if ``optional``) checked by ``check`` before pydantic sees it."""
    return Annotated[inner | None if optional else inner,
                     BeforeValidator(lambda v: v if optional and v is None else check(v))]


def Number(low=None, high=None, low_open=False, optional=False):  # noqa: N802  (a type)
    """A finite float within bounds (``low_open``: strictly above ``low``); the bounds go into the schema."""
    bounds = {} if low is None else ({"gt": low} if low_open else {"ge": low})
    bounds.update({} if high is None else {"le": high})
    return _typed(Annotated[float, Field(**bounds)], lambda v: checked_number(v, low, high, low_open), optional)


def Integer(low, high, optional=False):  # noqa: N802  (a type)
    return _typed(Annotated[int, Field(ge=low, le=high)], lambda v: checked_number(v, low, high, integer=True),
                  optional)


def checked_choice(value, allowed):
    if not isinstance(value, str) or value not in allowed:
        raise refuse(f"unknown value {value!r}; allowed: {', '.join(allowed)}")
    return value


def Choice(allowed, optional=False):  # noqa: N802  (a type)
    return _typed(Literal[tuple(allowed)], lambda v: checked_choice(v, allowed), optional)


def _checked_flag(value):
    if not isinstance(value, bool):
        raise refuse(f"must be true or false, got {value!r}")
    return value


Flag = Annotated[bool, BeforeValidator(_checked_flag)]


class Section(BaseModel):
    """A mapping of known keys: anything else (or a value that is not a mapping) is one line."""

    model_config = ConfigDict(extra="forbid", validate_default=False)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, value):
        allowed = tuple(cls.model_fields)
        if not isinstance(value, dict):
            raise refuse(f"must be a mapping with keys {', '.join(allowed)}; got {type(value).__name__}")
        for key in value:
            if key not in allowed:
                raise refuse(f"unknown key; allowed: {', '.join(allowed)}", str(key))
        return value
