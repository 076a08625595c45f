"""``tecvp tune``: tune gains in log-gain space with one of three tuners, then choose and check the result on
draws the tuning never saw.

Tuners (``tuning/tuners.py``: each one an immutable state with ``init``, ``ask`` and a pure ``step``):

- ``es``: antithetic Gaussian perturbations theta +- sigma * eps (``population`` of them, plus the centre)
  evaluated as one batch per iteration; the estimate g = sum_i u_i eps_i / (population * sigma), with u the
  objectives (or their centred ranks, ``fitness_shaping``), is fed to the optax optimizer. With ``backtrack``
  (default), a centre that falls where an earlier gain set stood sends the search back to the best gain set
  with fresh optimizer moments (the good gains of this robot sit at the edge of instability).
- ``cmaes``: Hansen's (mu/mu_w, lambda)-CMA-ES, written as pure numpy (``tuners.cmaes_*``), with the ES's
  start, sigma and rollouts per iteration (``es.population`` + 1 points) and seed ``tune.seed + 1``; its
  points are clipped into the bounds to be evaluated and its update uses the clipped points.
- ``autodiff``: ``jax.value_and_grad`` through the MJX rollout, truncated to its last ``horizon_steps``
  control steps (rollout.make_rollout's ``gradient_steps``), the gradient clipped to ``clip_norm`` (global
  norm) before the optimizer. MJX differentiates only a one-iteration constraint solver, so this program
  steps such a model; the final evaluation of start and best uses the full solver.

``compare_cmaes`` (method es) and ``compare_es`` (method cmaes) run the other population tuner too, with the
same start and budget; the exported gain set is the better of the two (on the validation draws if there are
any, else by the tuning objective) and ``best_gains.json``'s ``source.method`` says which.

theta are the logs of the searched dimensions (gain_space), kept inside the configured bounds. Tuning starts
from ``tune.start`` (a gain set x ``factor``, every element); the elements that are not searched keep those
start values. Each iteration is checkpointed (``checkpoint.npz``, written atomically: the leaves of every
tuner's state as numeric arrays and a JSON text, loaded without pickle and rebuilt on the structure of a
fresh ``init``, so a folder someone else wrote runs none of their code) so ``--resume`` continues where a
run stopped and ends with the same results as an uninterrupted run.

Generalisation (with a ``perturbations:`` section; docs/tune.md): three disjoint sets of draws of the same
ranges. *Tuning*: the spec's ``samples`` draws of its seed, indices 0 .. samples - 1 at every iteration
(``resample: never``) or [(i - 1) * samples, i * samples) at iteration i (``every_iteration``).
*Validation* (``tune.validation``, its own seed): after tuning, the candidates of every tuner (its
``candidates`` best points by tuning objective and its final centre) are re-evaluated there and the best
one that meets ``tune.constraints`` is exported. *Test* (``tune.test``, its own seed): the exported set (with
the start and the reference) is evaluated once there; neither tuning nor selection saw those draws. At the
end the exported set, the start and the paper's reference are also evaluated on the tuning draws and on
``held_out_slopes_deg``.

Outputs: history.csv (and ``<method>_history.csv`` of a comparison), population.csv, best_gains.json, test_draws.json
(with test draws: their spec, which the verdict's replay lines read), report.md
(``tune_report``), report.html, convergence.png. The state and checkpoint are ``tune_checkpoint``'s, the choice of
the exported set and its test verdict ``selection``'s.
"""

from __future__ import annotations

import csv
import os
import shutil
import time
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from tecvp_jax.model import robot
from tecvp_jax.report import plots
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.sim import rollout
from tecvp_jax.store import outputs, provenance
from tecvp_jax.store.atomic import atomic_file, atomic_json, atomic_text, atomic_write
from tecvp_jax.tuning import config, experiment, failures, html_reports, scoring, tuners
from tecvp_jax.tuning import evaluate as ev
from tecvp_jax.tuning import executor as executor_lib
from tecvp_jax.tuning import gain_space as gs
from tecvp_jax.tuning import halving as halving_lib
from tecvp_jax.tuning import objective as obj
from tecvp_jax.tuning.experiment import Experiment
from tecvp_jax.tuning.selection import (
    Selection,
    candidate_success_rate,
    constraints_block,
    delay_rows_ok,
    draw_spec_of,
    nominal_delay_scan,
    scenario_label,
    select,
    test_block,
    test_verdict,
    validation_block,
)
from tecvp_jax.tuning.tune_checkpoint import (
    CHECKPOINT,
    LEGACY_CHECKPOINT,
    SCREEN,
    STAGE_PREFIX,
    Phase,
    ResumeError,
    ScreenState,
    checkpoint_identity,
    empty_pool,
    load_checkpoint,
    pooled,
    restored_phase,
    save_checkpoint,
)
from tecvp_jax.tuning.tune_report import report_text

HISTORY_COLUMNS = ["method", "iteration", "rollouts_used", "objective", "status", "best_objective", "grad_norm"]


def make_optimizer(spec: config.Optimizer, iterations: int, clip_norm: float | None = None):
    """The optax optimizer of ``tune.optimizer``, its learning rate cosine-decayed to ``decay_to`` x its start.

    Args:
      spec: the ``tune.optimizer`` section: ``name`` (adam | sgd | adabelief | rmsprop), ``learning_rate`` and
        ``decay_to`` (< 1: the schedule ends at that fraction).
      iterations: the tune's iterations; the cosine runs over ``max(iterations - 1, 1)`` steps.
      clip_norm: when given (and not 0), the update is preceded by ``optax.clip_by_global_norm(clip_norm)``.

    Returns:
      An ``optax.GradientTransformation``.
    """
    rate = spec.learning_rate
    if spec.decay_to < 1.0:
        rate = optax.cosine_decay_schedule(rate, max(iterations - 1, 1), alpha=spec.decay_to)
    base = {"adam": optax.adam, "sgd": optax.sgd, "adabelief": optax.adabelief,
            "rmsprop": optax.rmsprop}[spec.name](rate)
    return optax.chain(optax.clip_by_global_norm(clip_norm), base) if clip_norm else base


def start_gains_flat(exp: Experiment) -> np.ndarray:
    """Every gain element at the start: ``factor`` x the start gain set.

    Args:
      exp: the experiment with a ``tune:`` section.

    Returns:
      (n,) float64 flat gains, n = ``exp.space.layout.size``; not clipped to the bounds.
    """
    return exp.space.layout.flatten(exp.start_gains) * exp.config.tune.start.factor


