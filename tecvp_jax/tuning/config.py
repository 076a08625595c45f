"""Experiment configs (YAML) as typed models (pydantic v2): schema, defaults and validation, all before
anything is compiled. The rest of the code reads a config as attributes (``cfg.sampler.seed``,
``cfg.sample_count``, ``cfg.tune.es.sigma``); ``tecvp schema`` prints the JSON Schema of a config file
(``configs/tecvp-config.schema.json``), which editors with the YAML language server use for completion and
checking when a file starts with ``# yaml-language-server: $schema=<path to that file>``.

A config is a mapping with these keys (every key is optional; the defaults are the models' own):

    name: tripod_grid              # default: the file's stem
    controller: tecvp              # tecvp | vmc
    backend: mjx                   # mjx (JAX, differentiable, accelerators) | mujoco (C MuJoCo, fastest on
                                   # CPUs; the same JAX controller; not for tune.method autodiff)
    scenarios:                     # list (default: one tripod period)
      - name: tripod               # tripod | switching | wheeled_slope        (required)
        periods: 1                 # tripod: gait periods (2 s each, after a 0.5 s settle)
        variant: all               # wheeled_slope: all | one_side | one_side_active
        duration_s: 1.0            # optional: cut the horizon short (0 < duration <= the plan's length)
        weight: 1.0                # > 0: each of its scenarios' (each slope's) weight in the weighted mean
                                   # of objective.scenario_aggregate (not split over the slopes)
    slopes_deg: [0, 5, 10, 15]     # or {start: 0, stop: 15, count: 4}; only wheeled_slope meets a slope,
                                   # the flat scenarios run once per gain set (slope 0)
    held_out_slopes_deg: [2.5, 7.5]  # optional: slopes never tuned on, for the final comparison
    gain_space:
      base: tuned                  # named gain set or a gains file (relative to the config): every
                                   # element that is not searched keeps its value
      parameters:                  # list (may be empty: the sweep then evaluates the base alone)
        - gain: K                  # tecvp: K Kd Kk Kdf Kkf Ks Kds Kks; vmc: Kvmck Kvmcd Kdf Kkf
          elements: [0, 1, 2, 3]   # default: every element of the vector
          tied: true               # true: one value for all listed elements; false: one dimension each
          low: 5.0                 # bounds (> 0), absolute; or relative to the base gain set's value:
          high: 200.0              # span: 100 (base / 100 .. base x 100) or factors: [0.2, 5] (base x 0.2 .. x 5)
          scale: log               # log | linear (how samplers spread points; tuners work in log space)
    sampler: {type: grid, points: 4, seed: 0}   # grid: points per dimension; random and sobol:
                                                 # {type: sobol, count: 64, seed: 0}, gain sets drawn
    objective:
      weights: {x_rmse_m: 100, ...}          # see tuning/objective.py for every term
      active_wheel_min_force_n: 50.0
      passive_wheel_band_n: [20.0, 300.0]
      fall_penalty: 10.0
      scenario_aggregate: mean     # mean (weighted by the entries' weights) | worst: how a gain set's
                                   # scenarios (entry x slope) combine (tuning/risk.py)
      aggregate: {method: cvar, alpha: 0.2}  # with perturbations only: mean | worst | cvar over each
                                   # scenario's draws (default mean, alpha 0.2)
      min_success_rate: 1.0        # with perturbations only: a set with a lower share of ok draws on any
                                   # scenario ranks after the rest
    perturbations: {samples: 8, seed: 0, payload_kg: {low: 0, high: 15}, ...}   # docs/robustness.md;
                                   # scale_with_robot: true: the ranges are the paper robot's, scaled to
                                   # the robot (masses and forces x weight, lengths x size)
    early_stop: false              # mujoco backend: a rollout that fell stops being stepped (same status)
    extends: mission               # optional: this file changes a shipped recipe (tuning/recipes/)
    validation: {top_k: 5, samples: 16, seed: 1}   # sweep only, needs perturbations: the top_k gain sets
                                   # re-run on samples fresh draws (default perturbations.samples) of seed
                                   # (not perturbations.seed), ranked again; best_gains.json is that best
    batch_size: 32                 # rollouts per compiled batch (1-4096)
    top_k: 10
    reference: table3              # gain set shown as the paper's row in reports
    output: runs/<name>            # output folder, relative to this config and inside its folder (default:
                                   # sweeps/<name> in the working directory; --out wins) (docs/files.md)
    executor: local                # local | ray (the command line's --executor and --ray-address win)
    ray: {address: 127.0.0.1:6379, cpus_per_worker: 1, max_chunk_retries: 3}   # docs/cluster.md
    tune:                          # for `tecvp tune` only
      method: es                   # es | cmaes | autodiff
      iterations: 30
      seed: 0
      start: {gain_set: table3, factor: 1.0}   # or {file: gains.json, factor: 1}: every element x factor;
                                   # elements not searched keep these values while tuning
      optimizer: {name: adam, learning_rate: 0.2, decay_to: 1.0}   # adam | sgd | adabelief | rmsprop;
                                   # decay_to < 1: cosine decay of the learning rate to that fraction
      es: {population: 16, sigma: 0.3, sigma_decay_to: 1.0, fitness_shaping: centered_ranks,  # or none
           backtrack: true}        # a falling centre returns to the best gain set (fresh optimizer moments)
      autodiff: {horizon_steps: 200, clip_norm: 1.0}
      compare_cmaes: false         # es only: also run CMA-ES with the same start, sigma and budget
      compare_es: false            # cmaes only: also run ES (the same, the other way round)
      compare_sweep: null          # a sweep's summary.json (same scenarios and objective): its best in the report
      resample: never              # never | every_iteration (needs perturbations): iteration i (1-based)
                                   # evaluates on draws [(i - 1) * samples, i * samples) of perturbations.seed
      validation: {samples: 8, seed: 1, candidates: 4, finalists: 3, max_delay_ms: 20}   # optional:
                                   # the candidates re-evaluated on these draws, the best there exported
      test: {samples: 8, seed: 2}  # optional: the exported set evaluated once on held-out draws
      constraints: {min_success_rate: 0.9, min_delay_margin_ms: 2, min_routh_margin: 1.5}   # optional,
                                   # each key optional; checked on the validation draws (needs validation),
                                   # and the exported set's verdict on the test draws
      ranking: status              # or feasibility_first: the worst scenario's success-rate shortfall first
      cmaes: {implementation: builtin, restarts: 0, lr_adapt: false}   # or cmaes (the package, IPOP)
      halving: {first_samples: 1, keep: 0.5}   # cmaes: each generation raced over its draws
      screen: {count: 31, first_samples: 1, keep: 0.5, seed: 0}   # a Sobol screen before the tuner

A wrong or missing field raises ``ConfigError`` with one line: the field's path and what is allowed.

Every config is a file from others, its cost bounded before any work: a regular file of at most
``MAX_CONFIG_BYTES`` read by ``_fields.read_yaml_file`` (SafeLoader tags only; duplicate keys, aliases and
deep nesting refused while parsing), lists bounded (``MAX_SLOPES``, ``MAX_SCENARIOS``, ``MAX_PARAMETERS``),
each rollout at most ``sim.scenarios.MAX_HORIZON_S`` of simulated time and at least one control step, and the
whole run at most ``MAX_RUN_ROLLOUTS`` rollouts and ``MAX_RUN_STEPS`` simulated steps (``experiment.run_cost``). The JSON
files it names (``perturbations: {from: identified.json}``, ``tune.compare_sweep``) are read by
``read_json_file`` (at most ``MAX_JSON_BYTES``, strict JSON) and checked key by key before use.

How it is built (the shared machinery is ``tecvp_jax._fields``): pydantic validates. Every section is a
``Section`` (``extra="forbid"``); every field is typed with the annotated types of ``_fields`` (``Number``,
``Integer``, ``Choice``, ``Flag``: pydantic's own constraints, which also go into the JSON Schema); a spread
(``{low, high}``) and a slope range (``{start, stop, count}``) are sections of their own in a tagged union, and
so are the sampler (``GridSampler`` or ``DrawnSampler``, by ``type``) and the tune start (``GainSetStart`` or
``FileStart``, by the key it gives). ``_fields.one_line`` writes pydantic's errors as the one-line messages. A
validated config is frozen plain data: defaults that depend on other keys are filled into the raw mapping before
validation (``Config._fill_defaults``), checks across fields sit in each model's ``model_validator(mode="after")``,
and values derived from the data alone are properties (``Config.sample_count``, ``Config.validation_spec``). The
robot, gain sets and files a config names are read once, after validation, by ``experiment.resolve``, which
returns the ``Experiment`` every command runs.

Adding a section (``perturbations:``, say) is one new class and one field::

    class Perturbations(Section):
        delay_steps: Integer(0, 100) = 0
        ...

    class Config(Section):
        ...
        perturbations: Perturbations = Field(default_factory=Perturbations)

The JSON Schema, the one-line errors and the unknown-key check follow from it; regenerate the committed
schema with ``tecvp schema > configs/tecvp-config.schema.json`` (``tests/test_config_schema.py`` fails
until it is current).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.resources
import json
import math
import os
import re
import typing
from typing import Annotated, Any

import numpy as np
from pydantic import (
    AfterValidator,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    PlainSerializer,
    Strict,
    Tag,
    ValidationError,
    ValidationInfo,
    create_model,
    model_serializer,
    model_validator,
)

from tecvp_jax._errors import TecvpError
from tecvp_jax._fields import (  # noqa: F401  (shared with model/robot_file.py)
    FLOAT32_MAX,
    Choice,
    Flag,
    Integer,
    Number,
    Refusal,
    Section,
    bounds_text,
    field_path,
    one_line,
    read_yaml_file,
    refuse,
    value_text,
)
from tecvp_jax._files import parse_json, read_input_bytes, short_list
from tecvp_jax.model import terrain as terrain_lib
from tecvp_jax.sim import perturbation_keys
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.sim import scenarios as scenarios_lib
from tecvp_jax.store import identified_io
from tecvp_jax.tuning import gain_space as gs
from tecvp_jax.tuning import objective as objective_lib
from tecvp_jax.tuning import risk
from tecvp_jax.tuning.defaults import default_robustness_config, scaled_perturbations

MAX_BATCH = 4096
MAX_ROLLOUTS = 1_000_000  # gain sets one sampler draws
MAX_CONFIG_BYTES = 1 << 20  # a config file (a few kilobytes in practice)
MAX_JSON_BYTES = 64 << 20  # a JSON file a config or --perturbations names (identified.json, summary.json, ...)
MAX_SLOPES = 1000  # slopes of slopes_deg or held_out_slopes_deg (a list or {start, stop, count})
MAX_SCENARIOS = 100  # entries of scenarios
MAX_PARAMETERS = 100  # entries of gain_space.parameters
MAX_SPAN = 1e6  # a relative bound's span: base / span .. base x span
MAX_NAME_CHARS = 100  # the config's name
MAX_RUN_ROLLOUTS = 10_000_000  # rollouts of one sweep or tune (gain sets x scenarios x slopes x draws)
MAX_RUN_STEPS = 10**11  # simulated control steps of one sweep or tune (its rollouts x their steps)
MAX_SEED = 2**31 - 1
TUNE_METHODS = ("es", "cmaes", "autodiff")
RECIPES = ("mission",)  # tecvp_jax/tuning/recipes/<name>.yaml (configs/mission.yaml is a copy)
CMAES_IMPLEMENTATIONS = ("builtin", "cmaes")
RANKINGS = ("status", "feasibility_first")
DELAY_MARGIN_ROBOTS = ("validation_draws", "nominal")  # Constraints.delay_margin_on
RESAMPLE = ("never", "every_iteration")
OPTIMIZERS = ("adam", "sgd", "adabelief", "rmsprop")
FITNESS_SHAPING = ("centered_ranks", "none")
BACKENDS = ("mjx", "mujoco")
GAIN_NAMES = tuple(dict.fromkeys(name for layout in gs.LAYOUTS.values() for _, name, _ in layout))
GAIN_LENGTHS = {name: length for layout in gs.LAYOUTS.values() for _, name, length in layout}
SCHEMA_ID = "tecvp-config.schema.json"


class ConfigError(TecvpError, ValueError):
    """A config error: one line naming the field and what is allowed."""


Seed = Integer(0, MAX_SEED)


Slope = Number(0.0, terrain_lib.MAX_SLOPE_DEG)


class SlopeRange(Section):
    """``count`` slopes spread evenly from ``start`` to ``stop`` [deg]."""

    start: Slope
    stop: Slope
    count: Integer(1, MAX_SLOPES)

    @model_validator(mode="after")
    def _ordered(self):
        if self.stop < self.start:
            raise refuse(f"stop {self.stop:g} is below start {self.start:g}")
        return self

    def values(self) -> list[float]:
        start, stop, count = self.start, self.stop, self.count
        return [start + (stop - start) * i / max(count - 1, 1) for i in range(count)] if count > 1 else [start]


SLOPE_FORMS = ("list of slopes in degrees", "{start, stop, count}")  # the tags name the forms in the refusals


def _slope_form(value):
    return SLOPE_FORMS[1] if isinstance(value, dict) else (SLOPE_FORMS[0] if isinstance(value, list) else None)


def _slope_values(allow_empty: bool):
    """The slopes of either form, as a list: distinct, and (``allow_empty`` False) at least one."""
    def check(value):
        values = value.values() if isinstance(value, SlopeRange) else value
        if not values and not allow_empty:
            raise refuse("is empty; give at least one slope in degrees")
        if len(set(values)) != len(values):
            raise refuse(f"lists a slope twice: {short_list(values)}")
        return values
    return AfterValidator(check)


def Slopes(allow_empty: bool):  # noqa: N802  (a type)
    """A list of distinct slopes in degrees, or ``{start, stop, count}`` spread evenly (a list after validation)."""
    items = Annotated[list[Slope], Field(max_length=MAX_SLOPES), Tag(SLOPE_FORMS[0])]
    if not allow_empty:  # in the schema only: the check above says "is empty" in its own words
        items = Annotated[items, Field(json_schema_extra={"minItems": 1})]
    return Annotated[items | Annotated[SlopeRange, Tag(SLOPE_FORMS[1])], Discriminator(_slope_form),
                     _slope_values(allow_empty)]


# ---------------------------------------------------------------- sections



class Scenario(Section):
    # one scenarios: entry; what it leaves out takes the scenario's defaults (sim/scenarios.py default_config).
    # model_dump() is its form in the outputs: periods and variant only where they apply (tripod, wheeled_slope)
    name: Choice(scenarios_lib.SCENARIOS)
    periods: Integer(1, scenarios_lib.max_periods(), optional=True) = Field(
        None, exclude_if=lambda v: v is None,
        description=f"tripod only: gait periods (default {scenarios_lib.default_config('tripod').config_periods})")
    variant: Choice(scenarios_lib.WHEELED_VARIANTS, optional=True) = Field(
        None, exclude_if=lambda v: v is None,
        description="wheeled_slope only: which wheels meet the slope "
                    f"(default {scenarios_lib.default_config('wheeled_slope').variant})")
    duration_s: Number(0.0, scenarios_lib.MAX_HORIZON_S, low_open=True, optional=True) = Field(
        None, description="cut the horizon short: one control step <= duration <= the plan's length [s]")
    weight: Number(0.0, low_open=True) = Field(
        1.0, description="weight of each of its scenarios (each slope) in objective.scenario_aggregate mean")

    @model_validator(mode="before")
    @classmethod
    def _scenario_defaults(cls, data):
        """A tripod's ``periods`` and a wheeled_slope's ``variant`` left out: the scenario's default."""
        if not isinstance(data, dict) or data.get("name") not in scenarios_lib.SCENARIOS:
            return data
        defaults = scenarios_lib.default_config(data["name"])
        for key, owner, default in (("periods", "tripod", defaults.config_periods),
                                    ("variant", "wheeled_slope", defaults.variant)):
            if data["name"] == owner and data.get(key) is None:
                data = {**data, key: default}
        return data

    @model_validator(mode="after")
    def _applies(self):
        for key, owner in (("periods", "tripod"), ("variant", "wheeled_slope")):
            if key in self.model_fields_set and self.name != owner:
                raise refuse(f"applies to the {owner} scenario only", key)
        if self.duration_s is not None:
            length = scenarios_lib.plan_length_s(self.name, self.periods)
            if self.duration_s > length:
                raise refuse(f"must be {bounds_text(0.0, length, low_open=True)}, got {value_text(self.duration_s)}",
                             "duration_s")
        return self


