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

Outputs: history.csv (and ``<method>_history.csv`` of a comparison), best_gains.json, report.md,
convergence.png.
"""

from __future__ import annotations

import csv
import os
import time
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from tecvp_jax._errors import TecvpError
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.store import checkpoint as checkpoint_file
from tecvp_jax.store import fingerprint, outputs
from tecvp_jax.store.atomic import atomic_file, atomic_json, atomic_text, atomic_write
from tecvp_jax.tuning import config, html_reports, replay, scoring, tuners
from tecvp_jax.tuning import evaluate as ev
from tecvp_jax.tuning import executor as executor_lib
from tecvp_jax.tuning import gain_space as gs
from tecvp_jax.tuning import halving as halving_lib
from tecvp_jax.tuning import objective as obj

CHECKPOINT = "checkpoint.npz"
LEGACY_CHECKPOINT = "checkpoint.pkl"  # written by versions before issue 14; never unpickled
CHECKPOINT_FORMAT = "tecvp-tune-checkpoint/4"
HISTORY_COLUMNS = ["method", "iteration", "rollouts_used", "objective", "status", "best_objective", "grad_norm"]
POOL_FIELDS = ("thetas", "objective", "status", "iteration", "shortfall")


class ResumeError(TecvpError, ValueError):
    pass


def make_optimizer(spec: config.Optimizer, iterations: int, clip_norm: float | None = None):
    """The optax optimizer; the learning rate decays along a cosine to ``decay_to`` x its start."""
    rate = spec.learning_rate
    if spec.decay_to < 1.0:
        rate = optax.cosine_decay_schedule(rate, max(iterations - 1, 1), alpha=spec.decay_to)
    base = {"adam": optax.adam, "sgd": optax.sgd, "adabelief": optax.adabelief,
            "rmsprop": optax.rmsprop}[spec.name](rate)
    return optax.chain(optax.clip_by_global_norm(clip_norm), base) if clip_norm else base


def start_gains_flat(cfg: config.Config) -> np.ndarray:
    """Every gain element at the start: ``factor`` x the start gain set."""
    start = cfg.tune.start
    return cfg.space.layout.flatten(start.gains) * start.factor


def tuning_space(cfg: config.Config) -> gs.GainSpace:
    """The searched dimensions around the start gain set: elements that are not searched keep their start
    values (``gain_space.base`` is the sweeps' base)."""
    space: gs.GainSpace = cfg.space
    return gs.GainSpace(space.layout, start_gains_flat(cfg), space.dimensions)


def start_theta(cfg: config.Config) -> np.ndarray:
    """Log of the searched dimensions at the start: ``factor`` x the start gain set, inside the bounds."""
    space: gs.GainSpace = cfg.space
    start = cfg.tune.start
    flat = space.layout.flatten(start.gains) * start.factor
    return np.clip(np.log(space.values_of(flat)), space.log_low, space.log_high)


def make_tuner(cfg, method: str) -> tuners.Tuner:
    """The population tuner ``method`` (es | cmaes) of ``cfg`` with its settings bound."""
    t, space = cfg.tune, cfg.space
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

class Pool(NamedTuple):
    """A tuner's best evaluated points by tuning objective (status first), best first: its candidates for
    the validation draws."""

    thetas: np.ndarray  # (k, d)
    objective: np.ndarray  # (k,)
    status: np.ndarray  # (k,) int64
    iteration: np.ndarray  # (k,) int64
    shortfall: np.ndarray | None = None  # (k,) the worst scenario's success rate below the minimum (None: 0s)


def empty_pool(ndim: int) -> Pool:
    return Pool(np.zeros((0, ndim)), np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))


def pooled(pool: Pool, thetas, fitness: tuners.Fitness, iteration: int, size: int) -> Pool:
    """The ``size`` best distinct points of ``pool`` and the newly evaluated ``thetas`` (ties: the earlier;
    with feasibility ranking the success-rate shortfall first; rows that did not see every draw left out)."""
    new = np.ones(len(fitness.objective), bool) if fitness.full is None else np.asarray(fitness.full, bool)
    shortfall = np.zeros(len(new)) if fitness.shortfall is None else np.asarray(fitness.shortfall, np.float64)
    thetas = np.concatenate([pool.thetas, np.asarray(thetas, np.float64)[new]])
    objective = np.concatenate([pool.objective, np.asarray(fitness.objective, np.float64)[new]])
    status = np.concatenate([pool.status, np.asarray(fitness.status, np.int64)[new]])
    its = np.concatenate([pool.iteration, np.full(int(new.sum()), iteration, np.int64)])
    earlier = np.zeros(len(pool.objective)) if pool.shortfall is None else pool.shortfall
    short = np.concatenate([earlier, np.round(shortfall[new], 9)])
    clean = np.where(np.isfinite(objective), objective, np.inf)
    keep = []
    for i in np.lexsort((np.arange(len(clean)), clean, status, short)):
        if len(keep) == size:
            break
        if not any(np.array_equal(thetas[i], thetas[j]) for j in keep):
            keep.append(i)
    keep = np.array(keep, np.int64)
    return Pool(thetas[keep], objective[keep], status[keep], its[keep], short[keep])


class Phase(NamedTuple):
    """One tuner's run: its state, budget, history rows (dicts) and candidates."""

    method: str
    state: Any  # tuners.EsState | tuners.CmaesState | tuners.GradientState
    rollouts_used: int
    history: tuple
    finished: bool
    pool: Pool

    @property
    def iteration(self) -> int:
        return self.state.iteration

    @property
    def best(self) -> tuners.Best:
        return self.state.best


def checkpoint_contents(sha: str, phases: dict) -> tuple[dict, dict]:
    """(JSON metadata, numeric arrays) of the tuning state ``phases`` (``checkpoint.save`` writes them): each
    phase's tuner state as its leaves, its pool as arrays, the rest (budget, history) as JSON."""
    meta = {"format": CHECKPOINT_FORMAT, "config_sha256": sha, "versions": fingerprint.numeric_versions(),
            "phases": {}}
    arrays = {}
    for name, phase in phases.items():
        leaves = tuners.leaves(phase.state)
        arrays.update({f"{name}/state/{i}": leaf for i, leaf in enumerate(leaves)})
        pool = phase.pool if phase.pool.shortfall is not None else phase.pool._replace(
            shortfall=np.zeros(len(phase.pool.objective)))
        arrays.update({f"{name}/pool/{key}": np.asarray(getattr(pool, key)) for key in POOL_FIELDS})
        meta["phases"][name] = {"method": phase.method, "rollouts_used": phase.rollouts_used,
                                "history": list(phase.history), "finished": phase.finished,
                                "state_leaves": len(leaves)}
    return meta, arrays


def restored_phase(name: str, meta: dict, arrays: dict, fresh_state) -> Phase:
    """Phase ``name`` of a checkpoint, its tuner state rebuilt on the structure of ``fresh_state`` (the
    tuner's ``init``); a state that does not fit is refused in one line."""
    entry = meta["phases"][name]
    try:
        stored = [arrays[f"{name}/state/{i}"] for i in range(entry["state_leaves"])]
        state = tuners.from_leaves(fresh_state, stored)
        pool = Pool(*[arrays[f"{name}/pool/{key}"] for key in POOL_FIELDS])
    except (KeyError, ValueError, TypeError, IndexError):
        raise ResumeError(f"--resume: the checkpoint's {name} state does not fit this config's tuner; run "
                          "without --resume") from None
    return Phase(entry["method"], state, int(entry["rollouts_used"]), tuple(entry["history"]),
                 bool(entry["finished"]), pool)


def _save_checkpoint(out, sha, phases):
    checkpoint_file.save(os.path.join(out, CHECKPOINT), *checkpoint_contents(sha, phases))
    outputs.claim(out, [CHECKPOINT])  # the folder's record of what tecvp wrote (store/outputs.py)


def _load_checkpoint(out, sha) -> tuple[dict, dict]:
    """(meta, arrays) of the folder's checkpoint, refused in one line unless this config wrote it."""
    path = os.path.join(out, CHECKPOINT)
    if not os.path.exists(path):
        legacy = os.path.exists(os.path.join(out, LEGACY_CHECKPOINT))
        raise ResumeError(f"--resume: {out} holds no checkpoint ({CHECKPOINT})"
                          + (f"; its {LEGACY_CHECKPOINT} of an older version is a pickle, which is never loaded "
                             "(unpickling runs code)" if legacy else "") + "; run without --resume")
    try:
        meta, arrays = checkpoint_file.load(path)
    except checkpoint_file.CheckpointError as error:
        raise ResumeError(f"--resume: {error}") from None
    if isinstance(meta, dict) and meta.get("config_sha256") == sha and meta.get("format") != CHECKPOINT_FORMAT:
        raise ResumeError(f"--resume: the checkpoint in {out} was written by another version of tecvp tune (format "
                          f"{meta.get('format')!r}, this one reads {CHECKPOINT_FORMAT!r}); run without --resume")
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT or meta.get("config_sha256") != sha:
        found = meta.get("config_sha256") if isinstance(meta, dict) else None
        raise ResumeError(f"--resume: the checkpoint in {out} belongs to another config or robot (sha256 "
                          f"{str(found or '?')[:12]}...); run without --resume or pick another --out")
    differences = fingerprint.version_differences(meta.get("versions"))
    if differences:
        raise ResumeError(f"--resume: the checkpoint in {out} was written with other versions ({'; '.join(differences)}):"
                          " the resumed tune would mix two versions' numbers; run without --resume (--overwrite), or "
                          "reinstall those versions")
    phases = meta.get("phases")
    fields = {"method": str, "rollouts_used": int, "history": list, "finished": bool, "state_leaves": int}
    if not isinstance(phases, dict) or not all(
            isinstance(entry, dict) and all(isinstance(entry.get(k), t) for k, t in fields.items())
            for entry in phases.values()):
        raise ResumeError(f"--resume: the checkpoint in {out} is malformed (its phases are not a tune's); run "
                          "without --resume (--overwrite)")
    return meta, arrays