def tuning_space(exp: Experiment) -> gs.GainSpace:
    """The searched dimensions around the start gain set.

    Elements that are not searched keep their start values (``gain_space.base`` is the sweeps' base).

    Args:
      exp: the experiment with a ``tune:`` section.

    Returns:
      A ``GainSpace`` with ``exp.space``'s layout and dimensions and base ``start_gains_flat(exp)``.
    """
    space: gs.GainSpace = exp.space
    return gs.GainSpace(space.layout, start_gains_flat(exp), space.dimensions)


def start_theta(exp: Experiment) -> np.ndarray:
    """Log of the searched dimensions at the start: ``factor`` x the start gain set, inside the bounds.

    Args:
      exp: the experiment with a ``tune:`` section.

    Returns:
      (d,) float64 theta (natural logs of the dimension values), clipped to [``log_low``, ``log_high``],
      d = ``exp.space.ndim``.
    """
    space: gs.GainSpace = exp.space
    flat = space.layout.flatten(exp.start_gains) * exp.config.tune.start.factor
    return np.clip(np.log(space.values_of(flat)), space.log_low, space.log_high)


def make_tuner(exp, method: str) -> tuners.Tuner:
    """The tuner ``method`` of ``exp`` with its settings bound.

    Args:
      exp: the experiment with a ``tune:`` section.
      method: ``es``, ``cmaes`` or ``autodiff``; ``cmaes`` is the cmaes package's IPOP-CMA-ES with
        ``tune.cmaes.implementation: cmaes``, else the pure-numpy CMA-ES. CMA-ES asks ``es.population + 1`` points
        with seed ``tune.seed + 1``; ``autodiff`` is gradient descent with ``tune.optimizer`` (its steps clipped
        to ``autodiff.clip_norm``).

    Returns:
      A ``tuners.Tuner``.
    """
    cfg = exp.config
    t, space = cfg.tune, exp.space
    if method == "autodiff":
        return tuners.make_gradient(tuners.GradientSettings(make_optimizer(t.optimizer, t.iterations,
                                                                           t.autodiff.clip_norm),
                                                            space.log_low, space.log_high))
    if method == "cmaes" and t.cmaes.implementation == "cmaes":
        return tuners.make_ipop(tuners.IpopSettings(t.es.population + 1, t.es.sigma, t.seed + 1, space.log_low,
                                                    space.log_high, t.iterations, t.cmaes.restarts, t.cmaes.lr_adapt))
    if method == "es":
        return tuners.make_es(tuners.EsSettings(make_optimizer(t.optimizer, t.iterations), t.es.population,
                                                t.es.sigma, t.es.sigma_decay_to, t.iterations, t.es.fitness_shaping,
                                                t.es.backtrack, t.seed, space.log_low, space.log_high))
    return tuners.make_cmaes(tuners.CmaesSettings(t.es.population + 1, t.es.sigma, t.seed + 1, space.log_low,
                                                  space.log_high))


# ------------------------------------------------------------------------------------------------ phases


BOUND_DRAW = -1  # Evaluation.draw of a rollout at the delay bound (tune.at_delay_bound): no draw of the mix
BOUND_POSITION = 1  # where the delay bound sits among the tuning draws: after the mix's first