class Parameter(Section):
    gain: Choice(GAIN_NAMES) = Field(description="tecvp: K Kd Kk Kdf Kkf Ks Kds Kks; vmc: Kvmck Kvmcd Kdf Kkf")
    elements: Annotated[list[Annotated[int, Strict()]], Field(min_length=1, max_length=max(GAIN_LENGTHS.values()))] \
        | None = Field(
        None, description="indices of the gain vector searched (default: every element)")
    tied: Flag = Field(True, description="one value for all listed elements (false: one dimension each)")
    low: Number(0.0, low_open=True, optional=True) = Field(None, description="absolute lower bound (with high)")
    high: Number(0.0, low_open=True, optional=True) = Field(None, description="absolute upper bound (with low)")
    span: Number(1.0, MAX_SPAN, low_open=True, optional=True) = Field(
        None, description="relative bounds: base / span .. base x span (the base gain set's value)")
    factors: Annotated[list[Number(0.0, low_open=True)], Field(min_length=2, max_length=2)] | None = Field(
        None, description="relative bounds: [a, b] for base x a .. base x b (a < b)")
    scale: Choice(gs.SCALES) = Field("log", description="how samplers spread points; tuners work in log space")

    @model_validator(mode="before")
    @classmethod
    def _every_element(cls, data):
        """``elements`` left out: every element of the gain."""
        if isinstance(data, dict) and data.get("elements") is None and isinstance(data.get("gain"), str) \
                and data["gain"] in GAIN_LENGTHS:
            data = {**data, "elements": list(range(GAIN_LENGTHS[data["gain"]]))}
        return data

    @model_validator(mode="after")
    def _consistent(self):
        length = GAIN_LENGTHS[self.gain]
        for e in self.elements:
            if not 0 <= e < length:
                raise refuse(f"{self.gain} has elements 0-{length - 1}, got {value_text(e)}", "elements")
        if len(set(self.elements)) != len(self.elements):
            raise refuse(f"lists an element twice: {short_list(self.elements)}", "elements")
        forms = [name for name, given in (("low and high", self.low is not None or self.high is not None),
                                          ("span", self.span is not None), ("factors", self.factors is not None))
                 if given]
        if len(forms) != 1:
            raise refuse("give the bounds one way: low and high (absolute), span (base / span .. base x span) or "
                         f"factors ([a, b]: base x a .. base x b), got {' and '.join(forms) or 'none'}")
        if forms == ["low and high"]:
            if self.low is None or self.high is None:
                raise refuse("give both low and high (or span, or factors)", "high" if self.high is None else "low")
            if not self.low < self.high:
                raise refuse(f"low {self.low:g} must be below high {self.high:g}")
        if self.factors is not None and not self.factors[0] < self.factors[1]:
            raise refuse(f"[a, b] needs a < b, got {short_list(self.factors)}", "factors")
        return self

    @property
    def relative(self) -> str | None:
        """``span`` or ``factors`` where the bounds are relative to the base gain set, else None."""
        return "span" if self.span is not None else "factors" if self.factors is not None else None

    def bounds(self, base_value: float | None) -> tuple[float, float]:
        """(low, high) of this parameter around ``base_value`` (the base gain set's value of its first element;
        unused for absolute bounds; None before the base is read: nan for relative bounds)."""
        if self.relative is None:
            return self.low, self.high
        if base_value is None:
            return math.nan, math.nan
        if self.span is not None:
            return base_value / self.span, base_value * self.span
        return base_value * self.factors[0], base_value * self.factors[1]


