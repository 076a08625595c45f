"""``tecvp tune``: optax in log-gain space, with one of two gradient sources.

- ``es``: antithetic Gaussian perturbations theta +- sigma * eps (``population`` of them, plus the centre)
  evaluated as one batch per iteration; the estimate g = sum_i u_i eps_i / (population * sigma), with u the
  objectives (or their centred ranks, ``fitness_shaping``), is fed to the optax optimizer. With ``backtrack``
  (default), a centre that falls where an earlier gain set stood sends the search back to the best gain set
  with fresh optimizer moments (the good gains of this robot sit at the edge of instability).
- ``autodiff``: ``jax.value_and_grad`` through the MJX rollout, truncated to its last ``horizon_steps``
  control steps (rollout.make_rollout's ``gradient_steps``), the gradient clipped to ``clip_norm`` (global
  norm) before the optimizer. MJX differentiates only a one-iteration constraint solver, so this program
  steps such a model; the final evaluation of start and best uses the full solver.

theta are the logs of the searched dimensions (gain_space), kept inside the configured bounds after every
step. Tuning starts from ``tune.start`` (a gain set x ``factor``, every element); the elements that are not
searched keep those start values. Each iteration is checkpointed (``checkpoint.npz``, written atomically:
numeric arrays and a JSON text, loaded without pickle, so a folder someone else wrote runs none of their
code) so ``--resume`` continues where a run stopped and ends with the same results as an uninterrupted run.
The optax state is stored as its leaves and rebuilt on the structure of a fresh ``optimizer.init``; CMA-ES
is stored as the points it asked and the values it was told, and rebuilt by replaying them on a fresh
``cma.CMAEvolutionStrategy`` with the same seed (each replayed ``ask`` must give the recorded points, bit
for bit, or the resume is refused). With ``compare_cmaes`` the
same objective is handed to CMA-ES (the ``cma`` package) with the same start, step size, rollouts per
iteration and iterations. At the end the best gain set, the start and the paper's reference are evaluated
on the tuning slopes and on ``held_out_slopes_deg``.

Outputs: history.csv (and cmaes_history.csv), best_gains.json, report.md, convergence.png.
"""

from __future__ import annotations

import csv
import os
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from tecvp_jax.store import checkpoint as checkpoint_file
from tecvp_jax.store.atomic import atomic_json, atomic_write
from tecvp_jax.tuning import config, sweep
from tecvp_jax.tuning import evaluate as ev
from tecvp_jax.tuning import executor as executor_lib
from tecvp_jax.tuning import gain_space as gs
from tecvp_jax.tuning import objective as obj

CHECKPOINT = "checkpoint.npz"
LEGACY_CHECKPOINT = "checkpoint.pkl"  # written by versions before issue 14; never unpickled
CHECKPOINT_FORMAT = "tecvp-tune-checkpoint/2"
PHASE_FIELDS = ("method", "iteration", "rollouts_used", "history", "finished")  # the JSON part of a phase
HISTORY_COLUMNS = ["method", "iteration", "rollouts_used", "objective", "status", "best_objective", "grad_norm"]


class ResumeError(ValueError):
    pass


def make_optimizer(spec: config.Optimizer, iterations: int, clip_norm: float | None = None):
    """The optax optimizer; the learning rate decays along a cosine to ``decay_to`` x its start."""
    rate = spec.learning_rate
    if spec.decay_to < 1.0:
        rate = optax.cosine_decay_schedule(rate, max(iterations - 1, 1), alpha=spec.decay_to)
    base = {"adam": optax.adam, "sgd": optax.sgd, "adabelief": optax.adabelief,
            "rmsprop": optax.rmsprop}[spec.name](rate)
    return optax.chain(optax.clip_by_global_norm(clip_norm), base) if clip_norm else base


