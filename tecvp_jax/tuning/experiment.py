"""A config resolved once against the files it names: the ``Experiment`` value every command runs.

``config.Config`` is plain data: a frozen, validated reading of the YAML. ``resolve`` reads what it names (the
robot, the base, reference and start gain sets, ``tune.compare_sweep``), carries the paper robot's defaults over
to another robot, bounds the run's cost and returns an ``Experiment``: the config as resolved, the robot, the gain
space around the base and the perturbation specs. ``load_config`` reads, validates and resolves a file (or the
embedded default) in one call. A file that cannot be used is one ``config.ConfigError`` line naming its key.
"""

from __future__ import annotations

import hashlib
import math
import os
from typing import Any, NamedTuple

from pydantic import ValidationError

from tecvp_jax._fields import FLOAT32_MAX, Refusal, field_path, one_line, refuse, value_text
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.model import robot as robot_lib
from tecvp_jax.model import robot_file
from tecvp_jax.sim import scenarios as scenarios_lib
from tecvp_jax.store import fingerprint
from tecvp_jax.store.gains_io import GainsFileError, load_gains
from tecvp_jax.tuning import gain_space as gs
from tecvp_jax.tuning.config import (
    MAX_NAME_CHARS,
    MAX_RUN_ROLLOUTS,
    MAX_RUN_STEPS,
    Config,
    ConfigError,
    Perturbations,
    canonical_text,
    expand_from,
    extended,
    read_config_file,
    read_json_file,
    refuse_empty,
    scaled_section,
)
from tecvp_jax.tuning.defaults import default_sweep_config, scaled_perturbations


class Experiment(NamedTuple):
    """A config resolved against its files: what a sweep, a tune or a comparison runs.

    Attributes:
      config: the validated config as resolved: ``robot`` the robot file's path, ``gain_space.base`` and
        ``reference`` the labels of the gain sets read (a name or a file's path), and on another robot than the
        paper's its perturbation ranges (``scale_with_robot``) and contact-force defaults scaled.
      robot: the ``model.robot.Robot`` simulated, or None for the paper's.
      space: the ``gain_space.GainSpace`` searched around the base gain set.
      reference_gains: the reference gain set (a gains pytree).
      start_gains: the tune's start gain set (a gains pytree), None without a ``tune`` section.
      compare_sweep: {path, config, best_objective, rollouts} of ``tune.compare_sweep``, or None.
      perturbation_spec: the ``PerturbationSpec`` the rollouts draw from (None without perturbations).
      tuning_spec: the spec of ``tune.tuning_perturbations`` (None: the tuning draws are ``perturbation_spec``'s).
    """

    config: Config
    robot: Any
    space: gs.GainSpace
    reference_gains: Any
    start_gains: Any
    compare_sweep: dict | None
    perturbation_spec: Any
    tuning_spec: Any

    @property
    def robot_value(self):
        """The robot simulated (``model.robot.Robot``; the paper's when ``robot`` is None)."""
        return robot_lib.resolve(self.robot)

    @property
    def tuning_perturbation_spec(self):
        """The spec of the tuning draws and of every tuning program (``tune.tuning_perturbations``; default:
        ``perturbation_spec``)."""
        return self.tuning_spec if self.tuning_spec is not None else self.perturbation_spec

    @property
    def inputs_sha256(self) -> str:
        """sha256 of the resolved inputs that shape a rollout's numbers beyond the config file's bytes: the robot
        file, the perturbation specs (ranges read from identified.json, scaled to the robot), the gain space
        and the reference and start gain sets (read from gains files). Two experiments with the same config
        digest and the same ``inputs_sha256`` run the same rollouts (``fingerprint.value_digest``)."""
        return fingerprint.value_digest({
            "robot_sha256": self.robot_value.sha256, "perturbations": self.perturbation_spec,
            "tuning_perturbations": self.tuning_spec, "space": self.space, "reference": self.reference_gains,
            "start": self.start_gains})

    def with_slopes(self, slopes_deg: list) -> "Experiment":
        """This experiment on other slopes (held-out evaluations).

        Args:
          slopes_deg: the slopes [deg].

        Returns:
          A copy whose config's ``slopes_deg`` is ``slopes_deg``.
        """
        return self._replace(config=self.config.model_copy(update={"slopes_deg": list(slopes_deg)}))


