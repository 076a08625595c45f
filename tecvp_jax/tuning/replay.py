"""Watching a failing draw: which draws of a perturbed run failed, and the perturbation spec of a replay.

- ``failing_draws`` / ``failing_text``: the rollouts of one gain set whose status is not ``ok``, by
  scenario, slope and draw index, as the sweep's and the robustness reports list them ("failing draws:
  wheeled_slope/all 10 deg: 7 (nonfinite), 12 (fell)"), and ``replay_command``, the ``tecvp simulate`` line
  that replays one of them;
- ``read_perturbations``: the spec of ``tecvp simulate --perturbations FILE``: a config (its
  ``perturbations:`` section), a file with only that section, or the JSON output of a perturbed run
  (``summary.json``, ``robustness.json``, ``best_gains.json``: their ``perturbations`` block of samples, seed
  and each key's [low, high]); a YAML file read with ``config.read_config_file`` (at most
  ``config.MAX_CONFIG_BYTES``), a ``.json`` file with ``config.read_json_file`` (at most
  ``config.MAX_JSON_BYTES``, strict JSON), and checked by the config's own ``Perturbations`` model, so a bad
  section gets the config's one-line errors;
- ``perturb_spec``: the spec of ``tecvp simulate --perturb KEY=VALUE,... --seed S``: every key at that one
  value, one sample; draw 0 of it is the rollout, its seed decides what the values leave random (push
  direction, noise stream, payload direction, terrain phases).
"""

from __future__ import annotations

import os
import shlex

import numpy as np
from pydantic import ValidationError

from tecvp_jax._errors import TecvpError
from tecvp_jax._fields import value_text
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.sim import perturbation_keys, scenarios
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.tuning import config as config_lib
from tecvp_jax.tuning import objective as obj

PUSH_PERTURB_KEYS = tuple(f"push.{k}" for k in pert.PUSH_KEYS)
PERTURB_KEYS = (*pert.SCALAR_KEYS, *PUSH_PERTURB_KEYS)  # what --perturb sets
FAILING_SHOWN = 12  # failing draws a report line names before "... and N more"


class ReplayError(TecvpError, ValueError):
    """Bad replay input: one line naming the option."""


def _section_line(error: ValidationError) -> str:
    """``one_line`` of an error of the perturbations section alone, its path under ``perturbations``."""
    line = config_lib.one_line(error, config_lib.Perturbations)
    top = "the config: "
    return "perturbations: " + line[len(top):] if line.startswith(top) else "perturbations." + line


def config_section_of_block(section: dict) -> dict:
    """The config section of a JSON output's perturbations block {samples, seed, ranges: {key: [low, high]}}."""
    ranges = section.get("ranges")
    if not isinstance(ranges, dict):
        raise ReplayError("--perturbations: perturbations.ranges: must be a mapping of key: [low, high]")
    out = {k: v for k, v in section.items() if k != "ranges"}
    for key, value in ranges.items():
        if key in PUSH_PERTURB_KEYS and not isinstance(out.get("push", {}), dict):
            raise ReplayError(f"--perturbations: perturbations.push: must be a mapping, got {value_text(out['push'])}")
        if key in PUSH_PERTURB_KEYS:
            out.setdefault("push", {})[key.split(".", 1)[1]] = value
        else:
            out[key] = value
    return out


def read_perturbations(path: str, robot=None) -> pert.PerturbationSpec:
    """The perturbation spec of ``path`` (see the module docstring for the files it reads).

    A config that ``extends`` a recipe gives the merged section; one that says ``scale_with_robot: true`` is
    scaled to ``robot``, as a run of that config on that robot draws it.

    Args:
      path: a YAML config or perturbations file, or a ``.json`` output of a perturbed run.
      robot: a ``Robot`` to scale to; None: the paper robot's ranges, as written.

    Returns:
      The ``PerturbationSpec``.

    Raises:
      ReplayError: the file cannot be read, has no perturbations section, or a bad one (one line).
    """
    try:
        if str(path).lower().endswith(".json"):
            raw = config_lib.read_json_file(path, "JSON output of a perturbed run")
        else:
            raw, digest = config_lib.read_config_file(path)
            raw, _ = config_lib.extended(raw, digest)
    except config_lib.ConfigError as error:
        raise ReplayError(f"--perturbations: {error}") from None
    if not isinstance(raw, dict) or raw.get("perturbations") is None:
        raise ReplayError(f"--perturbations: {path} has no perturbations section (a config, a file with one, or "
                          "a perturbed run's summary.json / robustness.json)")
    try:
        section = config_lib.expand_from(raw["perturbations"], os.path.dirname(os.path.abspath(path)))
    except config_lib.ConfigError as error:
        raise ReplayError(f"--perturbations: {path}: {error}") from None
    if isinstance(section, dict) and "ranges" in section:
        section = config_section_of_block(section)
    try:
        spec = config_lib.Perturbations.model_validate(section)
        if robot is not None and spec.scale_with_robot:
            spec = config_lib.scaled_section(spec, robot)
        return spec.spec()
    except ValidationError as error:
        raise ReplayError(f"--perturbations: {path}: {_section_line(error)}") from None