class GainSpaceSection(Section):
    base: str | None = Field(None, description="named gain set or gains file (.json, relative to the config); "
                                               "default: tuned (tecvp) or table4 (vmc)")
    parameters: Annotated[list[Parameter], Field(max_length=MAX_PARAMETERS)] = Field(default_factory=list)


class _Sampler(Section):
    """What every sampler has: its ``type`` (which picks the model) and its seed."""

    type: str
    seed: Seed = 0

    @model_serializer(mode="wrap")
    def _both_sizes(self, handler) -> dict:
        """The outputs' form: ``{type, seed, points, count}``, the size this type does not use None."""
        return {**dict.fromkeys(("type", "seed", "points", "count")), **handler(self)}


class GridSampler(_Sampler):
    """A full grid of ``points`` per searched dimension."""

    type: typing.Literal["grid"] = "grid"
    points: Integer(1, 1000) = Field(4, description="points per dimension")
    count: typing.ClassVar[None] = None


class DrawnSampler(_Sampler):
    """``count`` gain sets drawn: uniformly at random or from a scrambled Sobol sequence."""

    type: Choice([kind for kind in gs.SAMPLERS if kind != "grid"])
    count: Integer(1, MAX_ROLLOUTS) = Field(64, description="gain sets drawn")
    points: typing.ClassVar[None] = None


def _sampler_type(value):
    """A sampler's tag: its type (grid when it gives none); None for a value that is not a mapping."""
    return value.get("type", "grid") if isinstance(value, dict) else getattr(value, "type", None)


def _known_type(value):
    """A sampler mapping's type is one of ``gs.SAMPLERS`` (before it picks the model)."""
    kind = _sampler_type(value)
    if isinstance(value, dict) and not (isinstance(kind, str) and kind in gs.SAMPLERS):
        raise refuse(f"unknown value {value_text(kind)}; allowed: {', '.join(gs.SAMPLERS)}", "type")
    return value


# {type: grid, points} or {type: random | sobol, count}; a size the type does not use is an unknown key
SAMPLER_MODELS = {kind: GridSampler if kind == "grid" else DrawnSampler for kind in gs.SAMPLERS}
Sampler = Annotated[typing.Union[tuple(Annotated[model, Tag(kind)] for kind, model in SAMPLER_MODELS.items())],
                    Discriminator(_sampler_type), BeforeValidator(_known_type)]


# objective.weights: one non-negative weight per objective term, its default objective.DEFAULT_WEIGHTS's (declared there)
Weights = create_model("Weights", __base__=Section, __module__=__name__,
                       **{term: (Number(0.0), weight) for term, weight in objective_lib.DEFAULT_WEIGHTS.items()})


def _band(value):
    if not value[0] < value[1]:
        raise refuse(f"low {value[0]:g} must be below high {value[1]:g}")
    return value


class Aggregate(Section):
    method: Choice(risk.METHODS) = Field("mean", description="how each (gain set, scenario, slope)'s "
                                                                         "draws are reduced (tuning/risk.py)")
    alpha: Number(0.0, 1.0, low_open=True) = Field(0.2, description="cvar: the share of worst draws averaged")


class Objective(Section):
    weights: Weights = Field(default_factory=Weights)
    active_wheel_min_force_n: Number(0.0, low_open=True) = objective_lib.DEFAULT_SPEC["active_wheel_min_force_n"]
    passive_wheel_band_n: Annotated[list[Number(0.0, low_open=True)], Field(min_length=2, max_length=2),
                                    AfterValidator(_band)] = Field(
        default_factory=lambda: list(objective_lib.DEFAULT_SPEC["passive_wheel_band_n"]))
    fall_penalty: Number(0.0) = objective_lib.DEFAULT_SPEC["fall_penalty"]
    aggregate: Aggregate | None = Field(None, description="with perturbations only: mean | worst | cvar over the "
                                                          "draws (default mean)")
    min_success_rate: Number(0.0, 1.0, optional=True) = Field(
        None, description="with perturbations only: gain sets with a lower share of ok draws on any scenario "
                          "(entry and slope) rank last (default 1.0)")
    scenario_aggregate: Choice(risk.SCENARIO_METHODS) = Field(
        "mean", description="how a gain set's scenarios (entry and slope) combine: mean (weighted by each "
                            "entry's weight) or worst (tuning/risk.py)")

    def as_spec(self) -> dict:
        """The plain spec that ``objective.objective_terms`` reads and the JSON outputs record (with the risk
        settings of a perturbed run)."""
        spec = {"weights": {k: getattr(self.weights, k) for k in objective_lib.WEIGHT_TERMS},
                "active_wheel_min_force_n": self.active_wheel_min_force_n,
                "passive_wheel_band_n": list(self.passive_wheel_band_n), "fall_penalty": self.fall_penalty,
                "scenario_aggregate": self.scenario_aggregate}
        if self.aggregate is not None:
            spec["aggregate"] = self.aggregate.model_dump()
            spec["min_success_rate"] = self.min_success_rate
        return spec


