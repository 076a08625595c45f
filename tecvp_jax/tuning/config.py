"""Experiment configs (YAML): schema, defaults and validation, all before anything is compiled.

A config is a mapping with these keys (defaults in ``DEFAULTS``; every key is optional except where noted):

    name: tripod_grid              # default: the file's stem
    controller: tecvp              # tecvp | vmc
    backend: mjx                   # mjx (JAX, differentiable, accelerators) | mujoco (C MuJoCo, fastest on
                                   # CPUs; the same JAX controller; not for tune.method autodiff)
    scenarios:                     # list (default: one tripod period)
      - name: tripod               # tripod | switching | wheeled_slope        (required)
        periods: 1                 # tripod: gait periods (2 s each, after a 0.5 s settle)
        variant: all               # wheeled_slope: all | one_side | one_side_active
        duration_s: 1.0            # optional: cut the horizon short (0 < duration <= the plan's length)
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
          low: 5.0                 # bounds (> 0)
          high: 200.0
          scale: log               # log | linear (how samplers spread points; tuners work in log space)
    sampler: {type: grid, points: 8, count: 256, seed: 0}   # grid uses points per dimension,
                                                            # random and sobol use count
    objective:
      weights: {x_rmse_m: 100, ...}          # see tuning/objective.py for every term
      active_wheel_min_force_n: 50.0
      passive_wheel_band_n: [20.0, 300.0]
      fall_penalty: 10.0
    batch_size: 32                 # rollouts per compiled batch (1-4096)
    top_k: 10
    reference: table3              # gain set shown as the paper's row in reports
    output: sweeps/<name>          # default output folder (relative to the working directory)
    tune:                          # for `tecvp tune` only (defaults in TUNE_DEFAULTS)
      method: es                   # es | autodiff
      iterations: 30
      seed: 0
      start: {gain_set: table3, factor: 0.1}   # or {file: gains.json, factor: 1}: every element x factor;
                                   # elements not searched keep these values while tuning
      optimizer: {name: adam, learning_rate: 0.2, decay_to: 1.0}   # adam | sgd | adabelief | rmsprop;
                                   # decay_to < 1: cosine decay of the learning rate to that fraction
      es: {population: 16, sigma: 0.3, sigma_decay_to: 1.0, fitness_shaping: centered_ranks,  # or none
           backtrack: true}        # a falling centre returns to the best gain set (fresh optimizer moments)
      autodiff: {horizon_steps: 200, clip_norm: 1.0}
      compare_cmaes: false         # es only: also run CMA-ES with the same start, sigma and budget
      compare_sweep: null          # a sweep's summary.json (same scenarios and objective): its best in the report

A wrong or missing field raises ``ConfigError`` with one line: the field's path and what is allowed.
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
from typing import Any

from tecvp_jax.model import terrain as terrain_lib
from tecvp_jax.sim import scenarios as scenarios_lib
from tecvp_jax.tuning import gain_space as gs
from tecvp_jax.tuning import objective as objective_lib

MAX_BATCH = 4096
MAX_ROLLOUTS = 1_000_000
TUNE_METHODS = ("es", "autodiff")
OPTIMIZERS = ("adam", "sgd", "adabelief", "rmsprop")
FITNESS_SHAPING = ("centered_ranks", "none")
BACKENDS = ("mjx", "mujoco")


class ConfigError(ValueError):
    """A config error: one line naming the field and what is allowed."""


DEFAULTS: dict[str, Any] = {
    "name": None,
    "controller": "tecvp",
    "backend": "mjx",
    "scenarios": [{"name": "tripod", "periods": 1}],
    "slopes_deg": [0.0],
    "held_out_slopes_deg": [],
    "gain_space": {"base": None, "parameters": []},
    "sampler": {"type": "grid", "points": 4, "count": 64, "seed": 0},
    "objective": {},
    "batch_size": 32,
    "top_k": 10,
    "reference": "table3",
    "output": None,
    "tune": None,
}
TUNE_DEFAULTS: dict[str, Any] = {
    "method": "es",
    "iterations": 30,
    "seed": 0,
    "start": {"gain_set": "table3", "factor": 1.0},  # or {"file": path, "factor": f}
    "optimizer": {"name": "adam", "learning_rate": 0.2, "decay_to": 1.0},
    "es": {"population": 16, "sigma": 0.3, "sigma_decay_to": 1.0, "fitness_shaping": "centered_ranks",
           "backtrack": True},
    "autodiff": {"horizon_steps": 200, "clip_norm": 1.0},
    "compare_cmaes": False,
    "compare_sweep": None,  # path of a sweep's summary.json (relative to the config): its best, in the report
}


def default_sweep_config() -> dict:
    """The embedded default (``tecvp sweep`` with no file): a 4 x 4 log grid over stance K and Kk, one
    tripod period on flat ground, 16 gain sets plus the paper's reference (about a minute on 2 cores)."""
    return {
        "name": "default_tripod_grid",
        "scenarios": [{"name": "tripod", "periods": 1}],
        "slopes_deg": [0.0],
        "gain_space": {"base": "tuned", "parameters": [
            {"gain": "K", "low": 10.0, "high": 80.0, "scale": "log"},
            {"gain": "Kk", "low": 5000.0, "high": 40000.0, "scale": "log"},
        ]},
        "sampler": {"type": "grid", "points": 4},
        "batch_size": 17,
        "output": "out/sweep",
    }