BOUND_DRAW = -1  # Evaluation.draw of a rollout at the delay bound (tune.at_delay_bound): no draw of the mix
BOUND_POSITION = 1  # where the delay bound sits among the tuning draws: after the mix's first


class _Objective:
    """Objective of a batch of theta rows (log dimension values), evaluated with the sweep's batch program."""

    def __init__(self, cfg):
        self.cfg = cfg
        self.space: gs.GainSpace = cfg.space
        spec = cfg.tuning_perturbation_spec
        self.bound_steps = config.delay_bound_steps(cfg)  # tune.at_delay_bound: the delay it tunes at, else None
        bound = 0 if self.bound_steps is None else len(ev.rollout_rows(1, cfg.scenarios, cfg.slopes_deg))
        self.rollouts_per_gain_set = bound + len(ev.rollout_rows(1, cfg.scenarios, cfg.slopes_deg,
                                                                 0 if spec is None else spec.samples))

    def bound_evaluation(self, flat: np.ndarray) -> ev.Evaluation:
        """Full flat gain rows on the nominal robot with its control delay at ``bound_steps``
        (``tune.at_delay_bound``): one rollout per scenario and slope, draw index ``BOUND_DRAW``."""
        cfg = self.cfg
        spec = cfg.tuning_perturbation_spec
        at_bound = pert.make_spec(1, spec.seed, {"latency_steps": self.bound_steps})  # every other key nominal
        e = ev.evaluate(cfg.controller, cfg.scenarios, cfg.slopes_deg, flat, cfg.batch_size, backend=cfg.backend,
                        perturbations=spec, draw_spec=at_bound, robot_value=cfg.robot_value,
                        stop_fallen=cfg.early_stop, pad="power_of_two")
        return e._replace(draw=np.full_like(e.draw, BOUND_DRAW))

    def tuning_evaluation(self, flat: np.ndarray, draw_offset: int, first: int, count: int) -> ev.Evaluation:
        """Full flat gain rows on positions [first, first + count) of the tuning draws from ``draw_offset``:
        without ``tune.at_delay_bound`` position p is draw ``draw_offset + p``; with it position
        ``BOUND_POSITION`` is the nominal robot at the delay bound and the others the draws in order (a race's
        first rung sees a draw of the mix, its second the bound)."""
        spec = self.cfg.tuning_perturbation_spec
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
        return 1 if self.cfg.tuning_perturbation_spec is None else self.tuning_positions

    @property
    def tuning_positions(self) -> int:
        """Draws per scenario a tuning evaluation runs: the tuning draws, and the delay bound's with
        ``tune.at_delay_bound``."""
        return self.cfg.tuning_perturbation_spec.samples + (self.bound_steps is not None)

    def draw_offset(self, iteration: int | None) -> int:
        """The first tuning draw of ``iteration`` (1-based): 0, or (iteration - 1) x samples when resampling."""
        if iteration is None or self.cfg.tune.resample == "never":
            return 0
        return (iteration - 1) * self.cfg.perturbation_spec.samples

    def __call__(self, thetas: np.ndarray, iteration: int | None = None):
        return self.scored(self.space.to_flat(np.exp(np.asarray(thetas, np.float64))), self.draw_offset(iteration))

    def fitness(self, thetas: np.ndarray, iteration: int | None, halving=None) -> tuple[tuners.Fitness, int]:
        """(``Fitness``, rollouts run) of theta rows on the tuning draws of ``iteration``: every row on every
        draw, or with ``halving`` (a ``config.Halving``) a race over them (``tuning/halving.py``). With
        ``tune.ranking: feasibility_first`` the fitness carries the success-rate shortfall and its order."""
        cfg = self.cfg
        feasibility = cfg.tune.ranking == "feasibility_first"
        if halving is None:
            if self.bound_steps is None:
                scored = self(thetas, iteration)
            else:
                flat = self.space.to_flat(np.exp(np.asarray(thetas, np.float64)))
                scored = scoring.Scored(cfg, flat, self.tuning_evaluation(flat, self.draw_offset(iteration), 0,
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
        """Successive halving of full flat gain rows over the tuning draws [draw_offset, + samples)."""
        rungs = halving_lib.plan(len(flat), halving.first_samples, self.tuning_positions, halving.keep)

        def run(rows, first, count):
            return self.tuning_evaluation(rows, draw_offset, first, count)

        return halving_lib.race(np.asarray(flat, np.float64), rungs, run,
                                lambda rows, evaluation: scoring.Scored(self.cfg, rows, evaluation),
                                self.cfg.objective.min_success_rate)

    def evaluation(self, flat: np.ndarray, draw_offset: int = 0, draw_spec=None) -> ev.Evaluation:
        cfg = self.cfg
        return ev.evaluate(cfg.controller, cfg.scenarios, cfg.slopes_deg, flat, cfg.batch_size, backend=cfg.backend,
                           perturbations=cfg.tuning_perturbation_spec, draw_spec=draw_spec, draw_offset=draw_offset,
                           robot_value=cfg.robot_value, stop_fallen=cfg.early_stop, pad="power_of_two")

    def scored(self, flat: np.ndarray, draw_offset: int = 0, draw_spec=None, slopes=None) -> scoring.Scored:
        """``Scored`` of full flat gain rows on the tuning draws (shifted by ``draw_offset``) or on the draws of
        ``draw_spec`` (validation, test), on the tuning slopes or ``slopes``."""
        cfg = self.cfg if slopes is None else self.cfg.with_slopes(slopes)
        flat = np.asarray(flat, np.float64)
        distinct, first, sources = np.unique(flat, axis=0, return_index=True, return_inverse=True)
        if len(distinct) < len(flat):  # the same row twice (a start that is the reference): run it once
            order = np.argsort(first)  # in the order the rows come
            once = self.scored(flat[np.sort(first)], draw_offset, draw_spec, slopes).evaluation
            rank = np.empty(len(order), np.int64)
            rank[order] = np.arange(len(order))
            return scoring.Scored(cfg, flat, ev.repeated(once, rank[sources.reshape(-1)]))
        evaluation = ev.evaluate(cfg.controller, cfg.scenarios, cfg.slopes_deg, flat, cfg.batch_size,
                                 backend=cfg.backend, perturbations=cfg.tuning_perturbation_spec, draw_spec=draw_spec,
                                 draw_offset=draw_offset, robot_value=cfg.robot_value, stop_fallen=cfg.early_stop)
        return scoring.Scored(cfg, flat, evaluation)


def _history_row(method, iteration, rollouts, objective, status, best_objective, grad_norm, theta, labels):
    row = {"method": method, "iteration": iteration, "rollouts_used": rollouts, "objective": float(objective),
           "status": obj.STATUSES[int(status)], "best_objective": float(best_objective),
           "grad_norm": float(grad_norm)}
    row.update({label: float(v) for label, v in zip(labels, np.exp(theta))})
    return row


def population_rows(thetas: np.ndarray, fitness: tuners.Fitness, labels, all_draws: int) -> list[dict]:
    """population.csv's rows of one iteration: per asked point its number, the draws it saw (``all_draws``
    unless a race stopped it earlier), its objective and status there, and its gains."""
    draws = fitness.draws if fitness.draws is not None else np.full(len(thetas), all_draws)
    return [{"member": i, "draws": int(draws[i]), "objective": float(fitness.objective[i]),
             "status": obj.STATUSES[int(fitness.status[i])],
             **{label: float(v) for label, v in zip(labels, np.exp(thetas[i]))}} for i in range(len(thetas))]


def population_iteration(phase: Phase, tuner: tuners.Tuner, evaluate: _Objective, pool_size: int) -> Phase:
    """``phase`` one iteration on: ask, evaluate (one batch, or a race over the draws with ``tune.halving``),
    step; the history row and the pool follow."""
    it = phase.iteration + 1
    thetas = tuner.ask(phase.state)
    fitness, used = evaluate.fitness(thetas, it, evaluate.cfg.tune.halving)
    state = tuner.step(phase.state, fitness)
    rollouts = phase.rollouts_used + used
    c = tuner.reported(thetas, fitness)
    row = _history_row(phase.method, it, rollouts, fitness.objective[c], fitness.status[c], state.best.objective,
                       tuner.diagnostic(state), thetas[c], evaluate.space.labels)
    row["population"] = population_rows(thetas, fitness, evaluate.space.labels, evaluate.draws_per_scenario)
    return phase._replace(state=state, rollouts_used=rollouts, history=phase.history + (row,),
                          pool=pooled(phase.pool, thetas, fitness, it, pool_size))


SCREEN = "screen"
SCREEN_COLUMNS = ("draws", "objective", "shortfall", "status", "place")  # ScreenState.rows (in the checkpoint)


class ScreenState(NamedTuple):
    """The Sobol screen's state: done (1) or not (0), its best point, and per raced row (the start first)
    ``SCREEN_COLUMNS``."""

    iteration: int
    best: tuners.Best
    rows: np.ndarray  # (count + 1, 5)


def screen_thetas(cfg, theta0: np.ndarray) -> np.ndarray:
    """(count + 1, d): the start, then ``tune.screen.count`` scrambled-Sobol points of the log box."""
    space, screen = cfg.space, cfg.tune.screen
    unit = gs.sample_unit("sobol", space.ndim, screen.count, None, screen.seed)
    return np.concatenate([np.asarray(theta0, np.float64)[None],
                           space.log_low + unit * (space.log_high - space.log_low)])


def screen_draw_offset(cfg) -> int:
    """The screen's first tuning draw: after every iteration's draws when resampling (no tuner iteration
    sees them), else the same draws as every iteration."""
    t = cfg.tune
    return t.iterations * cfg.perturbation_spec.samples if t.resample == "every_iteration" else 0


STAGE_PREFIX = "stage_"  # a tune.stages entry's phase: stage_<name>


def stage_dimensions(cfg, stage: config.Stage) -> np.ndarray:
    """Indices of the searched dimensions whose gain is one of ``stage.gains``."""
    return np.array([j for j, d in enumerate(cfg.space.dimensions) if d.gain in stage.gains], np.int64)


def stage_config(cfg, stage: config.Stage):
    """``cfg`` on the scenario entries that ``stage.scenarios`` names (in the config's order)."""
    return cfg.model_copy(update={"scenarios": [s for s in cfg.scenarios if s.name in stage.scenarios]})


def stage_thetas(cfg, stage: config.Stage, theta0: np.ndarray) -> np.ndarray:
    """(count + 1, d): the start, then ``stage.count`` scrambled-Sobol points of the stage's dimensions
    (their part of the log box), every other dimension at the start's value."""
    space, idx = cfg.space, stage_dimensions(cfg, stage)
    unit = gs.sample_unit("sobol", len(idx), stage.count, None, stage.seed)
    thetas = np.repeat(np.asarray(theta0, np.float64)[None], stage.count + 1, axis=0)
    thetas[1:, idx] = space.log_low[idx] + unit * (space.log_high[idx] - space.log_low[idx])
    return thetas


def stage_draw_offset(cfg, k: int) -> int:
    """Stage ``k``'s first tuning draw: after the screen's when resampling (no other phase sees them)."""
    every = cfg.tune.resample == "every_iteration"
    return screen_draw_offset(cfg) + (k + 1) * cfg.perturbation_spec.samples if every else 0


def screen_phase(phase: Phase, cfg, evaluate: "_Objective", theta0: np.ndarray, pool_size: int,
                 thetas: np.ndarray | None = None, draw_offset: int | None = None, name: str = SCREEN,
                 race=None) -> Phase:
    """The screen: the start and the Sobol points raced over the draws (``tune.screen``); the best finalist
    by feasibility, then objective, is where the tuners start; the finalists join the candidates. A stage
    (``tune.stages``) is the same race (``race``: its ``config.Stage``) of its ``thetas`` from ``draw_offset``
    by ``evaluate`` on its scenarios."""
    thetas = screen_thetas(cfg, theta0) if thetas is None else thetas
    offset = screen_draw_offset(cfg) if draw_offset is None else draw_offset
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


def autodiff_iteration(phase: Phase, program, optimizer, space: gs.GainSpace, rollouts_per_eval: int,
                       pool_size: int) -> Phase:
    it = phase.iteration + 1
    theta = phase.state.theta
    value, grad = program(jnp.asarray(theta, jnp.float32))
    value = float(value)
    state = tuners.gradient_step(phase.state, optimizer, space.log_low, space.log_high, value, grad)
    status = 0 if np.isfinite(value) else obj.STATUSES.index("nonfinite")
    rollouts = phase.rollouts_used + rollouts_per_eval
    row = _history_row("autodiff", it, rollouts, value, status, state.best.objective, state.grad_norm, theta,
                       space.labels)
    fitness = tuners.Fitness(np.array([value]), np.array([status], np.int64))
    return phase._replace(state=state, rollouts_used=rollouts, history=phase.history + (row,),
                          pool=pooled(phase.pool, theta[None], fitness, it, pool_size))


def _centre(state) -> np.ndarray:
    """Where a tuner's search stands: CMA-ES's mean, the ES's (or gradient descent's) theta, the screen's best."""
    if isinstance(state, ScreenState):
        return np.array(state.best.theta, np.float64)
    return np.array(state.mean if isinstance(state, (tuners.CmaesState, tuners.IpopState)) else state.theta,
                    np.float64)


def run_tune(cfg: config.Config, sha: str, out: str, resume: bool = False, show_progress: bool = True, argv=None,
             on_iteration=None, overwrite: bool = False) -> dict:
    """Run (or resume) the tuning of ``cfg`` into folder ``out``.

    Args:
      resume: continue from ``out``'s checkpoint.
      overwrite: a new run into a folder of an earlier one: its files (all of them written by tecvp,
        ``store.outputs``) are deleted first.
      on_iteration: ``on_iteration(phase, iteration)`` is called after each checkpoint (tests use it to
        interrupt a run).

    Returns:
      ``tune_result``'s summary of the run.
    """
    cfg = cfg.with_space(tuning_space(cfg))
    t = cfg.tune
    space: gs.GainSpace = cfg.space
    if not resume and os.path.isdir(out) and os.listdir(out):
        if overwrite:
            try:
                outputs.clear_folder(out)
            except outputs.OutputError as error:
                raise ResumeError(str(error)) from None
        elif any(os.path.exists(os.path.join(out, name)) for name in (CHECKPOINT, LEGACY_CHECKPOINT)):
            raise ResumeError(f"--out: {out} holds a tuning checkpoint; pass --resume to continue it, --overwrite "
                              "to start again, or choose another folder")
        else:
            raise ResumeError(f"--out: {out} holds the outputs of an earlier run; pass --overwrite to replace them, "
                              "or choose another folder")
    # the checkpoint belongs to this config and this robot: another robot's state is never resumed
    ckpt_key = sha if cfg._robot is None else f"{sha}+robot:{cfg.robot_value.sha256}"
    meta, arrays = _load_checkpoint(out, ckpt_key) if resume else (None, None)
    saved = set(meta["phases"]) if meta else set()
    os.makedirs(out, exist_ok=True)
    evaluate = _Objective(cfg)
    theta0 = start_theta(cfg)
    wall_start = time.perf_counter()
    compile_before = ev.compile_seconds()
    pool_size = t.validation.candidates if t.validation is not None else 1

    def note(text):
        if show_progress:
            print(f"tune {cfg.name} {text}, {time.perf_counter() - wall_start:.0f} s", flush=True)

    order = t.phases
    phases, advance = {}, {}
    for k, stage in enumerate(t.stages):  # each gain family alone on its scenarios; its best joins the start
        name = STAGE_PREFIX + stage.name
        fresh = ScreenState(0, tuners.no_best(theta0), np.zeros(0))
        phases[name] = (restored_phase(name, meta, arrays, fresh._replace(rows=np.zeros((stage.count + 1, 5))))
                        if name in saved else Phase(name, fresh, 0, (), False, empty_pool(space.ndim)))
        if not phases[name].finished:
            sub = stage_config(cfg, stage)
            phases[name] = screen_phase(phases[name], sub, _Objective(sub), theta0, pool_size,
                                        stage_thetas(cfg, stage, theta0), stage_draw_offset(cfg, k), name, stage)
            _save_checkpoint(out, ckpt_key, phases)
            h = phases[name].history[-1]
            note(f"[stage {stage.name}] {', '.join(stage.gains)} on {', '.join(stage.scenarios)}: "
                 f"{stage.count} Sobol points and the start raced over the draws: best {h['best_objective']:.5g} "
                 f"({h['status']}), rollouts {h['rollouts_used']}")
        theta0 = np.array(phases[name].best.theta)
    if t.screen is not None:  # the Sobol screen first: the tuners start from its best point
        fresh = ScreenState(0, tuners.no_best(theta0), np.zeros(0))
        phases[SCREEN] = (restored_phase(SCREEN, meta, arrays, fresh._replace(rows=np.zeros((t.screen.count + 1, 5))))
                          if SCREEN in saved else Phase(SCREEN, fresh, 0, (), False, empty_pool(space.ndim)))
        if not phases[SCREEN].finished:
            phases[SCREEN] = screen_phase(phases[SCREEN], cfg, evaluate, theta0, pool_size)
            _save_checkpoint(out, ckpt_key, phases)
            h = phases[SCREEN].history[-1]
            note(f"[screen] {t.screen.count} Sobol points and the start raced over the draws: best "
                 f"{h['best_objective']:.5g} ({h['status']}), rollouts {h['rollouts_used']}")
        theta0 = np.array(phases[SCREEN].best.theta)
    for method in order:
        if method == "autodiff":
            optimizer = make_optimizer(t.optimizer, t.iterations, t.autodiff.clip_norm)
            program = _autodiff_program(cfg)
            fresh = tuners.gradient_init(theta0, optimizer)
            advance[method] = lambda ph, program=program, optimizer=optimizer: autodiff_iteration(  # noqa: E731
                ph, program, optimizer, space, evaluate.rollouts_per_gain_set, pool_size)
        else:
            tuner = make_tuner(cfg, method)
            fresh = tuner.init(theta0)
            advance[method] = lambda ph, tuner=tuner: population_iteration(ph, tuner, evaluate, pool_size)  # noqa: E731
        phases[method] = (restored_phase(method, meta, arrays, fresh) if method in saved else
                          Phase(method, fresh, 0, (), False, empty_pool(space.ndim)))
    for method in order:
        while phases[method].iteration < t.iterations:
            phases[method] = advance[method](phases[method])
            _save_checkpoint(out, ckpt_key, phases)
            h = phases[method].history[-1]
            note(f"[{method}] iteration {h['iteration']}/{t.iterations}: objective {h['objective']:.5g} "
                 f"({h['status']}), best {h['best_objective']:.5g}, rollouts {h['rollouts_used']}")
            if on_iteration is not None:
                on_iteration(method, phases[method].iteration)
        phases[method] = phases[method]._replace(finished=True)
    _save_checkpoint(out, ckpt_key, phases)
    tuning_s = time.perf_counter() - wall_start  # this invocation's iterations (none when resuming a finished run)
    theta0 = start_theta(cfg)  # the report's start: the configured one (the screen's best is a candidate)
    selection = select(cfg, evaluate, phases, ([SCREEN] if SCREEN in phases else []) + order, note)
    wall = time.perf_counter() - wall_start
    return _write_outputs(cfg, sha, out, phases, order, theta0, selection, evaluate, wall,
                          ev.compile_seconds() - compile_before, argv, tuning_s, note)


# ------------------------------------------------------------------------------------------------ selection

class Candidate(NamedTuple):
    label: str  # "es best", "es #2", "cmaes final centre", ...
    method: str
    theta: np.ndarray
    iteration: int
    tuning_objective: float  # nan: never evaluated while tuning (a final centre)
    tuning_status: str | None


class Selection(NamedTuple):
    """Which candidate is exported, and why."""

    candidates: list  # [Candidate]
    chosen: int
    by: str  # "validation" | "tuning objective"
    validation: Any = None  # scoring.Scored of the candidates on the validation draws
    rank: np.ndarray | None = None  # each candidate's place in the validation ranking (0 best)
    values: list | None = None  # per candidate: success_rate, routh_margin_tripod, delay_margin_ms
    violation: np.ndarray | None = None  # per candidate: the sum of its relative shortfalls (0: meets all)
    finalists: tuple = ()
    met: bool | None = None  # constraints given: whether the chosen candidate meets them all
    seconds: dict | None = None  # wall time of the selection's parts: validation_s, margins_s

    @property
    def best(self) -> Candidate:
        return self.candidates[self.chosen]


def candidates_of(phases: dict, order: list, with_pools: bool) -> list[Candidate]:
    """Each tuner's candidates, distinct: its pool (``with_pools``; else its best point alone) and its final
    centre (``with_pools`` only)."""
    out = []
    for method in order:
        phase = phases[method]
        pool = phase.pool
        for j in range(len(pool.objective) if with_pools else 0):
            out.append(Candidate(f"{method} best" if j == 0 else f"{method} #{j + 1}", method, pool.thetas[j],
                                 int(pool.iteration[j]), float(pool.objective[j]), obj.STATUSES[int(pool.status[j])]))
        if not with_pools:
            best = phase.best
            out.append(Candidate(f"{method} best", method, best.theta, best.iteration, best.objective,
                                 obj.STATUSES[best.status]))
        else:
            out.append(Candidate(f"{method} final centre", method, _centre(phase.state), phase.iteration,
                                 float("nan"), None))
    distinct = []
    for c in out:
        if not any(np.array_equal(c.theta, d.theta) for d in distinct):
            distinct.append(c)
    return distinct


def candidate_success_rate(scored: scoring.Scored, g: int) -> float:
    """The success rate of gain set ``g`` that constraints check: its worst scenario's share of draws that end
    ok (a scenario is one entry of ``scenarios:`` at one slope)."""
    return float(scored.worst_scenario_success_rate[g])


def shortfalls(c: config.Constraints, values: dict) -> dict:
    """Per constraint given: 0 where ``values`` meet it, else by how much they miss it, relative to the bound
    (the success rate's absolutely); inf for a delay margin that was not measured. A delay margin of None
    (not ok even at 0 ms) counts as -1 ms."""
    out = {}
    if c.min_success_rate is not None:
        out["min_success_rate"] = max(0.0, c.min_success_rate - values["success_rate"])
    if c.min_routh_margin is not None:
        v = values["routh_margin_tripod"]
        out["min_routh_margin"] = (np.inf if not np.isfinite(v) else
                                   max(0.0, (c.min_routh_margin - v) / (c.min_routh_margin or 1.0)))
    if c.min_delay_margin_ms is not None:
        if "delay_margin_ms" not in values:
            out["min_delay_margin_ms"] = np.inf
        else:
            v = -1.0 if values["delay_margin_ms"] is None else values["delay_margin_ms"]
            out["min_delay_margin_ms"] = max(0.0, (c.min_delay_margin_ms - v) / (c.min_delay_margin_ms or 1.0))
    return out


def delay_margins(cfg, flats: np.ndarray, draw_spec, threshold: float, max_steps: int | None = None,
                  nominal: bool = False) -> list:
    """The delay margin [ms] of each gain row on the draws of ``draw_spec``, with the machinery of ``tecvp
    robustness`` (its program with the latency range widened to 0-``MAX_DELAY_STEPS`` steps): every draw's
    control delay set to k steps for k = 0, 1, ...; the margin is the largest k x the time step up to which
    the row's success rate over the draws (every scenario and slope) stays >= ``threshold`` (None: not even
    at 0). A row leaves the search at its first failing k; the search ends when none is left.

    ``nominal``: the nominal robot instead of the draws (``draw_spec`` unused), and every scenario and slope
    must end ok (``threshold`` 1): ``tecvp robustness``'s delay margin."""
    from tecvp_jax.tuning import robustness

    wide = robustness.search_spec(cfg.perturbation_spec)
    step_ms = 1e3 * float(ev.mj_model(wide, cfg.robot_value).opt.timestep)
    last = robustness.MAX_DELAY_STEPS if max_steps is None else min(max_steps, robustness.MAX_DELAY_STEPS)
    if nominal:  # every delay of every row at once: a few full chunks instead of many small ones
        scans = nominal_delay_scan(cfg, np.atleast_2d(flats), last)
        return [None if any(k is None for k in scan) else min(scan) * step_ms for scan in scans]
    setups = []
    for scen in cfg.scenarios:
        prog = ev.program(ev.scenario_key(cfg.controller, scen, cfg.robot_value), cfg.backend, wide)
        base = [pert.draw(draw_spec, d, prog.start_contacts_xy) for d in range(draw_spec.samples)]
        terrains = [ev.terrain_for(prog, slope) for slope in (cfg.slopes_deg if ev.uses_slopes(scen) else [0.0])]
        setups.append((prog, terrains, base))
    margins, alive = [None] * len(flats), list(range(len(flats)))
    for k in range(last + 1):
        ok = {g: [] for g in alive}
        for prog, terrains, base in setups:  # every slope of a scenario in one call: fuller chunks
            rows = [(g, terrain, p._replace(latency_steps=np.asarray(k))) for terrain in terrains for g in alive
                    for p in base]
            metrics = ev.evaluate_rows(prog, flats[[g for g, _, _ in rows]], [t for _, t, _ in rows],
                                       pert.as_batch([p for _, _, p in rows]), cfg.batch_size,
                                       stop_fallen=cfg.early_stop, pad=_pad(cfg))
            for (g, _, _), status in zip(rows, metrics["status"]):
                ok[g].append(int(status) == 0)
        for g in list(alive):
            if np.mean(ok[g]) < threshold - 1e-12:
                alive.remove(g)
            else:
                margins[g] = k * step_ms
        if not alive:
            break
    return margins


def draw_spec_of(cfg, block):
    """The perturbation spec of ``tune.validation`` or ``tune.test``: the config's ranges, its samples and seed."""
    return cfg.perturbation_spec._replace(samples=block.samples, seed=block.seed)


def select(cfg, evaluate: _Objective, phases: dict, order: list, note=None) -> Selection:
    """The exported candidate. Without validation: the best point of the tuners by tuning objective (status
    first; ties: the configured method's). With validation: every candidate on the validation draws, ranked
    there (``Scored.order``: the objective after ``objective.min_success_rate``); with constraints, the
    finalists for the delay margin are the ``finalists`` best by (misses a constraint, how much, validation
    rank), and the exported one is the first by that order among those that meet every constraint, or the
    least-violating one if none does (``met`` False)."""
    t, space = cfg.tune, cfg.space
    if t.validation is None:
        cands = candidates_of(phases, order, with_pools=False)
        keys = [tuners.rank_key(c.tuning_objective, obj.STATUSES.index(c.tuning_status)) for c in cands]
        return Selection(cands, min(range(len(cands)), key=lambda i: (keys[i], i)), "tuning objective")
    cands = candidates_of(phases, order, with_pools=True)
    spec = draw_spec_of(cfg, t.validation)
    if note is not None:
        note(f"[validation] {len(cands)} candidates on {spec.samples} draws (seed {spec.seed})")
    flats = space.to_flat(np.exp(np.stack([c.theta for c in cands])))
    started = time.perf_counter()
    scored = evaluate.scored(flats, draw_spec=spec)
    seconds = {"validation_s": time.perf_counter() - started, "margins_s": 0.0}
    rank = np.empty(len(cands), np.int64)
    rank[scored.order()] = np.arange(len(cands))
    values = [{"success_rate": candidate_success_rate(scored, g),
               "routh_margin_tripod": float(scored.margins["routh_margin_tripod"][g])} for g in range(len(cands))]
    c = t.constraints
    if c is None:
        return Selection(cands, int(np.argmin(rank)), "validation", scored, rank, values, seconds=seconds)
    cheap = [sum(x for key, x in shortfalls(c, v).items() if key != "min_delay_margin_ms") for v in values]
    by_cheap = sorted(range(len(cands)), key=lambda g: (cheap[g] > 0, cheap[g], rank[g]))
    finalists = ()
    if c.min_delay_margin_ms is not None:
        finalists = tuple(by_cheap[:t.validation.finalists])
        threshold = c.min_success_rate if c.min_success_rate is not None else cfg.objective.min_success_rate
        if note is not None:
            note(f"[validation] the delay margin of {len(finalists)} finalist(s), up to {t.validation.max_delay_ms} ms")
        started = time.perf_counter()
        step_ms = 1e3 * float(ev.mj_model(cfg.perturbation_spec, cfg.robot_value).opt.timestep)
        cap = int(round(t.validation.max_delay_ms / step_ms))
        for g, margin in zip(finalists, delay_margins(cfg, flats[list(finalists)], spec, threshold, cap,
                                                      nominal=c.delay_margin_on == "nominal")):
            values[g]["delay_margin_ms"] = margin
        seconds["margins_s"] = time.perf_counter() - started
    violation = np.array([sum(shortfalls(c, v).values()) for v in values])
    chosen = min(range(len(cands)), key=lambda g: (violation[g] > 0, violation[g], rank[g]))
    return Selection(cands, chosen, "validation", scored, rank, values, violation, finalists,
                     bool(violation[chosen] == 0), seconds)


def _autodiff_program(cfg):
    """value_and_grad of the objective over the tuning rollouts w.r.t. theta (one compile per run): the mean
    over scenarios and slopes, and with perturbations the config's aggregate over each one's draws (the same
    draws at every iteration; the CVaR's worst draws are picked by a sort, differentiable almost everywhere)."""
    from tecvp_jax.sim import rollout

    space: gs.GainSpace = cfg.space
    t = cfg.tune
    from tecvp_jax.model import robot

    spec = cfg.tuning_perturbation_spec
    runs = []
    model = robot.load_mj_model(cfg.robot_value, heightfield=None if spec is None else pert.heightfield_kwargs(spec))
    model.opt.iterations = 1  # MJX's constraint solver loops with lax.while_loop unless it runs one iteration,
    # and reverse-mode autodiff cannot go through a while_loop: the gradient program steps a one-iteration
    # solver (its line search is scan-based). Histories report that program's objective; the final
    # evaluation (report.md, best_gains.json) uses the full solver.
    for scen in cfg.scenarios:
        key = ev.scenario_key(cfg.controller, scen, cfg.robot_value)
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

def _row_numbers(scored: scoring.Scored, g: int) -> dict:
    out = {"objective": scoring.clean(scored.objective[g]), "status": obj.STATUSES[scored.status[g]]}
    if scored.perturbed:
        out["success_rate"] = scoring.clean(candidate_success_rate(scored, g))
    return out


def validation_block(cfg, selection: Selection) -> dict:
    """best_gains.json's ``validation``: every candidate's numbers on the validation draws and the choice."""
    v, s = cfg.tune.validation, selection
    rows = []
    for g, c in enumerate(s.candidates):
        row = {"label": c.label, "method": c.method, "iteration": c.iteration,
               "tuning_objective": scoring.clean(c.tuning_objective), "tuning_status": c.tuning_status,
               "rank": int(s.rank[g]), **_row_numbers(s.validation, g),
               "routh_margin_tripod": scoring.clean(s.values[g]["routh_margin_tripod"])}
        if s.finalists:
            row["finalist"] = g in s.finalists
            row["delay_margin_ms"] = scoring.clean(s.values[g].get("delay_margin_ms"))
        if s.violation is not None:
            row["violation"] = scoring.clean(s.violation[g])
        rows.append(row)
    return {"samples": v.samples, "seed": v.seed, "candidates": rows, "chosen": s.best.label}


def constraints_block(cfg, selection: Selection) -> dict:
    """best_gains.json's ``constraints``: the bounds, the exported set's values and whether it meets them."""
    c, s = cfg.tune.constraints, selection
    values = s.values[s.chosen]
    on = {} if c.delay_margin_on == "validation_draws" else {"delay_margin_on": c.delay_margin_on}
    return {"bounds": {k: v for k, v in c.model_dump().items() if v is not None and k.startswith("min_")}, **on,
            "values": {k: scoring.clean(v) for k, v in values.items()},
            "shortfalls": {k: scoring.clean(v) for k, v in shortfalls(c, values).items()}, "met": s.met,
            "finalists": [s.candidates[g].label for g in s.finalists]}


def test_block(cfg, test: scoring.Scored, verdict: TestVerdict | None = None) -> dict:
    """best_gains.json's ``test``: the exported set (and the start and reference) on the test draws, and with
    constraints the verdict on them, scenario by scenario (``constraints_met``, ``verdict``, ``scenarios``)."""
    out = {"samples": cfg.tune.test.samples, "seed": cfg.tune.test.seed, **_row_numbers(test, 0),
           "start": _row_numbers(test, 1), "reference": _row_numbers(test, 2)}
    if verdict is not None:
        out.update(constraints_met=verdict.met, verdict=verdict.sentence,
                   delay_bound_ms=verdict.delay_bound_ms, routh_margin_tripod=scoring.clean(verdict.routh_margin),
                   scenarios=[{k: scoring.clean(v) if isinstance(v, float) else v for k, v in r.items()}
                              for r in verdict.scenarios])
    return out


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


class TestVerdict(NamedTuple):
    """Whether the exported set meets every constraint on the test draws, scenario by scenario.

    ``scenarios``: per scenario {scenario (label), ok, trials, success_rate, wilson_low, wilson_high,
    success_met, delay_ok, delay_success_rate, delay_met}; the delay columns are every test draw with its control
    delay set to the constraint's bound (absent without that constraint); with ``delay_margin_on: nominal``,
    ``nominal_delay_margin_ms`` (the nominal robot's, searched up to the bound) and ``delay_met`` instead."""

    met: bool
    scenarios: list
    min_success_rate: float | None
    delay_bound_ms: float | None
    delay_steps: int | None
    routh_margin: float
    routh_met: bool | None
    sentence: str


def _pad(cfg) -> str:
    """How the delay searches pad their chunks: to the next power of two where fallen rollouts stop early (the
    mission recipe's runs), else to ``batch_size`` (the chunk shapes the earlier committed tunes ran)."""
    return "power_of_two" if cfg.early_stop else "batch"


def _wide_program_ok(cfg, flats: np.ndarray, draws_of) -> list:
    """Per scenario entry: (slopes, G, D) bool, whether each gain row of ``flats`` (G, n) ends ok on each slope
    with each of the D draws ``draws_of(program)`` (``Perturbation``s) gives, run through ``tecvp robustness``'s
    wide-latency program (every slope, row and draw of a scenario in one call)."""
    from tecvp_jax.tuning import robustness

    wide = robustness.search_spec(cfg.perturbation_spec)
    out = []
    for scen in cfg.scenarios:
        prog = ev.program(ev.scenario_key(cfg.controller, scen, cfg.robot_value), cfg.backend, wide)
        draws = draws_of(prog)
        slopes = cfg.slopes_deg if ev.uses_slopes(scen) else [0.0]
        rows = [(ev.terrain_for(prog, slope), g, p) for slope in slopes for g in range(len(flats)) for p in draws]
        metrics = ev.evaluate_rows(prog, flats[[g for _, g, _ in rows]], [t for t, _, _ in rows],
                                   pert.as_batch([p for _, _, p in rows]), cfg.batch_size,
                                   stop_fallen=cfg.early_stop, pad=_pad(cfg))
        out.append(np.asarray(metrics["status"]).reshape(len(slopes), len(flats), len(draws)) == 0)
    return out


def delay_rows_ok(cfg, flats: np.ndarray, draw_spec, steps: int) -> list:
    """Per gain row, per scenario (entry x slope, in ``Scored`` order): (ok count, draws) with every draw of
    ``draw_spec``'s control delay set to ``steps`` (``tecvp robustness``'s wide-latency program)."""
    out = [[] for _ in flats]
    for ok in _wide_program_ok(cfg, flats, lambda prog: [
            pert.draw(draw_spec, d, prog.start_contacts_xy)._replace(latency_steps=np.asarray(steps))
            for d in range(draw_spec.samples)]):
        for j in range(ok.shape[0]):
            for g in range(len(flats)):
                out[g].append((int(ok[j, g].sum()), draw_spec.samples))
    return out


def nominal_delay_scan(cfg, flat: np.ndarray, steps: int) -> list:
    """Per scenario (entry x slope, in ``Scored`` order): the nominal robot's delay margin [steps] of the gain
    row ``flat`` (n,), searched up to ``steps`` (the largest k such that every delay 0..k ends ok; None: not
    even 0); of each row for ``flat`` (G, n). ``tecvp robustness``'s wide-latency program, every k and row of
    a scenario in one call."""
    from tecvp_jax.tuning import robustness

    flats = np.atleast_2d(np.asarray(flat))
    nominal = pert.nominal_draw(robustness.search_spec(cfg.perturbation_spec))
    delays = [nominal._replace(latency_steps=np.asarray(k)) for k in range(steps + 1)]
    out = [[] for _ in flats]
    for ok in _wide_program_ok(cfg, flats, lambda prog: delays):
        for j in range(ok.shape[0]):
            for g in range(len(flats)):
                failing = np.flatnonzero(~ok[j, g])
                out[g].append(steps if not len(failing) else (None if failing[0] == 0 else int(failing[0]) - 1))
    return out if np.ndim(flat) == 2 else out[0]


def test_verdict(cfg, test: scoring.Scored, delay: list | None, step_ms: float) -> TestVerdict:
    """The exported set (row 0 of ``test``) against ``tune.constraints`` on the test draws: each scenario's
    success rate (with its 95 % Wilson interval), each scenario at the delay bound (``delay``: row 0 of
    ``delay_rows_ok``; with ``constraints.delay_margin_on: nominal``, ``nominal_delay_scan``'s margins in
    steps), the Routh margin; and the one sentence that says so."""
    from tecvp_jax.tuning import robustness

    c = cfg.tune.constraints
    nominal = c.delay_margin_on == "nominal"
    rate = c.min_success_rate if c.min_success_rate is not None else cfg.objective.min_success_rate
    ok = test.rollout_status == 0
    rows = []
    for k, ref in enumerate(test.scenarios):
        mine = (test.evaluation.gain_set == 0) & (test.scenario_of_rollout == k)
        good, trials = int(ok[mine].sum()), int(mine.sum())
        low, high = robustness.wilson_interval(good, trials)
        label = scenario_label(ref)
        row = {"scenario": label, "ok": good, "trials": trials, "success_rate": good / trials, "wilson_low": low,
               "wilson_high": high, "success_met": good / trials >= rate - 1e-12}
        if delay is not None and nominal:
            margin = None if delay[k] is None else delay[k] * step_ms
            row.update(nominal_delay_margin_ms=margin,
                       delay_met=margin is not None and margin >= c.min_delay_margin_ms - 1e-9)
        elif delay is not None:
            d_ok, d_trials = delay[k]
            row.update(delay_ok=d_ok, delay_success_rate=d_ok / d_trials, delay_met=d_ok / d_trials >= rate - 1e-12)
        rows.append(row)
    routh = float(test.margins["routh_margin_tripod"][0])
    routh_met = None if c.min_routh_margin is None else bool(np.isfinite(routh) and routh >= c.min_routh_margin)
    misses = []
    bound = c.min_delay_margin_ms or 0
    delay_check = (("delay_met", "nominal_delay_margin_ms", f"a nominal delay margin below {bound:g} ms") if nominal
                   else ("delay_met", "delay_ok", f"below {rate:.0%} ok with a {bound:g} ms control delay"))
    for met, count, what in (("success_met", "ok", f"below {rate:.0%} ok"), delay_check):
        failed = sorted((r for r in rows if r.get(met) is False), key=lambda r: -1 if r[count] is None else r[count])
        if failed:
            worst = ", ".join(f"{r['scenario']} " + (f"{'-' if r[count] is None else format(r[count], 'g')} ms"
                                                     if count == "nominal_delay_margin_ms" else
                                                     f"{r[count]}/{r['trials']}") for r in failed[:3])
            misses.append(f"{what} on {len(failed)} of {len(rows)} scenarios ({'worst: ' if len(failed) > 3 else ''}"
                          f"{worst})")
    if routh_met is False:
        misses.append(f"Routh margin {routh:.3g} < {c.min_routh_margin:g}")
    n, draws = len(rows), cfg.tune.test.samples
    delay_steps = None if delay is None else int(round(c.min_delay_margin_ms / step_ms))
    if not misses:
        worst = min(rows, key=lambda r: (r["success_rate"], r.get("delay_success_rate", 1.0)))
        sentence = (f"The exported gains met every constraint on the {draws} test draws, on each of the {n} scenarios: "
                    f">= {rate:.0%} ok" + ((f", a nominal delay margin >= {bound:g} ms" if nominal else
                                            f", also with a {bound:g} ms control delay") if delay else "")
                    + (f", Routh margin {routh:.3g} >= {c.min_routh_margin:g}" if routh_met else "")
                    + f" (lowest: {worst['scenario']}, {worst['ok']}/{worst['trials']} ok).")
    else:
        sentence = f"The exported gains did NOT meet every constraint on the {draws} test draws: " + "; ".join(misses) + "."
    return TestVerdict(not misses, rows, rate, c.min_delay_margin_ms, delay_steps, routh, routh_met, sentence)


def final_run(cfg: config.Config, theta0: np.ndarray, selection: Selection, evaluate: _Objective,
              note=None) -> FinalRun:
    """Evaluate the exported set, the start and the reference once more (``FinalRun``)."""
    t, space = cfg.tune, cfg.space
    reference_flat = space.layout.flatten(cfg.reference_gains)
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
    test = evaluate.scored(flats, draw_spec=draw_spec_of(cfg, t.test)) if t.test is not None else None
    verdict = None
    if test is not None and test.perturbed and t.constraints is not None:
        c, delay = t.constraints, None
        step_ms = 1e3 * float(ev.mj_model(cfg.perturbation_spec, cfg.robot_value).opt.timestep)
        if c.min_delay_margin_ms is not None and c.delay_margin_on == "nominal":
            delay = nominal_delay_scan(cfg, flats[0], int(round(c.min_delay_margin_ms / step_ms)))
        elif c.min_delay_margin_ms is not None:
            delay = delay_rows_ok(cfg, flats[:1], draw_spec_of(cfg, t.test),
                                  int(round(c.min_delay_margin_ms / step_ms)))[0]
        verdict = test_verdict(cfg, test, delay, step_ms)
    return FinalRun(flats, scored, held, test, final_s, time.perf_counter() - started, verdict)


def tune_gains_document(cfg: config.Config, sha: str, phases, order, selection: Selection, final: FinalRun,
                        argv=None) -> dict:
    """best_gains.json of a tune: the exported set's document (``scoring.gains_document``) with its source
    and its held-out, validation, constraints and test blocks."""
    t, best = cfg.tune, selection.best
    source = {"kind": "tune", "config": cfg.name, "method": best.method, "iteration": best.iteration,
              "rollouts_used": phases[best.method].rollouts_used, "resample": t.resample}
    if len(order) > 1 or t.validation is not None:
        source.update(candidate=best.label, selected_by=selection.by)
    doc = scoring.gains_document(cfg, final.flats[0], final.scored, 0, sha, t.seed, source, argv)
    if cfg.tuning_perturbation_spec != cfg.perturbation_spec:  # tuned on a wider mix than validation and test
        doc["tuning_perturbations"] = scoring.perturbation_summary(cfg.tuning_perturbation_spec)
    held = final.held
    if held is not None:
        doc["held_out"] = {"slopes_deg": cfg.held_out_slopes_deg, "objective": scoring.clean(held.objective[0]),
                           "reference_objective": scoring.clean(held.objective[2]), "metrics": held.rollouts_of(0)}
    if t.validation is not None:
        doc["validation"] = validation_block(cfg, selection)
    if t.constraints is not None:
        doc["constraints"] = constraints_block(cfg, selection)
    if final.test is not None:
        doc["test"] = test_block(cfg, final.test, final.verdict)
    return doc


def tune_result(cfg: config.Config, phases, order, selection: Selection, final: FinalRun, wall, compile_s,
                tuning_s=None) -> dict:
    """What ``run_tune`` returns: the objectives and success rates of the exported set, the start and the
    reference, the budget used, the timings and the constraints' verdict."""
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
              "best_on_bounds_note": gs.bound_note(gs.bound_hits(cfg.space, np.exp(best.theta)))}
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


def write_plots(cfg: config.Config, out: str, phases, order, final: FinalRun) -> list[str]:
    """convergence.png (every tuner's best so far) and, with perturbations and several scenarios,
    survival.png (success rate per scenario, on the test draws if any); returns the files written."""
    from tecvp_jax.report import plots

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
                 f"{cfg.perturbation_spec.samples} draws, seed {cfg.perturbation_spec.seed}")
        with atomic_file(os.path.join(out, "survival.png"), suffix=".png") as tmp:
            plots.plot_scenario_survival(
                tmp, [scenario_label(s) for s in survival.scenarios],
                {"best (exported)": survival.scenario_success_rate[0], "start": survival.scenario_success_rate[1],
                 f"reference ({cfg.reference})": survival.scenario_success_rate[2]},
                f"{cfg.name}: success rate per scenario", draws)
        pictures.append("survival.png")
    return pictures