SPREAD_FORMS = ("number", "{low, high}", "[low, high]")  # the tags name the forms in the refusals


def _spread_form(value):
    if isinstance(value, dict):
        return SPREAD_FORMS[1]
    if isinstance(value, (list, tuple)):  # the form of the JSON outputs' perturbations block
        return SPREAD_FORMS[2]
    return SPREAD_FORMS[0] if isinstance(value, (int, float, str)) and not isinstance(value, bool) else None


def _spread_ends(value):
    """A number, ``{low, high}`` or ``[low, high]`` as (low, high), low not above high."""
    if isinstance(value, Section):
        value = (value.low, value.high)
    low, high = value if isinstance(value, (list, tuple)) else (value, value)
    if low > high:
        raise refuse(f"low {low:g} must not exceed high {high:g}")
    return (low, high)


@functools.cache
def _spread_range(low, high, integer):
    """The ``{low, high}`` section of a spread within [low, high] (one model per bounds, named after them)."""
    end = Integer(low, high) if integer else Number(low, high)
    name = f"{'Int' if integer else ''}Range_{low:g}_{high:g}".replace("-", "m").replace(".", "p").replace("+", "")
    return create_model(name, __base__=Section, __doc__="uniform between low and high", low=(end, ...),
                        high=(end, ...))


def Spread(low, high, integer=False, description=""):  # noqa: N802  (a type)
    """A perturbation key: a number, {low, high} (uniform) or [low, high] within [low, high]; None when absent."""
    end = Integer(low, high) if integer else Number(low, high)
    forms = (Annotated[end, Tag(SPREAD_FORMS[0])], Annotated[_spread_range(low, high, integer), Tag(SPREAD_FORMS[1])],
             Annotated[list[end], Field(min_length=2, max_length=2), Tag(SPREAD_FORMS[2])])
    spread = Annotated[typing.Union[forms], Discriminator(_spread_form), AfterValidator(_spread_ends),
                       PlainSerializer(lambda ends: ends)]  # (low, high): a tuple, whichever form it came in
    return Annotated[spread | None, Field(description=description)]


MAX_SAMPLES = 10_000


def _spread_of(key: perturbation_keys.PerturbationKey):
    """The ``Spread`` type of a key of ``perturbation_keys.KEYS``: its bounds, integer or not, its description."""
    return Spread(key.low, key.high, integer=key.integer, description=key.description)


# a push: section names its force; its duration and start default to their nominal values
Push = create_model("Push", __base__=Section, **{
    k.name.removeprefix("push."): (_spread_of(k), ... if k.name == "push.force_n" else (k.nominal, k.nominal))
    for k in perturbation_keys.KEYS.values() if k.group == "push"})


class _PerturbationsSection(Section):
    """Uncertainty drawn per rollout (``sim/perturbations.py``); every value a number or {low, high}."""

    samples: Integer(1, MAX_SAMPLES) = Field(description="draws per gain set x scenario x slope, the same for every "
                                                         "gain set")
    seed: Seed = 0

    @model_validator(mode="after")
    def _wavelength_needs_bumps(self):
        if self.terrain_wavelength_m is not None and self.terrain_roughness_m is None:
            raise refuse("needs terrain_roughness_m (the height of the bumps)", "terrain_wavelength_m")
        return self

    def spec(self):
        """The ``perturbations.PerturbationSpec`` of this section."""

        ranges = {k: getattr(self, k) for k in pert.SCALAR_KEYS if getattr(self, k) is not None}
        if self.push is not None:
            ranges["push"] = {sub: getattr(self.push, sub) for sub in pert.PUSH_KEYS}
        return pert.make_spec(self.samples, self.seed, ranges)


def _key_fields() -> dict:
    """The fields of the keys of ``perturbation_keys.KEYS``, in its order, the push keys as one ``push`` section."""
    fields = {}
    for name, k in perturbation_keys.KEYS.items():
        if k.group == "push":
            fields.setdefault("push", (Push | None, None))
        else:
            fields[name] = (_spread_of(k), None)
    return fields


Perturbations = create_model(
    "Perturbations", __base__=_PerturbationsSection, __doc__=_PerturbationsSection.__doc__, **_key_fields(),
    scale_with_robot=(Flag, Field(False, description="the ranges are the paper robot's: on another robot, masses "
                                                     "and forces scale with its weight, lengths with its size "
                                                     "(docs/robot.md)")))


def ranges_from_identified(doc: dict, widen: float) -> tuple[dict, list]:
    """({key: (low, high)}, notes) of an ``identified.json`` document (``identify/export.py``'s docstring): value
    +- widen x half-width of each identified key, per-leg keys as their legs' envelope, the latency in whole
    steps; an unidentified key keeps ``tecvp robustness``'s default range where it has one."""

    guessed = default_robustness_config()["perturbations"]
    ranges, notes = {}, []
    for name, entry in doc.get("parameters", {}).items():
        key = name.split(".")[0]
        if not entry.get("identifiable"):
            if key in guessed and key not in ranges:
                g = guessed[key]
                ranges[key] = (g["low"], g["high"]) if isinstance(g, dict) else (g, g)
                notes.append(f"{key}: not identifiable from the logs; tecvp robustness's default range kept")
            else:
                notes.append(f"{key}: not identifiable from the logs; left out")
            continue
        value = float(entry["value"])
        if key == "latency_steps":
            half = max((entry["high95"] - entry["low95"]) / 2.0, 0.5)
            low, high = int(math.floor(value - widen * half)), int(math.ceil(value + widen * half))
        else:
            half = float(entry["half_width95"])
            low, high = value - widen * half, value + widen * half
        bounds = perturbation_keys.KEYS[key]  # what a config allows
        low, high = max(low, bounds.low), min(high, bounds.high)
        if key in ranges:  # another leg of a per-leg key: the envelope
            low, high = min(low, ranges[key][0]), max(high, ranges[key][1])
        ranges[key] = (low, high)
    return ranges, notes


def read_json_file(path: str, what: str, error: type[Exception] | None = None, max_bytes: int = MAX_JSON_BYTES):
    """Read and parse a JSON file from others with a bounded cost.

    Args:
      path: the file.
      what: what it should be, for the message ("sweep summary.json").
      error: the exception class raised, with one line naming ``path`` (default ``ConfigError``).
      max_bytes: the largest file accepted [bytes].

    Returns:
      The parsed JSON of a regular file of at most ``max_bytes`` (``_files.read_input_bytes``), strict
      (``_files.parse_json``: no duplicate keys, NaN or nesting deeper than 32).
    """
    error = ConfigError if error is None else error
    return parse_json(read_input_bytes(path, what, error, max_bytes), path, error)


def check_identified(doc, where: str) -> dict:
    """``doc`` (a parsed identified.json) checked for what ``ranges_from_identified`` reads
    (``identified_io.check_identified``); anything else is one ``ConfigError`` line starting with ``where``."""
    return identified_io.check_identified(doc, where, ConfigError)


def read_identified(path: str) -> dict:
    """The parsed ``identified.json`` at ``path``, at most ``MAX_JSON_BYTES``, checked
    (``identified_io.read_identified``), or one ConfigError line naming the file and the key."""
    return identified_io.read_identified(path, "perturbations.from", ConfigError, MAX_JSON_BYTES)


