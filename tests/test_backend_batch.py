"""The ``mujoco`` backend on ``mujoco.batch.Batch`` (issue 19): the same results as the loop before it, at any
thread count, with the constants ``mj_setConst`` derives from a draw's masses and lengths on both backends."""

from __future__ import annotations

import csv
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from tecvp_jax import cli
from tecvp_jax.control import gains
from tecvp_jax.model import robot
from tecvp_jax.sim import backend_mujoco, rollout, scenarios
from tecvp_jax.sim import perturbations as pert

DATA = os.path.join(os.path.dirname(__file__), "data")


def _stack(trees):
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *trees)


@pytest.mark.locked
@pytest.mark.parametrize("name", ["tiny_perturbed_sweep", "tiny_rough_sweep"])
def test_perturbed_sweeps_match_the_committed_rows(name, tmp_path):
    """Per-simulation fields (ramps, payload, friction, damping, armature, strength, link lengths; noise,
    latency and a push beside them) and per-draw models (rough ground): every row of results.csv as the
    committed fixture has it, its status included (written by the code of the move to mujoco 4.2.0, issue 29;
    before it, by the ``mujoco.rollout`` loop of issue 19 with ``mj_setConst`` added: every status the same)."""
    out = str(tmp_path / name)
    assert cli.main(["sweep", os.path.join(DATA, f"{name}.yaml"), "--out", out, "--quiet"]) == 0
    mine = list(csv.DictReader(open(os.path.join(out, "results.csv"))))
    before = list(csv.DictReader(open(os.path.join(DATA, f"{name}_results.csv"))))
    assert len(mine) == len(before) and mine[0].keys() == before[0].keys()
    assert len({r["status"] for r in before}) > 1  # rollouts that end ok and rollouts that fail
    for a, b in zip(mine, before):
        assert a["status"] == b["status"] and a["draw"] == b["draw"] and a["gain_set"] == b["gain_set"]
        for key, value in b.items():
            try:
                expected = float(value)
            except ValueError:
                assert a[key] == value, key
                continue
            assert np.isclose(float(a[key]), expected, rtol=1e-6, atol=1e-12, equal_nan=True), (key, a[key], value)


@pytest.fixture(scope="module")
def perturbed_run(mj_model):
    """0.2 s of the wheeled slope drive on two slopes, 5 rows of model, sensing, timing and push draws."""
    spec = pert.make_spec(5, 11, {"payload_kg": (0.0, 15.0), "friction": (0.5, 1.0), "joint_armature_scale": (0.5, 2.0),
                                  "link_length_error_m": (-0.003, 0.003), "joint_angle_noise_rad": 2e-4,
                                  "latency_steps": (0, 2), "push": {"force_n": 300.0, "duration_s": 0.05,
                                                                    "time_s": (0.05, 0.1)}})
    slopes = [scenarios.make_scenario("wheeled_slope", "tecvp", slope_deg=s, mj_model=mj_model, duration_s=0.2)
              for s in (0.0, 10.0)]
    run = backend_mujoco.MujocoRollout(mj_model, slopes[1].setup, 0.2, record_every=5, perturbations=spec)
    args = (_stack([gains.tuned_gains()] * 5), _stack([slopes[i % 2].terrain for i in range(5)]),
            pert.draws(spec, range(5), None))
    return run, args


def test_results_do_not_depend_on_the_thread_count(perturbed_run, monkeypatch):
    run, args = perturbed_run
    results = []
    for threads in (1, 2, 3):
        monkeypatch.setenv("TECVP_THREADS", str(threads))
        metrics, traj = run.run(*args)
        assert run.profile["threads"] == threads
        results.append((metrics, traj))
    (m1, t1) = results[0]
    assert len(set(np.round(m1["x_rmse_m"], 9))) > 1  # the rows differ
    for metrics, traj in results[1:]:
        for name in m1:
            assert np.array_equal(metrics[name], m1[name], equal_nan=True), name
        for field, a, b in zip(traj._fields, traj, t1):
            assert np.array_equal(a, b, equal_nan=True), field


def test_a_draws_simulation_gets_the_constants_mj_setconst_derives(perturbed_run):
    """Each simulation of the batch runs on its draw's masses, lengths and ramps, with the inverse weights
    (the contacts' softness) and subtree masses of that robot, not the nominal one's."""
    run, (g, t, draws) = perturbed_run
    batch = run.new_batch(g, t, draws)
    torso = run.setup.index.torso_body
    for sim in range(batch.nsim):
        model = batch.get_model(sim)
        draw = pert.Perturbation(*[np.asarray(x)[sim] for x in draws])
        one = jax.tree.map(lambda x: np.asarray(x)[sim], t)
        expected = backend_mujoco.environment_model(run.model, one, run.setup.index.ramp_geoms, draw,
                                                    pert.model_addresses(run.model))
        for field in ("body_mass", "body_pos", "geom_pos", "geom_quat", "dof_armature", "body_subtreemass",
                      "body_invweight0", "dof_invweight0"):
            assert np.array_equal(getattr(model, field), getattr(expected, field)), (sim, field)
        assert model.body_subtreemass[torso] == pytest.approx(run.model.body_subtreemass[torso] + draw.payload_kg)
    heavy = int(np.argmax(np.asarray(draws.payload_kg)))
    assert np.asarray(draws.payload_kg)[heavy] > 5.0
    # a heavier torso: its translational inverse weight falls below the nominal robot's
    assert batch.get_model(heavy).body_invweight0[torso, 0] < 0.9 * run.model.body_invweight0[torso, 0]


