"""Unit tests of the controller functions: equations, signs, and that each jits, vmaps over a batch of gain
sets and has a finite gradient with respect to its gains."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tecvp_jax.control import controllers as ctl
from tecvp_jax.control import gains, planners
from tecvp_jax.control.gains import ControlParams
from tecvp_jax.model import kinematics, robot
from tecvp_jax.model import robot as _robot_mod

PAPER_LENGTHS = _robot_mod.paper_robot().lengths_m  # (l0, l1, l2) of the paper robot [m]


def _rotation(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _torso(rot=None, com=(0.0, 0.0, 0.55), vel=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)):
    rot = np.eye(3) if rot is None else rot
    return ctl.TorsoState(jnp.asarray(com, jnp.float32), jnp.asarray(rot, jnp.float32),
                          kinematics.roll_pitch_from_rotation(jnp.asarray(rot, jnp.float32)),
                          jnp.asarray(vel, jnp.float32), jnp.asarray(omega, jnp.float32))


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def test_eq8_planned_foot_velocity_keeps_the_foot_fixed_in_the_world():
    """Move the torso with the planned twist and the foot (relative to the hip) with V_fd: to first order
    the foot does not move in the world. Checked on random poses, twists and feet."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        rot = _rotation(*rng.uniform(-0.3, 0.3, 3))
        com = rng.uniform(-1, 1, 3)
        v = np.array([rng.uniform(-1, 1), 0.0, rng.uniform(-1, 1)])  # the torso's planned twist (eq. 7)
        w = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), 0.0])
        leg = rng.integers(6)
        foot_h = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.6, -0.3)])
        hip = robot.paper_robot().hip_in_com_m[leg]
        torso = _torso(rot, com)
        r = np.asarray(ctl.contact_point_from_com(torso, jnp.asarray(hip, jnp.float32), jnp.asarray(foot_h, jnp.float32)))
        vfd = np.asarray(ctl.desired_foot_velocity(jnp.asarray(v, jnp.float32), jnp.asarray(w, jnp.float32),
                                                   torso.rotation, jnp.asarray(r, jnp.float32)))
        def world_foot(dt):
            rot_dt = (np.eye(3) + _skew(w) * dt) @ rot  # first-order rotation
            foot_c = hip + np.array([foot_h[0] + vfd[0] * dt, 0.0, foot_h[1] + vfd[1] * dt])
            return com + v * dt + rot_dt @ foot_c
        dt = 1e-6  # first order: the residual velocity must vanish with dt (float32 planner: ~1e-6 m/s)
        # the y component of w x r is not realisable by a planar leg; compare within the leg's plane
        in_plane = rot.T @ (world_foot(dt) - world_foot(0.0)) / dt
        assert abs(in_plane[0]) < 2e-5 and abs(in_plane[2]) < 2e-5, in_plane
        # and without the planned foot motion the foot would move with the torso (the test can fail)
        moved = rot.T @ (com + v * dt + (np.eye(3) + _skew(w) * dt) @ rot @ (hip + [foot_h[0], 0, foot_h[1]])
                         - world_foot(0.0)) / dt
        assert np.hypot(moved[0], moved[2]) > 1e-2


def test_stance_pushes_down_when_the_torso_is_low():
    q = jnp.asarray(planners.stance_joints(robot.paper_robot().legged_com_height_m)[0], jnp.float32)
    torso = _torso(com=(0.0, 0.0, 0.54))
    tau, _ = ctl.stance_torques(q, jnp.zeros(2), jnp.zeros(2), torso, jnp.array([0.0, 0.55, 0.0, 0.0]),
                                jnp.asarray(robot.paper_robot().hip_in_com_m[0], jnp.float32), gains.tuned_gains().stance, 1e-3)
    force = jnp.linalg.solve(kinematics.foot_jacobian(q, PAPER_LENGTHS).T, tau)  # the foot force the torques realise
    assert force[1] < -1.0  # the leg pushes the ground down, so the ground lifts the torso


def test_stance_entry_integral_carries_the_planned_load():
    torso = _torso()
    kk = gains.tuned_gains().stance.Kk
    integral = ctl.stance_entry_integral(torso, jnp.full(6, 100.0), kk)
    np.testing.assert_allclose(kk * integral, np.tile([0.0, -100.0], (6, 1)), atol=1e-4)


def test_swing_spring_pulls_the_foot_to_its_reference():
    q = jnp.asarray(planners.stance_joints(robot.paper_robot().legged_com_height_m)[0], jnp.float32)
    foot = kinematics.foot_position(q, PAPER_LENGTHS)
    tau = ctl.swing_torques(q, jnp.zeros(2), foot + jnp.array([0.01, 0.02]), jnp.zeros(2), gains.table3_gains().swing)
    force = jnp.linalg.solve(kinematics.foot_jacobian(q, PAPER_LENGTHS).T, tau)
    np.testing.assert_allclose(force, [3000 * 0.01, 3000 * 0.02], rtol=1e-3)


def test_contact_force_feedforward_presses_the_knee_down():
    for leg in (robot.LF, robot.LR):
        q = planners.wheeled_joints(robot.paper_robot().wheel_contact_com_height_m)[leg]
        tau = ctl.contact_force_feedforward(90.0, q[0])
        jac = np.asarray(kinematics.knee_jacobian(jnp.asarray(q, jnp.float32), PAPER_LENGTHS))
        # the vertical knee force realised by the hip torque alone: tau = J[1, 0] f_z
        assert tau / jac[1, 0] == pytest.approx(-90.0, rel=1e-5)