def expand_from(section, config_dir: str = "."):
    """A ``perturbations:`` section in the form ``{from: DIR/identified.json, widen: 2, [samples, seed, other
    keys]}`` as the plain section: the identified ranges (``ranges_from_identified``), then the keys it gives
    itself (they win); ``samples`` defaults to ``perturbation_keys.IDENTIFIED_SAMPLES``. Any other section is returned as it is. ``from`` is read
    relative to the config's folder."""
    if not isinstance(section, dict) or "from" not in section:
        if isinstance(section, dict) and "widen" in section:
            raise ConfigError("perturbations.widen: applies to the form {from: DIR/identified.json, widen: W} only")
        return section
    source = section["from"]
    if not isinstance(source, str) or not source:
        raise ConfigError("perturbations.from: must be the path of an identified.json (tecvp identify --out DIR)")
    widen = section.get("widen", perturbation_keys.IDENTIFIED_WIDEN)
    if isinstance(widen, bool) or not isinstance(widen, (int, float)) or not 0 <= widen <= 100:
        raise ConfigError(f"perturbations.widen: must be a number in [0, 100], got {value_text(widen)}")
    path = source if os.path.isabs(source) else os.path.join(config_dir, source)
    ranges, _ = ranges_from_identified(read_identified(path), float(widen))
    out = {"samples": perturbation_keys.IDENTIFIED_SAMPLES, "seed": 0}
    out.update({k: [lo, hi] for k, (lo, hi) in ranges.items()})
    out.update({k: v for k, v in section.items() if k not in ("from", "widen")})
    return out


class SweepValidation(Section):
    """``tecvp sweep`` only: re-evaluate the sweep's top gain sets on fresh draws and name the best from those."""

    top_k: Integer(1, 1000) = Field(5, description="how many of the sweep's best gain sets are re-evaluated")
    samples: Integer(1, MAX_SAMPLES, optional=True) = Field(
        None, description="fresh draws per gain set x scenario x slope (default: perturbations.samples)")
    seed: Seed = Field(description="seed of the fresh draws: must differ from perturbations.seed")


EXECUTORS = ("local", "ray")
_ADDRESS = re.compile(r"^[A-Za-z0-9_.\-]+:[0-9]{1,5}$")


def check_ray_address(value):
    """``HOST:PORT`` of a Ray head (``ray start --head --port PORT``), or ``auto`` (Ray's own lookup)."""
    if value is None or value == "auto" or (isinstance(value, str) and _ADDRESS.match(value)):
        return value
    raise refuse(f"must be HOST:PORT (or auto), got {value_text(value)}")


class Ray(Section):
    """Where and how ``executor: ray`` runs (``tuning/executor.py``, the optional extra ``[ray]``)."""

    address: Annotated[str | None, BeforeValidator(check_ray_address)] = Field(
        None, description="HOST:PORT of the cluster's head (ray start --head); none: a local Ray instance for the run")
    cpus_per_worker: Integer(1, 1024) = Field(1, description="CPUs of each worker actor (its C MuJoCo threads)")
    max_chunk_retries: Integer(0, 100) = Field(3, description="how often a chunk whose worker died is sent again")


class _Start(Section):
    """Where tuning starts: a named gain set or a gains file (the other key absent or null), x ``factor``."""

    gain_set: str | None
    file: str | None
    factor: Number(0.0, low_open=True) = Field(1.0, description="every element x factor")

    @property
    def source_key(self) -> str:
        return "gain_set" if self.gain_set is not None else "file"


def _gains_file(value):
    if not value.endswith(".json"):
        raise refuse(f"must be a gains file ending in .json, got {value_text(value)}")
    return value


class GainSetStart(_Start):
    """Start from a named gain set, x factor."""

    gain_set: str = Field(description="named gain set to start from")
    file: None = None


class FileStart(_Start):
    """Start from a gains file, x factor."""

    gain_set: None = None
    file: Annotated[str, AfterValidator(_gains_file)] = Field(description="or a gains file (.json, relative to the "
                                                                           "config)")


START_SOURCES = ("gain_set", "file")


def _start_source(value):
    """A start's tag: the one key of ``START_SOURCES`` it gives a value (None: none or both, or not a mapping)."""
    given = [key for key in START_SOURCES
             if (value.get(key) if isinstance(value, dict) else getattr(value, key, None)) is not None]
    return given[0] if len(given) == 1 else None


# exactly one source: {gain_set, factor} or {file, factor}
Start = Annotated[Annotated[GainSetStart, Tag("gain_set")] | Annotated[FileStart, Tag("file")],
                  Discriminator(_start_source)]


class Optimizer(Section):
    name: Choice(OPTIMIZERS) = "adam"
    learning_rate: Number(0.0, 100.0, low_open=True) = 0.2
    decay_to: Number(0.0, 1.0) = Field(1.0, description="< 1: cosine decay of the learning rate to this fraction")


class Es(Section):
    population: Integer(2, 4096) = Field(16, description="es: antithetic pairs (even); cmaes asks population + 1")
    sigma: Number(0.0, 10.0, low_open=True) = 0.3
    sigma_decay_to: Number(0.0, 1.0, low_open=True) = 1.0
    fitness_shaping: Choice(FITNESS_SHAPING) = "centered_ranks"
    backtrack: Flag = Field(True, description="a falling centre returns to the best gain set")


class Autodiff(Section):
    horizon_steps: Integer(1, 100000) = 200
    clip_norm: Number(0.0, low_open=True) = 1.0


class Draws(Section):
    """A set of perturbation draws of the config's ranges with its own seed (docs/tune.md)."""

    samples: Integer(1, MAX_SAMPLES) = Field(description="draws per gain set x scenario x slope")
    seed: Seed = Field(description="must differ from perturbations.seed and the other sets' seeds")


MAX_DELAY_MS = 20  # the delay search (tuning/robustness.py) ends here [ms], in steps of the robot's control period


class TuneValidation(Draws):
    candidates: Integer(1, 64) = Field(4, description="per tuner: the best points by tuning objective re-evaluated "
                                                      "(with the final centre)")
    finalists: Integer(1, 64) = Field(3, description="min_delay_margin_ms: the top candidates on validation whose "
                                                     "delay margin is measured")
    max_delay_ms: Integer(0, MAX_DELAY_MS) = Field(MAX_DELAY_MS, description="the delay search ends here (a margin "
                                                                           "found there is at least this)")




class Constraints(Section):
    """Hard constraints on the exported gain set, checked on the validation draws."""

    min_success_rate: Number(0.0, 1.0, optional=True) = Field(
        None, description="the worst scenario's (entry and slope's) share of validation draws ok")
    min_delay_margin_ms: Number(0.0, MAX_DELAY_MS, optional=True) = Field(
        None, description="control delay [ms] up to which the validation success rate holds (tecvp robustness)")
    delay_margin_on: Choice(DELAY_MARGIN_ROBOTS) = Field(
        "validation_draws", description="validation_draws: the largest control delay up to which the validation "
                                        "draws' success rate holds; nominal: up to which the nominal robot ends ok "
                                        "on every scenario and slope (tecvp robustness's delay margin)")
    min_routh_margin: Number(0.0, optional=True) = Field(None, description="Routh margin of the tripod height loop "
                                                                           "(control/stability.py; tecvp only)")


class Halving(Section):
    """Successive halving over draws (``tuning/halving.py``): a rung's better ``keep`` share goes on to twice the
    draws, the last rung every draw."""

    first_samples: Integer(1, MAX_SAMPLES) = Field(description="draws per scenario of the first rung")
    keep: Number(0.0, 1.0, low_open=True) = Field(0.5, description="share of a rung that goes on (< 1)")

    @model_validator(mode="after")
    def _below_one(self):
        if not self.keep < 1.0:
            raise refuse(f"must be below 1 (a share that goes on), got {self.keep:g}", "keep")
        return self


class Screen(Halving):
    """A global first look before the tuner: ``count`` scrambled-Sobol points of the box (and the start), raced
    over the tuning draws; the tuner starts from the best."""

    count: Integer(1, 4096) = Field(description="Sobol points of the gain box (the start is raced with them)")
    seed: Seed = Field(0, description="of the Sobol points")


class Stage(Screen):
    """One family of gains searched alone before the screen and the tuner: ``count`` scrambled-Sobol points of
    its part of the box (every other dimension held at the start) and the start, raced over the draws on the
    scenarios the family acts on; its best joins the start of what follows."""

    name: Annotated[str, BeforeValidator(_name_text)] = Field(description="a label for the report and history")
    gains: Annotated[list[Choice(GAIN_NAMES)], Field(min_length=1, max_length=len(GAIN_NAMES))] = Field(
        description="the gains searched (each a gain_space.parameters entry's gain)")
    scenarios: Annotated[list[Choice(scenarios_lib.SCENARIOS)], Field(min_length=1, max_length=len(
        scenarios_lib.SCENARIOS))] = Field(description="the scenario names evaluated (every entry of each name)")