class _Objective:
    """Objective of a batch of theta rows (log dimension values), evaluated with the sweep's batch program.

    Args:
      exp: the experiment with a ``tune:`` section, its space the tuning space (``tuning_space``).
      executor: where its chunks run (default: a ``LocalExecutor``, this process); also the attribute
        ``executor``, which the tune's selection and final evaluation run on.
    """

    def __init__(self, exp, executor=None):
        cfg = exp.config
        self.exp = exp
        self.executor = executor_lib.or_local(executor)
        self.space: gs.GainSpace = exp.space
        spec = exp.tuning_perturbation_spec
        self.bound_steps = experiment.delay_bound_steps(exp)  # tune.at_delay_bound: the delay it tunes at, else None
        bound = 0 if self.bound_steps is None else len(ev.rollout_rows(1, cfg.scenarios, cfg.slopes_deg))
        self.rollouts_per_gain_set = bound + len(ev.rollout_rows(1, cfg.scenarios, cfg.slopes_deg,
                                                                 0 if spec is None else spec.samples))

    def bound_evaluation(self, flat: np.ndarray) -> ev.Evaluation:
        """Full flat gain rows on the nominal robot with its control delay at ``bound_steps`` (``tune.at_delay_bound``).

        Args:
          flat: (G, n) full flat gain rows.

        Returns:
          An ``Evaluation`` with one rollout per gain row, scenario and slope, every ``draw`` ``BOUND_DRAW``.
        """
        exp = self.exp
        cfg = exp.config
        spec = exp.tuning_perturbation_spec
        at_bound = pert.make_spec(1, spec.seed, {"latency_steps": self.bound_steps})  # every other key nominal
        e = ev.evaluate(cfg.controller, cfg.scenarios, cfg.slopes_deg, flat, cfg.batch_size, backend=cfg.backend,
                        perturbations=spec, executor=self.executor, draw_spec=at_bound, robot_value=exp.robot_value,
                        stop_fallen=cfg.early_stop, pad="power_of_two")
        return e._replace(draw=np.full_like(e.draw, BOUND_DRAW))

    def tuning_evaluation(self, flat: np.ndarray, draw_offset: int, first: int, count: int) -> ev.Evaluation:
        """Full flat gain rows on positions [first, first + count) of the tuning draws from ``draw_offset``.

        Without ``tune.at_delay_bound`` position p is draw ``draw_offset + p``; with it position ``BOUND_POSITION``
        is the nominal robot at the delay bound and the others the draws in order (a race's first rung sees a draw of
        the mix, its second the bound).

        Args:
          flat: (G, n) full flat gain rows.
          draw_offset: index of the tuning draw at position 0.
          first: the first position.
          count: how many positions, >= 1.

        Returns:
          The ``Evaluation`` of every row on those positions.
        """
        spec = self.exp.tuning_perturbation_spec
        if self.bound_steps is None:
            return self.evaluation(flat, draw_offset + first, spec._replace(samples=count))
        at_bound = first <= BOUND_POSITION < first + count
        start = first if first <= BOUND_POSITION else first - 1
        parts = [self.bound_evaluation(flat)] if at_bound else []
        if count - at_bound:
            parts.append(self.evaluation(flat, draw_offset + start, spec._replace(samples=count - at_bound)))
        return parts[0] if len(parts) == 1 else halving_lib.merge(parts, [np.arange(len(flat))] * len(parts))

    @property
    def draws_per_scenario(self) -> int:
        """Draws per scenario of a whole tuning evaluation: ``tuning_positions``, or 1 for the nominal robot."""
        return 1 if self.exp.tuning_perturbation_spec is None else self.tuning_positions

    @property
    def tuning_positions(self) -> int:
        """Draws per scenario a tuning evaluation runs: the tuning draws, and the delay bound's with
        ``tune.at_delay_bound``.
        """
        return self.exp.tuning_perturbation_spec.samples + (self.bound_steps is not None)

    def draw_offset(self, iteration: int | None) -> int:
        """The first tuning draw of ``iteration``.

        Args:
          iteration: 1-based iteration, or None.

        Returns:
          0 for None or ``resample: never``, else (iteration - 1) x ``perturbations.samples``.
        """
        if iteration is None or self.exp.config.tune.resample == "never":
            return 0
        return (iteration - 1) * self.exp.perturbation_spec.samples

    def __call__(self, thetas: np.ndarray, iteration: int | None = None):
        return self.scored(self.space.to_flat(np.exp(np.asarray(thetas, np.float64))), self.draw_offset(iteration))

    def fitness(self, thetas: np.ndarray, iteration: int | None, halving=None) -> tuple[tuners.Fitness, int]:
        """The fitness of theta rows on the tuning draws of ``iteration``.

        Every row runs on every draw, or with ``halving`` a race over them (``tuning/halving.py``). With
        ``tune.ranking: feasibility_first`` the fitness also carries the success-rate shortfall and its order.

        Args:
          thetas: (P, d) theta rows (log dimension values).
          iteration: 1-based iteration (selects the draws when resampling), or None for the first draws.
          halving: a ``config.Halving``, or None.

        Returns:
          (``tuners.Fitness`` with (P,) arrays, rollouts run).
        """
        exp = self.exp
        cfg = exp.config
        feasibility = cfg.tune.ranking == "feasibility_first"
        if halving is None:
            if self.bound_steps is None:
                scored = self(thetas, iteration)
            else:
                flat = self.space.to_flat(np.exp(np.asarray(thetas, np.float64)))
                scored = scoring.Scored(exp, flat, self.tuning_evaluation(flat, self.draw_offset(iteration), 0,
                                                                          self.tuning_positions))
            fitness = tuners.Fitness(np.asarray(scored.objective, np.float64), np.asarray(scored.rank_status, np.int64))
            if feasibility:
                short = halving_lib.shortfall(scored, cfg.objective.min_success_rate)
                values = halving_lib.rank_values(fitness.objective, short, fitness.status)
                fitness = fitness._replace(shortfall=short, order=np.lexsort((np.arange(len(values)), values)))
            return fitness, len(thetas) * self.rollouts_per_gain_set
        raced = self.race(self.space.to_flat(np.exp(np.asarray(thetas, np.float64))), self.draw_offset(iteration),
                          halving)
        return (tuners.Fitness(raced.objective, raced.status, raced.shortfall, raced.order, raced.full, raced.draws),
                raced.rollouts)

    def race(self, flat: np.ndarray, draw_offset: int, halving) -> halving_lib.Raced:
        """Successive halving of full flat gain rows over the tuning draws [draw_offset, + samples).

        Args:
          flat: (G, n) full flat gain rows.
          draw_offset: index of the first tuning draw.
          halving: a ``config.Halving`` (or ``Screen``, ``Stage``): ``first_samples`` and ``keep``.

        Returns:
          The race's ``halving.Raced``: (G,) objective, status, shortfall, draws, order and full, and the rollouts run.
        """
        rungs = halving_lib.plan(len(flat), halving.first_samples, self.tuning_positions, halving.keep)

        def run(rows, first, count):
            return self.tuning_evaluation(rows, draw_offset, first, count)

        return halving_lib.race(np.asarray(flat, np.float64), rungs, run,
                                lambda rows, evaluation: scoring.Scored(self.exp, rows, evaluation),
                                self.exp.config.objective.min_success_rate)

    def evaluation(self, flat: np.ndarray, draw_offset: int = 0, draw_spec=None) -> ev.Evaluation:
        """Full flat gain rows on the tuning perturbations, with the padding of the races (``pad="power_of_two"``).

        Args:
          flat: (G, n) full flat gain rows.
          draw_offset: index of the first draw.
          draw_spec: the draws to run (default the tuning perturbation spec).

        Returns:
          The ``Evaluation`` of every row on every scenario, slope and draw.
        """
        exp = self.exp
        cfg = exp.config
        return ev.evaluate(cfg.controller, cfg.scenarios, cfg.slopes_deg, flat, cfg.batch_size, backend=cfg.backend,
                           perturbations=exp.tuning_perturbation_spec, executor=self.executor, draw_spec=draw_spec,
                           draw_offset=draw_offset, robot_value=exp.robot_value, stop_fallen=cfg.early_stop,
                           pad="power_of_two")

    def scored(self, flat: np.ndarray, draw_offset: int = 0, draw_spec=None, slopes=None) -> scoring.Scored:
        """``Scored`` of full flat gain rows on the tuning draws or on the draws of ``draw_spec``.

        A row that appears twice is run once and its results copied.

        Args:
          flat: (G, n) full flat gain rows.
          draw_offset: index of the first tuning draw.
          draw_spec: other draws (validation, test); None: the tuning draws.
          slopes: slopes [deg] in place of the config's tuning slopes (the held-out ones), or None.

        Returns:
          A ``scoring.Scored`` of the G rows, in their order.
        """
        exp = self.exp if slopes is None else self.exp.with_slopes(slopes)
        cfg = exp.config
        flat = np.asarray(flat, np.float64)
        distinct, first, sources = np.unique(flat, axis=0, return_index=True, return_inverse=True)
        if len(distinct) < len(flat):  # the same row twice (a start that is the reference): run it once
            order = np.argsort(first)  # in the order the rows come
            once = self.scored(flat[np.sort(first)], draw_offset, draw_spec, slopes).evaluation
            rank = np.empty(len(order), np.int64)
            rank[order] = np.arange(len(order))
            return scoring.Scored(exp, flat, ev.repeated(once, rank[sources.reshape(-1)]))
        evaluation = ev.evaluate(cfg.controller, cfg.scenarios, cfg.slopes_deg, flat, cfg.batch_size,
                                 backend=cfg.backend, perturbations=exp.tuning_perturbation_spec,
                                 executor=self.executor, draw_spec=draw_spec, draw_offset=draw_offset,
                                 robot_value=exp.robot_value, stop_fallen=cfg.early_stop)
        return scoring.Scored(exp, flat, evaluation)