def test_mjx_recomputes_the_constants_as_mj_setconst_does(mj_model):
    from mujoco import mjx

    spec = pert.make_spec(2, 5, {"payload_kg": (5.0, 15.0), "payload_offset_m": 0.05,
                                 "joint_armature_scale": (0.5, 2.0), "link_length_error_m": (-0.003, 0.003)})
    draw = pert.draw(spec, 1)
    addresses = pert.model_addresses(mj_model)
    c_model = pert.perturbed_mj_model(mj_model, draw, addresses)
    mujoco.mj_setConst(c_model, mujoco.MjData(c_model))
    names = ("body_subtreemass", "body_invweight0", "dof_invweight0")
    model = jax.jit(lambda p: pert.perturbed_mjx_model(mjx.put_model(mj_model), p, addresses))(draw)
    for name in names:
        value = getattr(model, name)
        expected = getattr(c_model, name)
        assert not np.allclose(getattr(mj_model, name), expected, rtol=1e-3)  # the draw moved it
        assert np.allclose(np.asarray(value), expected, rtol=1e-5, atol=1e-9), name


def test_the_batch_starts_at_the_plans_first_pose(perturbed_run):
    run, (g, t, draws) = perturbed_run
    batch = run.new_batch(g, t, draws)
    qpos0 = rollout.initial_qpos(run.model, run.setup.plan)
    assert np.array_equal(batch.bind("qpos"), np.tile(qpos0, (batch.nsim, 1)))
    assert not np.any(batch.bind("qvel")) and not np.any(batch.bind("qacc_warmstart"))
    assert np.all(batch.bind("time") == 0.0) and robot.paper_robot().control_dt_s == run.model.opt.timestep


def test_overlapped_halves_take_the_same_motion(mj_model):
    """TECVP_OVERLAP's loop (the JAX step of one half beside the physics of the other, ``MujocoRollout.run``):
    every environment goes through the same calls and the step's arithmetic does not depend on the batch's size
    (``metrics.mean_in_order``), so its motion and metrics are those of the whole batch's loop, bit for bit, with
    ``stop_fallen`` and a recorded trajectory."""
    sc = scenarios.make_scenario("tripod", "tecvp", periods=1, mj_model=mj_model, duration_s=0.1)
    run = backend_mujoco.MujocoRollout(mj_model, sc.setup, 0.1, record_every=10)
    stiff = gains.tuned_gains()._replace(stance=gains.tuned_gains().stance._replace(K=jnp.full(4, 5e4)))
    args = (_stack([gains.tuned_gains(), stiff, gains.table3_gains(), gains.tuned_gains()]),
            _stack([sc.terrain] * 4))
    results = []
    for overlap in (False, True):
        run.overlap = overlap
        results.append(run.run(*args, stop_fallen=True))
        assert run.profile["overlap"] is overlap
    (m0, t0), (m1, t1) = results
    assert len({tuple(row) for row in np.round(t0.qpos[:, -1], 9)}) == 3  # three gain sets: three motions
    for name in m0:
        assert np.array_equal(m1[name], m0[name], equal_nan=True), name
    for field, a, b in zip(t0._fields, t0, t1):
        assert np.array_equal(a, b, equal_nan=True), field


def test_the_step_functions_are_read_back_from_the_program_cache(mj_model, tmp_path, monkeypatch):
    """The ``mujoco`` backend's step functions through ``CachedProgram`` (as ``evaluate.build_program`` builds
    them): a second rollout (a later process) reads start, advance and finish back instead of tracing them and
    gives the same results; a step function not cached yet (the record) is traced from the carry's structure
    even though start was not traced in that rollout."""
    from tecvp_jax.store import program_cache

    monkeypatch.setenv("TECVP_PROGRAM_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("TECVP_COMPILATION_CACHE", "1")
    sc = scenarios.make_scenario("tripod", "tecvp", periods=1, mj_model=mj_model, duration_s=0.02)

    def rollout_with_cache(record_every):
        def compile_step(name, fn, before_trace):
            return program_cache.CachedProgram(fn, f"test/tripod/{name}", before_trace=before_trace)
        return backend_mujoco.MujocoRollout(mj_model, sc.setup, 0.02, record_every=record_every,
                                            compile_step=compile_step)

    args = (_stack([gains.tuned_gains()] * 2), _stack([sc.terrain] * 2))
    first = rollout_with_cache(0)
    m0, _ = first.run(*args)
    assert first._advance.loaded_from_cache == 0
    second = rollout_with_cache(10)
    m1, trajectory = second.run(*args)
    assert [getattr(second, "_" + n).loaded_from_cache for n in ("start", "advance", "finish", "record")] == [1, 1, 1, 0]
    assert trajectory.qpos.shape == (2, 2, mj_model.nq)
    for name in m0:
        assert np.array_equal(m1[name], m0[name], equal_nan=True), name
