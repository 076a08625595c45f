"""A tune's report.md: the search, the tuners, the selection on the validation draws, the constraints and the
test, with the run's provenance."""

from __future__ import annotations

import numpy as np

from tecvp_jax.report import wording
from tecvp_jax.store import provenance
from tecvp_jax.tuning import config, experiment, failures, scoring
from tecvp_jax.tuning import gain_space as gs
from tecvp_jax.tuning import objective as obj
from tecvp_jax.tuning.selection import Selection, candidate_success_rate, shortfalls
from tecvp_jax.tuning.tune_checkpoint import SCREEN, STAGE_PREFIX

ALL_ROLLOUTS = "success rate (all rollouts)"  # the share of a gain set's rollouts that end ok
WORST_SCENARIO = "worst scenario's success rate"  # the lowest scenario's share: what min_success_rate is held against
SUCCESS_RATES = (f"Two success rates: the {ALL_ROLLOUTS} is the share of a gain set's rollouts that end ok; the "
                 f"{WORST_SCENARIO} (Selection, Constraints, Test) the share of its worst scenario's, the one the "
                 "minimum is held against.")
TUNER_NAMES = {"es": "ES", "cmaes": "CMA-ES (pure numpy, tuners.py)", "autodiff": "autodiff", SCREEN: "Sobol screen"}


LIBRARY_CMAES = "CMA-ES (the cmaes package)"


def tuner_name(exp, method: str) -> str:
    """How reports name tuner ``method`` of ``exp``.

    Args:
      exp: the tune's experiment.
      method: a phase name: ``es``, ``cmaes``, ``autodiff`` or ``screen``.

    Returns:
      The display name; ``cmaes`` names the cmaes package with ``tune.cmaes.implementation: cmaes``.
    """
    cfg = exp.config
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


def _widened_line(exp) -> str:
    """The report's note on ``tune.tuning_perturbations``: which ranges the validation and test draws keep."""
    base, wide = dict(exp.perturbation_spec.ranges), dict(exp.tuning_perturbation_spec.ranges)
    changed = [k for k in base if base[k] != wide[k]]
    if not changed:
        return ""
    return (" Tuned on a wider mix than it is held to (tune.tuning_perturbations): validation and test draw "
            + ", ".join(f"{k} {base[k].low:g}" + (f"-{base[k].high:g}" if base[k].high != base[k].low else "")
                        for k in changed) + ".")