def _history_row(method, iteration, rollouts, objective, status, best_objective, grad_norm, theta, labels):
    row = {"method": method, "iteration": iteration, "rollouts_used": rollouts, "objective": float(objective),
           "status": obj.STATUSES[int(status)], "best_objective": float(best_objective),
           "grad_norm": float(grad_norm)}
    row.update({label: float(v) for label, v in zip(labels, np.exp(theta))})
    return row


def population_rows(thetas: np.ndarray, fitness: tuners.Fitness, labels, all_draws: int) -> list[dict]:
    """population.csv's rows of one iteration.

    Args:
      thetas: (P, d) the asked theta rows.
      fitness: their ``tuners.Fitness``.
      labels: the d dimension labels.
      all_draws: the draws a row sees unless a race stopped it earlier.

    Returns:
      P dicts: member, draws, objective, status and each label's gain value (exp of theta).
    """
    draws = fitness.draws if fitness.draws is not None else np.full(len(thetas), all_draws)
    return [{"member": i, "draws": int(draws[i]), "objective": float(fitness.objective[i]),
             "status": obj.STATUSES[int(fitness.status[i])],
             **{label: float(v) for label, v in zip(labels, np.exp(thetas[i]))}} for i in range(len(thetas))]


def tuner_iteration(phase: Phase, tuner: tuners.Tuner, evaluate, pool_size: int) -> Phase:
    """``phase`` one iteration on: ask, evaluate, step; the history row and the pool follow.

    The evaluation is one batch, or a race over the draws with ``tune.halving``; a gradient tuner's is the value
    and gradient of the autodiff program (``_GradientObjective``).

    Args:
      phase: the tuner's ``Phase``.
      tuner: its ``tuners.Tuner``.
      evaluate: the objective its fitness comes from (``_Objective``, or ``_GradientObjective`` for a gradient
        tuner).
      pool_size: candidates kept in the phase's pool.

    Returns:
      The next ``Phase``; a population tuner's history row carries its population.csv rows.
    """
    it = phase.iteration + 1
    thetas = tuner.ask(phase.state)
    fitness, used = evaluate.fitness(thetas, it, evaluate.exp.config.tune.halving)
    state = tuner.step(phase.state, fitness)
    rollouts = phase.rollouts_used + used
    c = tuner.reported(thetas, fitness)
    row = _history_row(phase.method, it, rollouts, fitness.objective[c], fitness.status[c], state.best.objective,
                       tuner.diagnostic(state), thetas[c], evaluate.space.labels)
    if not tuner.gradient:
        row["population"] = population_rows(thetas, fitness, evaluate.space.labels, evaluate.draws_per_scenario)
    return phase._replace(state=state, rollouts_used=rollouts, history=phase.history + (row,),
                          pool=pooled(phase.pool, thetas, fitness, it, pool_size))


def screen_thetas(exp, theta0: np.ndarray) -> np.ndarray:
    """The start, then ``tune.screen.count`` scrambled-Sobol points of the log box.

    Args:
      exp: an experiment with ``tune.screen``.
      theta0: (d,) the start's theta.

    Returns:
      (count + 1, d) float64 theta rows.
    """
    cfg = exp.config
    space, screen = exp.space, cfg.tune.screen
    unit = gs.sample_unit("sobol", space.ndim, screen.count, None, screen.seed)
    return np.concatenate([np.asarray(theta0, np.float64)[None],
                           space.log_low + unit * (space.log_high - space.log_low)])


def screen_draw_offset(exp) -> int:
    """The screen's first tuning draw.

    Args:
      exp: an experiment with ``tune.screen``.

    Returns:
      ``iterations`` x ``samples`` when resampling (after every iteration's draws, so no tuner iteration sees
      them), else 0 (the same draws as every iteration).
    """
    cfg = exp.config
    t = cfg.tune
    return t.iterations * exp.perturbation_spec.samples if t.resample == "every_iteration" else 0


def stage_dimensions(exp, stage: config.Stage) -> np.ndarray:
    """Indices of the searched dimensions whose gain is one of ``stage.gains``.

    Args:
      exp: the experiment.
      stage: a ``tune.stages`` entry.

    Returns:
      (k,) int64 indices into ``exp.space.dimensions``.
    """
    return np.array([j for j, d in enumerate(exp.space.dimensions) if d.gain in stage.gains], np.int64)


def stage_config(exp, stage: config.Stage):
    """``exp`` on the scenario entries that ``stage.scenarios`` names (in the config's order).

    Args:
      exp: the experiment.
      stage: a ``tune.stages`` entry.

    Returns:
      A copy of ``exp`` with only those scenarios.
    """
    cfg = exp.config
    return exp._replace(config=cfg.model_copy(update={"scenarios": [s for s in cfg.scenarios
                                                                     if s.name in stage.scenarios]}))


def stage_thetas(exp, stage: config.Stage, theta0: np.ndarray) -> np.ndarray:
    """The start, then ``stage.count`` scrambled-Sobol points of the stage's dimensions.

    The points span the stage's part of the log box; every other dimension keeps the start's value.

    Args:
      exp: the experiment.
      stage: a ``tune.stages`` entry.
      theta0: (d,) the start's theta.

    Returns:
      (count + 1, d) float64 theta rows.
    """
    space, idx = exp.space, stage_dimensions(exp, stage)
    unit = gs.sample_unit("sobol", len(idx), stage.count, None, stage.seed)
    thetas = np.repeat(np.asarray(theta0, np.float64)[None], stage.count + 1, axis=0)
    thetas[1:, idx] = space.log_low[idx] + unit * (space.log_high[idx] - space.log_low[idx])
    return thetas


def stage_draw_offset(exp, k: int) -> int:
    """Stage ``k``'s first tuning draw: after the screen's when resampling (no other phase sees them), else 0.

    Args:
      exp: the experiment.
      k: the stage's index in ``tune.stages``.

    Returns:
      The draw index.
    """
    cfg = exp.config
    every = cfg.tune.resample == "every_iteration"
    return screen_draw_offset(exp) + (k + 1) * exp.perturbation_spec.samples if every else 0