def _number(text: str):
    """``text`` as an int or a float where it reads as one (else the text, for the model to refuse)."""
    text = text.strip()
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def perturb_spec(text: str, seed: int = 0) -> pert.PerturbationSpec:
    """The one-sample spec of ``--perturb KEY=VALUE,...`` with ``--seed`` ``seed`` (module docstring).

    Args:
      text: comma-separated ``KEY=VALUE`` items, KEY one of ``PERTURB_KEYS``, VALUE in the unit its name ends
        with (_m, _kg, _steps, ...; a bare factor otherwise).
      seed: the spec's seed.

    Returns:
      A ``PerturbationSpec`` of 1 sample with every given key fixed at its value.

    Raises:
      ReplayError: an item that is not KEY=VALUE, an unknown or repeated key, or a value (or seed) the
        ``Perturbations`` model refuses.
    """
    section: dict = {"samples": 1, "seed": seed}
    given = []
    for item in text.split(","):
        key, sep, value = (part.strip() for part in item.partition("="))
        if not sep or not key or not value:
            raise ReplayError(f"--perturb: {value_text(item.strip())} must be KEY=VALUE (KEY one of "
                              f"{', '.join(PERTURB_KEYS)})")
        if key not in PERTURB_KEYS:
            raise ReplayError(f"--perturb: unknown key {value_text(key)}; allowed: {', '.join(PERTURB_KEYS)}")
        if key in given:
            raise ReplayError(f"--perturb: {key} is given twice")
        given.append(key)
        if key in PUSH_PERTURB_KEYS:
            section.setdefault("push", {})[key.split(".", 1)[1]] = _number(value)
        else:
            section[key] = _number(value)
    try:
        return config_lib.Perturbations.model_validate(section).spec()
    except ValidationError as error:
        line = _section_line(error)
        if line.startswith("perturbations.seed: "):
            raise ReplayError(f"--seed: {line.split(': ', 1)[1]}") from None
        raise ReplayError(f"--perturb: {line.split('.', 1)[1]}") from None


# ---------------------------------------------------------------- failing draws

def scenario_label(name: str, variant: str | None, slope_deg: float) -> str:
    """``tripod``, or ``wheeled_slope/all 10 deg`` for the sloped scenario.

    Args:
      name: the scenario's name.
      variant: its variant, or None.
      slope_deg: its slope [deg], shown for ``wheeled_slope`` only.

    Returns:
      The label.
    """
    label = name + (f"/{variant}" if variant else "")
    return label + (f" {slope_deg:g} deg" if name == "wheeled_slope" else "")


def failing_draws(rollouts: list[dict]) -> list[dict]:
    """The entries of ``rollouts`` whose status is not ok, in their order.

    Args:
      rollouts: dicts with scenario_index (the rollout's scenario in its config's list), scenario, variant,
        slope_deg [deg], draw and status (a status name or code).

    Returns:
      {scenario_index, scenario, variant, slope_deg, draw, status (name)} per failing rollout.
    """
    out = []
    for r in rollouts:
        status = r["status"] if isinstance(r["status"], str) else obj.STATUSES[int(r["status"])]
        if status != "ok":
            out.append({"scenario_index": int(r["scenario_index"]), "scenario": r["scenario"],
                        "variant": r.get("variant"), "slope_deg": float(r["slope_deg"]), "draw": int(r["draw"]),
                        "status": status})
    return out


def failing_text(failing: list[dict], shown: int = FAILING_SHOWN) -> str:
    """``wheeled_slope/all 10 deg: 7 (nonfinite), 12 (fell); tripod: 3 (fell)``: the failing draws as one line.

    Args:
      failing: ``failing_draws`` entries.
      shown: the draws named before ``... and N more``.

    Returns:
      The line; ``none`` when every draw ended ok.
    """
    if not failing:
        return "none"
    groups: dict = {}
    for entry in failing[:shown]:
        label = scenario_label(entry["scenario"], entry["variant"], entry["slope_deg"])
        groups.setdefault(label, []).append(f"{entry['draw']} ({entry['status']})")
    text = "; ".join(f"{label}: {', '.join(items)}" for label, items in groups.items())
    return text + (f" ... and {len(failing) - shown} more" if len(failing) > shown else "")


def gains_option(gains_file: str) -> str:
    """How a replay line names the gains a robustness document records.

    Args:
      gains_file: the document's ``gains_file``: a path, or the bare name of a gain set.

    Returns:
      ``--gain-set NAME`` for a named gain set (a bare name, not a .json path), else ``--gains FILE``.
    """
    named = os.path.basename(gains_file) == gains_file and not gains_file.endswith(".json")
    return f"--gain-set {gains_file}" if named else f"--gains {gains_file}"


