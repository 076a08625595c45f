"""The NumPy/C-MuJoCo peer (``peer``), the jaxpr operation counts (``opcount``) and the controller-only cost
(``controller_cost``). Fast: C MuJoCo and small jitted controller functions only, no MJX compilation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tecvp_jax.control import controllers as ctl
from tecvp_jax.control import gains
from tecvp_jax.model import robot
from tecvp_jax.perf import controller_cost, opcount, peer
from tecvp_jax.sim import rollout, scenarios

# steps 0 (start), 100 and 400 (six-leg stance), 500 (group A lifts off: mode change), 501 and 900 (swing),
# 1500 (group A lands: entry integral), 1501 (right after it)
CAPTURE = (0, 100, 400, 500, 501, 900, 1500, 1501)


@pytest.fixture(scope="module")
def tripod():
    mj_model = robot.load_mj_model()
    scenario = scenarios.make_scenario("tripod", periods=1, mj_model=mj_model)
    result = peer.run_numpy_peer(scenario, gains.tuned_gains(), mj_model=mj_model, num_steps=max(CAPTURE) + 1,
                                 capture_steps=CAPTURE)
    return mj_model, scenario, result


def _jax_state(state, dtype):
    return ctl.ControllerState(jnp.asarray(state.velocity_error_integral, dtype),
                               jnp.asarray(state.previous_mode, jnp.int32))


def test_captured_steps_cover_swing_and_mode_changes(tripod):
    _, _, result = tripod
    snaps = result.snapshots
    assert sorted(snaps) == list(CAPTURE)
    assert np.all(snaps[400].reference.leg_mode == ctl.STANCE)
    assert np.any(snaps[501].reference.leg_mode == ctl.SWING)
    for k in (500, 1500):  # a mode change at this step
        assert np.any(snaps[k].controller_state.previous_mode != snaps[k].reference.leg_mode)
    entering = snaps[1500].reference.leg_mode == ctl.STANCE
    assert np.any(entering & (snaps[1500].controller_state.previous_mode == ctl.SWING))


def test_numpy_controller_matches_jax_control_step_float32(tripod):
    """The peer's torques and new integrals equal ``rollout.control_step`` (float32 JAX, its own planner call)
    on states taken along the peer's own C-MuJoCo run."""
    _, scenario, result = tripod
    g = gains.tuned_gains()
    step = jax.jit(lambda qpos, qvel, state, time: rollout.control_step(scenario.setup, qpos, qvel, state, time, g,
                                                                        scenario.terrain)[:2])
    for k, snap in sorted(result.snapshots.items()):
        ctrl, state = step(jnp.asarray(snap.qpos, jnp.float32), jnp.asarray(snap.qvel, jnp.float32),
                           _jax_state(snap.controller_state, jnp.float32), jnp.int32(k) * robot.paper_robot().control_dt_s)
        assert np.abs(snap.ctrl).max() > 10.0  # torques of tens of N m
        np.testing.assert_allclose(np.asarray(ctrl), snap.ctrl, rtol=0, atol=1e-3, err_msg=f"step {k}")
        np.testing.assert_allclose(np.asarray(state.velocity_error_integral),
                                   snap.new_controller_state.velocity_error_integral, rtol=0, atol=1e-8,
                                   err_msg=f"step {k}")
        np.testing.assert_array_equal(np.asarray(state.previous_mode), snap.new_controller_state.previous_mode)


def test_numpy_controller_matches_jax_tecvp_control_float64(tripod):
    """Given the same reference, the port agrees with ``tecvp_control`` run in float64 to round-off."""
    mj_model, scenario, result = tripod
    index = robot.model_index(mj_model)
    params = scenario.setup.params
    with jax.enable_x64(True):
        g64 = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), gains.tuned_gains())

        @jax.jit
        def control(qpos, qvel, reference, state):
            obs = rollout.observation_from_state(qpos, qvel, index)
            return ctl.tecvp_control(obs, reference, state, g64, params)

        for k, snap in sorted(result.snapshots.items()):
            reference = jax.tree.map(jnp.asarray, snap.reference)
            ctrl, state = control(jnp.asarray(snap.qpos), jnp.asarray(snap.qvel), reference,
                                  _jax_state(snap.controller_state, jnp.float64))
            assert ctrl.dtype == jnp.float64
            np.testing.assert_allclose(np.asarray(ctrl), snap.ctrl, rtol=0, atol=1e-9, err_msg=f"step {k}")
            np.testing.assert_allclose(np.asarray(state.velocity_error_integral),
                                       snap.new_controller_state.velocity_error_integral, rtol=0, atol=1e-12)