def screen_phase(phase: Phase, exp, evaluate: "_Objective", theta0: np.ndarray, pool_size: int,
                 thetas: np.ndarray | None = None, draw_offset: int | None = None, name: str = SCREEN,
                 race=None) -> Phase:
    """The screen: the start and the Sobol points raced over the draws (``tune.screen``).

    The best finalist by feasibility, then objective, is where the tuners start; the finalists join the candidates. A
    stage (``tune.stages``) is the same race (``race``: its ``config.Stage``) of its ``thetas`` from ``draw_offset``
    by ``evaluate`` on its scenarios.

    Args:
      phase: the screen's (or stage's) unfinished ``Phase``.
      exp: the experiment (a stage's: ``stage_config``).
      evaluate: the objective of ``exp``.
      theta0: (d,) the start's theta.
      pool_size: candidates kept in the pool.
      thetas: (m, d) rows to race; default ``screen_thetas``.
      draw_offset: first tuning draw; default ``screen_draw_offset``.
      name: the phase's name (``SCREEN`` or ``STAGE_PREFIX + stage.name``).
      race: the ``config.Halving`` settings of the race; default ``tune.screen``.

    Returns:
      The finished ``Phase`` with a ``ScreenState`` (iteration 1).
    """
    cfg = exp.config
    thetas = screen_thetas(exp, theta0) if thetas is None else thetas
    offset = screen_draw_offset(exp) if draw_offset is None else draw_offset
    raced = evaluate.race(evaluate.space.to_flat(np.exp(thetas)), offset, race or cfg.tune.screen)
    fitness = tuners.Fitness(raced.objective, raced.status, raced.shortfall, raced.order, raced.full)
    best = tuners.updated_best(phase.state.best, thetas[raced.order], fitness._replace(
        objective=raced.objective[raced.order], status=raced.status[raced.order],
        shortfall=raced.shortfall[raced.order], full=raced.full[raced.order]), 1)
    place = np.empty(len(thetas))
    place[raced.order] = np.arange(len(thetas))
    rows = np.stack([raced.draws, raced.objective, raced.shortfall, raced.status, place], axis=1).astype(np.float64)
    c = int(raced.order[0])
    row = _history_row(name, 1, raced.rollouts, raced.objective[c], raced.status[c], best.objective, float("nan"),
                       thetas[c], evaluate.space.labels)
    row["population"] = population_rows(thetas, fitness._replace(draws=raced.draws), evaluate.space.labels,
                                        evaluate.draws_per_scenario)
    return Phase(name, ScreenState(1, best, rows), raced.rollouts, (row,), True,
                 pooled(phase.pool, thetas, fitness, 1, pool_size))


class _GradientObjective:
    """The value and gradient of the autodiff program (``_autodiff_program``) at one theta row: the fitness of
    a gradient tuner.

    Args:
      exp: the experiment with a ``tune:`` section, its space the tuning space.
      rollouts_per_eval: rollouts one evaluation counts (``_Objective.rollouts_per_gain_set``).
    """

    def __init__(self, exp, rollouts_per_eval: int):
        self.exp = exp
        self.space: gs.GainSpace = exp.space
        self.rollouts_per_eval = rollouts_per_eval
        self.program = _autodiff_program(exp)

    def fitness(self, thetas: np.ndarray, iteration: int, halving=None):
        """The ``tuners.Fitness`` of one theta row.

        Args:
          thetas: (1, d) the row (the gradient tuner's theta).
          iteration: the iteration (unused: the program's draws are the same at every iteration).
          halving: None (a race needs a population).

        Returns:
          (``Fitness`` with (1,) objective and status, ``nonfinite`` for a non-finite value, and the (1, d)
          gradient; rollouts run).
        """
        value, grad = self.program(jnp.asarray(thetas[0], jnp.float32))
        value = float(value)
        status = 0 if np.isfinite(value) else obj.STATUSES.index("nonfinite")
        return (tuners.Fitness(np.array([value]), np.array([status], np.int64),
                               gradient=np.asarray(grad, np.float64)[None]), self.rollouts_per_eval)