def start_gains_flat(cfg: dict) -> np.ndarray:
    """Every gain element at the start: ``factor`` x the start gain set."""
    start = cfg.tune.start
    return cfg.space.layout.flatten(start.gains) * start.factor


def tuning_space(cfg: dict) -> gs.GainSpace:
    """The searched dimensions around the start gain set: elements that are not searched keep their start
    values (``gain_space.base`` is the sweeps' base)."""
    space: gs.GainSpace = cfg.space
    return gs.GainSpace(space.layout, start_gains_flat(cfg), space.dimensions)


def start_theta(cfg: dict) -> np.ndarray:
    """Log of the searched dimensions at the start: ``factor`` x the start gain set, inside the bounds."""
    space: gs.GainSpace = cfg.space
    start = cfg.tune.start
    flat = space.layout.flatten(start.gains) * start.factor
    return np.clip(np.log(space.values_of(flat)), space.log_low, space.log_high)


def centred_ranks(values: np.ndarray) -> np.ndarray:
    ranks = np.empty(len(values))
    ranks[np.lexsort((np.arange(len(values)), values))] = np.arange(len(values))
    return ranks / max(len(values) - 1, 1) - 0.5


def _key(objective, status):
    return (int(status), float(objective) if np.isfinite(objective) else np.inf)


def checkpoint_contents(sha: str, phases: dict) -> tuple[dict, dict]:
    """(JSON metadata, numeric arrays) of the tuning state ``phases`` (``checkpoint.save`` writes them)."""
    meta = {"format": CHECKPOINT_FORMAT, "config_sha256": sha, "phases": {}}
    arrays = {}
    for name, state in phases.items():
        entry = {key: state[key] for key in PHASE_FIELDS}
        arrays[f"{name}/theta"] = np.asarray(state["theta"], np.float64)
        entry["best"] = None
        if state["best"] is not None:
            entry["best"] = {key: state["best"][key] for key in ("objective", "status", "iteration")}
            arrays[f"{name}/best_theta"] = np.asarray(state["best"]["theta"], np.float64)
        if "opt_state" in state:
            leaves = jax.tree.leaves(jax.device_get(state["opt_state"]))
            entry["opt_state_leaves"] = len(leaves)
            arrays.update({f"{name}/opt_state/{i}": np.asarray(leaf) for i, leaf in enumerate(leaves)})
        if "cma_told" in state:
            entry["cma_iterations"] = len(state["cma_told"])
            for i, (thetas, values) in enumerate(state["cma_told"]):
                arrays[f"{name}/cma/{i}/thetas"] = np.asarray(thetas, np.float64)
                arrays[f"{name}/cma/{i}/values"] = np.asarray(values, np.float64)
        meta["phases"][name] = entry
    return meta, arrays


def _save_checkpoint(out, sha, phases):
    checkpoint_file.save(os.path.join(out, CHECKPOINT), *checkpoint_contents(sha, phases))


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
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT or meta.get("config_sha256") != sha:
        found = meta.get("config_sha256") if isinstance(meta, dict) else None
        raise ResumeError(f"--resume: the checkpoint in {out} belongs to another config (sha256 "
                          f"{str(found or '?')[:12]}...); run without --resume or pick another --out")
    return meta, arrays


def restored_phase(name: str, meta: dict, arrays: dict, sha: str, fresh_opt_state=None, new_cmaes=None,
                   space: gs.GainSpace | None = None) -> dict:
    """The in-memory state of phase ``name`` from its checkpoint: the optax state rebuilt on the structure
    of ``fresh_opt_state`` (a fresh ``optimizer.init``), CMA-ES by replaying its asks and tells on
    ``new_cmaes()`` (its points clipped to the bounds of ``space``, as the tuner clips them)."""
    entry = meta["phases"][name]
    state = {"version": CHECKPOINT_FORMAT, "config_sha256": sha, **{key: entry[key] for key in PHASE_FIELDS},
             "theta": arrays[f"{name}/theta"], "best": None}
    if entry["best"] is not None:
        state["best"] = {**entry["best"], "theta": arrays[f"{name}/best_theta"]}
    if fresh_opt_state is not None:
        state["opt_state"] = _rebuilt_opt_state(fresh_opt_state, [arrays[f"{name}/opt_state/{i}"]
                                                                  for i in range(entry["opt_state_leaves"])])
    if new_cmaes is not None:
        told = [(arrays[f"{name}/cma/{i}/thetas"], arrays[f"{name}/cma/{i}/values"])
                for i in range(entry["cma_iterations"])]
        state["cma"], state["cma_told"] = _replayed_cmaes(new_cmaes(), told, space), told
    return state