def test_peer_closed_loop_tracks_the_tripod_reference(tripod):
    """0.6 s of tripod (0.5 s six-leg settle, then group A lifts off) with the tuned gains. Measured here:
    max |z - z_ref| 1.2 mm, max |pitch| 0.74 mrad, max |x - x_ref| 0.8 mm."""
    mj_model, _, long_run = tripod
    scenario = scenarios.make_scenario("tripod", periods=1, duration_s=0.6, mj_model=mj_model)
    result = peer.run_numpy_peer(scenario, gains.tuned_gains(), mj_model=mj_model)
    assert result.env_steps == 600 and result.torso_z.shape == (600,)
    assert result.wall_s > 0 and result.env_steps_per_s > 0 and np.all(np.isfinite(result.qpos))
    np.testing.assert_array_equal(result.torso_z, long_run.torso_z[:600])  # deterministic
    ref = result.reference_pose
    assert np.abs(result.torso_z - ref[:, 1]).max() < 3e-3
    assert np.abs(result.torso_pitch - ref[:, 3]).max() < 3e-3
    assert np.abs(result.torso_x - ref[:, 0]).max() < 3e-3


def test_peer_rejects_wheel_legs_and_terrain_following():
    mj_model = robot.load_mj_model()
    switching = scenarios.make_scenario("switching", mj_model=mj_model)
    with pytest.raises(ValueError, match="WHEEL"):
        peer.run_numpy_peer(switching, gains.tuned_gains(), mj_model=mj_model, num_steps=1100)
    wheeled = scenarios.make_scenario("wheeled_slope", mj_model=mj_model)
    with pytest.raises(ValueError, match="terrain following"):
        peer.run_numpy_peer(wheeled, gains.tuned_gains(), mj_model=mj_model, num_steps=10)


def test_count_rules_on_a_small_function():
    def fn(a, b, x):
        y = (a @ b).sum()  # 2x3 @ 3x4: 24 mult, 16 add; sum of 8: 7 add
        z = x**3 - x  # integer_pow: 2 mult each; 5 sub
        return y + jnp.sum(-z) + jnp.sin(x[0])  # neg (other), 4 add in the sum, 2 add

    count = opcount.count_operations(fn, jnp.ones((2, 3)), jnp.ones((3, 4)), jnp.ones(5))
    assert (count.multiplications, count.additions) == (24 + 10, 16 + 7 + 5 + 4 + 2)
    assert count.other["neg"] == 5 and count.other["sin"] == 1

    def looped(x):
        return jax.lax.scan(lambda c, _: (c * 2.0 + 1.0, None), x, None, length=4)[0]

    assert opcount.count_operations(looped, jnp.ones(3))[:2] == (12, 12)


def test_tecvp_stance_operation_count_is_pinned():
    """Per leg, ``stance_torques`` as traced today (Table 1 says 14 / 13 for eq. 6-11 with kinematics as
    given; see ``opcount.stance_operation_report``). A change to ``stance_torques`` changes these numbers."""
    leg = opcount.tecvp_stance_leg_count()
    assert (leg.multiplications, leg.additions) == (56, 44)
    assert leg.arithmetic_other() == {"cos": 4, "neg": 9, "sin": 4}
    stages = opcount.tecvp_stance_stages()
    assert sum(s.count.multiplications for s in stages) == leg.multiplications
    assert sum(s.count.additions for s in stages) == leg.additions
    tripod = opcount.tecvp_stance_tripod_count()  # eq. 6-7 computed once under vmap
    assert (tripod.multiplications, tripod.additions) == (152, 124)
    vmc = opcount.vmc_tripod_count()
    assert vmc.multiplications > 3 * leg.multiplications and vmc.additions > 3 * leg.additions
    paper = opcount.paper_tables()
    assert paper["table1_tecvp_stance_per_leg"]["total"] == (14, 13)
    assert paper["table2_vmc_main_process"]["total"] == (90, 88)
    assert opcount.eq26_lu_operations(6) == paper["eq26_lu"]["multiplications"] == 70


def test_stance_operation_report():
    report = opcount.stance_operation_report()
    assert report["tecvp"]["stages_sum_matches"] and report["vmc"]["stages_sum_matches"]
    assert "| **total per leg** | **56** | **44** |" in report["markdown"]
    assert "**14** | **13** |" in report["markdown"] and "**90** | **88** |" in report["markdown"]


def test_controller_eval_rates_small_batch():
    rates = controller_cost.controller_eval_rates(batch=32, repeats=2)
    for key in ("tecvp_evals_per_s", "vmc_evals_per_s", "time_ratio_tecvp_over_vmc"):
        assert np.isfinite(rates[key]) and rates[key] > 0, key
    assert rates["paper_time_ratio_tecvp_over_vmc"] == pytest.approx(0.2216 / 0.2967)