def _write_outputs(cfg, sha, out, phases, order, theta0, selection: Selection, evaluate: _Objective, wall,
                   compile_s, argv, tuning_s=None, note=None):
    """Score the result once more (``final_run``) and write best_gains.json, the histories, the plots,
    report.md and the folder's provenance record into ``out``. Returns ``tune_result``."""
    from tecvp_jax.store import provenance

    final = final_run(cfg, theta0, selection, evaluate, note)
    atomic_json(os.path.join(out, "best_gains.json"),
                tune_gains_document(cfg, sha, phases, order, selection, final, argv))
    for phase in order:
        _write_history(out, history_name(phase, order), phases[phase].history, cfg.space.labels)
    population = _write_population(out, phases, order, cfg.space.labels)
    pictures = write_plots(cfg, out, phases, order, final)
    result = tune_result(cfg, phases, order, selection, final, wall, compile_s, tuning_s)
    report = _report(cfg, sha, phases, order, final.scored, final.held, final.test, selection, result, argv,
                     final.verdict)
    atomic_text(os.path.join(out, "report.md"), report)
    histories = [history_name(phase, order) for phase in order]
    prov = provenance.record(sha, cfg.tune.seed, backend=cfg.backend, argv=argv,
                             executor=executor_lib.current().record(), robot=cfg.robot_value)
    written = ["best_gains.json", *histories, *population, *pictures, "report.md", html_reports.REPORT, CHECKPOINT]
    provenance.write_folder_record(out, prov, written, config=cfg.name)
    html_reports.write(out, "tune")  # from the files above, the provenance record among them
    outputs.claim(out, [*written, provenance.PROVENANCE])
    return result