def _rebuilt_opt_state(fresh, leaves):
    expected = jax.tree.leaves(fresh)
    if [(np.shape(a), np.asarray(a).dtype) for a in expected] != [(b.shape, b.dtype) for b in leaves]:
        raise ResumeError("--resume: the checkpoint's optimizer state does not fit this config's optimizer")
    return jax.tree.unflatten(jax.tree.structure(fresh), [jnp.asarray(leaf) for leaf in leaves])


def _replayed_cmaes(es, told, space: gs.GainSpace):
    """``es`` (fresh, same seed) after the recorded asks and tells; refused if an ask gives other points."""
    for thetas, values in told:
        asked = np.clip(np.array(es.ask()), space.log_low, space.log_high)
        if asked.shape != thetas.shape or not np.array_equal(asked, thetas):
            raise ResumeError("--resume: CMA-ES does not replay the checkpoint's points; run without --resume")
        es.tell(list(thetas), list(values))
    return es


class _Objective:
    """Objective of a batch of theta rows (log dimension values), evaluated with the sweep's batch program."""

    def __init__(self, cfg):
        self.cfg = cfg
        self.space: gs.GainSpace = cfg.space
        spec = cfg.perturbation_spec
        self.rollouts_per_gain_set = len(ev.rollout_rows(1, cfg.scenarios, cfg.slopes_deg,
                                                         0 if spec is None else spec.samples))

    def __call__(self, thetas: np.ndarray, slopes=None):
        flat = self.space.to_flat(np.exp(np.asarray(thetas, np.float64)))
        slopes = self.cfg.slopes_deg if slopes is None else slopes
        evaluation = ev.evaluate(self.cfg.controller, self.cfg.scenarios, slopes, flat, self.cfg.batch_size,
                                 backend=self.cfg.backend, perturbations=self.cfg.perturbation_spec)
        scored = sweep.Scored(self.cfg, flat, evaluation)
        return scored


def _history_row(method, iteration, rollouts, objective, status, best_objective, grad_norm, theta, labels):
    row = {"method": method, "iteration": iteration, "rollouts_used": rollouts, "objective": float(objective),
           "status": obj.STATUSES[int(status)], "best_objective": float(best_objective),
           "grad_norm": float(grad_norm)}
    row.update({label: float(v) for label, v in zip(labels, np.exp(theta))})
    return row