def report_text(exp, sha, phases, order, scored, held, test, selection: Selection, result, argv, theta0,
                verdict=None) -> str:
    """A tune's report.md.

    Args:
      exp: the tune's experiment.
      sha: the config's sha256.
      phases: name -> ``Phase``.
      order: the tuners' phase names, the configured method first.
      scored: the ``Scored`` of rows 0 (exported), 1 (start) and 2 (reference) on the tuning draws.
      held: the same rows on the held-out slopes, or None.
      test: the same rows on the test draws, or None.
      selection: the ``Selection`` that chose row 0.
      result: ``tune.tune_result``'s dict.
      argv: the command line.
      theta0: (d,) the start's theta.
      verdict: the ``TestVerdict`` on the test draws, or None.

    Returns:
      The Markdown text.
    """
    cfg = exp.config
    t = cfg.tune
    space: gs.GainSpace = exp.space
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
        f"- robot `{exp.robot_value.name}` (sha256 {exp.robot_value.sha256[:12]}), backend `{cfg.backend}`, config "
        f"sha256 `{sha}`, seed {t.seed}, command `{provenance.command_line(argv)}`", ""]
    rate = scored.perturbed  # with perturbations: the share of ok rollouts over the draws
    if rate:
        spec, agg = exp.tuning_perturbation_spec, cfg.objective.aggregate
        draws = (f"Every gain set on the same {spec.samples} perturbation draws (seed {spec.seed})"
                 if t.resample == "never" else
                 f"Iteration i evaluates its whole population on fresh draws [(i - 1) x {spec.samples}, i x "
                 f"{spec.samples}) of seed {spec.seed} (resample: every_iteration; the Result table uses draws "
                 f"0-{spec.samples - 1})")
        lines += [draws + ": " + ", ".join(f"{k} {r.low:g}" + (f"-{r.high:g}" if r.high != r.low else "")
                                          for k, r in spec.ranges)
                  + f"; objective: {agg.method}" + (f" (alpha {agg.alpha:g})" if agg.method == "cvar" else "")
                  + f" over the draws; status: the worst draw's; ranked after a worst scenario's success rate of "
                  f"{cfg.objective.min_success_rate:g}. {SUCCESS_RATES}" + _widened_line(exp), ""]
    lines += ["## Result", "", "| | objective (tuning slopes) |" + (f" {ALL_ROLLOUTS} |" if rate else "") + " status |"
              + (" objective (held-out slopes) |" + (f" {ALL_ROLLOUTS} |" if rate else "") + " status |"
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
    lines += ["", f"Best: {exported}{tuner_name(exp, best.method)}, iteration {best.iteration} (objective during "
                  f"tuning {fmt(best.tuning_objective)}{start_row}"
                  + ("; the gradient program's one-iteration solver" if best.method == "autodiff" else "")
                  + f"). Re-evaluated: best {fmt(result['best_objective'])}, start {fmt(result['start_objective'])}"
                  f" ({result['best_objective'] / result['start_objective']:.3g} x the start).", ""]
    if len(order) > 1:
        lines += ["## Tuners compared (same start, sigma, rollouts per iteration and iterations)", "",
                  "| tuner | best objective (tuning) | rollouts |", "|---|---|---|"]
        for phase in order:
            name = f"es + {t.optimizer.name}" if phase == "es" else tuner_name(exp, phase)
            lines.append(f"| {name} | {fmt(phases[phase].best.objective)} | {phases[phase].rollouts_used} |")
        first, second = (phases[p].best.objective for p in order[:2])
        lines += ["", f"{order[0]} / {order[1]} best objective: {first / second:.3f}" if second > 0 else "",
                  f"Exported: the {tuner_name(exp, best.method)} candidate (by {selection.by}).", ""]
    lines += (_selection_lines(exp, selection, fmt) + _constraint_lines(exp, selection, fmt)
              + _test_lines(exp, test, fmt, verdict))
    if exp.compare_sweep:
        sw = exp.compare_sweep
        ours = main.best.objective
        lines += ["## Against the sweep", "",
                  f"Sweep `{sw['config']}` ({sw['path']}, {sw['rollouts']} rollouts): best objective "
                  f"{fmt(sw['best_objective'])}. This run's best: {fmt(ours)} after {main.rollouts_used} rollouts, "
                  f"{ours / sw['best_objective']:.3f} x the sweep's best.", ""]
    lines += ["## Best gains", ""]
    if result["best_on_bounds_note"]:
        lines += [f"**Bound:** {result['best_on_bounds_note']}.", ""]
    lines += ["| dimension | start | best |", "|---|---|---|"]
    start = np.exp(theta0)
    for j, d in enumerate(space.dimensions):
        lines.append(f"| {d.label} | {fmt(float(start[j]))} | {fmt(float(np.exp(best.theta[j])))} |")
    lines += ["", "![convergence](convergence.png)", ""]
    survival = test if test is not None else scored
    if survival.perturbed and len(survival.scenarios) > 1:
        where = "test" if test is not None else "tuning"
        lines += [f"## Per scenario ({where} draws)", "",
                  *scoring.scenario_table_lines(exp, survival, [("best (exported)", 0), ("start", 1),
                                                              (f"reference `{cfg.reference}`", 2)]),
                  "", "![success rate per scenario](survival.png)", ""]
    return "\n".join(lines)


def _selection_lines(exp, s: Selection, fmt) -> list:
    cfg = exp.config
    v = cfg.tune.validation
    if v is None:
        return []
    delay = bool(s.finalists)
    lines = ["## Selection", "",
             f"Candidates: each tuner's {v.candidates} best distinct points by tuning objective and its final centre "
             f"(ES theta, CMA-ES mean), re-evaluated on {v.samples} validation draws (seed {v.seed}), which tuning "
             "never saw; ranked there by objective after the worst scenario's success rate against "
             "objective.min_success_rate"
             + (", then checked against the constraints" if cfg.tune.constraints is not None else "") + ".", "",
             f"| candidate | iteration | tuning objective | validation objective | {WORST_SCENARIO} | status | "
             "Routh margin (tripod) |" + (" delay margin |" if delay else "")
             + (" violation |" if s.violation is not None else "") + " rank |",
             "|---|---|---|---|---|---|---|" + ("---|" if delay else "") + ("---|" if s.violation is not None else "")
             + "---|"]
    for g, c in enumerate(s.candidates):
        mark = "**" if g == s.chosen else ""
        row = (f"| {mark}{c.label}{mark} | {c.iteration} | {fmt(c.tuning_objective)} | {fmt(s.validation.objective[g])} "
               f"| {fmt(s.values[g]['success_rate'], 3)} | {obj.STATUSES[s.validation.status[g]]} | "
               f"{fmt(s.values[g]['routh_margin_tripod'], 3)} |")
        if delay:
            measured = "delay_margin_ms" in s.values[g]
            row += f" {wording.delay_margin_text(s.values[g]['delay_margin_ms'])} |" if measured else " not measured |"
        if s.violation is not None:
            row += f" {fmt(s.violation[g], 3)} |"
        lines.append(row + f" {int(s.rank[g]) + 1} |")
    why = f"first on the validation draws (objective {fmt(s.validation.objective[s.chosen])})"
    if s.met is True:
        why = "the best on the validation draws among the candidates that meet every constraint"
    elif s.met is False:
        why = "the least-violating candidate: none met every constraint"
    lines += ["", f"Chosen: **{s.best.label}** ({tuner_name(exp, s.best.method)}, iteration {s.best.iteration}): {why}.",
              ""]
    return lines


def _constraint_lines(exp, s: Selection, fmt) -> list:
    cfg = exp.config
    c = cfg.tune.constraints
    if c is None:
        return []
    values, misses = s.values[s.chosen], shortfalls(c, s.values[s.chosen])
    names = {"min_success_rate": (f"{WORST_SCENARIO} (validation)", "success_rate"),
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
        value = values.get(field)
        shown = wording.NO_DELAY_MARGIN if key == "min_delay_margin_ms" and value is None else fmt(value)
        lines.append(f"| {label} | >= {fmt(getattr(c, key))} | {shown} | {fmt(miss == 0)} |")
    period = experiment.control_period_ms(exp.robot_value)
    steps = f"0, {period:g}, {2 * period:g}, ... ms (whole control periods of {period:g} ms)"
    if s.finalists and c.delay_margin_on == "nominal":
        lines += ["", f"Delay margins measured for the {len(s.finalists)} finalists (the best candidates by constraint "
                      "violation, then validation rank) with tecvp robustness's delay search on the nominal robot: the "
                      f"control delay set to {steps} until a scenario or slope no longer ends ok."]
    elif s.finalists:
        lines += ["", f"Delay margins measured for the {len(s.finalists)} finalists (the best candidates by constraint "
                      "violation, then validation rank) with tecvp robustness's delay search: every validation draw's "
                      f"control delay set to {steps} until the success rate falls below "
                      f"{fmt(c.min_success_rate if c.min_success_rate is not None else cfg.objective.min_success_rate)}."]
    return lines + [""]


def _test_lines(exp, test, fmt, verdict=None) -> list:
    cfg = exp.config
    if test is None:
        return []
    v = cfg.tune.test
    lines = ["## Test", "", f"Once, on {v.samples} held-out test draws (seed {v.seed}) that neither tuning nor "
                            "selection saw:", "", f"| | objective | {WORST_SCENARIO} | status |", "|---|---|---|---|"]
    for i, label in enumerate(("best (exported)", "start", f"reference `{cfg.reference}`")):
        lines.append(f"| {label} | {fmt(test.objective[i])} | {fmt(candidate_success_rate(test, i), 3)} | "
                     f"{obj.STATUSES[test.status[i]]} |")
    if verdict is None:
        return lines + [""]
    delay = verdict.delay_bound_ms is not None
    nominal = delay and cfg.tune.constraints.delay_margin_on == "nominal"
    then = ""
    if nominal:
        then = (f"; then the nominal robot's delay margin, its control delay set to 0, 1, ... control periods up to "
                f"the bound, {verdict.delay_bound_ms:g} ms ({verdict.delay_steps} steps)")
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
            row += (f" {wording.NO_DELAY_MARGIN if margin is None else fmt(margin)}"
                    f"{'+' if margin is not None and margin >= verdict.delay_bound_ms else ''} | {fmt(r['delay_met'])} |")
        elif delay:
            row += f" {r['delay_ok']}/{r['trials']} | {fmt(r['delay_met'])} |"
        lines.append(row)
    if verdict.failures:
        lines += ["", "### Why the failing scenarios fail", "",
                  "Each scenario below the bound: the status most of its failing test draws end in, and the first "
                  "events of its first draw that ends so, run again on C MuJoCo (the line replays it with its plots "
                  "and events; run it in this folder):", "",
                  *[f"- {failures.failure_text(f)}" for f in verdict.failures]]
    if verdict.routh_met is not None:
        lines += ["", f"Routh margin of the tripod height loop: {fmt(verdict.routh_margin, 3)} (bound "
                      f"{cfg.tune.constraints.min_routh_margin:g}): {fmt(verdict.routh_met)}."]
    return lines + ["", verdict.sentence, ""]
