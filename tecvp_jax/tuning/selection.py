"""Which candidate a tune exports, and whether it holds on the test draws: the candidates of every tuner
(``candidates_of``), their numbers on the validation draws under ``tune.constraints`` (``select``, with the delay
margin searched for the finalists: ``delay_margins``), the test verdict scenario by scenario (``test_verdict``) and
the blocks of ``best_gains.json`` that record them."""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import numpy as np

from tecvp_jax.report import wording
from tecvp_jax.sim import metrics as metrics_lib
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.tuning import config, experiment, replay, robustness, scoring, tuners
from tecvp_jax.tuning import evaluate as ev
from tecvp_jax.tuning import objective as obj


def scenario_label(s: scoring.ScenarioRef) -> str:
    """A scenario as plots and reports name it: ``wheeled_slope/all 8 deg``, ``tripod``.

    Args:
      s: a scored run's scenario.

    Returns:
      The label (``replay.scenario_label``).
    """
    return replay.scenario_label(s.name, s.variant, s.slope_deg)


class Candidate(NamedTuple):
    """A point a tune may export: its label, tuner, theta ((d,) log dimension values) and its tuning numbers."""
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
        """The exported candidate, ``candidates[chosen]``."""
        return self.candidates[self.chosen]


def candidates_of(phases: dict, centres: dict, with_pools: bool) -> list[Candidate]:
    """Each tuner's candidates, distinct (the first of equal thetas kept).

    Args:
      phases: name -> ``Phase``.
      centres: the competing phases' names, in the order their candidates are listed -> (d,) the theta where
        each one's search stands at its end (``tuners.Tuner.centre``; a screen's best point).
      with_pools: True: each phase's pool and its final centre; False: its best point alone.

    Returns:
      The ``Candidate`` list.
    """
    out = []
    for method in centres:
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
            out.append(Candidate(f"{method} final centre", method, np.array(centres[method], np.float64),
                                 phase.iteration, float("nan"), None))
    distinct = []
    for c in out:
        if not any(np.array_equal(c.theta, d.theta) for d in distinct):
            distinct.append(c)
    return distinct


def candidate_success_rate(scored: scoring.Scored, g: int) -> float:
    """The success rate of gain set ``g`` that constraints check: its worst scenario's share of draws that end ok.

    A scenario is one entry of ``scenarios:`` at one slope.

    Args:
      scored: a perturbed ``scoring.Scored``.
      g: the gain set's row.

    Returns:
      The share in [0, 1].
    """
    return float(scored.worst_scenario_success_rate[g])


def shortfalls(c: config.Constraints, values: dict) -> dict:
    """Per constraint given: 0 where ``values`` meet it, else by how much they miss it.

    The miss is relative to the bound, the success rate's absolute; inf for a Routh margin that is not finite or
    a delay margin that was not measured. A delay margin of None (not ok even at 0 ms) counts as -1 ms.

    Args:
      c: the ``tune.constraints`` section.
      values: ``success_rate`` (share), ``routh_margin_tripod`` and, where measured, ``delay_margin_ms`` [ms].

    Returns:
      Constraint name (``min_success_rate``, ``min_routh_margin``, ``min_delay_margin_ms``) -> shortfall >= 0.
    """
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


def delay_margins(exp, flats: np.ndarray, draw_spec, threshold: float, max_steps: int | None = None,
                  nominal: bool = False, executor=None) -> list:
    """The delay margin [ms] of each gain row on the draws of ``draw_spec``.

    It uses the machinery of ``tecvp robustness`` (its program with the latency range widened to
    0-``robustness.max_delay_steps`` steps): every draw's control delay set to k control periods for k = 0, 1, ...;
    the margin is the largest k x the robot's control period up to which the row's success rate over the draws
    (every scenario and slope) stays >= ``threshold`` (None: not even at 0). A row leaves the search at its first
    failing k; the search ends when none is left.

    Args:
      exp: an experiment with perturbations.
      flats: (G, n) full flat gain rows.
      draw_spec: the draws (a ``PerturbationSpec``); unused with ``nominal``.
      threshold: the success rate, a share in [0, 1], a row must keep.
      max_steps: the largest k searched [steps] (at most ``robustness.max_delay_steps``); None: that.
      nominal: the nominal robot instead of the draws, and every scenario and slope must end ok (``threshold``
        unused): ``tecvp robustness``'s delay margin.
      executor: where the chunks run (default: a ``LocalExecutor``, this process).

    Returns:
      G margins in ms, each a float or None.
    """
    cfg = exp.config
    wide = robustness.search_spec(exp.perturbation_spec, exp.robot_value)
    top = robustness.max_delay_steps(exp.robot_value)
    last = top if max_steps is None else min(max_steps, top)
    if nominal:  # every delay of every row at once: a few full chunks instead of many small ones
        scans = nominal_delay_scan(exp, np.atleast_2d(flats), last, executor)
        return [None if any(k is None for k in scan) else robustness.delay_ms(min(scan), exp.robot_value)
                for scan in scans]
    setups = []
    for scen in cfg.scenarios:
        prog = ev.program(ev.scenario_key(cfg.controller, scen, exp.robot_value), cfg.backend, wide)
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
                                       pert.as_batch([p for _, _, p in rows]), cfg.batch_size, executor=executor,
                                       stop_fallen=cfg.early_stop, pad=chunk_padding(exp))
            for (g, _, _), status in zip(rows, metrics["status"]):
                ok[g].append(int(status) == metrics_lib.OK)
        for g in list(alive):
            if np.mean(ok[g]) < threshold - 1e-12:
                alive.remove(g)
            else:
                margins[g] = robustness.delay_ms(k, exp.robot_value)
        if not alive:
            break
    return margins


