"""The rollout status, decided inside the compiled program (metrics.finalize_metrics), on crafted steps."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tecvp_jax.control import planners
from tecvp_jax.model import robot
from tecvp_jax.sim import metrics, rollout, scenarios


@pytest.fixture(scope="module")
def standing(mj_model):
    """The tripod's first state and reference, as the closed loop sees them at t = 0."""
    sc = scenarios.make_scenario("tripod", mj_model=mj_model)
    qpos = jnp.asarray(rollout.initial_qpos(mj_model, sc.setup.plan), jnp.float32)
    qvel = jnp.zeros(mj_model.nv, jnp.float32)
    obs = rollout.observation_from_state(qpos, qvel, sc.setup.index)
    ref = planners.reference_at(sc.setup.plan, 0.5)
    forces = rollout.ContactForces(jnp.full(6, 150.0), jnp.zeros(6), jnp.zeros(()))
    return obs, ref, forces, qpos, qvel


def _status(standing, steps=20, joint=None, torque=None, nan_at=None):
    obs, ref, forces, qpos, qvel = standing
    if joint is not None:
        obs = obs._replace(joint_angles=obs.joint_angles.at[2, 1].set(joint))
    ctrl = jnp.zeros(13).at[4].set(0.0 if torque is None else torque)

    @jax.jit
    def run():
        acc = metrics.initial_metrics()
        for k in range(steps):
            q = qpos.at[0].set(jnp.nan) if nan_at is not None and k >= nan_at else qpos
            acc = metrics.update_metrics(acc, 0.5 + 0.001 * k, obs, ref, forces, ctrl, q, qvel)
        return metrics.finalize_metrics(acc, obs, 1.0, 0.0)

    out = run()
    return metrics.STATUSES[int(out["status"])], out


def test_a_standing_rollout_is_ok(standing):
    status, out = _status(standing)
    assert status == "ok" and float(out["joint_limit_steps"]) == 0 and float(out["torque_saturated_fraction"]) == 0


def test_joint_limit_needs_ten_steps_at_the_stop(standing):
    knee_stop = float(robot.paper_robot().knee_range_rad)
    assert _status(standing, steps=9, joint=knee_stop)[0] == "ok"  # a touch of the stop is not a status
    status, out = _status(standing, steps=10, joint=knee_stop - 0.5 * metrics.JOINT_LIMIT_MARGIN_RAD)
    assert status == "joint_limit" and float(out["joint_limit_steps"]) == 10
    assert _status(standing, steps=20, joint=knee_stop - 2 * metrics.JOINT_LIMIT_MARGIN_RAD)[0] == "ok"


def test_torque_saturation_and_severity_order(standing):
    hip_limit = float(robot.paper_robot().hip_torque_nm)
    status, out = _status(standing, torque=1.01 * hip_limit)
    assert status == "torque_saturated" and float(out["torque_saturated_fraction"]) == 1.0
    assert _status(standing, torque=0.99 * hip_limit)[0] == "ok"
    # worse statuses win: a joint limit over saturation, non-finite over everything
    assert _status(standing, torque=2 * hip_limit, joint=float(robot.paper_robot().knee_range_rad))[0] == "joint_limit"
    status, out = _status(standing, torque=2 * hip_limit, nan_at=5)
    assert status == "nonfinite" and bool(out["fell"])


def test_limits_match_the_mjcf(mj_model):
    index = robot.model_index(mj_model)
    import mujoco

    ranges = np.array([[mj_model.jnt_range[mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, f"{n}_{j}")][1]
                        for j in ("hip", "knee")] for n in robot.LEG_NAMES])
    assert np.allclose(ranges, robot.paper_robot().leg_joint_range_rad) and index.leg_qpos.shape == (6, 2)
    assert np.allclose(mj_model.actuator_ctrlrange[:, 1], robot.paper_robot().torque_limits_nm)