def scenario_label(s: scoring.ScenarioRef) -> str:
    """``wheeled_slope/all 8 deg``, ``tripod``: a scenario as plots and reports name it."""
    return replay.scenario_label(s.name, s.variant, s.slope_deg)


TUNER_NAMES = {"es": "ES", "cmaes": "CMA-ES (pure numpy, tuners.py)", "autodiff": "autodiff", SCREEN: "Sobol screen"}
LIBRARY_CMAES = "CMA-ES (the cmaes package)"


def tuner_name(cfg, method: str) -> str:
    """How reports name tuner ``method`` of ``cfg``."""
    if method == "cmaes" and cfg.tune.cmaes.implementation == "cmaes":
        return LIBRARY_CMAES
    return TUNER_NAMES[method]


def _search_line(t: config.Tune) -> str:
    """The ranking, the race and the screen of a tune, as the report's first lines name them."""
    parts = []
    if t.ranking == "feasibility_first":
        parts.append("ranked feasibility first (the worst scenario's success-rate shortfall below "
                     "objective.min_success_rate, then status, then objective)")
    if t.halving is not None:
        parts.append(f"each iteration raced over its draws by successive halving (first rung {t.halving.first_samples} "
                     f"draws, keep {t.halving.keep:g})")
    for st in t.stages:
        parts.append(f"stage {st.name}: {', '.join(st.gains)} screened alone on {', '.join(st.scenarios)} ({st.count} "
                     f"Sobol points and the start, the other gains held, raced from {st.first_samples} draws)")
    if t.at_delay_bound:
        parts.append(f"tuned also on the nominal robot with a {t.constraints.min_delay_margin_ms:g} ms control delay "
                     "(the delay bound; one more draw per scenario, the second of every race)")
    if t.screen is not None:
        parts.append(f"started from the best of a screen of {t.screen.count} Sobol points and the start, raced from "
                     f"{t.screen.first_samples} draws (seed {t.screen.seed})")
    if t.method == "cmaes" and t.cmaes.implementation == "cmaes":
        parts.append(f"CMA-ES of the cmaes package, {t.cmaes.restarts} IPOP restarts allowed"
                     + (", learning-rate adaptation" if t.cmaes.lr_adapt else ""))
    return "; ".join(parts)