def draw_spec_of(exp, block):
    """The perturbation spec of ``tune.validation`` or ``tune.test``: the config's ranges, its samples and seed.

    Args:
      exp: an experiment with perturbations.
      block: the ``tune.validation`` or ``tune.test`` section.

    Returns:
      A ``PerturbationSpec``.
    """
    return exp.perturbation_spec._replace(samples=block.samples, seed=block.seed)


def select(exp, evaluate, phases: dict, centres: dict, note=None) -> Selection:
    """The exported candidate.

    Without validation: the best point of the tuners by tuning objective (status first; ties: the configured
    method's). With validation: every candidate on the validation draws, ranked there (``Scored.order``: the
    objective after ``objective.min_success_rate``); with constraints, the finalists for the delay margin are the
    ``finalists`` best by (misses a constraint, how much, validation rank), and the exported one is the first by
    that order among those that meet every constraint, or the least-violating one if none does (``met`` False).

    Args:
      exp: the tune's experiment.
      evaluate: the tune's objective (``tune._Objective``); the delay margins run on its ``executor``.
      phases: name -> ``Phase``.
      centres: the phases whose candidates compete, in order -> the theta where each one's search ends
        (``candidates_of``).
      note: ``note(text)`` progress callback, or None.

    Returns:
      The ``Selection``.
    """
    cfg = exp.config
    t, space = cfg.tune, exp.space
    if t.validation is None:
        cands = candidates_of(phases, centres, with_pools=False)
        keys = [tuners.rank_key(c.tuning_objective, obj.STATUSES.index(c.tuning_status)) for c in cands]
        return Selection(cands, min(range(len(cands)), key=lambda i: (keys[i], i)), "tuning objective")
    cands = candidates_of(phases, centres, with_pools=True)
    spec = draw_spec_of(exp, t.validation)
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
        cap = experiment.delay_steps(t.validation.max_delay_ms, exp.robot_value, whole="down")
        for g, margin in zip(finalists, delay_margins(exp, flats[list(finalists)], spec, threshold, cap,
                                                      nominal=c.delay_margin_on == "nominal",
                                                      executor=evaluate.executor)):
            values[g]["delay_margin_ms"] = margin
        seconds["margins_s"] = time.perf_counter() - started
    violation = np.array([sum(shortfalls(c, v).values()) for v in values])
    chosen = min(range(len(cands)), key=lambda g: (violation[g] > 0, violation[g], rank[g]))
    return Selection(cands, chosen, "validation", scored, rank, values, violation, finalists,
                     bool(violation[chosen] == 0), seconds)


def chunk_padding(exp) -> str:
    """How the delay searches pad their chunks.

    Args:
      exp: the experiment.

    Returns:
      ``power_of_two`` where fallen rollouts stop early (``early_stop``: the mission recipe's runs), else ``batch``
      (chunks padded to ``batch_size``).
    """
    cfg = exp.config
    return "power_of_two" if cfg.early_stop else "batch"


class TestVerdict(NamedTuple):
    """Whether the exported set meets every constraint on the test draws, scenario by scenario.

    ``scenarios``: per scenario {scenario (label), ok, trials, success_rate, wilson_low, wilson_high,
    success_met, delay_ok, delay_success_rate, delay_met}; the delay columns are every test draw with its control
    delay set to the constraint's bound (absent without that constraint); with ``delay_margin_on: nominal``,
    ``nominal_delay_margin_ms`` (the nominal robot's, searched up to the bound) and ``delay_met`` instead.
    ``failures``: each scenario below the success bound's dominant failure (``failures.dominant_failures``), which
    ``sentence`` ends with; empty until ``tune.final_run`` replays them."""

    met: bool
    scenarios: list
    min_success_rate: float | None
    delay_bound_ms: float | None
    delay_steps: int | None
    routh_margin: float
    routh_met: bool | None
    sentence: str
    failures: tuple = ()