# ---------------------------------------------------------------- helpers

def _fail(field, message):
    raise ConfigError(f"{field or 'the config'}: {message}")


def _mapping(value, field, allowed_keys):
    if not isinstance(value, dict):
        _fail(field, f"must be a mapping with keys {', '.join(allowed_keys)}; got {type(value).__name__}")
    for key in value:
        if key not in allowed_keys:
            _fail(f"{field}.{key}" if field else key, f"unknown key; allowed: {', '.join(allowed_keys)}")
    return value


def _number(value, field, low=None, high=None, low_open=False, integer=False):
    if isinstance(value, str) and not integer:  # PyYAML reads 1.0e5 (no sign in the exponent) as a string
        try:
            value = float(value) if any(c.isdigit() for c in value) else value
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "an integer" if integer else "a number"
        _fail(field, f"must be {kind}, got {value!r}")
    if not math.isfinite(value):  # before the integer test: int(inf) raises
        _fail(field, f"must be finite, got {value!r}")
    if integer and int(value) != value:
        _fail(field, f"must be an integer, got {value!r}")
    if low is not None and (value <= low if low_open else value < low):
        _fail(field, f"must be {'>' if low_open else '>='} {low:g}" + (f" and <= {high:g}" if high is not None else "")
              + f", got {value!r}")
    if high is not None and value > high:
        low_text = f"{'>' if low_open else '>='} {low:g} and " if low is not None else ""
        _fail(field, f"must be {low_text}<= {high:g}, got {value!r}")
    return int(value) if integer else float(value)


def _choice(value, field, allowed):
    if not isinstance(value, str) or value not in allowed:
        _fail(field, f"unknown value {value!r}; allowed: {', '.join(allowed)}")
    return value


def _merged(defaults, given):
    out = copy.deepcopy(defaults)
    for key, value in given.items():
        if isinstance(out.get(key), dict) and isinstance(value, dict) and key not in ("start",):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


def _slopes(value, field, allow_empty=False):
    if isinstance(value, dict):
        _mapping(value, field, ("start", "stop", "count"))
        for key in ("start", "stop", "count"):
            if key not in value:
                _fail(f"{field}.{key}", "is missing (a range needs start, stop and count)")
        count = _number(value["count"], f"{field}.count", 1, 1000, integer=True)
        start = _number(value["start"], f"{field}.start")
        stop = _number(value["stop"], f"{field}.stop")
        if stop < start:
            _fail(field, f"stop {stop:g} is below start {start:g}")
        value = [start + (stop - start) * i / max(count - 1, 1) for i in range(count)] if count > 1 else [start]
    if not isinstance(value, list):
        _fail(field, f"must be a list of slopes in degrees or {{start, stop, count}}, got {value!r}")
    if not value and not allow_empty:
        _fail(field, "is empty; give at least one slope in degrees")
    out = []
    for i, slope in enumerate(value):
        out.append(_number(slope, f"{field}[{i}]", 0.0, terrain_lib.MAX_SLOPE_DEG))
    if len(set(out)) != len(out):
        _fail(field, f"lists a slope twice: {out}")
    return out


