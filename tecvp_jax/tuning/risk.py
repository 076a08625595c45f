"""Risk-aware scores of gain sets evaluated on perturbation draws (``objective.aggregate`` of a config), and
the combination of a gain set's scenarios (``objective.scenario_aggregate``, each entry's ``weight``).

A **scenario** is one (scenario entry, slope) of a config: a ``wheeled_slope`` entry with slopes
[0, 4, 8, 12] is four scenarios, a flat entry one (slope 0). Each (gain set, scenario) is run on the same
``samples`` draws (common random numbers). Its draws' objectives are reduced to one number by the config's
``aggregate``:

    mean    the average over the draws
    worst   the largest (worst) objective of any draw
    cvar    the conditional value at risk at ``alpha``: the mean of the worst ceil(alpha * samples) draws
            (alpha = 1 is the mean, alpha -> 0 the worst)

and a gain set's objective combines its scenarios' aggregated objectives J_s by ``scenario_aggregate``:

    mean    the weighted mean sum_s w_s J_s / sum_s w_s, where w_s is the weight of the scenario's entry
            (each slope of an entry carries the entry's full weight: an entry on four slopes counts four
            times; with every weight 1 this is the plain mean over scenarios)
    worst   max_s J_s (the weights do not enter)

Without perturbations each scenario has one rollout, whose objective is J_s. Per scenario, a gain set's
``success rate`` is the share of its draws whose status is ``ok``. Ranking: the sets whose success rate
reaches ``objective.min_success_rate`` on every scenario (their worst scenario's rate) come first, by
objective; then the others, by that worst rate (higher first), then objective. Lower objective is better
throughout. ``wilson_interval`` is a success rate's 95 % interval (robustness, the tune's test, report.html).
"""

from __future__ import annotations

import math

import numpy as np

METHODS = ("mean", "worst", "cvar")


def cvar(values, alpha: float) -> float:
    """Mean of the worst (largest) ceil(alpha * n) of ``values`` (non-finite values count as infinitely bad).

    Args:
      values: (n,) objectives (n >= 1; lower is better).
      alpha: the share of worst values averaged, 0 < alpha <= 1 (at least one value is averaged).

    Returns:
      The conditional value at risk (+inf if any value is not finite: those are the worst).
    """
    values = np.sort(np.where(np.isfinite(values), values, np.inf))[::-1]
    count = max(1, int(math.ceil(alpha * len(values) - 1e-9)))
    return float(np.mean(values[:count]))


def aggregate(values, method: str, alpha: float = 0.2) -> float:
    """One number from the objectives of one (gain set, scenario, slope)'s draws.

    Args:
      values: (n,) objectives of the draws.
      method: one of ``METHODS``: ``mean``, ``worst`` (the largest; non-finite as +inf) or ``cvar``.
      alpha: the CVaR share (``cvar`` only), 0 < alpha <= 1.

    Returns:
      The aggregated objective.

    Raises:
      ValueError: ``method`` is not one of ``METHODS`` (a plain ``ValueError``, not a ``TecvpError``).
    """
    values = np.asarray(values, np.float64)
    if method == "mean":
        return float(np.mean(values))
    if method == "worst":
        return float(np.max(np.where(np.isfinite(values), values, np.inf)))
    if method == "cvar":
        return cvar(values, alpha)
    raise ValueError(f"aggregate.method: {method!r}; allowed: {', '.join(METHODS)}")


def scenario_ids(scenario, slope_deg) -> tuple[np.ndarray, np.ndarray]:
    """Number the scenarios (entry, slope) of a batch of rollouts.

    Args:
      scenario: (R,) scenario entry index of each rollout.
      slope_deg: (R,) slope of each rollout [deg].

    Returns:
      ``(ids, first)``: ids (R,) int, the scenario index of every rollout, the S scenarios ordered by (entry
      index, slope); first (S,) int, the first rollout of each scenario (which names its entry and slope).
    """
    keys = np.stack([np.asarray(scenario, np.float64), np.asarray(slope_deg, np.float64)], axis=1)
    _, first, ids = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return ids.reshape(-1), first