def _wide_program_ok(exp, flats: np.ndarray, draws_of, executor=None) -> list:
    """Per scenario entry: (slopes, G, D) bool, whether each gain row of ``flats`` (G, n) ends ok on each slope
    with each of the D draws ``draws_of(program)`` (``Perturbation``s) gives, run through ``tecvp robustness``'s
    wide-latency program (every slope, row and draw of a scenario in one call) on ``executor`` (None: local)."""
    cfg = exp.config
    wide = robustness.search_spec(exp.perturbation_spec, exp.robot_value)
    out = []
    for scen in cfg.scenarios:
        prog = ev.program(ev.scenario_key(cfg.controller, scen, exp.robot_value), cfg.backend, wide)
        draws = draws_of(prog)
        slopes = cfg.slopes_deg if ev.uses_slopes(scen) else [0.0]
        rows = [(ev.terrain_for(prog, slope), g, p) for slope in slopes for g in range(len(flats)) for p in draws]
        metrics = ev.evaluate_rows(prog, flats[[g for _, g, _ in rows]], [t for t, _, _ in rows],
                                   pert.as_batch([p for _, _, p in rows]), cfg.batch_size, executor=executor,
                                   stop_fallen=cfg.early_stop, pad=chunk_padding(exp))
        out.append(np.asarray(metrics["status"]).reshape(len(slopes), len(flats), len(draws)) == metrics_lib.OK)
    return out


def delay_rows_ok(exp, flats: np.ndarray, draw_spec, steps: int, executor=None) -> list:
    """Per gain row, per scenario: the draws of ``draw_spec`` that end ok with their control delay set to ``steps``.

    Scenarios are entry x slope, in ``Scored`` order; the runs use ``tecvp robustness``'s wide-latency program.

    Args:
      exp: an experiment with perturbations.
      flats: (G, n) full flat gain rows.
      draw_spec: the draws (a ``PerturbationSpec``).
      steps: the control delay [steps of the robot's control period].
      executor: where the chunks run (default: a ``LocalExecutor``, this process).

    Returns:
      G lists of (ok count, draws) per scenario.
    """
    out = [[] for _ in flats]
    for ok in _wide_program_ok(exp, flats, lambda prog: [
            pert.draw(draw_spec, d, prog.start_contacts_xy)._replace(latency_steps=np.asarray(steps))
            for d in range(draw_spec.samples)], executor):
        for j in range(ok.shape[0]):
            for g in range(len(flats)):
                out[g].append((int(ok[j, g].sum()), draw_spec.samples))
    return out


def nominal_delay_scan(exp, flat: np.ndarray, steps: int, executor=None) -> list:
    """Per scenario: the nominal robot's delay margin [steps] of a gain row, searched up to ``steps``.

    The margin is the largest k such that every delay 0..k ends ok (None: not even 0). Scenarios are entry x slope
    in ``Scored`` order; ``tecvp robustness``'s wide-latency program runs every k and row of a scenario in one call.

    Args:
      exp: the experiment.
      flat: (n,) one full flat gain row, or (G, n) several.
      steps: the largest delay searched [steps].
      executor: where the chunks run (default: a ``LocalExecutor``, this process).

    Returns:
      A list of margins per scenario (int or None) for (n,); a list of G such lists for (G, n).
    """
    flats = np.atleast_2d(np.asarray(flat))
    nominal = pert.nominal_draw(robustness.search_spec(exp.perturbation_spec, exp.robot_value))
    delays = [nominal._replace(latency_steps=np.asarray(k)) for k in range(steps + 1)]
    out = [[] for _ in flats]
    for ok in _wide_program_ok(exp, flats, lambda prog: delays, executor):
        for j in range(ok.shape[0]):
            for g in range(len(flats)):
                failing = np.flatnonzero(~ok[j, g])
                out[g].append(steps if not len(failing) else (None if failing[0] == 0 else int(failing[0]) - 1))
    return out if np.ndim(flat) == 2 else out[0]