class CmaesOptions(Section):
    """Which CMA-ES ``method: cmaes`` runs."""

    implementation: Choice(CMAES_IMPLEMENTATIONS) = Field(
        "builtin", description="builtin (tuners.py, numpy) or cmaes (the cmaes package, with IPOP restarts)")
    restarts: Integer(0, 6) = Field(0, description="cmaes only: IPOP restarts, each with twice the population")
    lr_adapt: Flag = Field(False, description="cmaes only: the library's learning-rate adaptation (noisy objectives)")


class Tune(Section):
    method: Choice(TUNE_METHODS) = "es"
    iterations: Integer(1, 100000) = 30
    seed: Seed = 0
    start: Start = Field(default_factory=lambda: GainSetStart(gain_set="table3"))
    optimizer: Optimizer = Field(default_factory=Optimizer)
    es: Es = Field(default_factory=Es)
    autodiff: Autodiff = Field(default_factory=Autodiff)
    compare_cmaes: Flag = Field(False, description="es only: also run CMA-ES with the same start and budget")
    compare_es: Flag = Field(False, description="cmaes only: also run ES with the same start and budget")
    compare_sweep: str | None = Field(None, description="a sweep's summary.json: its best in the report")
    resample: Choice(RESAMPLE) = Field("never", description="every_iteration: fresh perturbation draws each "
                                                            "iteration (needs perturbations)")
    validation: TuneValidation | None = Field(None, description="draws the candidates are re-evaluated and chosen on")
    test: Draws | None = Field(None, description="held-out draws the exported set is evaluated on once")
    constraints: Constraints | None = Field(None, description="hard constraints, checked on the validation draws")
    ranking: Choice(RANKINGS) = Field("status", description="status: the worst status first; feasibility_first: the "
                                                           "worst scenario's success-rate shortfall first (needs "
                                                           "perturbations), then status, then objective")
    cmaes: CmaesOptions = Field(default_factory=CmaesOptions)
    halving: Halving | None = Field(None, description="cmaes only: each iteration races its population over its draws")
    screen: Screen | None = Field(None, description="a Sobol screen of the box, raced over the draws, before the tuner")
    tuning_perturbations: dict[str, Any] | None = Field(
        None, description="ranges that replace the perturbations section's for the tuning draws only (stages, screen, "
                          "generations), e.g. {latency_steps: {low: 0, high: 4}}: a wider mix to tune on than the "
                          "one validation and test hold the gains to; keys the section gives, widened only")
    stages: Annotated[list[Stage], Field(max_length=8)] = Field(
        default_factory=list, description="gain families screened alone, in order, before the screen and the tuner")
    at_delay_bound: Flag = Field(False, description="also tune on the nominal robot with its control delay at "
                                                    "constraints.min_delay_margin_ms: one more tuning draw per "
                                                    "scenario (the second of every race), counted in its success "
                                                    "rate and objective")

    @model_validator(mode="after")
    def _comparisons(self):
        for key, needs in (("compare_cmaes", "es"), ("compare_es", "cmaes")):
            if getattr(self, key) and self.method != needs:
                raise refuse(f"needs method {needs} (the comparison uses the same population budget), "
                             f"got method {self.method}", key)
        if self.resample != "never" and self.method == "autodiff":
            raise refuse("applies to methods es and cmaes (the autodiff program compiles its draws in)", "resample")
        if self.constraints is not None and self.validation is None:
            raise refuse("needs tune.validation (the constraints are checked on the validation draws)",
                         "constraints")
        if self.es.population % 2 and "es" in self.phases:
            raise refuse(f"must be even for method es (antithetic pairs), got {self.es.population}", "es", "population")
        if self.halving is not None and self.method != "cmaes":
            raise refuse(f"needs method cmaes (ES's gradient estimate needs every row on every draw), got method "
                         f"{self.method}", "halving")
        if self.screen is not None and self.method == "autodiff":
            raise refuse("applies to methods es and cmaes", "screen")
        if self.at_delay_bound and (self.constraints is None or self.constraints.min_delay_margin_ms is None
                                    or self.method == "autodiff"):
            raise refuse("needs tune.constraints.min_delay_margin_ms (the delay it tunes at) and method es or cmaes",
                         "at_delay_bound")
        if self.cmaes.implementation == "builtin" and (self.cmaes.restarts or self.cmaes.lr_adapt):
            raise refuse("restarts and lr_adapt need implementation cmaes (the cmaes package)", "cmaes")
        return self

    @property
    def phases(self) -> list[str]:
        """The tuners this run runs, the configured method first."""
        return [self.method] + (["cmaes"] if self.compare_cmaes else []) + (["es"] if self.compare_es else [])


def _name_text(value):
    if value is not None and (not isinstance(value, str) or not value or len(value) > MAX_NAME_CHARS
                              or not all(ch.isalnum() or ch in "_-." for ch in value) or value.startswith(".")):
        raise refuse(f"must be a non-empty string of letters, digits, '_', '-', '.' (at most {MAX_NAME_CHARS}, not "
                     f"starting with '.': it names the folder sweeps/<name>), got {value_text(value)}")
    return value


def _output_text(value):
    if value is not None and (not isinstance(value, str) or not value):
        raise refuse(f"must be a folder path, got {value_text(value)}")
    return value