def test_wheeled_integral_is_bounded_by_the_anti_windup_limit():
    q = jnp.asarray(planners.wheeled_joints(robot.paper_robot().wheel_contact_com_height_m)[0], jnp.float32)
    params = ControlParams()
    g = gains.table3_gains().wheeled
    integral = jnp.zeros(())
    torso = _torso(com=(0.0, 0.0, 0.30))  # far below the reference: the integral would wind up
    for _ in range(2000):
        _, integral = ctl.wheeled_leg_torques(q, jnp.zeros(2), integral, torso, jnp.array([0.0, 0.39, 0.0, 0.0]),
                                              jnp.asarray(robot.paper_robot().hip_in_com_m[0], jnp.float32), q[1], 90.0, g, params,
                                              1e-3)
    assert abs(float(g.Kks[0] * integral)) == pytest.approx(params.wheeled_integral_force_limit_n, rel=1e-4)


def test_vmc_force_distribution_realises_the_wrench():
    rng = np.random.default_rng(3)
    points = jnp.asarray(np.column_stack([robot.paper_robot().hip_xy_in_c_m, np.full(6, -0.5)]) + rng.normal(0, 0.05, (6, 3)), jnp.float32)
    wrench = jnp.array([30.0, 560.0, 5.0, -8.0, 0.0])
    for legs in (robot.GROUP_A, robot.GROUP_B, tuple(range(6))):
        mask = np.zeros((6, 2))
        mask[list(legs)] = 1.0
        t = ctl.force_distribution_matrix(points)
        f = ctl.distribute_forces(t, wrench, jnp.asarray(mask.reshape(-1), jnp.float32))
        np.testing.assert_allclose(t @ f, wrench, rtol=1e-3, atol=1e-2)
        assert np.all(np.asarray(f).reshape(6, 2)[mask.reshape(6, 2)[:, 0] == 0] == 0)


# --------------------------------------------------------------- jit, vmap over gain batches, grad


def _batch(tree, n=3):
    return jax.tree.map(lambda x: jnp.stack([x * (1.0 + 0.1 * i) for i in range(n)]), tree)


def _inputs():
    q = jnp.asarray(planners.stance_joints(robot.paper_robot().legged_com_height_m), jnp.float32)
    qd = jnp.full((6, 2), 0.1)
    torso = _torso(_rotation(0.01, -0.02, 0.0), com=(0.01, 0.0, 0.545), vel=(0.05, 0, 0.01), omega=(0.01, 0.02, 0))
    hip = jnp.asarray(robot.paper_robot().hip_in_com_m[0], jnp.float32)
    ref = jnp.array([0.02, 0.55, 0.0, 0.0])
    return q, qd, torso, hip, ref


def _stance(g):
    q, qd, torso, hip, ref = _inputs()
    tau, integral = ctl.stance_torques(q[0], qd[0], jnp.array([0.01, -0.02]), torso, ref, hip, g.stance, 1e-3)
    return tau


def _swing(g):
    q, qd, *_ = _inputs()
    return ctl.swing_torques(q[0], qd[0], kinematics.foot_position(q[0], PAPER_LENGTHS) + 0.01, jnp.zeros(2), g.swing)


def _wheeled(g):
    q, qd, torso, hip, ref = _inputs()
    qw = jnp.asarray(planners.wheeled_joints(robot.paper_robot().wheel_contact_com_height_m)[0], jnp.float32)
    tau, _ = ctl.wheeled_leg_torques(qw, qd[0], jnp.zeros(()), torso, ref, hip, qw[1], 90.0, g.wheeled, ControlParams(),
                                     1e-3)
    return tau


def _vmc(g):
    q, qd, torso, hip, ref = _inputs()
    mode = jnp.array([0, 1, 0, 1, 0, 1])
    return ctl.vmc_support_torques(q, torso, ref, jnp.zeros(4), mode, g, 567.0)


def _observation_reference():
    q, qd, torso, hip, ref = _inputs()
    obs = ctl.Observation(torso, q, qd, jnp.zeros(()))
    plan = planners.tripod_plan(567.0)
    return obs, planners.reference_at(plan, 1.2)


def _tecvp_step(g):
    obs, reference = _observation_reference()
    state = ctl.initial_controller_state(obs.torso, reference, g.stance.Kk)
    return ctl.tecvp_control(obs, reference, state, g, ControlParams())[0]


def _vmc_step(g):
    obs, reference = _observation_reference()
    state = ctl.ControllerState(jnp.zeros((6, 2)), reference.leg_mode)
    return ctl.vmc_control(obs, reference, state, g, ControlParams(), 567.0)[0]


CASES = [(_stance, gains.tuned_gains), (_swing, gains.tuned_gains), (_wheeled, gains.table3_gains),
         (_vmc, gains.table4_gains), (_tecvp_step, gains.tuned_gains), (_vmc_step, gains.table4_gains)]


@pytest.mark.parametrize("fn,make_gains", CASES, ids=[c[0].__name__ for c in CASES])
def test_controller_jits_vmaps_over_gain_batches_and_has_finite_gradients(fn, make_gains):
    g = make_gains()
    eager = fn(g)
    jitted = jax.jit(fn)(g)
    np.testing.assert_allclose(jitted, eager, rtol=1e-4, atol=1e-4)
    batch = jax.jit(jax.vmap(fn))(_batch(g))
    assert batch.shape == (3,) + eager.shape
    np.testing.assert_allclose(batch[0], eager, rtol=1e-4, atol=1e-4)
    assert not np.allclose(batch[0], batch[2])  # the gains really enter
    grads = jax.grad(lambda gg: jnp.sum(fn(gg) ** 2))(g)
    leaves = jax.tree.leaves(grads)
    assert all(np.all(np.isfinite(leaf)) for leaf in leaves)
    assert any(np.any(np.asarray(leaf) != 0) for leaf in leaves)
