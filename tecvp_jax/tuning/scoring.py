"""Scoring evaluated gain sets, shared by ``sweep``, ``tune`` and ``compare``: ``Scored`` (objective,
statuses, success rates and per-scenario numbers of a set of gain sets, and their ranking), the
``best_gains.json`` document of one of them (``gains_document``), their Routh margins, the Markdown tables
the reports share, and ``fmt``, the reports' number format.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from tecvp_jax.control import stability
from tecvp_jax.sim.simulate import to_python as clean  # JSON-ready scalar: NaN and infinities become null
from tecvp_jax.store import provenance
from tecvp_jax.store.gains_io import SCHEMA, gains_to_dict
from tecvp_jax.tuning import evaluate as ev
from tecvp_jax.tuning import objective as obj
from tecvp_jax.tuning import risk
from tecvp_jax.tuning.experiment import Experiment

TRACKING_TERMS = ("x_rmse_m", "z_rmse_m", "roll_max_abs_rad", "pitch_max_abs_rad")
MARGIN_COLUMNS = ("routh_margin_tripod", "routh_margin_standing")
METRIC_COLUMNS = ("fell", "nonfinite", "survival_fraction", "joint_limit_steps", "torque_saturated_fraction", "x_rmse_m", "z_rmse_m", "roll_max_abs_rad",
                  "pitch_max_abs_rad", "progress_ratio", "active_wheel_min_fz_n", "active_wheel_contact_fraction",
                  "passive_wheel_fz_min_n", "passive_wheel_fz_max_n", "torque_rms_nm")


class ScenarioRef(NamedTuple):
    """One scenario of a scored run: a config entry (``cfg.scenarios[entry]``) at one slope."""

    entry: int
    name: str
    variant: str | None
    slope_deg: float
    weight: float


CVAR_TRACKING = ("x_rmse_m", "z_rmse_m")  # per scenario: their CVaR over the draws (objective.aggregate.alpha)


class Scored:
    """A set of evaluated gain sets, scored and ranked (shared by sweep, tune and compare).

    Per scenario (``scenarios``: each config entry at each of its slopes, ordered by entry and slope) it holds
    (G, S) arrays: ``scenario_objective`` (the draws reduced by ``objective.aggregate``; without perturbations the
    one rollout's objective), ``scenario_success_rate`` and ``scenario_cvar`` (name -> the CVaR of that metric over
    the draws, at ``aggregate.alpha``; without perturbations the rollout's own value). A gain set's ``objective``
    ((G,)) combines its scenarios by ``objective.scenario_aggregate`` (``risk.combine_scenarios``);
    ``success_rate`` is over all its rollouts, ``worst_scenario_success_rate`` the lowest scenario's, which
    ``min_success_rate`` is held against. ``status`` (G,) is the worst rollout's status code, ``rank_status`` the
    same with 0 for a perturbed set that meets ``min_success_rate``; ``margins`` are ``stance_margins``.

    Args:
      exp: the experiment the gain sets were evaluated under (its scenarios, slopes, objective and perturbations).
      flat: (G, n) full flat gains of the evaluated gain sets.
      evaluation: their ``Evaluation`` (R rollouts).
    """

    def __init__(self, exp: Experiment, flat: np.ndarray, evaluation: ev.Evaluation):
        cfg = exp.config
        self.exp, self.flat, self.evaluation = exp, np.asarray(flat, np.float64), evaluation
        self.num = len(self.flat)
        terms = obj.objective_terms(evaluation.metrics, cfg.objective.as_spec())
        self.terms = {k: np.asarray(v, np.float64) for k, v in terms.items()}
        self.rollout_status = obj.status_codes(evaluation.metrics)
        reduce = lambda values, f: ev.per_gain_set(evaluation, values, self.num, f)  # noqa: E731
        self.perturbed = exp.perturbation_spec is not None
        self._score_scenarios()
        if self.perturbed:
            self.success_rate = risk.success_rates(self.rollout_status, evaluation.gain_set, self.num)
        else:
            self.success_rate = None
        self.status = reduce(self.rollout_status, np.max)
        # what tuners rank by, status first: with perturbations, 0 (ok) for a set that meets min_success_rate
        self.rank_status = self.status.copy()
        if self.perturbed:
            self.rank_status[[self.meets_success_rate(g) for g in range(self.num)]] = 0
        self.margins = stance_margins(exp, self.flat)
        self.mean_terms = {k: reduce(v, np.mean) for k, v in self.terms.items()}
        quantities = obj.unweighted_terms(evaluation.metrics, cfg.objective.as_spec())
        self.mean_quantities = {k: reduce(np.asarray(v, np.float64), np.mean) for k, v in quantities.items()}
        self.tracking = sum(self.mean_terms[k] for k in TRACKING_TERMS)
        self.active_min = reduce(evaluation.metrics["active_wheel_min_fz_n"],
                                 lambda v: np.nanmin(v) if np.isfinite(v).any() else np.nan)
        self.torque = reduce(evaluation.metrics["torque_rms_nm"], np.mean)

    def _score_scenarios(self):
        """Per (gain set, scenario): the aggregated objective, success rate and CVaR tracking; then each gain
        set's objective over its scenarios (``tuning/risk.py``)."""
        e, o = self.evaluation, self.exp.config.objective
        ids, first = risk.scenario_ids(e.scenario, e.slope_deg)
        self.scenario_of_rollout = ids
        self.scenarios = [ScenarioRef(int(e.scenario[i]), self.exp.config.scenarios[e.scenario[i]].name,
                                      self.exp.config.scenarios[e.scenario[i]].variant, float(e.slope_deg[i]),
                                      float(self.exp.config.scenarios[e.scenario[i]].weight)) for i in first]
        method, alpha = (o.aggregate.method, o.aggregate.alpha) if self.perturbed else ("mean", 1.0)
        shape = (e.gain_set, ids, self.num, len(self.scenarios))
        self.scenario_objective = risk.scenario_objectives(self.terms["total"], *shape, method, alpha)
        self.scenario_success_rate = risk.scenario_success_rates(self.rollout_status, *shape)
        self.worst_scenario_success_rate = np.min(self.scenario_success_rate, axis=1)
        self.scenario_cvar = {k: risk.scenario_cvars(e.metrics[k], *shape, alpha) for k in CVAR_TRACKING}
        self.objective = risk.combine_scenarios(self.scenario_objective, [s.weight for s in self.scenarios],
                                                o.scenario_aggregate)

    def scenario_table(self, g: int) -> list[dict]:
        """Gain set ``g``'s scenarios, in the order of ``scenarios``.

        Args:
          g: the gain set's row.

        Returns:
          One JSON-ready dict per scenario: scenario, variant, slope_deg, weight, success_rate, objective,
          cvar_x_rmse_m [m], cvar_z_rmse_m [m].
        """
        return [{"scenario": s.name, "variant": s.variant, "slope_deg": s.slope_deg, "weight": s.weight,
                 "success_rate": clean(self.scenario_success_rate[g, k]),
                 "objective": clean(self.scenario_objective[g, k]),
                 **{f"cvar_{m}": clean(self.scenario_cvar[m][g, k]) for m in CVAR_TRACKING}}
                for k, s in enumerate(self.scenarios)]

    def order(self, candidates=None) -> np.ndarray:
        """Gain sets best first.

        With perturbations by ``risk.rank_order`` (the sets whose worst scenario meets ``min_success_rate`` first, by
        objective); else by ``objective.rank_order`` (status, then objective); ties by position.

        Args:
          candidates: the gain sets to rank, indices into the rows; None: every row.

        Returns:
          (k,) int indices into the rows, best first.
        """
        candidates = np.arange(self.num) if candidates is None else np.asarray(candidates)
        if self.perturbed:
            return candidates[risk.rank_order(self.objective[candidates],
                                              self.worst_scenario_success_rate[candidates],
                                              self.exp.config.objective.min_success_rate)]
        return candidates[obj.rank_order(self.objective[candidates], self.status[candidates])]

    def meets_success_rate(self, g: int) -> bool:
        """Whether gain set ``g`` reaches the config's min_success_rate on every scenario.

        Args:
          g: the gain set's row.

        Returns:
          True without perturbations; else whether its worst scenario's success rate is >= the minimum (1e-12 of
          tolerance).
        """
        return (not self.perturbed
                or self.worst_scenario_success_rate[g] >= self.exp.config.objective.min_success_rate - 1e-12)

    def rollouts_of(self, g: int) -> list[dict]:
        """Per-rollout metrics of gain set ``g``: one entry per scenario, slope and draw.

        Args:
          g: the gain set's row.

        Returns:
          JSON-ready dicts: scenario, variant, slope_deg, status, objective, draw (with perturbations) and every
          ``METRIC_COLUMNS`` metric (SI units, as the metric names say).
        """
        e = self.evaluation
        out = []
        for i in np.flatnonzero(e.gain_set == g):
            spec = self.exp.config.scenarios[e.scenario[i]]
            entry = {"scenario": spec.name, "variant": spec.variant, "slope_deg": float(e.slope_deg[i]),
                     "status": obj.STATUSES[self.rollout_status[i]], "objective": clean(self.terms["total"][i])}
            if e.draw is not None:
                entry["draw"] = int(e.draw[i])
            entry.update({k: clean(e.metrics[k][i]) for k in METRIC_COLUMNS})
            out.append(entry)
        return out


def stance_margins(exp, flat: np.ndarray) -> dict:
    """Routh margins (``control.stability``) of every gain set's stance gains on the nominal robot's mass.

    Args:
      exp: the experiment (controller, layout and robot).
      flat: (G, n) full flat gains.

    Returns:
      ``MARGIN_COLUMNS`` name -> (G,) float64 margin (dimensionless; stable above 1); NaN for VMC, which has no
      TeCVP stance loop.
    """
    cfg = exp.config
    n = len(flat)
    if cfg.controller != "tecvp":
        return {k: np.full(n, np.nan) for k in MARGIN_COLUMNS}
    gains = exp.space.layout.unflatten(np.asarray(flat, np.float64))
    return stability.routh_margins(gains.stance, float(np.sum(ev.mj_model(None, exp.robot_value).body_mass)))


def perturbation_summary(spec) -> dict | None:
    """The perturbation spec as JSON: samples, seed and each key's [low, high].

    Args:
      spec: a ``PerturbationSpec``, or None.

    Returns:
      The dict, or None for None.
    """
    if spec is None:
        return None
    return {"samples": spec.samples, "seed": spec.seed, "ranges": {k: [r.low, r.high] for k, r in spec.ranges}}


def gains_document(exp: Experiment, flat: np.ndarray, scored: Scored, g: int, sha: str, seed, source: dict,
                   argv=None) -> dict:
    """The best_gains.json document (schema tecvp-gains/1) of gain set ``g``.

    Args:
      exp: the experiment the gain set was scored under.
      flat: (n,) its full flat gains.
      scored: the ``Scored`` holding it.
      g: its row in ``scored``.
      sha: the config's sha256.
      seed: the seed recorded (the sampler's or the tune's).
      source: the ``source`` block: which command and which choice made it.
      argv: the command line, for the provenance.

    Returns:
      The JSON-ready document: the gains, objective (with terms and per-scenario table), stability margins,
      perturbations, per-rollout metrics, scenarios, slopes [deg] and provenance fields.
    """
    cfg = exp.config
    gains = exp.space.layout.unflatten(np.asarray(flat, np.float64))
    prov = provenance.record(sha, seed, backend=cfg.backend, argv=argv, robot=exp.robot_value)
    return {
        "schema": SCHEMA,
        **gains_to_dict(gains),
        "objective": {"value": clean(scored.objective[g]), "status": obj.STATUSES[scored.status[g]],
                      **(success_fields(scored, g) if scored.perturbed else {}),
                      "terms": {k: clean(v[g]) for k, v in scored.mean_terms.items() if k != "total"},
                      "spec": cfg.objective.as_spec(), "scenarios": scored.scenario_table(g)},
        "stability": {k: clean(v[g]) for k, v in scored.margins.items()},
        **({"perturbations": perturbation_summary(exp.perturbation_spec)} if scored.perturbed else {}),
        "metrics": scored.rollouts_of(g),
        "scenarios": [s.model_dump() for s in cfg.scenarios],
        "slopes_deg": cfg.slopes_deg,
        "held_out_slopes_deg": cfg.held_out_slopes_deg,
        "source": source,
        "batch_size": cfg.batch_size,
        "config_sha256": sha,
        "seed": seed,
        "backend": prov["backend"],
        "robot": prov["robot"],
        "versions": prov["versions"],
        "source_sha256": prov["source_sha256"],
        "command": prov["command"],
        "created": prov["created"],
    }


def fmt(value, digits=4):
    """A number as the reports show it: ``digits`` significant digits, "-" for none or a non-finite value, yes/no.

    Args:
      value: a number, bool or None.
      digits: significant digits of a float.

    Returns:
      The text; an integer is shown whole.
    """
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(value)
    return f"{value:.{digits}g}"


def success_fields(scored: Scored, g: int) -> dict:
    """A perturbed gain set's success rate over all its rollouts and on its worst scenario.

    Args:
      scored: a perturbed ``Scored``.
      g: the gain set's row.

    Returns:
      {success_rate, worst_scenario_success_rate}, shares in [0, 1].
    """
    return {"success_rate": clean(scored.success_rate[g]),
            "worst_scenario_success_rate": clean(scored.worst_scenario_success_rate[g])}


def objective_terms_table(spec: dict, scored: Scored, best: int, ref: int) -> list[str]:
    """Markdown lines: per term, the quantity its weight multiplies, the weight and the weighted term.

    The quantity is shown with its unit; the numbers are the best gain set's and the reference's means over
    rollouts.

    Args:
      spec: the objective spec (``Objective.as_spec()``).
      scored: the ``Scored`` holding both gain sets.
      best: the best gain set's row.
      ref: the reference's row.

    Returns:
      The Markdown lines, the total last.
    """
    weights = obj.term_weights(spec)
    lines = ["Objective terms of the best gain set and of the reference (means over rollouts). Term = weight x "
             "quantity, the quantity in SI units (m, rad, N m); the quantity columns show it in the unit named:", "",
             "| term | quantity [unit] | weight | best: quantity | best: term | reference: quantity | "
             "reference: term |", "|---|---|---|---|---|---|---|"]
    for t in (*obj.WEIGHT_TERMS, "fall"):
        description, unit, factor = obj.TERM_QUANTITIES[t]
        cells = [t, f"{description} [{unit}]", fmt(weights[t])]
        for g in (best, ref):
            cells += [fmt(scored.mean_quantities[t][g] * factor), fmt(scored.mean_terms[t][g])]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append(f"| total | | | | {fmt(scored.mean_terms['total'][best])} | | "
                 f"{fmt(scored.mean_terms['total'][ref])} |")
    return lines


def scenario_aggregate_text(exp) -> str:
    """How the report names ``objective.scenario_aggregate``.

    Args:
      exp: the experiment.

    Returns:
      "the worst scenario's", "the mean over scenarios" or, with weights other than 1, its weighted mean.
    """
    cfg = exp.config
    if cfg.objective.scenario_aggregate == "worst":
        return "the worst scenario's"
    weights = {s.weight for s in cfg.scenarios}
    return "the mean over scenarios" if weights == {1.0} else "the mean over scenarios weighted by each entry's weight"


def scenario_table_lines(exp, scored: Scored, rows: list[tuple[str, int]]) -> list[str]:
    """Markdown lines: per scenario (entry and slope) of each (label, gain set) in ``rows``.

    Each row shows the scenario's weight, success rate, aggregated objective and tracking (CVaR of x and z RMS over
    its draws, in mm).

    Args:
      exp: the experiment.
      scored: the ``Scored`` holding the gain sets.
      rows: (label, gain set row) pairs, in the order shown.

    Returns:
      The Markdown lines.
    """
    cfg = exp.config
    perturbed = scored.perturbed
    alpha = cfg.objective.aggregate.alpha if perturbed else None
    how = (f"{cfg.objective.aggregate.method} over its draws" if perturbed else "its rollout's")
    lines = [f"Per scenario (entry and slope): objective = {how}; the gain set's objective is "
             f"{scenario_aggregate_text(exp)}"
             + (f"; success rate = share of its draws that end ok; x and z RMS: CVaR (alpha {alpha:g}) over its "
                "draws" if perturbed else "") + ":", "",
             "| gain set | scenario | slope [deg] | weight | success rate | objective | x RMS [mm] | z RMS [mm] |",
             "|---|---|---|---|---|---|---|---|"]
    for label, g in rows:
        for k, s in enumerate(scored.scenarios):
            name = s.name + (f" ({s.variant})" if s.variant else "")
            cells = [label, name, fmt(s.slope_deg), fmt(s.weight), fmt(scored.scenario_success_rate[g, k], 3),
                     fmt(scored.scenario_objective[g, k]),
                     *(fmt(scored.scenario_cvar[m][g, k] * 1e3) for m in CVAR_TRACKING)]
            lines.append("| " + " | ".join(cells) + " |")
    return lines
