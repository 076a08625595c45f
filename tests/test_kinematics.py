import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from tecvp_jax.model import kinematics, robot
from tecvp_jax.model import robot as _robot_mod

PAPER_LENGTHS = _robot_mod.paper_robot().lengths_m  # (l0, l1, l2) of the paper robot [m]


def test_foot_kinematics_matches_mujoco_sites(mj_model):
    data = mujoco.MjData(mj_model)
    index = robot.model_index(mj_model)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(100):
        q = rng.uniform(-2.5, 2.5, size=(6, 2))
        quat = rng.normal(size=4)
        data.qpos[:] = mj_model.qpos0
        data.qpos[0:3] = rng.uniform(-1, 1, 3)
        data.qpos[3:7] = quat / np.linalg.norm(quat)
        data.qpos[index.leg_qpos] = q
        mujoco.mj_kinematics(mj_model, data)
        rot = data.xmat[index.torso_body].reshape(3, 3)
        fk = np.asarray(kinematics.foot_position(jnp.asarray(q, jnp.float64 if jax.config.x64_enabled else jnp.float32), PAPER_LENGTHS))
        for i, name in enumerate(robot.LEG_NAMES):
            site = data.site(f"{name}_foot").xpos
            in_h = rot.T @ (site - data.xpos[index.torso_body]) - np.array([*robot.paper_robot().hip_xy_in_c_m[i], robot.paper_robot().hip_z_in_c_m])
            assert abs(in_h[1]) < 1e-9  # the leg moves in the x-z plane of H
            worst = max(worst, np.max(np.abs(in_h[[0, 2]] - fk[i])))
    assert worst < 1e-6, worst


def test_knee_kinematics_matches_mujoco_wheel_bodies(mj_model):
    data = mujoco.MjData(mj_model)
    index = robot.model_index(mj_model)
    q = np.random.default_rng(1).uniform(-2, 2, size=(6, 2))
    data.qpos[index.leg_qpos] = q
    mujoco.mj_kinematics(mj_model, data)
    rot = data.xmat[index.torso_body].reshape(3, 3)
    for i, name in enumerate(robot.LEG_NAMES):
        if not robot.paper_robot().has_knee_wheel[i]:
            continue
        wheel = data.body(f"{name}_wheel").xpos
        in_h = rot.T @ (wheel - data.xpos[index.torso_body]) - np.array([*robot.paper_robot().hip_xy_in_c_m[i], robot.paper_robot().hip_z_in_c_m])
        np.testing.assert_allclose(in_h[[0, 2]], np.asarray(kinematics.knee_position(q[i, 0], PAPER_LENGTHS)), atol=1e-6)


def test_jacobians_match_autodiff():
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = jnp.asarray(rng.uniform(-2.5, 2.5, 2), jnp.float32)
        np.testing.assert_allclose(kinematics.foot_jacobian(q, PAPER_LENGTHS), jax.jacfwd(lambda qq: kinematics.foot_position(qq, PAPER_LENGTHS))(q), atol=1e-5)
        knee = lambda qq: kinematics.knee_position(qq[0], PAPER_LENGTHS)  # noqa: E731
        np.testing.assert_allclose(kinematics.knee_jacobian(q, PAPER_LENGTHS), jax.jacfwd(knee)(q), atol=1e-5)


def test_inverse_kinematics_round_trip_both_branches():
    for forward in (True, False):
        for target in ([0.1, -0.52], [-0.15, -0.3], [0.0, -0.6]):
            q = kinematics.leg_inverse_kinematics(target, forward, PAPER_LENGTHS)
            np.testing.assert_allclose(kinematics.foot_position(jnp.asarray(q, jnp.float32), PAPER_LENGTHS), target, atol=1e-5)
            assert (q[1] > 0) == forward


def test_inverse_kinematics_of_a_folded_leg_is_the_joints_own_angle():
    """A foot above the hip joint, the shank folded back over the thigh (a retracted leg of a long-shank robot):
    the hip angle within (-pi, pi], not a turn off, and the pose round-trips."""
    for forward in (True, False):
        for q in ([np.deg2rad(85.5), np.deg2rad(149.0)], [np.deg2rad(-85.5), np.deg2rad(-149.0)],
                  [np.deg2rad(120.0), np.deg2rad(160.0)], [np.deg2rad(-120.0), np.deg2rad(-160.0)]):
            if (q[1] > 0) != forward:
                continue
            foot = np.asarray(kinematics.foot_position(np.asarray(q), PAPER_LENGTHS), float)
            assert foot[1] + PAPER_LENGTHS[0] > 0  # above the hip joint
            solved = kinematics.leg_inverse_kinematics(foot, forward, PAPER_LENGTHS)
            np.testing.assert_allclose(solved, q, atol=1e-9)


def test_inverse_kinematics_refuses_unreachable_points():
    import pytest

    with pytest.raises(ValueError, match="out of the leg's reach"):
        kinematics.leg_inverse_kinematics([0.0, -1.0], True, PAPER_LENGTHS)


def test_roll_pitch_from_rotation():
    roll, pitch = 0.1, -0.2
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    rot = np.array([[cp, sp * sr, sp * cr], [0, cr, -sr], [-sp, cp * sr, cp * cr]])  # R_y(pitch) R_x(roll)
    np.testing.assert_allclose(kinematics.roll_pitch_from_rotation(jnp.asarray(rot)), [roll, pitch], atol=1e-6)
    quat = np.array([np.cos(0.15), np.sin(0.15), 0, 0])  # roll 0.3 about x
    np.testing.assert_allclose(kinematics.roll_pitch_from_rotation(kinematics.rotation_matrix_from_quat(jnp.asarray(quat))),
                               [0.3, 0.0], atol=1e-6)