def run_tune(exp: Experiment, sha: str, out: str, resume: bool = False, show_progress: bool = True, argv=None,
             on_iteration=None, overwrite: bool = False, executor=None) -> dict:
    """Run (or resume) the tuning of ``exp`` into folder ``out``.

    Args:
      exp: the experiment with a ``tune:`` section.
      sha: the config's sha256; it keys the checkpoint (with the robot's sha256 for a robot file).
      out: the output folder.
      resume: continue from ``out``'s checkpoint.
      show_progress: print one line per iteration.
      argv: the command line, for the provenance record.
      on_iteration: ``on_iteration(phase, iteration)`` is called after each checkpoint (tests use it to
        interrupt a run).
      overwrite: a new run into a folder of an earlier one: its files (all of them written by tecvp,
        ``store.outputs``) are deleted first.
      executor: where the chunks run (``executor.make``; default: a ``LocalExecutor``, this process); the caller
        closes it.

    Returns:
      ``tune_result``'s summary of the run.

    Raises:
      ResumeError: ``out`` is not empty without ``resume`` or ``overwrite``, it cannot be cleared, or its
        checkpoint is missing or belongs to another config, robot, format or version.
    """
    exp = exp._replace(space=tuning_space(exp))
    cfg = exp.config
    t = cfg.tune
    space: gs.GainSpace = exp.space
    if not resume and os.path.isdir(out) and os.listdir(out):
        if overwrite:  # the earlier outputs stay until the new ones replace the folder whole, at the end
            try:
                outputs.check_folder(out, overwrite=True, mode="tune")  # wholly tecvp's, or refused naming why
            except outputs.OutputError as error:
                raise ResumeError(str(error)) from None
        elif any(os.path.exists(os.path.join(out, name)) for name in (CHECKPOINT, LEGACY_CHECKPOINT)):
            raise ResumeError(f"--out: {out} holds a tuning checkpoint; pass --resume to continue it, --overwrite "
                              "to start again, or choose another folder")
        else:
            raise ResumeError(f"--out: {out} holds the outputs of an earlier run; pass --overwrite to replace them, "
                              "or choose another folder")
    # the checkpoint belongs to this config and this robot: another robot's state is never resumed
    ckpt_key = checkpoint_identity(exp, sha)
    meta, arrays = load_checkpoint(out, ckpt_key) if resume else (None, None)
    bounds = (space.log_low, space.log_high)  # every point a tuner evaluates lies inside (clipped)
    saved = set(meta["phases"]) if meta else set()
    os.makedirs(out, exist_ok=True)
    evaluate = _Objective(exp, executor)
    theta0 = start_theta(exp)
    wall_start = time.perf_counter()
    compile_before = ev.compile_seconds()
    pool_size = t.validation.candidates if t.validation is not None else 1

    def note(text):
        if show_progress:
            print(f"tune {cfg.name} {text}, {time.perf_counter() - wall_start:.0f} s", flush=True)

    order = t.phases
    phases = {}
    for k, stage in enumerate(t.stages):  # each gain family alone on its scenarios; its best joins the start
        name = STAGE_PREFIX + stage.name
        fresh = ScreenState(0, tuners.no_best(theta0), np.zeros(0))
        shaped = fresh._replace(rows=np.zeros((stage.count + 1, 5)))  # the stored state's structure
        phases[name] = (restored_phase(name, meta, arrays, shaped, bounds)
                        if name in saved else Phase(name, fresh, 0, (), False, empty_pool(space.ndim)))
        if not phases[name].finished:
            sub = stage_config(exp, stage)
            phases[name] = screen_phase(phases[name], sub, _Objective(sub, evaluate.executor), theta0, pool_size,
                                        stage_thetas(exp, stage, theta0), stage_draw_offset(exp, k), name, stage)
            save_checkpoint(out, ckpt_key, phases)
            h = phases[name].history[-1]
            note(f"[stage {stage.name}] {', '.join(stage.gains)} on {', '.join(stage.scenarios)}: "
                 f"{stage.count} Sobol points and the start raced over the draws: best {h['best_objective']:.5g} "
                 f"({h['status']}), rollouts {h['rollouts_used']}")
        theta0 = np.array(phases[name].best.theta)
    if t.screen is not None:  # the Sobol screen first: the tuners start from its best point
        fresh = ScreenState(0, tuners.no_best(theta0), np.zeros(0))
        shaped = fresh._replace(rows=np.zeros((t.screen.count + 1, 5)))  # the stored state's structure
        phases[SCREEN] = (restored_phase(SCREEN, meta, arrays, shaped, bounds)
                          if SCREEN in saved else Phase(SCREEN, fresh, 0, (), False, empty_pool(space.ndim)))
        if not phases[SCREEN].finished:
            phases[SCREEN] = screen_phase(phases[SCREEN], exp, evaluate, theta0, pool_size)
            save_checkpoint(out, ckpt_key, phases)
            h = phases[SCREEN].history[-1]
            note(f"[screen] {t.screen.count} Sobol points and the start raced over the draws: best "
                 f"{h['best_objective']:.5g} ({h['status']}), rollouts {h['rollouts_used']}")
        theta0 = np.array(phases[SCREEN].best.theta)
    tuner_of = {method: make_tuner(exp, method) for method in order}
    objective_of = {method: _GradientObjective(exp, evaluate.rollouts_per_gain_set) if tuner_of[method].gradient
                    else evaluate for method in order}
    for method in order:
        fresh = tuner_of[method].init(theta0)
        phases[method] = (restored_phase(method, meta, arrays, fresh, bounds) if method in saved else
                          Phase(method, fresh, 0, (), False, empty_pool(space.ndim)))
    for method in order:
        while phases[method].iteration < t.iterations:
            phases[method] = tuner_iteration(phases[method], tuner_of[method], objective_of[method], pool_size)
            save_checkpoint(out, ckpt_key, phases)
            h = phases[method].history[-1]
            note(f"[{method}] iteration {h['iteration']}/{t.iterations}: objective {h['objective']:.5g} "
                 f"({h['status']}), best {h['best_objective']:.5g}, rollouts {h['rollouts_used']}")
            if on_iteration is not None:
                on_iteration(method, phases[method].iteration)
        phases[method] = phases[method]._replace(finished=True)
    save_checkpoint(out, ckpt_key, phases)
    tuning_s = time.perf_counter() - wall_start  # this invocation's iterations (none when resuming a finished run)
    theta0 = start_theta(exp)  # the report's start: the configured one (the screen's best is a candidate)
    centres = {**({SCREEN: phases[SCREEN].best.theta} if SCREEN in phases else {}),
               **{method: tuner_of[method].centre(phases[method].state) for method in order}}
    selection = select(exp, evaluate, phases, centres, note)
    wall = time.perf_counter() - wall_start
    # the outputs and the checkpoint are published together, replacing the folder whole (an earlier run's outputs
    # under --overwrite stay until then; a kill leaves them, and the next command finishes the swap)
    with outputs.atomic_folder(out) as tmp:
        shutil.copy2(os.path.join(out, CHECKPOINT), os.path.join(tmp, CHECKPOINT))
        return _write_outputs(exp, sha, tmp, phases, order, theta0, selection, evaluate, wall,
                              ev.compile_seconds() - compile_before, argv, tuning_s, note)


# ------------------------------------------------------------------------------------------------ selection


def _autodiff_program(exp):
    """value_and_grad of the objective over the tuning rollouts w.r.t. theta (one compile per run): the mean
    over scenarios and slopes, and with perturbations the config's aggregate over each one's draws (the same
    draws at every iteration; the CVaR's worst draws are picked by a sort, differentiable almost everywhere)."""

    cfg = exp.config
    space: gs.GainSpace = exp.space
    t = cfg.tune

    spec = exp.tuning_perturbation_spec
    runs = []
    model = robot.load_mj_model(exp.robot_value, heightfield=None if spec is None else pert.heightfield_kwargs(spec))
    model.opt.iterations = 1  # MJX's constraint solver loops with lax.while_loop unless it runs one iteration,
    # and reverse-mode autodiff cannot go through a while_loop: the gradient program steps a one-iteration
    # solver (its line search is scan-based). Histories report that program's objective; the final
    # evaluation (report.md, best_gains.json) uses the full solver.
    for scen in cfg.scenarios:
        key = ev.scenario_key(cfg.controller, scen, exp.robot_value)
        sc = ev.build_scenario(key, model)
        run = rollout.make_rollout(model, sc.setup, sc.duration_s, gradient_steps=t.autodiff.horizon_steps,
                                   perturbations=spec)
        prog = ev.Program(key, sc, run, None, space.layout)
        slopes = cfg.slopes_deg if ev.uses_slopes(scen) else [0.0]
        terrain = ev.stack_terrains([ev.terrain_for(prog, s) for s in slopes])
        draws = None
        if spec is not None:
            spots = pert.start_contacts_xy(robot.contact_model(model, sc.setup.ramp_contacts),
                                           rollout.initial_qpos(model, sc.setup.plan, sc.setup.robot))
            draws = jax.tree.map(jnp.asarray, pert.draws(spec, range(spec.samples), spots))
        runs.append((run, terrain, draws))
    aggregate = None if spec is None else cfg.objective.aggregate

    def reduce_draws(values):  # (samples,) objectives of one (scenario, slope)
        if aggregate.method == "mean":
            return jnp.mean(values)
        if aggregate.method == "worst":
            return jnp.max(values)
        count = max(1, int(np.ceil(aggregate.alpha * values.shape[0] - 1e-9)))
        return jnp.mean(jnp.sort(values)[-count:])

    def loss(theta):
        flat = space.to_flat(jnp.exp(theta)).astype(jnp.float32)
        gains = space.layout.unflatten(flat)
        totals = []
        for run, terrain, draws in runs:
            if draws is None:
                metrics = jax.vmap(lambda tr: run.run(gains, tr)[0])(terrain)
                totals.append(obj.objective_terms(metrics, cfg.objective.as_spec())["total"])
                continue
            metrics = jax.vmap(lambda tr: jax.vmap(lambda p: run.run(gains, tr, p)[0])(draws))(terrain)
            total = obj.objective_terms(metrics, cfg.objective.as_spec())["total"]  # (slopes, samples)
            totals.append(jax.vmap(reduce_draws)(total))
        return jnp.mean(jnp.concatenate(totals))

    return jax.jit(jax.value_and_grad(loss))