def _scenario(value, field):
    _mapping(value, field, ("name", "periods", "variant", "duration_s"))
    if "name" not in value:
        _fail(f"{field}.name", f"is missing; allowed: {', '.join(scenarios_lib.SCENARIOS)}")
    name = _choice(value["name"], f"{field}.name", scenarios_lib.SCENARIOS)
    out = {"name": name}
    if name == "tripod":
        out["periods"] = _number(value.get("periods", 1), f"{field}.periods", 1, 50, integer=True)
    elif "periods" in value:
        _fail(f"{field}.periods", "applies to the tripod scenario only")
    if name == "wheeled_slope":
        out["variant"] = _choice(value.get("variant", "all"), f"{field}.variant", scenarios_lib.WHEELED_VARIANTS)
    elif "variant" in value:
        _fail(f"{field}.variant", "applies to the wheeled_slope scenario only")
    length = scenarios_lib.plan_length_s(name, out.get("periods", 1))
    out["duration_s"] = None
    if value.get("duration_s") is not None:
        out["duration_s"] = _number(value["duration_s"], f"{field}.duration_s", 0.0, length, low_open=True)
    return out


def _gain_source(value, field, controller, config_dir):
    from tecvp_jax.control import gains as gains_lib
    from tecvp_jax.store.gains_io import GainsFileError, load_gains

    if isinstance(value, str) and (value.endswith(".json") or os.sep in value):
        path = value if os.path.isabs(value) else os.path.join(config_dir, value)
        try:
            return load_gains(path, controller), path
        except GainsFileError as error:
            _fail(field, str(error))
    sets = gains_lib.TECVP_GAIN_SETS if controller == "tecvp" else gains_lib.VMC_GAIN_SETS
    if not isinstance(value, str) or value not in sets:
        _fail(field, f"unknown gain set {value!r} for controller {controller}; allowed: {', '.join(sorted(sets))} "
                     "or a gains file (.json)")
    return sets[value](), value


def _parameters(value, field, layout: gs.GainLayout):
    if not isinstance(value, list):
        _fail(field, f"must be a list of gain parameters, got {value!r}")
    dims, used = [], set()
    for i, param in enumerate(value):
        pf = f"{field}[{i}]"
        _mapping(param, pf, ("gain", "elements", "tied", "low", "high", "scale"))
        for key in ("gain", "low", "high"):
            if key not in param:
                _fail(f"{pf}.{key}", "is missing")
        gain = _choice(param["gain"], f"{pf}.gain", layout.names)
        length = layout.slices[gain].stop - layout.slices[gain].start
        elements = param.get("elements", list(range(length)))
        if not isinstance(elements, list) or not elements:
            _fail(f"{pf}.elements", f"must be a non-empty list of indices 0-{length - 1}, got {elements!r}")
        for e in elements:
            if isinstance(e, bool) or not isinstance(e, int) or not 0 <= e < length:
                _fail(f"{pf}.elements", f"{gain} has elements 0-{length - 1}, got {e!r}")
        if len(set(elements)) != len(elements):
            _fail(f"{pf}.elements", f"lists an element twice: {elements}")
        tied = param.get("tied", True)
        if not isinstance(tied, bool):
            _fail(f"{pf}.tied", f"must be true or false, got {tied!r}")
        low = _number(param["low"], f"{pf}.low", 0.0, low_open=True)
        high = _number(param["high"], f"{pf}.high", 0.0, low_open=True)
        if not low < high:
            _fail(f"{pf}", f"low {low:g} must be below high {high:g}")
        scale = _choice(param.get("scale", "log"), f"{pf}.scale", gs.SCALES)
        start = layout.slices[gain].start
        for e in elements:
            if (gain, e) in used:
                _fail(f"{pf}.elements", f"{gain}{e} is already searched by another parameter")
            used.add((gain, e))
        groups = [elements] if tied else [[e] for e in elements]
        for group in groups:
            if len(group) == length and length > 1:
                label = gain
            elif len(group) == 1:
                label = f"{gain}{group[0]}" if length > 1 else gain
            else:
                label = f"{gain}[{','.join(map(str, group))}]"
            dims.append(gs.Dimension(label, gain, tuple(start + e for e in group), low, high, scale, i))
    return dims