def _es_iteration(state, cfg, evaluate, optimizer):
    t = cfg.tune
    space: gs.GainSpace = cfg.space
    it = state["iteration"] + 1
    population = t.es.population
    sigma = es_sigma(t, it)
    rng = np.random.default_rng([t.seed, it])
    half = rng.standard_normal((population // 2, space.ndim))
    eps = np.concatenate([half, -half])
    theta = state["theta"]
    candidates = np.clip(theta + sigma * eps, space.log_low, space.log_high)
    thetas = np.concatenate([theta[None], candidates])
    scored = evaluate(thetas)
    values = scored.objective[1:]
    values = np.where(np.isfinite(values), values, 1e9)
    utility = centred_ranks(values) if t.es.fitness_shaping == "centered_ranks" else values - values.mean()
    grad = (utility[:, None] * eps).sum(0) / (population * sigma)
    updates, opt_state = optimizer.update(jnp.asarray(grad, jnp.float32), state["opt_state"],
                                          jnp.asarray(theta, jnp.float32))
    new_theta = np.clip(theta + np.asarray(updates, np.float64), space.log_low, space.log_high)
    _update_best(state, thetas, scored.objective, scored.rank_status, it)
    if t.es.backtrack and scored.rank_status[0] > state["best"]["status"]:
        # The centre fell where a gain set evaluated before stood: step back to the best one and forget the
        # optimizer's moments, so momentum does not carry the search over the stability edge again.
        new_theta = np.array(state["best"]["theta"])
        opt_state = optimizer.init(jnp.asarray(new_theta, jnp.float32))
        opt_state = _keep_schedule_count(opt_state, state["opt_state"])
    state["rollouts_used"] += len(thetas) * evaluate.rollouts_per_gain_set
    state["history"].append(_history_row("es", it, state["rollouts_used"], scored.objective[0], scored.rank_status[0],
                                         state["best"]["objective"], np.linalg.norm(grad), theta, space.labels))
    state.update(theta=new_theta, opt_state=opt_state, iteration=it)


def _keep_schedule_count(fresh, old):
    """``fresh`` optimizer state, but with the learning-rate schedule's step count of ``old`` (the schedule
    goes on; the moments and their bias correction start over)."""
    if isinstance(fresh, optax.ScaleByScheduleState):
        return old
    if isinstance(fresh, tuple):
        items = [_keep_schedule_count(f, o) for f, o in zip(fresh, old)]
        return type(fresh)(*items) if hasattr(fresh, "_fields") else type(fresh)(items)
    return fresh


def es_sigma(t: config.Tune, iteration: int) -> float:
    """Perturbation scale at ``iteration`` (1-based): cosine from sigma to sigma * sigma_decay_to."""
    frac = (iteration - 1) / max(t.iterations - 1, 1)
    end = t.es.sigma_decay_to
    return t.es.sigma * (end + (1.0 - end) * 0.5 * (1.0 + np.cos(np.pi * frac)))


def _update_best(state, thetas, objectives, statuses, iteration):
    """Keep the best (status first, then objective) of ``thetas`` and the best so far in ``state``."""
    for i in range(len(thetas)):
        if state["best"] is None or _key(objectives[i], statuses[i]) < _key(state["best"]["objective"],
                                                                           state["best"]["status"]):
            state["best"] = {"theta": np.array(thetas[i]), "objective": float(objectives[i]),
                             "status": int(statuses[i]), "iteration": iteration}


def _cmaes_iteration(state, cfg, evaluate):
    space: gs.GainSpace = cfg.space
    es = state["cma"]
    it = state["iteration"] + 1
    thetas = np.clip(np.array(es.ask()), space.log_low, space.log_high)
    scored = evaluate(thetas)
    values = np.where(np.isfinite(scored.objective), scored.objective, 1e9) + 1e3 * scored.rank_status
    es.tell(list(thetas), list(values))
    state["cma_told"].append((thetas, values))  # the checkpoint rebuilds CMA-ES by replaying these
    _update_best(state, thetas, scored.objective, scored.rank_status, it)
    state["rollouts_used"] += len(thetas) * evaluate.rollouts_per_gain_set
    centre = int(np.argmin(values))
    state["history"].append(_history_row("cmaes", it, state["rollouts_used"], scored.objective[centre],
                                         scored.rank_status[centre], state["best"]["objective"], float(es.sigma),
                                         thetas[centre], space.labels))
    state["iteration"] = it


def _autodiff_program(cfg):
    """value_and_grad of the objective over the tuning rollouts w.r.t. theta (one compile per run): the mean
    over scenarios and slopes, and with perturbations the config's aggregate over each one's draws (the same
    draws at every iteration; the CVaR's worst draws are picked by a sort, differentiable almost everywhere)."""
    from tecvp_jax.sim import perturbations as pert
    from tecvp_jax.sim import rollout

    space: gs.GainSpace = cfg.space
    t = cfg.tune
    from tecvp_jax.model import robot

    spec = cfg.perturbation_spec
    runs = []
    model = robot.load_mj_model(heightfield=None if spec is None else pert.heightfield_kwargs(spec))
    model.opt.iterations = 1  # MJX's constraint solver loops with lax.while_loop unless it runs one iteration,
    # and reverse-mode autodiff cannot go through a while_loop: the gradient program steps a one-iteration
    # solver (its line search is scan-based). Histories report that program's objective; the final
    # evaluation (report.md, best_gains.json) uses the full solver.
    for scen in cfg.scenarios:
        key = ev.scenario_key(cfg.controller, scen)
        sc = ev.build_scenario(key, model)
        run = rollout.make_rollout(model, sc.setup, sc.duration_s, gradient_steps=t.autodiff.horizon_steps,
                                   perturbations=spec)
        prog = ev.Program(key, sc, run, None, space.layout)
        slopes = cfg.slopes_deg if ev.uses_slopes(scen) else [0.0]
        terrain = ev.stack_terrains([ev.terrain_for(prog, s) for s in slopes])
        draws = None
        if spec is not None:
            spots = pert.start_contacts_xy(robot.contact_model(model, sc.setup.ramp_contacts),
                                           rollout.initial_qpos(model, sc.setup.plan))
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


def _autodiff_iteration(state, cfg, program, optimizer, rollouts_per_eval):
    space: gs.GainSpace = cfg.space
    it = state["iteration"] + 1
    theta = state["theta"]
    value, grad = program(jnp.asarray(theta, jnp.float32))
    value, grad = float(value), np.asarray(grad, np.float64)
    grad = np.where(np.isfinite(grad), grad, 0.0)
    updates, opt_state = optimizer.update(jnp.asarray(grad, jnp.float32), state["opt_state"],
                                          jnp.asarray(theta, jnp.float32))
    state["rollouts_used"] += rollouts_per_eval
    status = 0 if np.isfinite(value) else obj.STATUSES.index("nonfinite")
    _update_best(state, theta[None], [value], [status], it)
    state["history"].append(_history_row("autodiff", it, state["rollouts_used"], value, status,
                                         state["best"]["objective"], np.linalg.norm(grad), theta, space.labels))
    state.update(theta=np.clip(theta + np.asarray(updates, np.float64), space.log_low, space.log_high),
                 opt_state=opt_state, iteration=it)


def _fresh_state(cfg, sha, method, theta0, optimizer=None):
    state = {"version": CHECKPOINT_FORMAT, "config_sha256": sha, "method": method, "iteration": 0,
             "theta": np.array(theta0), "best": None, "rollouts_used": 0, "history": [], "finished": False}
    if optimizer is not None:
        state["opt_state"] = optimizer.init(jnp.asarray(theta0, jnp.float32))
    return state


def _new_cmaes(t: dict, theta0: np.ndarray, space: gs.GainSpace):
    """CMA-ES from the tuner's start, with its sigma, a population of the ES's plus one, and seed + 1."""
    import cma

    return cma.CMAEvolutionStrategy(list(theta0), t.es.sigma,
                                    {"popsize": t.es.population + 1,
                                     "bounds": [list(space.log_low), list(space.log_high)],
                                     "seed": t.seed + 1, "verbose": -9})


def run_tune(cfg: dict, sha: str, out: str, resume: bool = False, show_progress: bool = True, argv=None,
             on_iteration=None) -> dict:
    """Run (or resume) the tuning of ``cfg`` into folder ``out``. ``on_iteration(phase, iteration)`` is called
    after each checkpoint (tests use it to interrupt a run)."""
    cfg = cfg.with_space(tuning_space(cfg))
    t = cfg.tune
    space: gs.GainSpace = cfg.space
    if not resume and any(os.path.exists(os.path.join(out, name)) for name in (CHECKPOINT, LEGACY_CHECKPOINT)):
        raise ResumeError(f"--out: {out} holds a tuning checkpoint; pass --resume to continue it or choose "
                          "another folder")
    meta, arrays = _load_checkpoint(out, sha) if resume else (None, None)
    saved = set(meta["phases"]) if meta else set()
    iterations = t.iterations
    os.makedirs(out, exist_ok=True)
    evaluate = _Objective(cfg)
    theta0 = start_theta(cfg)
    wall_start = time.perf_counter()
    compile_before = ev.compile_seconds()
    method = t.method
    if method == "es":
        optimizer = make_optimizer(t.optimizer, iterations)
        step = lambda st: _es_iteration(st, cfg, evaluate, optimizer)  # noqa: E731
    else:
        optimizer = make_optimizer(t.optimizer, iterations, t.autodiff.clip_norm)
        program = _autodiff_program(cfg)
        step = lambda st: _autodiff_iteration(st, cfg, program, optimizer, evaluate.rollouts_per_gain_set)  # noqa: E731
    fresh_opt_state = optimizer.init(jnp.asarray(theta0, jnp.float32))
    phases = {method: restored_phase(method, meta, arrays, sha, fresh_opt_state) if method in saved else
              _fresh_state(cfg, sha, method, theta0, optimizer)}
    order = [method]
    new_cmaes = lambda: _new_cmaes(t, theta0, space)  # noqa: E731
    if t.compare_cmaes:
        order.append("cmaes")
        if "cmaes" in saved:
            phases["cmaes"] = restored_phase("cmaes", meta, arrays, sha, new_cmaes=new_cmaes, space=space)
    for phase in order:
        if phase == "cmaes":
            if "cmaes" not in phases:
                phases["cmaes"] = {**_fresh_state(cfg, sha, "cmaes", theta0), "cma": new_cmaes(), "cma_told": []}
            run_step = lambda st: _cmaes_iteration(st, cfg, evaluate)  # noqa: E731
        else:
            run_step = step
        state = phases[phase]
        while state["iteration"] < iterations:
            run_step(state)
            _save_checkpoint(out, sha, phases)
            if show_progress:
                h = state["history"][-1]
                print(f"tune {cfg.name} [{phase}] iteration {h['iteration']}/{iterations}: objective "
                      f"{h['objective']:.5g} ({h['status']}), best {h['best_objective']:.5g}, rollouts "
                      f"{h['rollouts_used']}, {time.perf_counter() - wall_start:.0f} s", flush=True)
            if on_iteration is not None:
                on_iteration(phase, state["iteration"])
        state["finished"] = True
    _save_checkpoint(out, sha, phases)
    wall = time.perf_counter() - wall_start
    return _write_outputs(cfg, sha, out, phases, order, theta0, wall, ev.compile_seconds() - compile_before, argv)


def _write_outputs(cfg, sha, out, phases, order, theta0, wall, compile_s, argv):
    t = cfg.tune
    space: gs.GainSpace = cfg.space
    main = phases[order[0]]
    best_theta = main["best"]["theta"]
    # rows: 0 best, 1 start, 2 the reference gain set as it is (every element, like the sweep's reference row)
    reference_flat = space.layout.flatten(cfg.reference_gains)
    flats = np.stack([space.to_flat(np.exp(best_theta)), space.to_flat(np.exp(theta0)), reference_flat])
    spec = cfg.perturbation_spec  # the final numbers are on the same draws as the tuning's
    tuned_eval = ev.evaluate(cfg.controller, cfg.scenarios, cfg.slopes_deg, flats, cfg.batch_size,
                             backend=cfg.backend, perturbations=spec)
    scored = sweep.Scored(cfg, flats, tuned_eval)
    held = None
    if cfg.held_out_slopes_deg and any(ev.uses_slopes(s) for s in cfg.scenarios):
        held_eval = ev.evaluate(cfg.controller, cfg.scenarios, cfg.held_out_slopes_deg, flats,
                                cfg.batch_size, backend=cfg.backend, perturbations=spec)
        held = sweep.Scored(cfg.with_slopes(cfg.held_out_slopes_deg), flats, held_eval)
    source = {"kind": "tune", "config": cfg.name, "method": t.method, "iteration": main["best"]["iteration"],
              "rollouts_used": main["rollouts_used"]}
    doc = sweep.gains_document(cfg, flats[0], scored, 0, sha, t.seed, source, argv)
    if held is not None:
        doc["held_out"] = {"slopes_deg": cfg.held_out_slopes_deg, "objective": sweep.clean(held.objective[0]),
                           "reference_objective": sweep.clean(held.objective[2]), "metrics": held.rollouts_of(0)}

    atomic_json(os.path.join(out, "best_gains.json"), doc)
    for phase in order:
        name = "history.csv" if phase == order[0] else f"{phase}_history.csv"
        rows = phases[phase]["history"]

        def write_csv(tmp, rows=rows):
            with open(tmp, "w", newline="", encoding="utf-8") as handle:
                writer = csv.DictWriter(handle, fieldnames=HISTORY_COLUMNS + list(space.labels))
                writer.writeheader()
                for r in rows:
                    writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
        atomic_write(os.path.join(out, name), write_csv)
    from tecvp_jax.report import plots

    extra = {}
    for phase in order[1:]:
        h = phases[phase]["history"]
        extra[f"{phase}: best so far"] = ([r["rollouts_used"] for r in h], [r["best_objective"] for r in h])

    def write_png(tmp):
        plots.plot_convergence(tmp + ".png", main["history"], f"{cfg.name}: {t.method} tuning", extra)
        os.replace(tmp + ".png", tmp)
    atomic_write(os.path.join(out, "convergence.png"), write_png)
    result = {"best_objective": float(scored.objective[0]), "start_objective": float(scored.objective[1]),
              "reference_objective": float(scored.objective[2]),
              "best_objective_tuning": main["best"]["objective"],
              "start_objective_tuning": main["history"][0]["objective"],
              "rollouts_used": main["rollouts_used"], "wall_time_s": wall, "compile_time_s": compile_s,
              "best_on_bounds_note": gs.bound_note(gs.bound_hits(space, np.exp(best_theta)))}
    if scored.perturbed:
        result.update(best_success_rate=float(scored.success_rate[0]), start_success_rate=float(scored.success_rate[1]),
                      reference_success_rate=float(scored.success_rate[2]))
    report = _report(cfg, sha, phases, order, scored, held, result, argv)

    def write_md(tmp):
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(report)
    atomic_write(os.path.join(out, "report.md"), write_md)
    from tecvp_jax.store import provenance

    histories = ["history.csv" if phase == order[0] else f"{phase}_history.csv" for phase in order]
    prov = provenance.record(sha, t.seed, backend=cfg.backend, argv=argv, executor=executor_lib.current().record())
    provenance.write_folder_record(out, prov,
                                   ["best_gains.json", *histories, "convergence.png", "report.md", CHECKPOINT],
                                   config=cfg.name)
    return result


def _report(cfg, sha, phases, order, scored, held, result, argv):
    from tecvp_jax.store import provenance

    t = cfg.tune
    space: gs.GainSpace = cfg.space
    main = phases[order[0]]
    fmt = sweep._fmt
    lines = [f"# Tuning `{cfg.name}` ({t.method})", ""]
    budget = main["rollouts_used"]
    per_iter = budget // max(main["iteration"], 1)
    lines += ["- dimensions (log space, bounds): " + ", ".join(
        f"{d.label} [{d.low:g}, {d.high:g}]" for d in space.dimensions),
        f"- start: {t.start.gain_set or t.start.file} x {t.start.factor:g}; "
        f"optimizer {t.optimizer.name} (learning rate {t.optimizer.learning_rate:g})"
        + (f"; population {t.es.population} antithetic + centre, sigma {t.es.sigma:g}, "
           f"fitness shaping {t.es.fitness_shaping}" if t.method == "es" else
           f"; gradient through the last {t.autodiff.horizon_steps} control steps, clipped to global norm "
           f"{t.autodiff.clip_norm:g}"),
        f"- budget: {main['iteration']} iterations, {budget} rollouts ({per_iter} per iteration); "
        f"wall {result['wall_time_s']:.1f} s this invocation (compiling {result['compile_time_s']:.1f} s)",
        f"- tuning slopes {cfg.slopes_deg} deg; held-out slopes {cfg.held_out_slopes_deg} deg",
        f"- backend `{cfg.backend}`, config sha256 `{sha}`, seed {t.seed}, command `{provenance.command_line(argv)}`", ""]
    rate = scored.perturbed  # with perturbations: the share of ok rollouts over the draws
    if rate:
        spec, agg = cfg.perturbation_spec, cfg.objective.aggregate
        lines += [f"Every gain set on the same {spec.samples} perturbation draws (seed {spec.seed}): "
                  + ", ".join(f"{k} {r.low:g}" + (f"-{r.high:g}" if r.high != r.low else "") for k, r in spec.ranges)
                  + f"; objective: {agg.method}" + (f" (alpha {agg.alpha:g})" if agg.method == "cvar" else "")
                  + f" over the draws; status: the worst draw's; ranked after a success rate of "
                  f"{cfg.objective.min_success_rate:g}.", ""]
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
    lines += ["", f"Best found at iteration {main['best']['iteration']} (objective during tuning "
                  f"{fmt(main['best']['objective'])}, start {fmt(main['history'][0]['objective'])}"
                  + ("; the gradient program's one-iteration solver" if t.method == "autodiff" else "")
                  + f"). Re-evaluated: best {fmt(result['best_objective'])}, start {fmt(result['start_objective'])}"
                  f" ({result['best_objective'] / result['start_objective']:.3g} x the start).", ""]
    if "cmaes" in phases:
        c = phases["cmaes"]
        ours, theirs = main["best"]["objective"], c["best"]["objective"]
        lines += ["## Against CMA-ES (same start, sigma, rollouts per iteration and iterations)", "",
                  "| tuner | best objective | rollouts |", "|---|---|---|",
                  f"| es + {t.optimizer.name} | {fmt(ours)} | {main['rollouts_used']} |",
                  f"| CMA-ES (cma) | {fmt(theirs)} | {c['rollouts_used']} |", "",
                  f"es / CMA-ES best objective: {ours / theirs:.3f}" if theirs > 0 else "", ""]
    if t.compare_sweep_summary:
        sw = t.compare_sweep_summary
        ours = main["best"]["objective"]
        lines += ["## Against the sweep", "",
                  f"Sweep `{sw['config']}` ({sw['path']}, {sw['rollouts']} rollouts): best objective "
                  f"{fmt(sw['best_objective'])}. This run's best: {fmt(ours)} after {main['rollouts_used']} rollouts, "
                  f"{ours / sw['best_objective']:.3f} x the sweep's best.", ""]
    lines += ["## Best gains", ""]
    if result["best_on_bounds_note"]:
        lines += [f"**Bound:** {result['best_on_bounds_note']}.", ""]
    lines += ["| dimension | start | best |", "|---|---|---|"]
    start = np.exp(start_theta(cfg))
    for j, d in enumerate(space.dimensions):
        lines.append(f"| {d.label} | {fmt(float(start[j]))} | "
                     f"{fmt(float(np.exp(main['best']['theta'][j])))} |")
    lines += ["", "![convergence](convergence.png)", ""]
    return "\n".join(lines)