def gain_source(value, controller: str, config_dir: str, where: tuple, robot=None, any_robot: bool = False):
    """A gain set named by a config.

    Args:
      value: a gain set name, or a gains file (.json or a path, relative to ``config_dir``).
      controller: ``tecvp`` or ``vmc``.
      config_dir: the config's folder.
      where: the field path of the key that names it, for the refusal.
      robot: the ``model.robot.Robot`` the gains are for (None: the paper's); a named set is scaled to it
        (``gains.scaled_gains``).
      any_robot: accept a gains file tuned for another robot.

    Returns:
      (gains pytree, label: the name, or the file's path).

    Raises:
      Refusal: an unknown name, or a gains file that cannot be used.
    """
    if isinstance(value, str) and (value.endswith(".json") or os.sep in value):
        path = value if os.path.isabs(value) else os.path.join(config_dir, value)
        try:
            return load_gains(path, controller, robot=robot, any_robot=any_robot), path
        except GainsFileError as error:
            raise refuse(str(error), *where) from None
    sets = gains_lib.TECVP_GAIN_SETS if controller == "tecvp" else gains_lib.VMC_GAIN_SETS
    if not isinstance(value, str) or value not in sets:
        raise refuse(f"unknown gain set {value_text(value)} for controller {controller}; allowed: "
                     f"{', '.join(sorted(sets))} or a gains file (.json)", *where)
    return gains_lib.scaled_gains(sets[value](), robot), value


def _robot_of(cfg: Config, config_dir: str, robot_path: str | None):
    """(robot file path or None, ``Robot`` or None for the paper's) of ``robot_path`` (``--robot``, wins) or the
    config's ``robot`` (relative to ``config_dir``); a robot the checks refuse is one ``ConfigError`` line."""
    where = "--robot" if robot_path is not None else "robot"
    path = robot_path if robot_path is not None else cfg.robot
    if path is None:
        return None, None
    if robot_path is None and not os.path.isabs(path):
        path = os.path.join(config_dir, path)
    try:
        robot = robot_lib.Robot.load(path)
    except robot_file.RobotError as error:
        message = str(error)  # a file that cannot be read is named by its error already
        raise ConfigError(f"{where}: {message if message.startswith(f'{path}: ') else f'{path}: {message}'}") from None
    return path, (None if robot == robot_lib.paper_robot() else robot)


def _for_robot(cfg: Config, robot) -> tuple[Config, Any]:
    """(the config carried over to ``robot``, the tuning draws' spec or None).

    On another robot than the paper's, a perturbations section that says ``scale_with_robot`` (and the tuning
    ranges of ``tune.tuning_perturbations``) scale with it, and the objective's contact-force target and band
    that the config leaves at their defaults scale with its weight (``Robot.weight_scale``).
    """
    if robot is None:
        return cfg, cfg.tuning_section_spec()  # None without tune.tuning_perturbations
    update = {}
    p = cfg.perturbations
    if p is not None and p.scale_with_robot:
        try:
            update["perturbations"] = scaled = scaled_section(p, robot)
        except ValidationError as error:
            raise ConfigError(f"perturbations.scale_with_robot: the ranges scaled to {robot.name} leave the allowed "
                              f"ones: {one_line(error, Perturbations)}") from None
        try:
            tuning_spec = cfg.tuning_section_spec(p, scaled.spec(), robot)
        except Refusal as error:
            raise ConfigError(f"{field_path(['tune', 'tuning_perturbations', *error.where[2:]])}: scaled to "
                              f"{robot.name}: {error.message}") from None
    else:
        tuning_spec = cfg.tuning_section_spec()
    objective, scaled_terms = cfg.objective, {}
    if "active_wheel_min_force_n" not in objective.model_fields_set:
        scaled_terms["active_wheel_min_force_n"] = objective.active_wheel_min_force_n * robot.weight_scale
    if "passive_wheel_band_n" not in objective.model_fields_set:
        scaled_terms["passive_wheel_band_n"] = [v * robot.weight_scale for v in objective.passive_wheel_band_n]
    if scaled_terms:
        update["objective"] = objective.model_copy(update=scaled_terms)
    return cfg.model_copy(update=update), tuning_spec