def _sampler(value, field, ndim):
    _mapping(value, field, ("type", "points", "count", "seed"))
    kind = _choice(value.get("type"), f"{field}.type", gs.SAMPLERS)
    seed = _number(value.get("seed", 0), f"{field}.seed", 0, 2**31 - 1, integer=True)
    out = {"type": kind, "seed": seed, "points": None, "count": None}
    if kind == "grid":
        out["points"] = _number(value.get("points"), f"{field}.points", 1, 1000, integer=True)
        total = out["points"] ** ndim
    else:
        out["count"] = _number(value.get("count"), f"{field}.count", 1, MAX_ROLLOUTS, integer=True)
        total = out["count"]
    if total > MAX_ROLLOUTS:
        _fail(field, f"draws {total} gain sets; at most {MAX_ROLLOUTS}")
    out["total"] = total if ndim else 1
    return out


def _objective(value, field):
    _mapping(value, field, tuple(objective_lib.DEFAULT_SPEC))
    spec = _merged(objective_lib.DEFAULT_SPEC, value)
    weights = spec["weights"]
    _mapping(weights, f"{field}.weights", objective_lib.WEIGHT_TERMS)
    out = {"weights": {k: _number(weights[k], f"{field}.weights.{k}", 0.0) for k in objective_lib.WEIGHT_TERMS}}
    out["active_wheel_min_force_n"] = _number(spec["active_wheel_min_force_n"], f"{field}.active_wheel_min_force_n",
                                              0.0, low_open=True)
    band = spec["passive_wheel_band_n"]
    if not isinstance(band, list) or len(band) != 2:
        _fail(f"{field}.passive_wheel_band_n", f"must be [low, high] in newtons, got {band!r}")
    lo = _number(band[0], f"{field}.passive_wheel_band_n[0]", 0.0, low_open=True)
    hi = _number(band[1], f"{field}.passive_wheel_band_n[1]", 0.0, low_open=True)
    if not lo < hi:
        _fail(f"{field}.passive_wheel_band_n", f"low {lo:g} must be below high {hi:g}")
    out["passive_wheel_band_n"] = [lo, hi]
    out["fall_penalty"] = _number(spec["fall_penalty"], f"{field}.fall_penalty", 0.0)
    return out