class Config(Section):
    """One experiment: what to simulate, which gains to search and how to score them."""

    model_config = ConfigDict(extra="forbid", title="tecvp-jax experiment config")

    name: Annotated[str | None, BeforeValidator(_name_text)] = Field(None, description="default: the file's stem")
    controller: Choice(scenarios_lib.CONTROLLERS) = "tecvp"
    backend: Choice(BACKENDS) = Field("mjx", description="mjx (JAX, differentiable) or mujoco (C MuJoCo)")
    scenarios: Annotated[list[Scenario], Field(min_length=1, max_length=MAX_SCENARIOS)] = Field(
        default_factory=lambda: [Scenario(name="tripod")])
    slopes_deg: Slopes(allow_empty=False) = Field(default_factory=lambda: [0.0], description="or {start, stop, count}")
    held_out_slopes_deg: Slopes(allow_empty=True) = Field(default_factory=list, description="never tuned on")
    gain_space: GainSpaceSection = Field(default_factory=GainSpaceSection)
    sampler: Sampler = Field(default_factory=GridSampler)
    objective: Objective = Field(default_factory=Objective)
    batch_size: Integer(1, MAX_BATCH) = Field(32, description="rollouts per compiled batch")
    top_k: Integer(1, 1000) = 10
    reference: str = Field(
        "table3", description="gain set shown as the paper's row in reports")
    output: Annotated[str | None, BeforeValidator(_output_text)] = Field(
        None, description="output folder, relative to the config's folder and inside it (default: sweeps/<name> in "
                          "the working directory; --out wins)")
    tune: Tune | None = Field(None, description="for `tecvp tune` only")
    perturbations: Perturbations | None = Field(None, description="uncertainty drawn per rollout (optional)")
    executor: Choice(EXECUTORS) = Field("local", description="where chunks run: local (this process) or ray "
                                                             "(a Ray cluster; the command line's --executor wins)")
    ray: Ray | None = Field(None, description="the Ray executor's settings (optional)")
    validation: SweepValidation | None = Field(None, description="tecvp sweep only: re-rank the top gain sets on fresh "
                                                            "draws (needs perturbations)")
    robot: str | None = Field(None, description="robot file (schema tecvp-robot/1, relative to the config; default: "
                                                "the paper's robot); the command line's --robot wins")
    early_stop: Flag = Field(False, description="backend mujoco: a rollout that fell stops being stepped (its status "
                                                "and criteria are the full run's; a fallen robot that would turn "
                                                "non-finite later reports fell; progress_ratio is where it fell)")
    extends: Choice(RECIPES, optional=True) = Field(
        None, description="a shipped recipe this config changes (mission): the recipe's keys, this file's mappings "
                          "merged into them key by key, its other values (lists included) in place of the recipe's")
    @model_validator(mode="before")
    @classmethod
    def _fill_defaults(cls, data, info: ValidationInfo):
        """The defaults that depend on other keys or on the command, filled into the raw mapping before it is
        validated: ``name`` (the file's stem), an empty ``tune`` section for ``tecvp tune``, the risk settings of a
        perturbed run (``objective.aggregate``, ``objective.min_success_rate``) and ``validation.samples``
        (``perturbations.samples``)."""
        if not isinstance(data, dict):
            return data
        context = info.context or {}
        data = dict(data)
        if data.get("name") is None:
            data["name"] = context.get("name") or "config"
        if data.get("tune") is None and context.get("need_tune"):
            data["tune"] = {}
        perturbations = data.get("perturbations")
        if perturbations is None:
            return data
        objective = data.get("objective", {})
        if isinstance(objective, dict):
            objective = dict(objective)
            if objective.get("aggregate") is None:
                objective["aggregate"] = {}
            if objective.get("min_success_rate") is None:
                objective["min_success_rate"] = 1.0
            data["objective"] = objective
        validation = data.get("validation")
        samples = perturbations.get("samples") if isinstance(perturbations, dict) else getattr(
            perturbations, "samples", None)
        if isinstance(validation, dict) and validation.get("samples") is None and samples is not None:
            data["validation"] = {**validation, "samples": samples}
        return data

    @model_validator(mode="after")
    def _checks(self, info: ValidationInfo):
        """Checks across sections: scenarios and slopes not repeated, the sampler's total bounded, the risk, tune,
        scenario weight and validation settings consistent. The gain sets and files a config names are read
        when it is resolved (``experiment.resolve``)."""
        need_tune = bool((info.context or {}).get("need_tune"))
        keys = [(s.name, s.variant, s.periods, s.duration_s) for s in self.scenarios]
        if len(set(keys)) != len(keys):
            raise refuse("lists the same scenario twice", "scenarios")
        overlap = set(self.slopes_deg) & set(self.held_out_slopes_deg)
        if overlap:
            raise refuse(f"must not repeat tuning slopes, found {short_list(sorted(overlap))}", "held_out_slopes_deg")
        dims = self.searched_dimensions()
        total = self.sample_count
        if total > MAX_ROLLOUTS:
            raise refuse(f"draws {value_text(total)} gain sets; at most {MAX_ROLLOUTS}", "sampler")
        self._check_risk()
        if self.tune is not None:
            self._check_tune(dims)
        self._check_scenario_weights()
        self._check_validation(need_tune)
        return self

    def searched_dimensions(self, base_flat=None) -> list[gs.Dimension]:
        """The searched dimensions of ``gain_space.parameters`` (``dimensions``).

        Args:
          base_flat: (layout.size,) the base gain set that relative bounds scale; None: relative bounds are nan.

        Returns:
          One ``gain_space.Dimension`` per tied group or element.
        """
        return dimensions(self.gain_space.parameters, gs.GainLayout(self.controller), base_flat)

    @property
    def sample_count(self) -> int:
        """Gain sets the sampler draws: ``points ** dims`` on a grid, ``count`` otherwise, 1 when no dimension is
        searched."""
        dims = self.searched_dimensions()
        if not dims:
            return 1
        return self.sampler.points ** len(dims) if self.sampler.type == "grid" else self.sampler.count

    @property
    def output_folder(self) -> str:
        """The output folder: ``output`` as written, else ``sweeps/<name>`` (relative to the working directory)."""
        return self.output if self.output is not None else os.path.join("sweeps", self.name)

    @property
    def base_gain_set(self) -> str:
        """``gain_space.base``, or the controller's default: tuned (tecvp) or table4 (vmc)."""
        if self.gain_space.base is not None:
            return self.gain_space.base
        return "tuned" if self.controller == "tecvp" else "table4"

    def _check_scenario_weights(self):
        """The autodiff tuner differentiates the plain mean over scenarios: refuse weights or worst with it."""
        if self.tune is None or self.tune.method != "autodiff":
            return
        why = "tune.method autodiff differentiates the plain mean over scenarios"
        if self.objective.scenario_aggregate != "mean":
            raise refuse(f"{why}; allowed with it: mean (or use method es)", "objective", "scenario_aggregate")
        for i, s in enumerate(self.scenarios):
            if s.weight != 1.0:
                raise refuse(f"{why}; allowed with it: 1 (or use method es), got {s.weight:g}", "scenarios", i,
                             "weight")

    def _check_validation(self, need_tune: bool):
        """Validation re-draws the perturbations: it needs them, a seed of its own, and a sweep."""
        v = self.validation
        if v is None:
            return
        if need_tune:
            raise refuse("applies to `tecvp sweep` only (tune scores on its own draws)", "validation")
        if self.perturbations is None:
            raise refuse("needs a perturbations section: validation re-evaluates the top gain sets on fresh draws "
                         "of it", "validation")
        if v.seed == self.perturbations.seed:
            raise refuse(f"must differ from perturbations.seed ({v.seed}): validation needs draws the sweep did not "
                         "rank on", "validation", "seed")

    @property
    def validation_spec(self):
        """The ``PerturbationSpec`` of the validation draws: the perturbation ranges with the validation's
        seed and samples (None without a validation section)."""
        if self.validation is None:
            return None
        return self.perturbations.model_copy(update={"seed": self.validation.seed,
                                                     "samples": self.validation.samples}).spec()

    def _check_risk(self):
        """The risk settings of the objective exist with perturbations only."""
        if self.perturbations is None:
            for key in ("aggregate", "min_success_rate"):
                if getattr(self.objective, key) is not None:
                    raise refuse("applies to perturbed runs only: add a perturbations section", "objective", key)

    def _check_tune(self, dims):
        t = self.tune
        if not dims:
            raise refuse("is empty; tuning needs at least one gain parameter", "gain_space", "parameters")
        if t.method == "autodiff" and self.backend != "mjx":
            raise refuse(f"tune.method autodiff needs backend mjx (C MuJoCo is not differentiable), "
                         f"got {self.backend!r}", "backend")
        self._check_tune_draws(dims)

    def _check_tune_draws(self, dims):
        """resample, validation and test need perturbations; the three sets of draws must be disjoint (each
        its own seed); constraints on stability margins need a TeCVP controller."""
        t, p = self.tune, self.perturbations
        used = {"resample": t.resample != "never", "validation": t.validation is not None, "test": t.test is not None,
                "ranking": t.ranking != "status", "halving": t.halving is not None, "screen": t.screen is not None,
                "at_delay_bound": t.at_delay_bound}
        for key, on in used.items():
            if on and p is None:
                raise refuse("needs a perturbations section (its ranges are drawn)", "tune", key)
        seeds = [("perturbations.seed", p.seed if p is not None else None)]
        for key in ("validation", "test"):
            block = getattr(t, key)
            if block is None:
                continue
            for other, seed in seeds:
                if block.seed == seed:
                    raise refuse(f"must differ from {other} ({seed}): the {key} draws would repeat those draws",
                                 "tune", key, "seed")
            seeds.append((f"tune.{key}.seed", block.seed))
        for key in ("halving", "screen"):
            block = getattr(t, key)
            if block is not None and block.first_samples > p.samples:
                raise refuse(f"must be at most perturbations.samples ({p.samples}), got {block.first_samples}", "tune",
                             key, "first_samples")
        self._check_stages(dims)
        self.tuning_section_spec()
        c = t.constraints
        if c is not None and c.min_routh_margin is not None and self.controller != "tecvp":
            raise refuse(f"applies to controller tecvp only (the Routh margin of its stance loop), got "
                         f"{self.controller}", "tune", "constraints", "min_routh_margin")

    def tuning_section_spec(self, section=None, base=None, robot=None):
        """The spec of the tuning draws: the perturbations section with ``tune.tuning_perturbations``'s ranges.

        Args:
          section: the perturbations section as written (default: this config's).
          base: the spec every tuning range must hold (default: this config's perturbations section's: the
            validation and test draws run through the same program).
          robot: a ``model.robot.Robot`` the ranges are scaled to when the section says ``scale_with_robot``, or
            None.

        Returns:
          The ``PerturbationSpec`` of the tuning draws, or None without ``tune.tuning_perturbations``.

        Raises:
          Refusal: a key the section does not give, a range that leaves the allowed ones or does not hold
            ``base``'s.
        """
        t = self.tune
        p = self.perturbations if section is None else section
        if t is None or t.tuning_perturbations is None:
            return None
        if p is None:
            raise refuse("needs a perturbations section (it widens its ranges)", "tune", "tuning_perturbations")
        base = self.perturbations.spec() if base is None else base
        given = p.model_dump(mode="json", exclude_none=True)
        for key, value in t.tuning_perturbations.items():
            if key in ("samples", "seed", "scale_with_robot") or key not in given:
                allowed = sorted(k for k in given if k not in ("samples", "seed", "scale_with_robot"))
                raise refuse(f"must be a range the perturbations section gives (allowed: {short_list(allowed)})",
                             "tune", "tuning_perturbations", key)
        raw = merged(given, t.tuning_perturbations)
        if robot is not None and p.scale_with_robot:
            raw = scaled_perturbations(raw, robot)
        try:
            spec = Perturbations.model_validate(raw).spec()
        except ValidationError as error:
            raise refuse(one_line(error, Perturbations), "tune", "tuning_perturbations") from None
        for key, r in base.ranges:
            w = spec.get(key)
            if not (np.all(np.asarray(w.low) <= np.asarray(r.low)) and np.all(np.asarray(r.high) <= np.asarray(w.high))):
                raise refuse(f"must hold the section's range ({_range_text(r)}), got {_range_text(w)}: validation and "
                             "test draw from it", "tune", "tuning_perturbations", key.split(".")[0])
        return spec

    def _check_stages(self, dims):
        """Each stage screens gains the gain space searches, on scenarios the config runs, under a screen."""
        t = self.tune
        if t.stages and self.perturbations is None:
            raise refuse("needs a perturbations section (a stage races over its draws)", "tune", "stages")
        searched = {d.gain for d in dims}
        run = {s.name for s in self.scenarios}
        names = [st.name for st in t.stages]
        for i, st in enumerate(t.stages):
            if st.name in names[:i]:
                raise refuse(f"repeats the stage name {st.name!r}", "tune", "stages", i, "name")
            for key, wanted, have, what in (("gains", st.gains, searched, "gain_space.parameters"),
                                            ("scenarios", st.scenarios, run, "scenarios")):
                missing = [x for x in wanted if x not in have]
                if missing:
                    raise refuse(f"names {short_list(missing)}, not in {what} (allowed: {short_list(sorted(have))})",
                                 "tune", "stages", i, key)
                if len(set(wanted)) != len(wanted):
                    raise refuse("lists a name twice", "tune", "stages", i, key)
            if st.first_samples > self.perturbations.samples:
                raise refuse(f"must be at most perturbations.samples ({self.perturbations.samples}), got "
                             f"{st.first_samples}", "tune", "stages", i, "first_samples")