def _method_line(t: config.Tune) -> str:
    if t.method == "es":
        return (f"; optimizer {t.optimizer.name} (learning rate {t.optimizer.learning_rate:g}); population "
                f"{t.es.population} antithetic + centre, sigma {t.es.sigma:g}, fitness shaping {t.es.fitness_shaping}")
    if t.method == "cmaes":
        return f"; CMA-ES, population {t.es.population + 1}, initial sigma {t.es.sigma:g}, seed {t.seed + 1}"
    return (f"; optimizer {t.optimizer.name} (learning rate {t.optimizer.learning_rate:g}); gradient through the "
            f"last {t.autodiff.horizon_steps} control steps, clipped to global norm {t.autodiff.clip_norm:g}")


def _widened_line(cfg) -> str:
    """The report's note on ``tune.tuning_perturbations``: which ranges the validation and test draws keep."""
    base, wide = dict(cfg.perturbation_spec.ranges), dict(cfg.tuning_perturbation_spec.ranges)
    changed = [k for k in base if base[k] != wide[k]]
    if not changed:
        return ""
    return (" Tuned on a wider mix than it is held to (tune.tuning_perturbations): validation and test draw "
            + ", ".join(f"{k} {base[k].low:g}" + (f"-{base[k].high:g}" if base[k].high != base[k].low else "")
                        for k in changed) + ".")


