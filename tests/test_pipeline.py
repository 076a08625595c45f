"""The pipelined ``mujoco`` loop (two halves, one's JAX step beside the other's C step) computes exactly what
the unpipelined loop computes: metrics and trajectories bit for bit, nominal and perturbed, and a sweep's
results.csv byte for byte."""

from __future__ import annotations

import os

import jax
import numpy as np

from tecvp_jax import cli
from tecvp_jax.control import gains
from tecvp_jax.sim import backend_mujoco, scenarios
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.tuning import evaluate

DATA = os.path.join(os.path.dirname(__file__), "data")
BATCH = 5  # odd: the halves are 3 and 2 rows


def _stack(trees):
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *trees)


def _spread_gains(batch: int):
    """The tuned gains with the stance stiffness spread over 0.2x..5x: rollouts that differ, some falling."""
    base = gains.tuned_gains()
    return _stack([base._replace(stance=base.stance._replace(Kk=base.stance.Kk * s))
                   for s in np.geomspace(0.2, 5.0, batch)])


def _both_ways(mj_model, spec=None, draws=None):
    sc = scenarios.make_scenario("tripod", "tecvp", periods=1, mj_model=mj_model, duration_s=0.3)
    runs = [backend_mujoco.MujocoRollout(mj_model, sc.setup, 0.3, record_every=10, perturbations=spec,
                                         pipeline=p) for p in (False, True)]
    args = (_spread_gains(BATCH), _stack([sc.terrain] * BATCH)) + (() if draws is None else (draws,))
    return [run.run(*args) for run in runs]


def _assert_identical(plain, piped):
    (metrics_a, traj_a), (metrics_b, traj_b) = plain, piped
    assert metrics_a.keys() == metrics_b.keys()
    for name in metrics_a:
        assert np.array_equal(metrics_a[name], metrics_b[name], equal_nan=True), name
    for field, a, b in zip(traj_a._fields, traj_a, traj_b):
        assert a.shape == b.shape and a.shape[0] == BATCH, field
        assert np.array_equal(a, b, equal_nan=True), field


def test_lanes_are_the_whole_batch_or_two_halves():
    assert backend_mujoco.lane_rows(8, False) == [slice(0, 8)]
    assert backend_mujoco.lane_rows(8, True) == [slice(0, 4), slice(4, 8)]
    assert backend_mujoco.lane_rows(5, True) == [slice(0, 3), slice(3, 5)]
    assert backend_mujoco.lane_rows(1, True) == [slice(0, 1)]


def test_pipelining_is_the_default_from_its_batch_size_with_jax_off_the_cpu(mj_model, monkeypatch):
    sc = scenarios.make_scenario("tripod", "tecvp", periods=1, mj_model=mj_model, duration_s=0.01)
    run = backend_mujoco.MujocoRollout(mj_model, sc.setup, 0.01)
    limit = backend_mujoco.PIPELINE_MIN_BATCH
    assert not run.pipelined(4 * limit)  # CPU-only JAX: no gain measured, so off
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    assert not run.pipelined(limit - 1) and run.pipelined(limit)
    assert backend_mujoco.MujocoRollout(mj_model, sc.setup, 0.01, pipeline=True).pipelined(2)
    off = backend_mujoco.MujocoRollout(mj_model, sc.setup, 0.01, pipeline=False)
    assert not off.pipelined(4 * limit)


def test_pipelined_loop_gives_the_unpipelined_metrics_and_trajectories(mj_model):
    plain, piped = _both_ways(mj_model)
    assert 0 < int(np.sum(plain[0]["fell"])) < BATCH or len(set(plain[0]["z_rmse_m"])) == BATCH
    _assert_identical(plain, piped)


def test_pipelined_loop_keeps_the_perturbed_path(mj_model):
    """Push (xfrc_applied), sensor noise and latency, one draw per row: bit for bit either way."""
    spec = pert.make_spec(BATCH, 3, {"push": {"force_n": 200.0, "duration_s": 0.1, "time_s": 0.1},
                                     "joint_angle_noise_rad": 2e-4, "latency_steps": (0, 2)})
    draws = pert.as_batch([pert.draw(spec, d) for d in range(BATCH)])
    plain, piped = _both_ways(mj_model, spec, draws)
    assert len(set(np.round(plain[0]["x_rmse_m"], 12))) > 1  # the draws differ
    _assert_identical(plain, piped)


def test_pipelined_sweep_writes_the_same_results_csv(tiny_sweep_mujoco, tmp_path, monkeypatch):
    monkeypatch.setattr(backend_mujoco, "PIPELINE_MIN_BATCH", 2)  # the tiny sweep's chunks of 4, pipelined
    monkeypatch.setattr(backend_mujoco.jax, "default_backend", lambda: "gpu")
    # its own programs: the pipelined halves compile another shape, which the shared program must not count
    monkeypatch.setattr(evaluate, "_PROGRAMS", {})
    out = str(tmp_path / "piped")
    assert cli.main(["sweep", os.path.join(DATA, "tiny_sweep.yaml"), "--backend", "mujoco", "--out", out,
                     "--quiet"]) == 0
    with open(os.path.join(out, "results.csv"), "rb") as a, \
            open(os.path.join(tiny_sweep_mujoco, "results.csv"), "rb") as b:
        assert a.read() == b.read()