def control_period_ms(robot=None) -> float:
    """The robot's control period [ms]: one step of the ``latency_steps`` perturbation, of the delay search and of
    every delay a report converts from steps.

    Args:
      robot: a ``model.robot.Robot`` (None: the paper's).

    Returns:
      ``Robot.control_dt_s`` in ms (1.0 for the paper's robot).
    """
    return 1e3 * robot_lib.resolve(robot).control_dt_s


def delay_steps(delay_ms: float, robot=None, whole: str = "up") -> int:
    """A control delay [ms] in whole control periods of ``robot``.

    Args:
      delay_ms: the delay [ms].
      robot: a ``model.robot.Robot`` (None: the paper's).
      whole: ``up`` for a bound (the delay checked is at least ``delay_ms``), ``down`` for the end of a search (at
        most ``delay_ms``).

    Returns:
      The delay [steps of ``control_period_ms(robot)``].
    """
    steps = delay_ms / control_period_ms(robot)
    return int(math.ceil(steps - 1e-9) if whole == "up" else math.floor(steps + 1e-9))


def delay_bound_steps(exp: Experiment) -> int | None:
    """The control delay that ``tune.at_delay_bound`` tunes at.

    Args:
      exp: the experiment.

    Returns:
      ``constraints.min_delay_margin_ms`` in the robot's control periods, rounded up (``delay_steps``) [steps];
      None when it is off.
    """
    return _bound_steps(exp.config.tune, exp.robot)


def _bound_steps(t, robot) -> int | None:
    """``delay_bound_steps`` of a tune section on ``robot`` (None: the paper's)."""
    if t is None or not t.at_delay_bound:
        return None
    return delay_steps(t.constraints.min_delay_margin_ms, robot)


def _check_delay_bound(t, robot, tuning_spec) -> None:
    """The tuning draws' latency range (``tuning_spec``) must reach the bound (the tuning program holds that many
    steps)."""
    steps = _bound_steps(t, robot)
    top = 0 if tuning_spec is None else tuning_spec.max_latency_steps
    if steps > top:
        raise ConfigError(f"tune.at_delay_bound: the delay bound is {steps} steps "
                          f"({t.constraints.min_delay_margin_ms:g} ms), past the tuning draws' "
                          f"latency_steps (up to {top}); widen tune.tuning_perturbations.latency_steps to reach {steps}")