def _report(cfg, sha, phases, order, scored, held, test, selection: Selection, result, argv, verdict=None):
    from tecvp_jax.store import provenance

    t = cfg.tune
    space: gs.GainSpace = cfg.space
    main = phases[order[0]]
    best = selection.best
    fmt = scoring.fmt
    lines = [f"# Tuning `{cfg.name}` ({t.method})", ""]
    if verdict is not None:
        lines += [f"**{verdict.sentence}**", ""]
    budget = main.rollouts_used
    per_iter = budget // max(main.iteration, 1)
    lines += ["- dimensions (log space, bounds): " + ", ".join(
        f"{d.label} [{d.low:g}, {d.high:g}]" for d in space.dimensions),
        f"- start: {t.start.gain_set or t.start.file} x {t.start.factor:g}" + _method_line(t),
        *([f"- search: {_search_line(t)}"] if _search_line(t) else []),
        f"- budget: {main.iteration} iterations, {budget} rollouts ({per_iter} per iteration)"
        + (f" per tuner ({', '.join(order)})" if len(order) > 1 else "")
        + "".join(f", {p.rollouts_used} in the {p.method.replace(STAGE_PREFIX, 'stage ')}" for p in phases.values()
                  if p.method == SCREEN or p.method.startswith(STAGE_PREFIX))
        + f"; wall {result['wall_time_s']:.1f} s this invocation (compiling {result['compile_time_s']:.1f} s"
        + "".join(f"; {name[:-2].replace('_', ' ')} {seconds:.1f} s" for name, seconds in result["wall_split_s"].items()
                  if seconds is not None) + ")",
        f"- tuning slopes {cfg.slopes_deg} deg; held-out slopes {cfg.held_out_slopes_deg} deg",
        f"- robot `{cfg.robot_value.name}` (sha256 {cfg.robot_value.sha256[:12]}), backend `{cfg.backend}`, config "
        f"sha256 `{sha}`, seed {t.seed}, command `{provenance.command_line(argv)}`", ""]
    rate = scored.perturbed  # with perturbations: the share of ok rollouts over the draws
    if rate:
        spec, agg = cfg.tuning_perturbation_spec, cfg.objective.aggregate
        draws = (f"Every gain set on the same {spec.samples} perturbation draws (seed {spec.seed})"
                 if t.resample == "never" else
                 f"Iteration i evaluates its whole population on fresh draws [(i - 1) x {spec.samples}, i x "
                 f"{spec.samples}) of seed {spec.seed} (resample: every_iteration; the Result table uses draws "
                 f"0-{spec.samples - 1})")
        lines += [draws + ": " + ", ".join(f"{k} {r.low:g}" + (f"-{r.high:g}" if r.high != r.low else "")
                                          for k, r in spec.ranges)
                  + f"; objective: {agg.method}" + (f" (alpha {agg.alpha:g})" if agg.method == "cvar" else "")
                  + f" over the draws; status: the worst draw's; ranked after a success rate of "
                  f"{cfg.objective.min_success_rate:g}." + _widened_line(cfg), ""]
    lines += ["## Result", "", "| | objective (tuning slopes) |" + (" success rate |" if rate else "") + " status |"
              + (" objective (held-out slopes) |" + (" success rate |" if rate else "") + " status |"
                 if held is not None else ""),
              "|---|---|" + ("---|" if rate else "") + "---|" + (("---|---|" + ("---|" if rate else ""))
                                                                 if held is not None else "")]
    for i, label in enumerate(("best (tuned)", "start", f"reference `{cfg.reference}`")):
        row = (f"| {label} | {fmt(scored.objective[i])} |" + (f" {fmt(scored.success_rate[i], 3)} |" if rate else "")
               + f" {obj.STATUSES[scored.status[i]]} |")
        if held is not None:
            row += (f" {fmt(held.objective[i])} |" + (f" {fmt(held.success_rate[i], 3)} |" if rate else "")
                    + f" {obj.STATUSES[held.status[i]]} |")
        lines.append(row)
    exported = f"`{best.label}`, " if len(selection.candidates) > 1 or t.validation is not None else ""
    start_row = f", start {fmt(main.history[0]['objective'])}" if t.method != "cmaes" else ""  # ES: the centre
    lines += ["", f"Best: {exported}{tuner_name(cfg, best.method)}, iteration {best.iteration} (objective during "
                  f"tuning {fmt(best.tuning_objective)}{start_row}"
                  + ("; the gradient program's one-iteration solver" if best.method == "autodiff" else "")
                  + f"). Re-evaluated: best {fmt(result['best_objective'])}, start {fmt(result['start_objective'])}"
                  f" ({result['best_objective'] / result['start_objective']:.3g} x the start).", ""]
    if len(order) > 1:
        lines += ["## Tuners compared (same start, sigma, rollouts per iteration and iterations)", "",
                  "| tuner | best objective (tuning) | rollouts |", "|---|---|---|"]
        for phase in order:
            name = f"es + {t.optimizer.name}" if phase == "es" else tuner_name(cfg, phase)
            lines.append(f"| {name} | {fmt(phases[phase].best.objective)} | {phases[phase].rollouts_used} |")
        first, second = (phases[p].best.objective for p in order[:2])
        lines += ["", f"{order[0]} / {order[1]} best objective: {first / second:.3f}" if second > 0 else "",
                  f"Exported: the {tuner_name(cfg, best.method)} candidate (by {selection.by}).", ""]
    lines += (_selection_lines(cfg, selection, fmt) + _constraint_lines(cfg, selection, fmt)
              + _test_lines(cfg, test, fmt, verdict))
    if t.compare_sweep_summary:
        sw = t.compare_sweep_summary
        ours = main.best.objective
        lines += ["## Against the sweep", "",
                  f"Sweep `{sw['config']}` ({sw['path']}, {sw['rollouts']} rollouts): best objective "
                  f"{fmt(sw['best_objective'])}. This run's best: {fmt(ours)} after {main.rollouts_used} rollouts, "
                  f"{ours / sw['best_objective']:.3f} x the sweep's best.", ""]
    lines += ["## Best gains", ""]
    if result["best_on_bounds_note"]:
        lines += [f"**Bound:** {result['best_on_bounds_note']}.", ""]
    lines += ["| dimension | start | best |", "|---|---|---|"]
    start = np.exp(start_theta(cfg))
    for j, d in enumerate(space.dimensions):
        lines.append(f"| {d.label} | {fmt(float(start[j]))} | {fmt(float(np.exp(best.theta[j])))} |")
    lines += ["", "![convergence](convergence.png)", ""]
    survival = test if test is not None else scored
    if survival.perturbed and len(survival.scenarios) > 1:
        where = "test" if test is not None else "tuning"
        lines += [f"## Per scenario ({where} draws)", "",
                  *scoring.scenario_table_lines(cfg, survival, [("best (exported)", 0), ("start", 1),
                                                              (f"reference `{cfg.reference}`", 2)]),
                  "", "![success rate per scenario](survival.png)", ""]
    return "\n".join(lines)