# -------------------------------------------------------------------------------------------------- outputs


def _write_history(out, name, rows, labels):
    def write_csv(tmp):
        with open(tmp, "w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=HISTORY_COLUMNS + list(labels), extrasaction="ignore")
            writer.writeheader()
            for r in rows:
                writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write(os.path.join(out, name), write_csv)


POPULATION = "population.csv"
POPULATION_COLUMNS = ["method", "iteration", "member", "draws", "objective", "status"]


def _write_population(out, phases, order, labels) -> list[str]:
    """population.csv: every point each population iteration (and each screen or stage) asked for, with the
    draws it saw, its objective and status there and its gains; nothing when no phase recorded one."""
    rows = [{"method": phases[p].method, "iteration": h["iteration"], **member}
            for p in order for h in phases[p].history for member in h.get("population", ())]
    if not rows:
        return []

    def write_csv(tmp):
        with open(tmp, "w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=POPULATION_COLUMNS + list(labels))
            writer.writeheader()
            for r in rows:
                writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write(os.path.join(out, POPULATION), write_csv)
    return [POPULATION]


def history_name(phase: str, order: list) -> str:
    """The history file of ``phase``.

    Args:
      phase: a phase name.
      order: the tuners' phase names, the configured method first.

    Returns:
      ``history.csv`` for ``order[0]``, else ``<phase>_history.csv``.
    """
    return "history.csv" if phase == order[0] else f"{phase}_history.csv"


class FinalRun(NamedTuple):
    """The end of a tune: rows 0 (the exported set), 1 (the start) and 2 (the reference gain set as it is,
    every element, like the sweep's reference row), scored."""

    flats: np.ndarray  # (3, n) their full flat gains
    scored: Any  # scoring.Scored on the tuning draws 0 .. samples - 1 (every iteration's without resampling)
    held: Any  # on the held-out slopes (None without any, or without a scenario that meets a slope)
    test: Any  # on the test draws (None without tune.test)
    final_s: float  # seconds of the tuning-draw and held-out evaluations
    test_s: float  # seconds of the test evaluation (and its delay check)
    verdict: Any = None  # TestVerdict: the exported set against the constraints on the test draws


def final_run(exp: Experiment, theta0: np.ndarray, selection: Selection, evaluate: _Objective,
              note=None, folder: str = ".") -> FinalRun:
    """Evaluate the exported set, the start and the reference once more.

    Args:
      exp: the tune's experiment.
      theta0: (d,) the start's theta.
      selection: the exported candidate.
      evaluate: the tune's objective (its ``executor`` runs the delay checks too).
      note: ``note(text)`` progress callback, or None.
      folder: the output folder (the failures' replay lines run there).

    Returns:
      A ``FinalRun``; its ``verdict`` only with test draws, perturbations and ``tune.constraints``, with the
      dominant failure of each scenario below the success bound (``failures.dominant_failures``: one test draw
      each replayed on C MuJoCo for its first events).
    """
    cfg = exp.config
    t, space = cfg.tune, exp.space
    reference_flat = space.layout.flatten(exp.reference_gains)
    flats = np.stack([space.to_flat(np.exp(selection.best.theta)), space.to_flat(np.exp(theta0)), reference_flat])
    started = time.perf_counter()
    scored = evaluate.scored(flats)
    held = None
    if cfg.held_out_slopes_deg and any(ev.uses_slopes(s) for s in cfg.scenarios):
        held = evaluate.scored(flats, slopes=cfg.held_out_slopes_deg)
    final_s = time.perf_counter() - started
    started = time.perf_counter()
    if note is not None and t.test is not None:
        note(f"[test] the exported set on {t.test.samples} test draws (seed {t.test.seed})")
    test = evaluate.scored(flats, draw_spec=draw_spec_of(exp, t.test)) if t.test is not None else None
    verdict = None
    if test is not None and test.perturbed and t.constraints is not None:
        c, delay = t.constraints, None
        bound = None if c.min_delay_margin_ms is None else experiment.delay_steps(c.min_delay_margin_ms,
                                                                                 exp.robot_value)
        if bound is not None and c.delay_margin_on == "nominal":
            delay = nominal_delay_scan(exp, flats[0], bound, evaluate.executor)
        elif bound is not None:
            delay = delay_rows_ok(exp, flats[:1], draw_spec_of(exp, t.test), bound, evaluate.executor)[0]
        verdict = test_verdict(exp, test, delay)
        found = failures.dominant_failures(exp, test, verdict, flats[0], draw_spec_of(exp, t.test), note, folder)
        if found:
            verdict = verdict._replace(failures=tuple(found),
                                       sentence=f"{verdict.sentence} {failures.failures_sentence(found)}")
    return FinalRun(flats, scored, held, test, final_s, time.perf_counter() - started, verdict)


def tune_gains_document(exp: Experiment, sha: str, phases, order, selection: Selection, final: FinalRun,
                        argv=None) -> dict:
    """best_gains.json of a tune.

    Args:
      exp: the tune's experiment.
      sha: the config's sha256.
      phases: name -> ``Phase``.
      order: the tuners' phase names.
      selection: the exported candidate.
      final: the ``FinalRun``.
      argv: the command line, for the provenance.

    Returns:
      The exported set's document (``scoring.gains_document``) with its source and its held-out, validation,
      constraints and test blocks where they apply.
    """
    cfg = exp.config
    t, best = cfg.tune, selection.best
    source = {"kind": "tune", "config": cfg.name, "method": best.method, "iteration": best.iteration,
              "rollouts_used": phases[best.method].rollouts_used, "resample": t.resample}
    if len(order) > 1 or t.validation is not None:
        source.update(candidate=best.label, selected_by=selection.by)
    doc = scoring.gains_document(exp, final.flats[0], final.scored, 0, sha, t.seed, source, argv)
    if exp.tuning_perturbation_spec != exp.perturbation_spec:  # tuned on a wider mix than validation and test
        doc["tuning_perturbations"] = scoring.perturbation_summary(exp.tuning_perturbation_spec)
    held = final.held
    if held is not None:
        doc["held_out"] = {"slopes_deg": cfg.held_out_slopes_deg, "objective": scoring.clean(held.objective[0]),
                           "reference_objective": scoring.clean(held.objective[2]), "metrics": held.rollouts_of(0)}
    if t.validation is not None:
        doc["validation"] = validation_block(exp, selection)
    if t.constraints is not None:
        doc["constraints"] = constraints_block(exp, selection)
    if final.test is not None:
        doc["test"] = test_block(exp, final.test, final.verdict)
    return doc


def tune_result(exp: Experiment, phases, order, selection: Selection, final: FinalRun, wall, compile_s,
                tuning_s=None) -> dict:
    """What ``run_tune`` returns.

    Args:
      exp: the tune's experiment.
      phases: name -> ``Phase``.
      order: the tuners' phase names.
      selection: the exported candidate.
      final: the ``FinalRun``.
      wall: seconds of the tuning and selection in this invocation.
      compile_s: seconds spent compiling.
      tuning_s: seconds of the tuning iterations alone, or None.

    Returns:
      A dict: the objectives (and with perturbations the success rates) of the exported set, the start and the
      reference, the budget used, the timings in seconds and the constraints' verdict.
    """
    main, best, scored, test = phases[order[0]], selection.best, final.scored, final.test
    split = {"tuning_s": tuning_s, **(selection.seconds or {}), "final_evaluation_s": final.final_s,
             **({"test_s": final.test_s} if test is not None else {})}
    result = {"best_objective": float(scored.objective[0]), "start_objective": float(scored.objective[1]),
              "reference_objective": float(scored.objective[2]),
              "best_objective_tuning": best.tuning_objective,
              "start_objective_tuning": main.history[0]["objective"],
              "rollouts_used": main.rollouts_used, "wall_time_s": wall + final.final_s + final.test_s,
              "wall_split_s": split, "compile_time_s": compile_s,
              "method": best.method, "selected_by": selection.by,
              "best_on_bounds_note": gs.bound_note(gs.bound_hits(exp.space, np.exp(best.theta)))}
    if scored.perturbed:
        result.update(best_success_rate=float(scored.success_rate[0]), start_success_rate=float(scored.success_rate[1]),
                      reference_success_rate=float(scored.success_rate[2]))
    if selection.validation is not None:
        result.update(validation_objective=float(selection.validation.objective[selection.chosen]),
                      validation_success_rate=candidate_success_rate(selection.validation, selection.chosen))
    if selection.met is not None:
        result["constraints_met"] = selection.met
    if test is not None:
        result.update(test_objective=float(test.objective[0]), test_success_rate=candidate_success_rate(test, 0))
    if final.verdict is not None:
        result.update(test_constraints_met=final.verdict.met, verdict=final.verdict.sentence)
    return result


def write_plots(exp: Experiment, out: str, phases, order, final: FinalRun) -> list[str]:
    """convergence.png and, with perturbations and several scenarios, survival.png.

    convergence.png shows every tuner's best so far; survival.png the success rate per scenario, on the test draws
    if any.

    Args:
      exp: the tune's experiment.
      out: the output folder.
      phases: name -> ``Phase``.
      order: the tuners' phase names.
      final: the ``FinalRun``.

    Returns:
      The names of the files written.
    """

    cfg = exp.config
    t = cfg.tune
    extra = {}
    for phase in order[1:]:
        h = phases[phase].history
        extra[f"{phase}: best so far"] = ([r["rollouts_used"] for r in h], [r["best_objective"] for r in h])
    with atomic_file(os.path.join(out, "convergence.png"), suffix=".png") as tmp:
        plots.plot_convergence(tmp, phases[order[0]].history, f"{cfg.name}: {t.method} tuning", extra)
    pictures = ["convergence.png"]
    survival = final.test if final.test is not None else final.scored
    if survival.perturbed and len(survival.scenarios) > 1:
        draws = (f"{t.test.samples} test draws, seed {t.test.seed}" if final.test is not None else
                 f"{exp.perturbation_spec.samples} draws, seed {exp.perturbation_spec.seed}")
        with atomic_file(os.path.join(out, "survival.png"), suffix=".png") as tmp:
            plots.plot_scenario_survival(
                tmp, [scenario_label(s) for s in survival.scenarios],
                {"best (exported)": survival.scenario_success_rate[0], "start": survival.scenario_success_rate[1],
                 f"reference ({cfg.reference})": survival.scenario_success_rate[2]},
                f"{cfg.name}: success rate per scenario", draws)
        pictures.append("survival.png")
    return pictures


def _write_outputs(exp, sha, out, phases, order, theta0, selection: Selection, evaluate: _Objective, wall,
                   compile_s, argv, tuning_s=None, note=None):
    """Score the result once more (``final_run``) and write best_gains.json, the histories, the plots,
    report.md and the folder's provenance record into ``out``. Returns ``tune_result``."""

    cfg = exp.config
    final = final_run(exp, theta0, selection, evaluate, note, out)
    atomic_json(os.path.join(out, "best_gains.json"),
                tune_gains_document(exp, sha, phases, order, selection, final, argv))
    tested = [failures.TEST_DRAWS] if final.test is not None else []
    if tested:  # what `tecvp simulate --perturbations test_draws.json --draw N` replays a test draw from
        atomic_json(os.path.join(out, failures.TEST_DRAWS),
                    {"perturbations": scoring.perturbation_summary(draw_spec_of(exp, cfg.tune.test))})
    for phase in order:
        _write_history(out, history_name(phase, order), phases[phase].history, exp.space.labels)
    population = _write_population(out, phases, order, exp.space.labels)
    pictures = write_plots(exp, out, phases, order, final)
    result = tune_result(exp, phases, order, selection, final, wall, compile_s, tuning_s)
    report = report_text(exp, sha, phases, order, final.scored, final.held, final.test, selection, result, argv,
                         theta0, final.verdict)
    atomic_text(os.path.join(out, "report.md"), report)
    histories = [history_name(phase, order) for phase in order]
    prov = provenance.record(sha, cfg.tune.seed, backend=cfg.backend, argv=argv,
                             executor=executor_lib.record(evaluate.executor), robot=exp.robot_value)
    written = ["best_gains.json", *tested, *histories, *population, *pictures, "report.md", html_reports.REPORT,
               CHECKPOINT]
    provenance.write_folder_record(out, prov, written, config=cfg.name)
    html_reports.write(out, "tune")  # from the files above, the provenance record among them
    outputs.claim(out, [*written, provenance.PROVENANCE])
    return result