def resolve(cfg: Config, config_dir: str = ".", robot_path: str | None = None, any_robot: bool = False,
            need_tune: bool = False) -> Experiment:
    """Read what a validated config names and bound the run's cost.

    Args:
      cfg: a validated config.
      config_dir: the folder its relative paths start from.
      robot_path: the command line's ``--robot`` (wins over the config's ``robot``), or None.
      any_robot: accept gains files tuned for another robot (``--any-robot``).
      need_tune: the run is a ``tecvp tune`` (its cost is the tune's, not the sweep's).

    Returns:
      The ``Experiment``.

    Raises:
      ConfigError: one line naming the key of a file that cannot be used, or a run past ``MAX_RUN_ROLLOUTS`` /
        ``MAX_RUN_STEPS`` (``run_cost``).
    """
    path, robot = _robot_of(cfg, config_dir, robot_path)
    if path is not None:
        cfg = cfg.model_copy(update={"robot": path})
    try:
        cfg, tuning_spec = _for_robot(cfg, robot)
    except Refusal as error:
        raise ConfigError(f"{field_path(error.where)}: {error.message}") from None
    check_cost(cfg, robot, need_tune)
    check_plans(cfg, robot)
    spec = None if cfg.perturbations is None else cfg.perturbations.spec()
    if cfg.tune is not None and cfg.tune.at_delay_bound:
        _check_delay_bound(cfg.tune, robot, spec if tuning_spec is None else tuning_spec)
    try:
        base, base_label = gain_source(cfg.base_gain_set, cfg.controller, config_dir, ("gain_space", "base"), robot,
                                       any_robot)
        layout = gs.GainLayout(cfg.controller)
        base_flat = layout.flatten(base)
        space = gs.GainSpace(layout, base_flat, cfg.searched_dimensions(base_flat))  # relative bounds: the base's
        reference_gains, reference_label = gain_source(cfg.reference, cfg.controller, config_dir, ("reference",),
                                                       robot, any_robot)
        start_gains, compare = None, None
        t = cfg.tune
        if t is not None:
            key = t.start.source_key
            start_gains, _ = gain_source(getattr(t.start, key), cfg.controller, config_dir, ("tune", "start", key),
                                         robot, any_robot)
            largest = float(max(abs(layout.flatten(start_gains)))) * t.start.factor
            if largest > FLOAT32_MAX:
                raise refuse(f"x{t.start.factor:.6g} takes the start gains to {largest:.6g}, past float32's "
                             f"{FLOAT32_MAX:.6g} (the simulation runs in float32)", "tune", "start", "factor")
            if t.compare_sweep is not None:
                compare = sweep_summary(t.compare_sweep, config_dir)
    except Refusal as error:
        raise ConfigError(f"{field_path(error.where)}: {error.message}") from None
    cfg = cfg.model_copy(update={"gain_space": cfg.gain_space.model_copy(update={"base": base_label}),
                                 "reference": reference_label})
    return Experiment(cfg, robot, space, reference_gains, start_gains, compare, spec, tuning_spec)


def check_plans(cfg: Config, robot=None) -> None:
    """Refuse a run that asks for a plan the nominal robot cannot take (``sim.plan_checks.scenario_check``: under
    ideal tracking a joint at its stop, a foot out of reach, a lifted wheel in the ground, a torque over the
    motor's), before anything is compiled.

    Args:
      cfg: a validated config: each of its scenarios, each wheeled one at every slope (tuning and held-out).
      robot: the ``model.robot.Robot``, or None for the paper's.

    Raises:
      ConfigError: ``scenarios[i]: the ... plan ...; change ...`` naming the first infeasible plan.
    """
    from tecvp_jax.sim import plan_checks

    slopes = list(cfg.slopes_deg) + list(cfg.held_out_slopes_deg)
    for i, entry in enumerate(cfg.scenarios):
        wheeled = entry.name == "wheeled_slope"
        for slope in (slopes if wheeled else [None]):
            refusal = plan_checks.scenario_check(entry.name, robot, entry.variant if wheeled else None,
                                                 None if slope is None else float(slope), entry.periods).refusal
            if refusal is None:
                continue
            hint = ("`tecvp robot FILE` says the steepest slope each variant's plan takes; ask for fewer slopes in "
                    "slopes_deg / held_out_slopes_deg (the one command's recipe: a config of `extends: mission` "
                    "with its own slopes_deg)"
                    if wheeled and slope > 0 else "`tecvp robot FILE` walks every plan")
            raise ConfigError(f"scenarios[{i}]: {refusal} (robot {robot_lib.resolve(robot).name}: {hint})")


def _horizon_steps(cfg: Config, robot) -> list[int]:
    """Control steps of one rollout of each scenario entry at the robot's control period; an entry's
    ``duration_s`` shorter than one control step is refused (``scenarios[i].duration_s``)."""
    dt = robot_lib.resolve(robot).control_dt_s
    steps = []
    for i, s in enumerate(cfg.scenarios):
        plan = scenarios_lib.plan_length_s(s.name, s.periods, robot)
        horizon = plan if s.duration_s is None else s.duration_s
        refusal = scenarios_lib.horizon_refusal(horizon, plan, dt)
        if refusal is not None:
            raise ConfigError(f"{field_path(['scenarios', i, 'duration_s'])}: {refusal}")
        steps.append(math.ceil(horizon / dt - 1e-9))
    return steps


