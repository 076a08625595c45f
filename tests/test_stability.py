"""The Routh margin of the stance height loop (``control/stability.py``) against simulated falls."""

from __future__ import annotations

import itertools

import numpy as np

from tecvp_jax.control import gains, stability
from tecvp_jax.tuning import config, evaluate

MASS_KG = 57.8


def test_routh_margin_is_the_routh_hurwitz_boundary():
    """Margin 1 exactly where the cubic's roots cross the imaginary axis; the tuned set and Table 3."""
    K, Kk = 25.0, 20000.0
    # solve n Kd (Kd K + Kk) = m Kk K for Kd: the boundary
    kd = (-3 * Kk + np.sqrt((3 * Kk) ** 2 + 4 * 3 * K * MASS_KG * Kk * K)) / (2 * 3 * K)
    assert np.isclose(stability.routh_margin(K, kd, Kk, MASS_KG, 3), 1.0)
    assert abs(stability.growth_rate_1_s(K, kd, Kk, MASS_KG, 3)) < 1e-6 * np.sqrt(3 * Kk / MASS_KG)
    assert stability.growth_rate_1_s(K, 1.1 * kd, Kk, MASS_KG, 3) < 0 < stability.growth_rate_1_s(K, 0.9 * kd, Kk,
                                                                                                   MASS_KG, 3)
    tuned, table3 = gains.tuned_gains().stance, gains.table3_gains().stance
    assert stability.routh_margins(tuned, MASS_KG)["routh_margin_tripod"] > 10
    assert stability.routh_margins(table3, MASS_KG)["routh_margin_tripod"] < 0.03  # NOTES: needs m < 1.5 kg
    assert np.isclose(stability.routh_margins(table3, MASS_KG)["routh_margin_standing"],
                      2 * stability.routh_margins(table3, MASS_KG)["routh_margin_tripod"])


def test_delay_margin_shrinks_with_the_stance_gain():
    """The high-K optimum of the nominal sweeps (K = 5000) tolerates well under one 1 ms step of delay;
    the tuned K = 25 about 12 ms (the issue's measurement: it stands at 1, 2 and 4 steps)."""
    assert stability.delay_margin_s(5000.0, 2000.0, 52819.0, MASS_KG, 3) < 0.0005
    assert 0.008 < stability.delay_margin_s(25.0, 2000.0, 20000.0, MASS_KG, 3) < 0.02
    assert stability.delay_margin_s(1000.0, 10.0, 200.0, MASS_KG, 3) == 0.0  # unstable without delay


def test_routh_prediction_matches_simulated_falls_on_a_grid_of_gains():
    """60 stance gain sets (K, Kd, Kk over two decades each), 1.5 s of tripod (1 s of it on three legs) on
    the mujoco backend. Every set the margin calls stable (> 1) stands; every set it calls unstable whose
    deviations grow faster than 5 /s (e-fold in 0.2 s) falls; the slower unstable ones may outlast the run."""
    layout = evaluate.program(evaluate.ScenarioKey("tecvp", "tripod", None, 1, 1.5), "mujoco").layout
    grid = list(itertools.product([5.0, 25.0, 100.0, 400.0], [5.0, 20.0, 100.0, 500.0, 2000.0],
                                  [200.0, 2000.0, 20000.0]))
    flats = []
    for K, Kd, Kk in grid:
        g = gains.tuned_gains()
        flats.append(layout.flatten(g._replace(stance=g.stance._replace(
            K=np.full(4, K, np.float32), Kd=np.full(2, Kd, np.float32), Kk=np.full(2, Kk, np.float32)))))
    e = evaluate.evaluate("tecvp", [config.Scenario(name="tripod", periods=1, duration_s=1.5)], [0.0], np.stack(flats),
                          len(grid), backend="mujoco")
    mass = float(np.sum(evaluate.mj_model().body_mass))
    stable = unstable_fast = 0
    for (K, Kd, Kk), fell in zip(grid, e.metrics["fell"]):
        margin = stability.routh_margin(K, Kd, Kk, mass, 3)
        if margin > 1.0:
            assert not fell, (K, Kd, Kk, margin)
            stable += 1
        elif stability.growth_rate_1_s(K, Kd, Kk, mass, 3) > 5.0:
            assert fell, (K, Kd, Kk, margin)
            unstable_fast += 1
    assert stable >= 25 and unstable_fast >= 15  # both sides of the boundary are well represented