def _tune(value, field, space_ndim, controller, config_dir):
    _mapping(value, field, tuple(TUNE_DEFAULTS))
    t = _merged(TUNE_DEFAULTS, value)
    out = {"method": _choice(t["method"], f"{field}.method", TUNE_METHODS)}
    out["iterations"] = _number(t["iterations"], f"{field}.iterations", 1, 100000, integer=True)
    out["seed"] = _number(t["seed"], f"{field}.seed", 0, 2**31 - 1, integer=True)
    start = t["start"]
    _mapping(start, f"{field}.start", ("gain_set", "file", "factor"))
    if ("gain_set" in start) == ("file" in start):
        _fail(f"{field}.start", "give exactly one of gain_set or file")
    source = start.get("gain_set", start.get("file"))
    key = "gain_set" if "gain_set" in start else "file"
    if key == "file" and not str(source).endswith(".json"):
        _fail(f"{field}.start.file", f"must be a gains file ending in .json, got {source!r}")
    gains, name = _gain_source(source, f"{field}.start.{key}", controller, config_dir)
    out["start"] = {key: source, "factor": _number(start.get("factor", 1.0), f"{field}.start.factor", 0.0,
                                                   low_open=True), "gains": gains}
    opt = t["optimizer"]
    _mapping(opt, f"{field}.optimizer", ("name", "learning_rate", "decay_to"))
    out["optimizer"] = {"name": _choice(opt.get("name", "adam"), f"{field}.optimizer.name", OPTIMIZERS),
                        "learning_rate": _number(opt.get("learning_rate", 0.2), f"{field}.optimizer.learning_rate",
                                                 0.0, 100.0, low_open=True),
                        "decay_to": _number(opt.get("decay_to", 1.0), f"{field}.optimizer.decay_to", 0.0, 1.0)}
    es = t["es"]
    _mapping(es, f"{field}.es", ("population", "sigma", "sigma_decay_to", "fitness_shaping", "backtrack"))
    if not isinstance(es.get("backtrack", True), bool):
        _fail(f"{field}.es.backtrack", f"must be true or false, got {es.get('backtrack')!r}")
    population = _number(es.get("population", 16), f"{field}.es.population", 2, 4096, integer=True)
    if population % 2:
        _fail(f"{field}.es.population", f"must be even (antithetic pairs), got {population}")
    out["es"] = {"population": population,
                 "sigma": _number(es.get("sigma", 0.3), f"{field}.es.sigma", 0.0, 10.0, low_open=True),
                 "sigma_decay_to": _number(es.get("sigma_decay_to", 1.0), f"{field}.es.sigma_decay_to", 0.0, 1.0,
                                           low_open=True),
                 "fitness_shaping": _choice(es.get("fitness_shaping", "centered_ranks"), f"{field}.es.fitness_shaping",
                                            FITNESS_SHAPING),
                 "backtrack": es.get("backtrack", True)}
    ad = t["autodiff"]
    _mapping(ad, f"{field}.autodiff", ("horizon_steps", "clip_norm"))
    out["autodiff"] = {"horizon_steps": _number(ad.get("horizon_steps", 200), f"{field}.autodiff.horizon_steps", 1,
                                                100000, integer=True),
                       "clip_norm": _number(ad.get("clip_norm", 1.0), f"{field}.autodiff.clip_norm", 0.0,
                                            low_open=True)}
    if not isinstance(t["compare_cmaes"], bool):
        _fail(f"{field}.compare_cmaes", f"must be true or false, got {t['compare_cmaes']!r}")
    out["compare_cmaes"] = t["compare_cmaes"]
    if out["compare_cmaes"] and out["method"] != "es":
        _fail(f"{field}.compare_cmaes", "needs method es (the comparison uses the same population budget)")
    out["compare_sweep"] = None
    if t["compare_sweep"] is not None:
        import json

        path = t["compare_sweep"]
        if not isinstance(path, str):
            _fail(f"{field}.compare_sweep", f"must be the path of a sweep's summary.json, got {path!r}")
        path = path if os.path.isabs(path) else os.path.join(config_dir, path)
        try:
            with open(path, encoding="utf-8") as handle:
                summary = json.load(handle)
            best = summary["best"]["objective"]
            float(best)
        except (OSError, ValueError, KeyError, TypeError):
            _fail(f"{field}.compare_sweep", f"{path} is not a readable sweep summary.json with best.objective")
        out["compare_sweep"] = {"path": os.path.relpath(path, config_dir), "config": summary.get("config"),
                                "best_objective": float(best), "rollouts": summary.get("rollouts")}
    if space_ndim == 0:
        _fail("gain_space.parameters", "is empty; tuning needs at least one gain parameter")
    return out


# ---------------------------------------------------------------- entry points

def _refuse_empty(raw):
    """An empty file (or one of comments only) parses to None: it would silently run the base gain set alone."""
    if raw is None or raw == {}:
        _fail("", "is empty; give at least scenarios and gain_space.parameters (run `tecvp sweep` without a "
                  "file for the default sweep)")