def run_cost(cfg: Config, robot=None, need_tune: bool = False) -> tuple[int, int]:
    """The size of the run a config asks for.

    Args:
      cfg: a validated config.
      robot: the ``model.robot.Robot`` it simulates (None: the paper's).
      need_tune: the run is a ``tecvp tune``.

    Returns:
      (rollouts, simulated control steps at the robot's control period, each rollout its whole horizon) of a
      sweep (its gain sets and the reference on every scenario entry, slope and draw; its validation; the
      held-out slopes) or, for ``tecvp tune``, of a tune (iterations x (population + 1) gain sets per tuner,
      one per iteration for autodiff; its validation, test and held-out rollouts).
    """
    steps = _horizon_steps(cfg, robot)

    def per_set(samples, slopes):
        rows = [(len(slopes) if s.name == "wheeled_slope" else 1) * max(samples or 0, 1) for s in cfg.scenarios]
        return sum(rows), sum(r * n for r, n in zip(rows, steps))

    samples = cfg.perturbations.samples if cfg.perturbations is not None else 0
    held_out = [per_set(samples, cfg.held_out_slopes_deg)] * 2 if cfg.held_out_slopes_deg else []
    t = cfg.tune
    if need_tune and t is not None:
        width = 1 if t.method == "autodiff" else t.es.population + 1
        if t.cmaes.restarts and t.method == "cmaes":
            width = (t.es.population + 1) * 2 ** t.cmaes.restarts  # an upper bound: every run the largest
        parts = [(len(t.phases) * t.iterations * width, per_set(samples, cfg.slopes_deg))]
        if t.screen is not None:
            parts.append((t.screen.count + 1, per_set(samples, cfg.slopes_deg)))
        if t.validation is not None:
            parts.append((len(t.phases) * t.validation.candidates + 1, per_set(t.validation.samples, cfg.slopes_deg)))
        if t.test is not None:
            parts.append((2, per_set(t.test.samples, cfg.slopes_deg)))
    else:
        parts = [(cfg.sample_count + 1, per_set(samples, cfg.slopes_deg))]
        if cfg.validation is not None:
            parts.append((cfg.validation.top_k + 1, per_set(cfg.validation.samples, cfg.slopes_deg)))
    parts += [(1, cost) for cost in held_out]
    return sum(n * r for n, (r, _) in parts), sum(n * k for n, (_, k) in parts)


def check_cost(cfg: Config, robot=None, need_tune: bool = False) -> None:
    """Refuse a run of more than ``MAX_RUN_ROLLOUTS`` rollouts or ``MAX_RUN_STEPS`` simulated control steps.

    Args:
      cfg: a validated config.
      robot: the ``model.robot.Robot`` it simulates (None: the paper's).
      need_tune: the run is a ``tecvp tune``.

    Raises:
      ConfigError: one line with the run's size (``run_cost``), or a horizon shorter than one control step.
    """
    rollouts, steps = run_cost(cfg, robot, need_tune)
    if rollouts > MAX_RUN_ROLLOUTS or steps > MAX_RUN_STEPS:
        raise ConfigError(f"the config: asks for {value_text(rollouts)} rollouts, {float(steps):.6g} simulated "
                          f"control steps in all; a run may have at most {MAX_RUN_ROLLOUTS} rollouts and "
                          f"{MAX_RUN_STEPS:.6g} steps (fewer gain sets, slopes, draws or iterations, or shorter "
                          "scenarios)")