def test_verdict(exp, test: scoring.Scored, delay: list | None) -> TestVerdict:
    """The exported set (row 0 of ``test``) against ``tune.constraints`` on the test draws.

    It checks each scenario's success rate (with its 95 % Wilson interval), each scenario at the delay bound and
    the Routh margin, and writes the one sentence that says so.

    Args:
      exp: an experiment with ``tune.constraints`` and ``tune.test``.
      test: the ``Scored`` of the exported set, the start and the reference on the test draws.
      delay: None (no delay constraint), row 0 of ``delay_rows_ok``, or with ``constraints.delay_margin_on:
        nominal`` ``nominal_delay_scan``'s margins [steps of the robot's control period].

    Returns:
      The ``TestVerdict``.
    """
    cfg = exp.config
    c = cfg.tune.constraints
    nominal = c.delay_margin_on == "nominal"
    rate = c.min_success_rate if c.min_success_rate is not None else cfg.objective.min_success_rate
    ok = test.rollout_status == metrics_lib.OK
    rows = []
    for k, ref in enumerate(test.scenarios):
        mine = (test.evaluation.gain_set == 0) & (test.scenario_of_rollout == k)
        good, trials = int(ok[mine].sum()), int(mine.sum())
        low, high = robustness.wilson_interval(good, trials)
        label = scenario_label(ref)
        row = {"scenario": label, "ok": good, "trials": trials, "success_rate": good / trials, "wilson_low": low,
               "wilson_high": high, "success_met": good / trials >= rate - 1e-12}
        if delay is not None and nominal:
            margin = None if delay[k] is None else robustness.delay_ms(delay[k], exp.robot_value)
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
            worst = ", ".join(f"{r['scenario']} " + ((wording.FAILS_WITHOUT_DELAY if r[count] is None else
                                                      f"{r[count]:g} ms") if count == "nominal_delay_margin_ms" else
                                                     f"{r[count]}/{r['trials']}") for r in failed[:3])
            misses.append(f"{what} on {len(failed)} of {len(rows)} scenarios ({'worst: ' if len(failed) > 3 else ''}"
                          f"{worst})")
    if routh_met is False:
        misses.append(f"Routh margin {routh:.3g} < {c.min_routh_margin:g}")
    n, draws = len(rows), cfg.tune.test.samples
    delay_steps = None if delay is None else experiment.delay_steps(c.min_delay_margin_ms, exp.robot_value)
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


def _row_numbers(scored: scoring.Scored, g: int) -> dict:
    out = {"objective": scoring.clean(scored.objective[g]), "status": obj.STATUSES[scored.status[g]]}
    if scored.perturbed:
        out["success_rate"] = scoring.clean(candidate_success_rate(scored, g))
    return out


def validation_block(exp, selection: Selection) -> dict:
    """best_gains.json's ``validation``: every candidate's numbers on the validation draws and the choice.

    Args:
      exp: an experiment with ``tune.validation``.
      selection: the ``Selection`` made on the validation draws.

    Returns:
      A JSON-ready dict: samples, seed, candidates (one row each) and the chosen label.
    """
    cfg = exp.config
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


def constraints_block(exp, selection: Selection) -> dict:
    """best_gains.json's ``constraints``: the bounds, the exported set's values and whether it meets them.

    Args:
      exp: an experiment with ``tune.constraints``.
      selection: the ``Selection`` made under them.

    Returns:
      A JSON-ready dict: bounds, values, shortfalls, met and the finalists' labels.
    """
    cfg = exp.config
    c, s = cfg.tune.constraints, selection
    values = s.values[s.chosen]
    on = {} if c.delay_margin_on == "validation_draws" else {"delay_margin_on": c.delay_margin_on}
    return {"bounds": {k: v for k, v in c.model_dump().items() if v is not None and k.startswith("min_")}, **on,
            "values": {k: scoring.clean(v) for k, v in values.items()},
            "shortfalls": {k: scoring.clean(v) for k, v in shortfalls(c, values).items()}, "met": s.met,
            "finalists": [s.candidates[g].label for g in s.finalists]}


def test_block(exp, test: scoring.Scored, verdict: TestVerdict | None = None) -> dict:
    """best_gains.json's ``test``: the exported set (and the start and reference) on the test draws.

    Args:
      exp: an experiment with ``tune.test``.
      test: the ``Scored`` of rows 0 (exported), 1 (start) and 2 (reference) on the test draws.
      verdict: with constraints, the ``TestVerdict``: ``constraints_met``, ``verdict``, ``scenarios`` and
        ``failures`` (the dominant failure of each scenario below the bound) follow.

    Returns:
      A JSON-ready dict.
    """
    cfg = exp.config
    out = {"samples": cfg.tune.test.samples, "seed": cfg.tune.test.seed, **_row_numbers(test, 0),
           "start": _row_numbers(test, 1), "reference": _row_numbers(test, 2)}
    if verdict is not None:
        out.update(constraints_met=verdict.met, verdict=verdict.sentence,
                   delay_bound_ms=verdict.delay_bound_ms, routh_margin_tripod=scoring.clean(verdict.routh_margin),
                   scenarios=[{k: scoring.clean(v) if isinstance(v, float) else v for k, v in r.items()}
                              for r in verdict.scenarios], failures=list(verdict.failures))
    return out
