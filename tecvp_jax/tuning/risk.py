"""Risk-aware scores of gain sets evaluated on perturbation draws (``objective.aggregate`` of a config).

Each (gain set, scenario, slope) is run on the same ``samples`` draws (common random numbers). Its draws'
objectives are reduced to one number by the config's ``aggregate``:

    mean    the average over the draws
    worst   the largest (worst) objective of any draw
    cvar    the conditional value at risk at ``alpha``: the mean of the worst ceil(alpha * samples) draws
            (alpha = 1 is the mean, alpha -> 0 the worst)

and a gain set's objective is the mean of these over its scenarios and slopes. Its ``success_rate`` is the
fraction of all its rollouts (draws included) whose status is ``ok``. Ranking: the sets whose success rate
reaches ``objective.min_success_rate`` come first, by objective; then the others, by success rate (higher
first), then objective. Lower objective is better throughout.
"""

from __future__ import annotations

import math

import numpy as np

METHODS = ("mean", "worst", "cvar")
DEFAULT_AGGREGATE = {"method": "mean", "alpha": 0.2}


def cvar(values, alpha: float) -> float:
    """Mean of the worst (largest) ceil(alpha * n) of ``values`` (non-finite values count as infinitely bad)."""
    values = np.sort(np.where(np.isfinite(values), values, np.inf))[::-1]
    count = max(1, int(math.ceil(alpha * len(values) - 1e-9)))
    return float(np.mean(values[:count]))


def aggregate(values, method: str, alpha: float = 0.2) -> float:
    """One number from the objectives of one (gain set, scenario, slope)'s draws."""
    values = np.asarray(values, np.float64)
    if method == "mean":
        return float(np.mean(values))
    if method == "worst":
        return float(np.max(np.where(np.isfinite(values), values, np.inf)))
    if method == "cvar":
        return cvar(values, alpha)
    raise ValueError(f"aggregate.method: {method!r}; allowed: {', '.join(METHODS)}")


def group_ids(gain_set, scenario, slope_deg) -> np.ndarray:
    """An integer per rollout naming its (gain set, scenario, slope) group."""
    keys = np.stack([np.asarray(gain_set, np.float64), np.asarray(scenario, np.float64),
                     np.asarray(slope_deg, np.float64)], axis=1)
    _, ids = np.unique(keys, axis=0, return_inverse=True)
    return ids.reshape(-1)


def gain_set_objectives(objective, gain_set, scenario, slope_deg, num_gain_sets: int, method: str,
                        alpha: float) -> np.ndarray:
    """(G,) the mean over each gain set's (scenario, slope) groups of the group's aggregated objective."""
    ids = group_ids(gain_set, scenario, slope_deg)
    out = np.empty(num_gain_sets)
    for g in range(num_gain_sets):
        mine = np.asarray(gain_set) == g
        groups = np.unique(ids[mine])
        out[g] = np.mean([aggregate(objective[mine & (ids == k)], method, alpha) for k in groups])
    return out


def success_rates(status, gain_set, num_gain_sets: int) -> np.ndarray:
    """(G,) the fraction of each gain set's rollouts whose status code is 0 (``ok``)."""
    status, gain_set = np.asarray(status), np.asarray(gain_set)
    return np.array([np.mean(status[gain_set == g] == 0) for g in range(num_gain_sets)])


def rank_order(objective, success_rate, min_success_rate: float) -> np.ndarray:
    """Indices best first: every set with success rate >= ``min_success_rate`` by objective, then the rest by
    success rate (higher first) and objective; ties by index."""
    objective = np.where(np.isfinite(objective), objective, np.inf)
    short = np.asarray(success_rate) < min_success_rate - 1e-12
    return np.lexsort((np.arange(len(objective)), objective, np.where(short, -np.asarray(success_rate), 0.0),
                       short))