def sweep_summary(path: str, config_dir: str) -> dict:
    """The sweep a tune compares itself with (``tune.compare_sweep``).

    Args:
      path: its summary.json (relative to ``config_dir``).
      config_dir: the config's folder.

    Returns:
      {path (relative to the config), config, best_objective, rollouts}; the file is read by
      ``config.read_json_file`` (at most ``MAX_JSON_BYTES``, strict JSON).

    Raises:
      Refusal: a file that is not a sweep's summary.json, naming ``tune.compare_sweep``.
    """
    path = path if os.path.isabs(path) else os.path.join(config_dir, path)
    where = ("tune", "compare_sweep")
    try:
        summary = read_json_file(path, "sweep summary.json")
    except ConfigError as error:
        raise refuse(str(error), *where) from None
    best = summary.get("best") if isinstance(summary, dict) else None
    objective = best.get("objective") if isinstance(best, dict) else None
    if isinstance(objective, bool) or not isinstance(objective, (int, float)) or abs(objective) > FLOAT32_MAX:
        raise refuse(f"{path} is not a sweep summary.json with a number best.objective, got "
                     f"{value_text(objective)}", *where)
    name, rollouts = summary.get("config"), summary.get("rollouts")
    if not (name is None or isinstance(name, str) and len(name) <= MAX_NAME_CHARS) or not (
            rollouts is None or isinstance(rollouts, int) and not isinstance(rollouts, bool) and rollouts >= 0):
        raise refuse(f"{path}: config must be a name and rollouts a count, got {value_text(name)} and "
                     f"{value_text(rollouts)}", *where)
    return {"path": os.path.relpath(path, config_dir), "config": name, "best_objective": float(objective),
            "rollouts": rollouts}


def validate(raw, name: str, config_dir: str = ".", need_tune: bool = False, robot_path: str | None = None,
             any_robot: bool = False) -> Experiment:
    """Validate a parsed config and resolve it.

    Args:
      raw: the parsed YAML.
      name: the default ``name`` (the file's stem).
      config_dir: the folder its relative paths start from.
      need_tune: the run is a ``tecvp tune`` (an absent ``tune`` section is the default one).
      robot_path: the command line's ``--robot``, or None.
      any_robot: the command line's ``--any-robot``.

    Returns:
      The ``Experiment`` (``resolve``).

    Raises:
      ConfigError: one line naming the field.
    """
    refuse_empty(raw)
    if isinstance(raw, dict) and isinstance(raw.get("perturbations"), dict):
        raw = {**raw, "perturbations": expand_from(raw["perturbations"], config_dir)}
    try:
        cfg = Config.model_validate(raw, context={"name": name, "need_tune": need_tune})
    except ValidationError as error:
        raise ConfigError(one_line(error, Config)) from None
    return resolve(cfg, config_dir, robot_path, any_robot, need_tune)


def _with_backend(raw, backend):
    """``raw`` with the command line's backend in place of its own (a non-mapping is left for validate)."""
    if backend is None or not (raw is None or isinstance(raw, dict)):
        return raw
    return {**(raw or {}), "backend": backend}


def load_config(path: str | None, need_tune: bool = False, backend: str | None = None, robot_path: str | None = None,
                any_robot: bool = False) -> tuple[Experiment, str]:
    """Read, parse, validate and resolve a config file.

    Args:
      path: the YAML file, or None for the embedded default (``defaults.default_sweep_config``).
      need_tune: the run is a ``tecvp tune``.
      backend: the command line's ``--backend``: replaces the config's own before validation, or None.
      robot_path: the command line's ``--robot``: replaces the config's robot, or None.
      any_robot: accept gains files tuned for another robot (``--any-robot``).

    Returns:
      (the ``Experiment``, sha256 of the file's bytes: of the canonical JSON of the default; ``backend`` leaves
      it the file's).

    Raises:
      ConfigError: one line naming the file's problem and field.
    """
    if path is None:
        raw = default_sweep_config()
        digest = hashlib.sha256(canonical_text(raw).encode()).hexdigest()
        exp = validate(_with_backend(raw, backend), raw["name"], ".", need_tune, robot_path, any_robot)
        if exp.robot is not None:  # the default's perturbation ranges are the paper robot's: carry them over
            raw = {**raw, "perturbations": scaled_perturbations(raw["perturbations"], exp.robot)}
            exp = validate(_with_backend(raw, backend), raw["name"], ".", need_tune, robot_path, any_robot)
        return exp, digest
    raw, digest = read_config_file(path)
    refuse_empty(raw)  # before --backend adds a key to it
    raw, digest = extended(raw, digest)
    name = os.path.splitext(os.path.basename(path))[0]
    exp = validate(_with_backend(raw, backend), name, os.path.dirname(os.path.abspath(path)), need_tune,
                   robot_path, any_robot)
    return exp, digest