def per_scenario(values, gain_set, ids, num_gain_sets: int, num_scenarios: int, reduce) -> np.ndarray:
    """Reduce per-rollout values to one per (gain set, scenario).

    Args:
      values: (R,) per-rollout values.
      gain_set: (R,) int gain-set index of each rollout, in [0, num_gain_sets).
      ids: (R,) int scenario index of each rollout (``scenario_ids``), in [0, num_scenarios).
      num_gain_sets: G.
      num_scenarios: S.
      reduce: function of a 1-D array (a group's values, in their row order) -> float.

    Returns:
      (G, S) float: ``reduce`` of each (gain set, scenario)'s values; NaN where it has no rollout.
    """
    values, gain_set, ids = np.asarray(values), np.asarray(gain_set), np.asarray(ids)
    out = np.full((num_gain_sets, num_scenarios), np.nan)
    if not len(values):
        return out
    group = gain_set * num_scenarios + ids
    order = np.argsort(group, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(group[order]) != 0])
    for rows in np.split(order, starts[1:]):
        g, s = divmod(int(group[rows[0]]), num_scenarios)
        out[g, s] = reduce(values[rows])
    return out


def scenario_objectives(objective, gain_set, ids, num_gain_sets: int, num_scenarios: int, method: str,
                        alpha: float) -> np.ndarray:
    """(G, S) J_s: each (gain set, scenario)'s draws reduced by ``aggregate``.

    Args:
      objective: (R,) per-rollout objectives.
      gain_set: (R,) int gain-set index of each rollout.
      ids: (R,) int scenario index of each rollout (``scenario_ids``).
      num_gain_sets: G.
      num_scenarios: S.
      method: ``aggregate``'s method (one of ``METHODS``).
      alpha: the CVaR share (``cvar`` only).

    Returns:
      (G, S) float64 aggregated objectives (NaN where a pair has no rollout).

    Raises:
      ValueError: ``method`` is not one of ``METHODS`` (from ``aggregate``).
    """
    return per_scenario(np.asarray(objective, np.float64), gain_set, ids, num_gain_sets, num_scenarios,
                        lambda v: aggregate(v, method, alpha))


def scenario_success_rates(status, gain_set, ids, num_gain_sets: int, num_scenarios: int) -> np.ndarray:
    """(G, S) the share of each (gain set, scenario)'s draws whose status code is 0 (``ok``).

    Args:
      status: (R,) int per-rollout status codes (``objective.STATUSES``).
      gain_set: (R,) int gain-set index of each rollout.
      ids: (R,) int scenario index of each rollout (``scenario_ids``).
      num_gain_sets: G.
      num_scenarios: S.

    Returns:
      (G, S) float success rates in [0, 1] (NaN where a pair has no rollout).
    """
    return per_scenario(np.asarray(status) == 0, gain_set, ids, num_gain_sets, num_scenarios, np.mean)


def scenario_cvars(values, gain_set, ids, num_gain_sets: int, num_scenarios: int, alpha: float) -> np.ndarray:
    """(G, S) the CVaR at ``alpha`` of a per-rollout quantity (``x_rmse_m``, say) over each scenario's draws.

    Args:
      values: (R,) per-rollout values, in the quantity's own unit.
      gain_set: (R,) int gain-set index of each rollout.
      ids: (R,) int scenario index of each rollout (``scenario_ids``).
      num_gain_sets: G.
      num_scenarios: S.
      alpha: the share of worst draws averaged, 0 < alpha <= 1.

    Returns:
      (G, S) float64, in the quantity's unit (NaN where a pair has no rollout).
    """
    return per_scenario(np.asarray(values, np.float64), gain_set, ids, num_gain_sets, num_scenarios,
                        lambda v: cvar(v, alpha))


