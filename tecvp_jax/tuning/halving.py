"""Successive halving over perturbation draws: many gain sets on a few draws, the better half on more.

The inner loop of Hyperband (Li et al., JMLR 18, 2018; successive halving: Jamieson and Talwalkar, AISTATS
2016), as ASHA runs it in Ray Tune and Optuna's ``SuccessiveHalvingPruner``, with draws as the resource: at
rung r the survivors are evaluated on draws [n_{r-1}, n_r) (n_r = ``first`` x 2^r, the last rung every draw),
ranked on every draw they have seen, and the better ``keep`` share goes on. A set eliminated at rung r ranks
after every set that went further (its estimate rests on fewer draws), then by its own key.

Everything here is a pure function of arrays; the draws each rung evaluates are fixed by the rung, so a race
is deterministic and a resumed tune repeats it exactly.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import numpy as np

from tecvp_jax.tuning import evaluate as ev

FEASIBILITY_PENALTY = 1e9  # what one unit of success-rate shortfall weighs against the objective
OBJECTIVE_CLIP = 1e6  # objectives are clipped to this (non-finite ones set to it) inside a rank value


class Rung(NamedTuple):
    """One rung of a race: the cumulative draws its gain sets have seen after it, and how many it evaluates."""

    draws: int  # draws every survivor of this rung has seen (cumulative)
    points: int  # gain sets evaluated at this rung


def plan(points: int, first: int, total: int, keep: float = 0.5) -> list[Rung]:
    """The rungs of a race of ``points`` gain sets over ``total`` draws.

    Args:
      points: gain sets entering the race (>= 1).
      first: draws of the first rung (1 .. total); each later rung doubles them, the last has ``total``.
      total: every draw a finalist sees.
      keep: the share of a rung that goes on (0 < keep < 1), at least one set.

    Returns:
      The rungs in order; ``[Rung(total, points)]`` when ``first >= total`` (no halving).
    """
    out, draws, alive = [], min(first, total), points
    while True:
        out.append(Rung(draws, alive))
        if draws >= total:
            return out
        draws, alive = min(2 * draws, total), max(1, math.ceil(alive * keep))


def rank_values(objective, shortfall, status) -> np.ndarray:
    """One number per gain set whose order is the lexicographic (success-rate shortfall, status, objective):
    feasibility first, so a search climbs out of failure before it polishes the objective.

    Args:
      objective: (P,) objectives (non-finite ones rank as ``OBJECTIVE_CLIP``).
      shortfall: (P,) how far each set's worst scenario's success rate is below the minimum (0: meets it).
      status: (P,) rank status (0 ok).

    Returns:
      (P,) float64 values, smaller better.
    """
    objective = np.asarray(objective, np.float64)
    clipped = np.minimum(np.where(np.isfinite(objective), objective, OBJECTIVE_CLIP), OBJECTIVE_CLIP)
    return (FEASIBILITY_PENALTY * np.round(np.asarray(shortfall, np.float64), 9)
            + 10 * OBJECTIVE_CLIP * np.asarray(status, np.float64) + clipped)


def shortfall(scored, min_success_rate: float) -> np.ndarray:
    """(G,) how far each gain set's worst scenario's success rate is below ``min_success_rate``.

    Args:
      scored: a ``scoring.Scored`` of G gain sets (its ``worst_scenario_success_rate``, (G,) in [0, 1]).
      min_success_rate: the share of ok draws every scenario must reach, in [0, 1].

    Returns:
      (G,) float64 shortfalls >= 0 (0: the set meets the minimum).
    """
    return np.maximum(0.0, min_success_rate - np.asarray(scored.worst_scenario_success_rate, np.float64))


class Raced(NamedTuple):
    """The outcome of a race, per gain set (all (P,)) and in all."""

    objective: np.ndarray  # on every draw the set has seen
    status: np.ndarray  # rank status there (0: meets the minimum success rate)
    shortfall: np.ndarray  # the worst scenario's success rate below the minimum (0: meets it)
    draws: np.ndarray  # int: draws seen
    order: np.ndarray  # int: indices best first (finalists first, each rung by its rank values)
    full: np.ndarray  # bool: the set saw every draw
    rollouts: int  # rollouts run
    final: object  # scoring.Scored of the finalists (rows: np.flatnonzero(full) in order)


def merge(parts: list[ev.Evaluation], index_maps: list[np.ndarray]) -> ev.Evaluation:
    """One evaluation of several over disjoint draws: part k's gain set j becomes ``index_maps[k][j]``.

    Args:
      parts: evaluations of some gain sets on some draws each.
      index_maps: per part, (G_k,) int: the merged gain-set index of each of its gain sets.

    Returns:
      The rows of every part, concatenated, gain sets renumbered; counts summed.
    """
    gain = np.concatenate([np.asarray(m)[p.gain_set] for p, m in zip(parts, index_maps)])
    keys = parts[0].metrics.keys()
    draws = None if parts[0].draw is None else np.concatenate([p.draw for p in parts])
    return ev.Evaluation(gain, np.concatenate([p.scenario for p in parts]), np.concatenate([p.slope_deg for p in parts]),
                         {k: np.concatenate([np.asarray(p.metrics[k]) for p in parts]) for k in keys},
                         sum(p.env_steps for p in parts), sum(p.chunks for p in parts),
                         sum(p.computed_rollouts for p in parts), sum(p.computed_env_steps for p in parts),
                         sum(p.resumed_chunks for p in parts), draws)


def race(flat: np.ndarray, rungs: list[Rung], evaluate: Callable, score: Callable, min_success_rate: float) -> Raced:
    """Successive halving of gain sets ``flat`` over the draws of ``rungs``.

    Args:
      flat: (P, n) full flat gain rows.
      rungs: ``plan(P, ...)``.
      evaluate: ``evaluate(rows, first_draw, count) -> Evaluation`` of flat rows on draws
        [first_draw, first_draw + count) of the race's draws.
      score: ``score(rows, evaluation) -> scoring.Scored`` of those rows on that evaluation.
      min_success_rate: the share of ok draws every scenario must reach (the shortfall is below it).

    Returns:
      ``Raced`` of the P gain sets: ``order`` puts the finalists first, then the sets eliminated at each
      rung (the latest rung first), each group by its rank values at that rung (``rank_values``), ties by
      index.
    """
    num = len(flat)
    objective, status = np.full(num, np.inf), np.zeros(num, np.int64)
    short, seen = np.ones(num), np.zeros(num, np.int64)
    alive = np.arange(num)
    parts, maps, eliminated, rollouts, scored = [], [], [], 0, None
    done = 0
    for r, rung in enumerate(rungs):
        part = evaluate(flat[alive], done, rung.draws - done)
        rollouts += len(part.gain_set)
        parts.append(part)
        maps.append(alive)
        merged = merge(parts, maps)
        keep = np.isin(merged.gain_set, alive)
        local = np.searchsorted(alive, merged.gain_set[keep])
        subset = merged._replace(gain_set=local, scenario=merged.scenario[keep], slope_deg=merged.slope_deg[keep],
                                 metrics={k: v[keep] for k, v in merged.metrics.items()},
                                 draw=None if merged.draw is None else merged.draw[keep])
        scored = score(flat[alive], subset)
        objective[alive] = scored.objective
        status[alive] = scored.rank_status
        short[alive] = shortfall(scored, min_success_rate)
        seen[alive] = rung.draws
        done = rung.draws
        values = rank_values(objective[alive], short[alive], status[alive])
        ranked = alive[np.lexsort((alive, values))]
        if r + 1 < len(rungs):
            survivors = np.sort(ranked[:rungs[r + 1].points])
            eliminated.append(ranked[rungs[r + 1].points:])
            alive = survivors
            continue
        eliminated.append(ranked)
    order = np.concatenate(eliminated[::-1])
    full = seen == rungs[-1].draws
    return Raced(objective, status, short, seen, order, full, rollouts, scored)