def _selection_lines(cfg, s: Selection, fmt) -> list:
    v = cfg.tune.validation
    if v is None:
        return []
    delay = bool(s.finalists)
    lines = ["## Selection", "",
             f"Candidates: each tuner's {v.candidates} best distinct points by tuning objective and its final centre "
             f"(ES theta, CMA-ES mean), re-evaluated on {v.samples} validation draws (seed {v.seed}), which tuning "
             "never saw; ranked there by objective after the success rate of objective.min_success_rate"
             + (", then checked against the constraints" if cfg.tune.constraints is not None else "") + ".", "",
             "| candidate | iteration | tuning objective | validation objective | success rate | status | "
             "Routh margin (tripod) |" + (" delay margin [ms] |" if delay else "")
             + (" violation |" if s.violation is not None else "") + " rank |",
             "|---|---|---|---|---|---|---|" + ("---|" if delay else "") + ("---|" if s.violation is not None else "")
             + "---|"]
    for g, c in enumerate(s.candidates):
        mark = "**" if g == s.chosen else ""
        row = (f"| {mark}{c.label}{mark} | {c.iteration} | {fmt(c.tuning_objective)} | {fmt(s.validation.objective[g])} "
               f"| {fmt(s.values[g]['success_rate'], 3)} | {obj.STATUSES[s.validation.status[g]]} | "
               f"{fmt(s.values[g]['routh_margin_tripod'], 3)} |")
        if delay:
            row += (f" {fmt(s.values[g]['delay_margin_ms'])} |" if "delay_margin_ms" in s.values[g]
                    else " not measured |")
        if s.violation is not None:
            row += f" {fmt(s.violation[g], 3)} |"
        lines.append(row + f" {int(s.rank[g]) + 1} |")
    why = f"first on the validation draws (objective {fmt(s.validation.objective[s.chosen])})"
    if s.met is True:
        why = "the best on the validation draws among the candidates that meet every constraint"
    elif s.met is False:
        why = "the least-violating candidate: none met every constraint"
    lines += ["", f"Chosen: **{s.best.label}** ({tuner_name(cfg, s.best.method)}, iteration {s.best.iteration}): {why}.",
              ""]
    return lines