def reference_option(reference: str, controller: str) -> str:
    """How a replay line names a sweep's reference.

    Args:
      reference: the config's ``reference``.
      controller: ``tecvp`` or ``vmc``.

    Returns:
      ``--gain-set NAME`` where it is one of ``controller``'s named gain sets, else ``--gains FILE``.
    """
    named = gains_lib.TECVP_GAIN_SETS if controller == "tecvp" else gains_lib.VMC_GAIN_SETS
    return f"--gain-set {reference}" if reference in named else f"--gains {reference}"


def simulate_options(scenario: dict, slope_deg: float) -> dict:
    """The options of ``tecvp simulate`` that run a config's scenario entry at one slope as the config ran it.

    Args:
      scenario: the scenario entry (``config.Scenario.model_dump()``).
      slope_deg: the slope [deg] (wheeled_slope only).

    Returns:
      ``scenarios.make_scenario``'s keyword -> value, in the order a replay line gives them: ``periods`` (tripod:
      the entry's, or a config's default), ``variant`` and ``slope_deg`` (wheeled_slope), ``duration_s`` (where the
      entry cuts the horizon short).
    """
    out = {}
    if scenario["name"] == "tripod":
        out["periods"] = scenario.get("periods") or scenarios.default_config("tripod").config_periods
    if scenario["name"] == "wheeled_slope":
        out["variant"] = scenario.get("variant") or scenarios.default_config("wheeled_slope").variant
        out["slope_deg"] = float(slope_deg)
    if scenario.get("duration_s") is not None:
        out["duration_s"] = scenario["duration_s"]
    return out


def replay_command(entry: dict, scenario: dict, backend: str, perturbations_file: str, gains_option: str,
                   controller: str = "tecvp", robot_file: str | None = None) -> str:
    """The ``tecvp simulate`` line that replays the failing draw ``entry`` of the scenario ``scenario``.

    Args:
      entry: a ``failing_draws`` entry.
      scenario: the scenario entry (``config.Scenario.model_dump()``).
      backend: ``mjx`` or ``mujoco``.
      perturbations_file: the file that holds the draws' spec, as the line names it.
      gains_option: ``--gains FILE`` or ``--gain-set NAME``.
      controller: ``tecvp`` or ``vmc``.
      robot_file: the robot file the run simulated (``--robot``), or None for the paper's robot.

    Returns:
      The command line.
    """
    parts = ["tecvp simulate", scenario["name"]]
    if robot_file is not None:
        parts += ["--robot", shlex.quote(robot_file)]  # a path is the user's: one shell word, whatever it holds
    if controller != "tecvp":
        parts += ["--controller", controller]
    for key, value in simulate_options(scenario, entry["slope_deg"]).items():
        parts += [f"--{key.replace('_', '-')}", value if isinstance(value, str) else f"{value:g}"]
    parts += [gains_option, "--backend", backend, "--perturbations", perturbations_file, "--draw", str(entry["draw"])]
    return " ".join(parts)


# ---------------------------------------------------------------- what a replay shows

def draw_values(spec: pert.PerturbationSpec, draw: pert.Perturbation, draw_index: int) -> dict:
    """The values draw ``draw_index`` of ``spec`` took for the keys ``spec`` sets, for metrics.json.

    Values are in SI units; the rough ground is given as its roughness and wavelength, not its heights; float32
    values as their shortest decimal.

    Args:
      spec: the perturbation spec.
      draw: its draw ``draw_index`` (a ``Perturbation``).
      draw_index: the draw's index.

    Returns:
      Draw field name (the ``fills`` of each key, ``perturbation_keys.KEYS``; the push's also its random
      direction) -> a number or a list.
    """
    out = {}
    for key, _ in spec.ranges:
        if key in pert.TERRAIN_KEYS:
            out[key] = float(pert.draw_scalar(spec, key, draw_index))  # the draw keeps only the heights
            continue
        for field in perturbation_keys.KEYS[key].fills:
            value = np.asarray(getattr(draw, field))
            if value.dtype == np.float32:  # the shortest decimal of the float32 the loop used: 0.1, not 0.100000001
                value = np.array([float(str(v)) for v in value.ravel()]).reshape(value.shape)
            out[field] = value.tolist() if value.ndim else value.item()
    return out


def events_text(events: dict) -> str:
    """One line of a rollout's events (``sim/events.py``): ``push 0.1-0.15 s, first joint stop -, ...``.

    Args:
      events: the rollout's events (times in s, None where it did not happen).

    Returns:
      The line.
    """
    def at(t, name=None):
        return "-" if t is None else f"{t:g} s" + (f" ({name})" if name else "")

    push = events["push_s"]
    return ", ".join([f"push {'-' if push is None else f'{push[0]:g}-{push[1]:g} s'}",
                      f"first joint stop {at(events['first_joint_stop_s'], events['first_joint_stop_joint'])}",
                      f"first slip {at(events['first_slip_s'], events['first_slip_contact'])}",
                      f"first non-finite {at(events['first_nonfinite_s'])}"])
