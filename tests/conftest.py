"""Shared fixtures. Compiling an MJX rollout costs 15-25 s here, so each closed loop is compiled once per
session and batched (vmap) over the gain sets or terrains that the tests need."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import settings

import tecvp_jax
from tecvp_jax import cli
from tecvp_jax.control import gains
from tecvp_jax.model import robot, terrain
from tecvp_jax.sim import rollout, scenarios

tecvp_jax.configure()  # before any JAX computation: XLA flags, compilation cache, quiet imports
# no per-example deadline (hypothesis's default is 200 ms): on a busy machine an example is slower, not wrong
settings.register_profile("tecvp", deadline=None)
settings.load_profile("tecvp")

DATA = os.path.join(os.path.dirname(__file__), "data")
TINY_SWEEP = os.path.join(DATA, "tiny_sweep.yaml")


@pytest.fixture(scope="session")
def tiny_sweep(tmp_path_factory):
    """``tecvp sweep tests/data/tiny_sweep.yaml`` (MJX): 3 chunks of 0.3 s tripod rollouts, divergent corners."""
    out = str(tmp_path_factory.mktemp("sweep") / "run")
    assert cli.main(["sweep", TINY_SWEEP, "--out", out, "--quiet"]) == 0
    return out


@pytest.fixture(scope="session")
def tiny_sweep_mujoco(tmp_path_factory):
    """The same sweep on the ``mujoco`` backend."""
    out = str(tmp_path_factory.mktemp("sweep_mujoco") / "run")
    assert cli.main(["sweep", TINY_SWEEP, "--backend", "mujoco", "--out", out, "--quiet"]) == 0
    return out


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


PROVENANCE_KEYS = ("config_sha256", "seed", "backend", "versions", "source_sha256", "command")


def assert_provenance(block, config_sha256=None, backend=None, command_start="tecvp "):
    """``block`` records what made an output: the config digest, the seed, the backend, the package
    versions and the command line."""
    for key in PROVENANCE_KEYS:
        assert key in block, key
    assert isinstance(block["config_sha256"], str) and len(block["config_sha256"]) == 64
    if config_sha256 is not None:
        assert block["config_sha256"] == config_sha256
    from tecvp_jax.store import fingerprint

    assert block["source_sha256"] == fingerprint.source_digest()
    if backend is not None:
        assert block["backend"] == backend
    for package in ("tecvp-jax", "jax", "mujoco", "mujoco-mjx"):
        assert block["versions"][package], package
    assert block["command"].startswith(command_start), block["command"]