def validate(raw, name: str, config_dir: str = ".", need_tune: bool = False) -> dict:
    """Check ``raw`` (parsed YAML) and return the resolved config (defaults filled in, gains loaded)."""
    _refuse_empty(raw)
    _mapping(raw, "", tuple(DEFAULTS))
    c = _merged(DEFAULTS, raw)
    cfg: dict[str, Any] = {}
    cfg["name"] = c["name"] if c["name"] is not None else name
    if not isinstance(cfg["name"], str) or not cfg["name"] or not all(ch.isalnum() or ch in "_-." for ch in cfg["name"]):
        _fail("name", f"must be a non-empty string of letters, digits, '_', '-', '.', got {cfg['name']!r}")
    cfg["controller"] = _choice(c["controller"], "controller", scenarios_lib.CONTROLLERS)
    cfg["backend"] = _choice(c["backend"], "backend", BACKENDS)
    if not isinstance(c["scenarios"], list) or not c["scenarios"]:
        _fail("scenarios", f"must be a non-empty list of scenarios ({', '.join(scenarios_lib.SCENARIOS)})")
    cfg["scenarios"] = [_scenario(s, f"scenarios[{i}]") for i, s in enumerate(c["scenarios"])]
    keys = [(s["name"], s.get("variant"), s.get("periods"), s["duration_s"]) for s in cfg["scenarios"]]
    if len(set(keys)) != len(keys):
        _fail("scenarios", "lists the same scenario twice")
    cfg["slopes_deg"] = _slopes(c["slopes_deg"], "slopes_deg")
    cfg["held_out_slopes_deg"] = _slopes(c["held_out_slopes_deg"], "held_out_slopes_deg", allow_empty=True)
    overlap = set(cfg["slopes_deg"]) & set(cfg["held_out_slopes_deg"])
    if overlap:
        _fail("held_out_slopes_deg", f"must not repeat tuning slopes, found {sorted(overlap)}")
    layout = gs.GainLayout(cfg["controller"])
    space = c["gain_space"]
    _mapping(space, "gain_space", ("base", "parameters"))
    base_name = space.get("base") or ("tuned" if cfg["controller"] == "tecvp" else "table4")
    base, base_label = _gain_source(base_name, "gain_space.base", cfg["controller"], config_dir)
    dims = _parameters(space.get("parameters", []), "gain_space.parameters", layout)
    cfg["gain_space"] = {"base": base_label, "parameters": space.get("parameters", [])}
    cfg["space"] = gs.GainSpace(layout, layout.flatten(base), dims)
    cfg["sampler"] = _sampler(c["sampler"], "sampler", len(dims))
    cfg["objective"] = _objective(c["objective"], "objective")
    cfg["batch_size"] = _number(c["batch_size"], "batch_size", 1, MAX_BATCH, integer=True)
    cfg["top_k"] = _number(c["top_k"], "top_k", 1, 1000, integer=True)
    ref = c["reference"]
    cfg["reference_gains"], cfg["reference"] = _gain_source(ref, "reference", cfg["controller"], config_dir)
    out = c["output"] if c["output"] is not None else os.path.join("sweeps", cfg["name"])
    if not isinstance(out, str) or not out:
        _fail("output", f"must be a folder path, got {out!r}")
    cfg["output"] = out
    if c["tune"] is not None or need_tune:
        cfg["tune"] = _tune(c["tune"] or {}, "tune", len(dims), cfg["controller"], config_dir)
        if cfg["tune"]["method"] == "autodiff" and cfg["backend"] != "mjx":
            _fail("backend", f"tune.method autodiff needs backend mjx (C MuJoCo is not differentiable), "
                             f"got {cfg['backend']!r}")
    else:
        cfg["tune"] = None
    return cfg


def canonical_text(raw) -> str:
    import json

    return json.dumps(raw, sort_keys=True, separators=(",", ":"), default=str)


def _with_backend(raw, backend):
    """``raw`` with the command line's backend in place of its own (a non-mapping is left for validate)."""
    if backend is None or not (raw is None or isinstance(raw, dict)):
        return raw
    return {**(raw or {}), "backend": backend}


def load_config(path: str | None, need_tune: bool = False, backend: str | None = None) -> tuple[dict, str]:
    """Read, parse and validate a config file (``None``: the embedded default). Returns (config, sha256)
    where the digest is of the file's bytes (of the canonical JSON of the default). ``backend`` (the
    command line's ``--backend``) replaces the config's own before validation; the digest stays the file's."""
    import yaml

    if path is None:
        raw = default_sweep_config()
        digest = hashlib.sha256(canonical_text(raw).encode()).hexdigest()
        return validate(_with_backend(raw, backend), raw["name"], ".", need_tune), digest
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except OSError as error:
        raise ConfigError(f"{path}: cannot read config ({error.strerror})") from None
    try:
        raw = yaml.safe_load(data.decode("utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{where}") from None
    _refuse_empty(raw)  # before --backend adds a key to it
    name = os.path.splitext(os.path.basename(path))[0]
    cfg = validate(_with_backend(raw, backend), name, os.path.dirname(os.path.abspath(path)), need_tune)
    return cfg, hashlib.sha256(data).hexdigest()
