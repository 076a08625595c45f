"""Shared fixtures. Compiling an MJX rollout costs 15-25 s here, so each closed loop is compiled once per
session and batched (vmap) over the gain sets or terrains that the tests need."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tecvp_jax  # noqa: F401  (sets XLA flags before jax initialises)
from tecvp_jax import gains, robot, rollout, scenarios, terrain


@pytest.fixture(scope="session")
def mj_model():
    return robot.load_mj_model()


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def _run_batch(mj_model, scenario, gain_sets, terrains, record_every=10):
    run = rollout.make_rollout(mj_model, scenario.setup, scenario.duration_s, record_every=record_every)
    batched = jax.jit(jax.vmap(run.run))
    metrics, traj = batched(_stack(gain_sets), _stack(terrains))
    metrics = {k: np.asarray(v) for k, v in metrics.items()}
    traj = rollout.StepRecord(*[np.asarray(x) for x in traj])
    return metrics, traj


@pytest.fixture(scope="session")
def tripod_tecvp(mj_model):
    """Tripod, 2 periods, flat: batch [tuned, table3] in one compiled program."""
    sc = scenarios.make_scenario("tripod", "tecvp", periods=2, mj_model=mj_model)
    return _run_batch(mj_model, sc, [gains.tuned_gains(), gains.table3_gains()], [sc.terrain, sc.terrain])


@pytest.fixture(scope="session")
def tripod_vmc(mj_model):
    sc = scenarios.make_scenario("tripod", "vmc", periods=2, mj_model=mj_model)
    return _run_batch(mj_model, sc, [gains.table4_gains()], [sc.terrain])


@pytest.fixture(scope="session")
def switching_both(mj_model):
    out = {}
    for controller, g in (("tecvp", gains.tuned_gains()), ("vmc", gains.table4_gains())):
        sc = scenarios.make_scenario("switching", controller, mj_model=mj_model)
        out[controller] = _run_batch(mj_model, sc, [g], [sc.terrain])
    return out


WHEELED_CASES = [("all", 10.0), ("one_side", 10.0), ("one_side_active", 10.0), ("all", 5.0)]


@pytest.fixture(scope="session")
def wheeled_batch(mj_model):
    """wheeled_slope: variants and slopes as one batch of terrains (one compilation)."""
    sc = scenarios.make_scenario("wheeled_slope", "tecvp", mj_model=mj_model)
    start = scenarios.ramp_start_for_wheeled()
    terrains = [terrain.make_terrain(v, s, start) for v, s in WHEELED_CASES]
    return _run_batch(mj_model, sc, [gains.tuned_gains()] * len(terrains), terrains)