def _constraint_lines(cfg, s: Selection, fmt) -> list:
    c = cfg.tune.constraints
    if c is None:
        return []
    values, misses = s.values[s.chosen], shortfalls(c, s.values[s.chosen])
    names = {"min_success_rate": ("success rate (validation)", "success_rate"),
             "min_routh_margin": ("Routh margin (tripod)", "routh_margin_tripod"),
             "min_delay_margin_ms": ("delay margin [ms] (" + ("nominal robot" if c.delay_margin_on == "nominal" else
                                                              "validation draws") + ")", "delay_margin_ms")}
    lines = ["## Constraints", ""]
    if not s.met:
        lines += ["**NO CANDIDATE MET EVERY CONSTRAINT: the exported gain set is the least-violating candidate and "
                  "does not meet the constraints below.**", ""]
    lines += ["| constraint | bound | exported set | met |", "|---|---|---|---|"]
    for key, miss in misses.items():
        label, field = names[key]
        lines.append(f"| {label} | >= {fmt(getattr(c, key))} | {fmt(values.get(field))} | {fmt(miss == 0)} |")
    if s.finalists and c.delay_margin_on == "nominal":
        lines += ["", f"Delay margins measured for the {len(s.finalists)} finalists (the best candidates by constraint "
                      "violation, then validation rank) with tecvp robustness's delay search on the nominal robot: the "
                      "control delay set to 0, 1, 2, ... ms until a scenario or slope no longer ends ok."]
    elif s.finalists:
        lines += ["", f"Delay margins measured for the {len(s.finalists)} finalists (the best candidates by constraint "
                      "violation, then validation rank) with tecvp robustness's delay search: every validation draw's "
                      "control delay set to 0, 1, 2, ... ms until the success rate falls below "
                      f"{fmt(c.min_success_rate if c.min_success_rate is not None else cfg.objective.min_success_rate)}."]
    return lines + [""]


def _test_lines(cfg, test, fmt, verdict=None) -> list:
    if test is None:
        return []
    v = cfg.tune.test
    lines = ["## Test", "", f"Once, on {v.samples} held-out test draws (seed {v.seed}) that neither tuning nor "
                            "selection saw:", "", "| | objective | success rate | status |", "|---|---|---|---|"]
    for i, label in enumerate(("best (exported)", "start", f"reference `{cfg.reference}`")):
        lines.append(f"| {label} | {fmt(test.objective[i])} | {fmt(candidate_success_rate(test, i), 3)} | "
                     f"{obj.STATUSES[test.status[i]]} |")
    if verdict is None:
        return lines + [""]
    delay = verdict.delay_bound_ms is not None
    nominal = delay and cfg.tune.constraints.delay_margin_on == "nominal"
    then = ""
    if nominal:
        then = (f"; then the nominal robot's delay margin, its control delay set to 0, 1, ... up to the bound, "
                f"{verdict.delay_bound_ms:g} ms ({verdict.delay_steps} steps)")
    elif delay:
        then = (f"; then every test draw again with its control delay set to the bound, {verdict.delay_bound_ms:g} ms "
                f"({verdict.delay_steps} steps)")
    lines += ["", "### The exported set against the constraints, scenario by scenario (test draws)", "",
              f"Each scenario's share of ok test draws with its 95 % Wilson interval, held against "
              f"{verdict.min_success_rate:g}{then}.", "",
              "| scenario | ok | success rate | 95 % interval | met |"
              + (" nominal delay margin [ms] | met |" if nominal else " ok at the delay bound | met |" if delay else ""),
              "|---|---|---|---|---|" + ("---|---|" if delay else "")]
    for r in verdict.scenarios:
        row = (f"| {r['scenario']} | {r['ok']}/{r['trials']} | {fmt(r['success_rate'], 3)} | "
               f"[{fmt(r['wilson_low'], 3)}, {fmt(r['wilson_high'], 3)}] | {fmt(r['success_met'])} |")
        if nominal:
            margin = r["nominal_delay_margin_ms"]
            row += (f" {'-' if margin is None else fmt(margin)}"
                    f"{'+' if margin is not None and margin >= verdict.delay_bound_ms else ''} | {fmt(r['delay_met'])} |")
        elif delay:
            row += f" {r['delay_ok']}/{r['trials']} | {fmt(r['delay_met'])} |"
        lines.append(row)
    if verdict.routh_met is not None:
        lines += ["", f"Routh margin of the tripod height loop: {fmt(verdict.routh_margin, 3)} (bound "
                      f"{cfg.tune.constraints.min_routh_margin:g}): {fmt(verdict.routh_met)}."]
    return lines + ["", verdict.sentence, ""]
