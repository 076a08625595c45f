"""What ``tecvp identify`` fits and how: the perturbation keys it can fit (``Key``: bounds, nominal, scale), the
names ``--params`` takes and what they expand to; the fit's settings are ``settings.Settings``."""

from __future__ import annotations

from typing import NamedTuple

from tecvp_jax._errors import TecvpError
from tecvp_jax.model import robot
from tecvp_jax.sim import perturbation_keys


class IdentifyError(TecvpError, ValueError):
    """Bad input to the fit (one line) or nothing identifiable."""


class Key(NamedTuple):
    """A fit parameter: its perturbation key, search bounds, nominal value and scale (the finite-difference
    step is ``FD_FRACTION`` of the scale)."""

    name: str
    low: float
    high: float
    nominal: float
    scale: float


# what `--params` takes, in the order its refusals list them (each an ``asked_as`` of perturbation_keys.KEYS)
ASKABLE = ("payload_kg", "payload_offset_xy_m", "friction", "joint_damping_scale", "joint_armature_scale",
           "motor_strength_scale", "latency_steps", "link_length_error_m")
_IDENTIFIED = {name: k.identified for name, k in perturbation_keys.KEYS.items() if k.identified is not None}
# the fit's continuous parameters (the latency is profiled over whole steps)
_KEYS = {name: Key(name, i.low, i.high, i.nominal, i.scale) for name, i in _IDENTIFIED.items() if i.scale is not None}
# an askable name that is not itself a key -> the keys it asks for
EXPANDS = {asked: tuple(name for name, i in _IDENTIFIED.items() if i.asked_as == asked)
           for asked in dict.fromkeys(i.asked_as for name, i in _IDENTIFIED.items() if i.asked_as != name)}
# the parameters released only once the others have converged (their valley with the payload is narrow)
GEOMETRY = tuple(name for name, i in _IDENTIFIED.items() if i.late)


def fit_keys(asked: list[str], per_leg: bool) -> tuple[list[str], bool]:
    """The fit's parameters of ``--params``.

    ``payload_offset_xy_m`` and ``link_length_error_m`` expand to their components; with ``per_leg`` each link
    length error is one parameter per leg (``<key>.<leg>``).

    Args:
      asked: the keys ``parse_params`` returned.
      per_leg: fit the thigh and shank length errors leg by leg.

    Returns:
      (the continuous parameter names, whether ``latency_steps`` is profiled).
    """
    names, latency = [], False
    for key in asked:
        if key == "latency_steps":
            latency = True
            continue
        for name in EXPANDS.get(key, (key,)):
            if per_leg and name in ("thigh_length_error_m", "shank_length_error_m"):
                names += [f"{name}.{leg}" for leg in robot.LEG_NAMES]
            else:
                names.append(name)
    return names, latency


def key_of(name: str) -> Key:
    """The ``Key`` of a parameter name, per-leg names (``<key>.<leg>``) included.

    Args:
      name: a name ``fit_keys`` returned.

    Returns:
      Its key's bounds, nominal and scale, under ``name``.
    """
    base = name.split(".")[0]
    k = _KEYS[base]
    return k._replace(name=name)


def parse_params(text: str) -> list[str]:
    """``--params KEY[,KEY...]`` checked: known keys, none twice.

    Args:
      text: the option's text.

    Returns:
      The keys, in the order given (each one of ``ASKABLE``).

    Raises:
      IdentifyError: no key, an unknown key or a key given twice.
    """
    keys = [k.strip() for k in text.split(",") if k.strip()]
    if not keys:
        raise IdentifyError(f"--params: give at least one of {', '.join(ASKABLE)}")
    for k in keys:
        if k not in ASKABLE:
            raise IdentifyError(f"--params: unknown key {k!r}; allowed: {', '.join(ASKABLE)}")
    if len(set(keys)) != len(keys):
        raise IdentifyError("--params: a key is given twice")
    return keys