FIELDS = tuple(Config.model_fields)


def scaled_section(section: Perturbations, robot) -> Perturbations:
    """A perturbations section with its ranges scaled to ``robot``.

    Args:
      section: the section as validated.
      robot: a ``model.robot.Robot``.

    Returns:
      The section with masses and forces x the robot's weight scale, lengths x its size scale
      (``defaults.scaled_perturbations``).

    Raises:
      pydantic.ValidationError: the scaled ranges leave the allowed ones.
    """
    return Perturbations.model_validate(scaled_perturbations(section.model_dump(mode="json", exclude_none=True),
                                                             robot))


def dimensions(parameters: list[Parameter], layout: gs.GainLayout, base_flat=None) -> list[gs.Dimension]:
    """The searched dimensions of ``parameters`` (one per tied group or per element).

    Args:
      parameters: the config's ``gain_space.parameters``.
      layout: the controller's flat gain layout.
      base_flat: (layout.size,) the base gain set, which relative bounds (``span``, ``factors``) scale; None
        before it is read (relative bounds are then nan).

    Returns:
      One ``gain_space.Dimension`` per tied group or element, its bounds in the gains' units. A relative bound
      on a base value that is not positive, or past float32's range, is refused (``Refusal`` naming the field).
    """
    dims, used = [], set()
    for i, param in enumerate(parameters):
        where = ("gain_space", "parameters", i)
        if param.gain not in layout.names:
            raise refuse(f"unknown value {param.gain!r}; allowed: {', '.join(layout.names)}", *where, "gain")
        length = layout.slices[param.gain].stop - layout.slices[param.gain].start
        start = layout.slices[param.gain].start
        for e in param.elements:
            if (param.gain, e) in used:
                raise refuse(f"{param.gain}{e} is already searched by another parameter", *where, "elements")
            used.add((param.gain, e))
        groups = [param.elements] if param.tied else [[e] for e in param.elements]
        for group in groups:
            base_value = None if base_flat is None else float(base_flat[start + group[0]])
            if param.relative is not None and base_value is not None and not base_value > 0.0:
                raise refuse(f"{param.gain}{group[0]} is {base_value:g} in the base gain set: a relative bound needs "
                             "a positive base value; give low and high", *where, param.relative)
            low, high = param.bounds(base_value)
            if param.relative is not None and base_value is not None and not high <= FLOAT32_MAX:
                raise refuse(f"takes {param.gain} to {high:.6g}, past float32's {FLOAT32_MAX:.6g}", *where,
                             param.relative)
            if len(group) == length and length > 1:
                label = param.gain
            elif len(group) == 1:
                label = f"{param.gain}{group[0]}" if length > 1 else param.gain
            else:
                label = f"{param.gain}[{','.join(map(str, group))}]"
            dims.append(gs.Dimension(label, param.gain, tuple(start + e for e in group), low, high, param.scale, i,
                                     param.relative))
    return dims


# ---------------------------------------------------------------- entry points

def json_schema() -> dict:
    """The JSON Schema of a config file (``tecvp schema``)."""
    schema = Config.model_json_schema()
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": SCHEMA_ID, **schema}


def schema_text() -> str:
    """The JSON Schema as the committed file holds it (indented, sorted keys, final newline)."""
    return json.dumps(json_schema(), indent=2, sort_keys=True) + "\n"


def refuse_empty(raw):
    """An empty file (or one of comments only) parses to None: it would silently run the base gain set alone."""
    if raw is None or raw == {}:
        raise ConfigError("the config: is empty; give at least scenarios and gain_space.parameters (run "
                          "`tecvp sweep` without a file for the default sweep)")


def canonical_text(raw) -> str:
    return json.dumps(raw, sort_keys=True, separators=(",", ":"), default=str)


def recipe_path(name: str) -> str:
    """The file of shipped recipe ``name`` (one of ``RECIPES``)."""

    return str(importlib.resources.files("tecvp_jax.tuning") / "recipes" / f"{name}.yaml")


def _range_text(r) -> str:
    """A ``perturbations.Range`` as a refusal shows it: ``0-2`` (each bound in 6 digits, arrays flattened)."""
    low, high = (np.asarray(x, np.float64).ravel() for x in (r.low, r.high))
    return "/".join(f"{a:g}" if a == b else f"{a:g}-{b:g}" for a, b in zip(low, high))


def merged(base: dict, changes: dict) -> dict:
    """``base`` with ``changes``: mappings merged key by key (recursively), any other value replaced."""
    out = dict(base)
    for key, value in changes.items():
        out[key] = merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def extended(raw, digest: str) -> tuple[Any, str]:
    """(``raw`` merged onto the recipe its ``extends`` names, a digest of both files) or ``raw`` as it is.
    The recipe's ``name`` is left out (the file's stem names the run unless the file gives one)."""
    if not isinstance(raw, dict) or raw.get("extends") is None:
        return raw, digest
    name = raw["extends"]
    if not isinstance(name, str) or name not in RECIPES:
        raise ConfigError(f"extends: unknown recipe {value_text(name)}; allowed: {', '.join(RECIPES)}")
    recipe, recipe_digest = read_config_file(recipe_path(name))
    recipe = {k: v for k, v in recipe.items() if k != "name"}
    return merged(recipe, raw), hashlib.sha256(f"{digest}+{name}:{recipe_digest}".encode()).hexdigest()


def read_config_file(path: str):
    """(parsed YAML, sha256 of the file's bytes) of ``path``: a regular file of at most ``MAX_CONFIG_BYTES``
    (``_fields.read_yaml_file``); a file that cannot be read or parsed is a one-line ``ConfigError`` (with the
    line of a YAML error)."""
    return read_yaml_file(path, "config", ConfigError, MAX_CONFIG_BYTES)