SCENARIO_METHODS = ("mean", "worst")


def combine_scenarios(per_scenario_objective, weights, method: str) -> np.ndarray:
    """Each gain set's objective from its scenarios' aggregated objectives J_s.

    Args:
      per_scenario_objective: (G, S) aggregated objectives J_s (``scenario_objectives``).
      weights: (S,) scenario weights w_s > 0 (``mean`` only).
      method: one of ``SCENARIO_METHODS``: ``mean``, the weighted mean sum_s w_s J_s / sum_s w_s, or
        ``worst``, max_s J_s (non-finite counts as infinitely bad; the weights do not enter).

    Returns:
      (G,) float64 objectives.

    Raises:
      ValueError: ``method`` is not one of ``SCENARIO_METHODS`` (a plain ``ValueError``).
    """
    values = np.asarray(per_scenario_objective, np.float64)
    weights = np.asarray(weights, np.float64)
    if method == "mean":  # row by row, in scenario order: with unit weights the bits of np.mean
        return np.array([np.sum(weights * row) / np.sum(weights) for row in values])
    if method == "worst":
        return np.max(np.where(np.isfinite(values), values, np.inf), axis=1)
    raise ValueError(f"scenario_aggregate: {method!r}; allowed: {', '.join(SCENARIO_METHODS)}")


def success_rates(status, gain_set, num_gain_sets: int) -> np.ndarray:
    """(G,) the fraction of each gain set's rollouts whose status code is 0 (``ok``).

    Args:
      status: (R,) int per-rollout status codes.
      gain_set: (R,) int gain-set index of each rollout.
      num_gain_sets: G.

    Returns:
      (G,) float success rates in [0, 1] (NaN for a gain set without rollouts).
    """
    status, gain_set = np.asarray(status), np.asarray(gain_set)
    return np.array([np.mean(status[gain_set == g] == 0) for g in range(num_gain_sets)])


def rank_order(objective, success_rate, min_success_rate: float) -> np.ndarray:
    """Indices best first: every set with success rate >= ``min_success_rate`` by objective, then the rest by
    success rate (higher first) and objective; ties by index.

    A sweep passes each set's worst scenario's rate (``Scored.worst_scenario_success_rate``), so a set below
    the minimum on any scenario ranks after every set that meets it.

    Args:
      objective: (G,) objectives (lower is better; non-finite ranks as +inf).
      success_rate: (G,) success rates in [0, 1].
      min_success_rate: the rate a set must reach, in [0, 1] (1e-12 of tolerance).

    Returns:
      (G,) int indices into the gain sets, best first.
    """
    objective = np.where(np.isfinite(objective), objective, np.inf)
    short = np.asarray(success_rate) < min_success_rate - 1e-12
    return np.lexsort((np.arange(len(objective)), objective, np.where(short, -np.asarray(success_rate), 0.0),
                       short))


WILSON_Z = 1.959964  # the standard normal's 97.5 % quantile: a 95 % interval


def wilson_interval(successes: int, trials: int, z: float = WILSON_Z) -> tuple[float, float]:
    """The Wilson score interval of a success rate (95 % by default).

    Centre (p + z^2 / 2n) / (1 + z^2 / n), half-width z sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n),
    with p = successes / n. Unlike p +- z sqrt(p (1 - p) / n) it stays inside [0, 1] and is not empty at 0 or
    n successes (64 of 64 ok: 0.944-1).

    Args:
      successes: ok draws (0 .. trials).
      trials: draws n.
      z: the standard normal quantile of the interval (default ``WILSON_Z``: 95 %).

    Returns:
      ``(low, high)`` within [0, 1]; ``(0.0, 1.0)`` when ``trials <= 0``.
    """
    if trials <= 0:
        return (0.0, 1.0)
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return (max(0.0, centre - half), min(1.0, centre + half))
