"""Perturbations (``sim/perturbations.py``): each key changes what it says, by the amount it says, on the
physics the controller does not see; draws are data (one compiled program per scenario), deterministic and
common to every gain set; the two backends agree on a seeded draw.

Most closed loops here run on the ``mujoco`` backend (its JAX side compiles in seconds); MJX is exercised by a
perturbed sweep and by the backend-agreement test."""

from __future__ import annotations

import contextlib
import io
import os

import jax
import mujoco
import numpy as np
import pytest
import yaml

from tecvp_jax import cli
from tecvp_jax.control import gains
from tecvp_jax.model import kinematics, robot
from tecvp_jax.model import robot as _robot_mod
from tecvp_jax.sim import backend_mujoco, rollout, scenarios
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.tuning import config, evaluate, experiment, risk

PAPER_LENGTHS = _robot_mod.paper_robot().lengths_m  # (l0, l1, l2) of the paper robot [m]

DATA = os.path.join(os.path.dirname(__file__), "data")


def _stack(trees):
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *trees)


def _run_mujoco(mj_model, spec, draws, duration_s, record_every=1, gain_set=None):
    """One tripod closed loop per draw on C MuJoCo (tuned gains unless given), recorded every step."""
    sc = scenarios.make_scenario("tripod", "tecvp", periods=1, mj_model=mj_model, duration_s=duration_s)
    n = len(draws)
    run = backend_mujoco.MujocoRollout(mj_model, sc.setup, duration_s, record_every=record_every, perturbations=spec)
    g = _stack([gain_set or gains.tuned_gains()] * n)
    return run.run(g, _stack([sc.terrain] * n), pert.as_batch(draws))


def _nominal(spec):
    """A draw with every key of ``spec`` at its nominal value (same pytree as ``spec``'s draws)."""
    return pert.draw(pert.make_spec(1, 0, {}), 0)


# ------------------------------------------------------------------------------------------------ draws


def test_draws_are_deterministic_per_index_and_key():
    spec = pert.make_spec(8, 3, {"payload_kg": (0.0, 15.0), "latency_steps": (0, 2), "friction": (0.4, 1.0)})
    a, b = pert.draw(spec, 5), pert.draw(spec, 5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    more = pert.make_spec(64, 3, {"payload_kg": (0.0, 15.0), "latency_steps": (0, 2), "friction": (0.4, 1.0),
                                  "joint_angle_noise_rad": 1e-4})
    # draw 5 is the same whatever the number of samples and whatever other keys are on
    assert pert.draw(more, 5).payload_kg == a.payload_kg and pert.draw(more, 5).friction == a.friction
    other_seed = pert.draw(pert.make_spec(8, 4, {"payload_kg": (0.0, 15.0)}), 5)
    assert other_seed.payload_kg != a.payload_kg
    values = np.array([pert.draw(spec, d).latency_steps for d in range(200)])
    assert set(values) == {0, 1, 2}  # integer keys: uniform over low..high, both ends included
    payloads = np.array([pert.draw(spec, d).payload_kg for d in range(400)])
    assert 0.0 <= payloads.min() and payloads.max() <= 15.0 and abs(payloads.mean() - 7.5) < 0.75


def test_common_random_numbers_give_identical_gain_sets_identical_rollouts():
    """The same gains twice in one evaluation (different chunk positions): every draw gives both the same
    metrics bit for bit, so gain sets are compared on identical conditions."""
    spec = pert.make_spec(3, 11, {"payload_kg": (0.0, 20.0), "joint_angle_noise_rad": 2e-4, "latency_steps": (0, 2)})
    layout = evaluate.program(evaluate.ScenarioKey("tecvp", "tripod", None, 1, 0.2), "mujoco", spec).layout
    flat = np.stack([layout.flatten(gains.table3_gains()), layout.flatten(gains.tuned_gains()),
                     layout.flatten(gains.tuned_gains())])
    e = evaluate.evaluate("tecvp", [config.Scenario(name="tripod", periods=1, duration_s=0.2)], [0.0], flat, 4,
                          backend="mujoco", perturbations=spec)
    assert list(e.draw) == [0, 1, 2] * 3
    for k in ("x_rmse_m", "z_rmse_m", "torque_rms_nm", "status"):
        assert np.array_equal(e.metrics[k][3:6], e.metrics[k][6:9]), k
        assert not np.array_equal(e.metrics[k][0:3], e.metrics[k][3:6]) or k == "status"
    assert len(set(e.metrics["z_rmse_m"][3:6])) == 3  # the three draws differ from one another


# ------------------------------------------------------------------------------------------------ model


def test_payload_raises_the_stance_torques_by_its_weight_share(mj_model):
    """20 kg at the torso's CoM, unknown to the controller, on the six stance legs of the settle phase: the
    feet carry 20 kg x g more (within 1 %), and each leg's hip and knee torques rise by J^T of its share."""
    spec = pert.make_spec(1, 0, {"payload_kg": 20.0})
    metrics, traj = _run_mujoco(mj_model, spec, [_nominal(spec), pert.draw(spec, 0)], 0.5)
    assert list(metrics["status"]) == [0, 0]
    window = slice(350, 500)  # after the integral has taken up the load
    load = traj.foot_force[:, window].mean(axis=1)  # (2, 6) N
    assert abs((load[1].sum() - load[0].sum()) - 20.0 * robot.GRAVITY) < 0.01 * 20.0 * robot.GRAVITY
    assert np.all(load[1] - load[0] > 0.1 * 20.0 * robot.GRAVITY / 6)  # every leg takes a share
    torque = traj.applied_torques[:, window, :12].mean(axis=1).reshape(2, 6, 2)
    q = traj.joint_angles[1, window].mean(axis=0)
    for leg in range(6):
        jac = np.asarray(kinematics.foot_jacobian(q[leg], PAPER_LENGTHS))
        expected = jac.T @ np.array([0.0, -(load[1, leg] - load[0, leg])])  # the leg pushes down harder
        assert np.allclose(torque[1, leg] - torque[0, leg], expected, rtol=0.05, atol=0.1), leg
    assert abs(traj.torso_pose[1, -1, 1] - traj.torso_pose[0, -1, 1]) < 1e-3  # and the torso holds its height


def _perturbed_model(mj_model, keys):
    spec = pert.make_spec(1, 0, keys)
    p = pert.draw(spec, 0)
    return pert.perturbed_mj_model(mj_model, p, pert.model_addresses(mj_model)), p


def test_payload_offset_moves_the_centre_of_mass_and_the_inertia(mj_model):
    model, p = _perturbed_model(mj_model, {"payload_kg": 10.0, "payload_offset_m": 0.2})
    t = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    m0 = mj_model.body_mass[t]
    assert np.isclose(model.body_mass[t], m0 + 10.0)
    offset = np.array([*p.payload_offset_m, 0.0])
    assert np.isclose(np.linalg.norm(offset), 0.2)
    assert np.allclose(model.body_ipos[t], mj_model.body_ipos[t] + 10.0 / (m0 + 10.0) * offset)
    reduced = m0 * 10.0 / (m0 + 10.0)  # parallel axes about the joint CoM
    expected = mj_model.body_inertia[t] + reduced * np.array([offset[1] ** 2, offset[0] ** 2, 0.04])
    assert np.allclose(model.body_inertia[t], expected)
    assert mj_model.body_mass[t] == m0  # the shared model is untouched


def test_friction_damping_armature_and_motor_strength_are_the_physics_of_a_step(mj_model):
    """Each model key through MuJoCo's own computations: the contact's friction coefficient, the damping
    force, the mass matrix's diagonal and the actuator force of a given command."""
    model, _ = _perturbed_model(mj_model, {"friction": 0.4, "joint_damping_scale": 3.0,
                                           "joint_armature_scale": 2.0, "motor_strength_scale": 0.7})
    sc = scenarios.make_scenario("tripod", mj_model=mj_model)
    for m, mu, damping, armature, strength in ((mj_model, 1.0, 1.0, 1.0, 1.0), (model, 0.4, 3.0, 2.0, 0.7)):
        d = mujoco.MjData(m)
        d.qpos[:] = rollout.initial_qpos(mj_model, sc.setup.plan)
        d.qpos[2] -= 0.001  # feet 1 mm into the ground: six contacts
        d.qvel[sc.setup.index.leg_qvel[0, 0]] = 0.5
        d.ctrl[:] = 10.0
        mujoco.mj_forward(m, d)
        assert d.ncon > 0 and np.allclose(d.contact.friction[:, 0], mu)
        dof = sc.setup.index.leg_qvel[0, 0]
        assert np.isclose(d.qfrc_damper[dof], -1.0 * damping * 0.5)  # the MJCF's 1 N m s/rad, scaled
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        nominal_full = np.zeros((m.nv, m.nv))
        d0 = mujoco.MjData(mj_model)
        d0.qpos[:] = d.qpos
        mujoco.mj_forward(mj_model, d0)
        mujoco.mj_fullM(mj_model, d0, nominal_full)
        assert np.isclose(full[dof, dof] - nominal_full[dof, dof], 0.2 * (armature - 1.0))
        assert np.allclose(d.actuator_force, 10.0 * strength)


def test_model_draws_keep_the_terrain_of_a_slope(mj_model):
    """A model draw on a 10 degree ramp: both backends' perturbed models keep the ramps where the terrain put
    them (a draw changes its own fields only), with the payload on top."""
    import jax.numpy as jnp
    from mujoco import mjx

    from tecvp_jax.model import terrain as terrain_lib

    sc = scenarios.make_scenario("wheeled_slope", "tecvp", slope_deg=10.0, mj_model=mj_model)
    ramps = sc.setup.index.ramp_geoms
    p = pert.draw(pert.make_spec(1, 0, {"payload_kg": 5.0, "friction": 0.7}), 0)
    sloped = backend_mujoco.terrain_model(mj_model, sc.terrain, ramps)
    model = pert.perturbed_mj_model(sloped, p, pert.model_addresses(mj_model))
    assert np.allclose(model.geom_pos[ramps], sloped.geom_pos[ramps]) and np.all(model.geom_pos[ramps][:, 2] == 0.0)
    assert np.allclose(model.geom_quat[ramps], sloped.geom_quat[ramps])
    t = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    assert np.isclose(model.body_mass[t], mj_model.body_mass[t] + 5.0)
    on_mjx = terrain_lib.apply_terrain(mjx.put_model(mj_model), sc.terrain, ramps)
    on_mjx = pert.perturbed_mjx_model(on_mjx, jax.tree.map(jnp.asarray, p), pert.model_addresses(mj_model))
    assert np.allclose(np.asarray(on_mjx.geom_pos)[ramps], sloped.geom_pos[ramps], atol=1e-6)
    assert np.allclose(np.asarray(on_mjx.geom_friction)[:, 0], 0.7)


def test_link_length_errors_move_the_physical_feet_only(mj_model):
    """+1 cm thigh and -2 cm shank on one leg: with straight legs its foot hangs 1 cm higher in the physics;
    the controller's kinematics keep L1 and L2."""
    spec = pert.make_spec(1, 0, {"link_length_error_m": 0.0})
    p = pert.draw(spec, 0)._replace(link_length_error_m=np.array([[0.01, -0.02]] + [[0.0, 0.0]] * 5))
    model = pert.perturbed_mj_model(mj_model, p, pert.model_addresses(mj_model))
    heights = []
    for m in (mj_model, model):
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)  # qpos0: straight legs
        heights.append([d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{n}_foot")][2]
                        for n in robot.LEG_NAMES])
    assert np.isclose(heights[1][0] - heights[0][0], 0.01, atol=1e-9)
    assert np.allclose(heights[1][1:], heights[0][1:])
    assert np.isclose(float(kinematics.foot_position(np.zeros(2), PAPER_LENGTHS)[1]), -(robot.paper_robot().lengths_m[0] + robot.paper_robot().lengths_m[1] + robot.paper_robot().lengths_m[2]), atol=1e-6)


# --------------------------------------------------------------------------------------------- sensing


def test_sensor_noise_has_the_configured_std_and_is_white():
    stds = {"joint_angle_noise_rad": 1e-3, "joint_rate_noise_rad_s": 0.05, "imu_attitude_noise_rad": 2e-3,
            "imu_rate_noise_rad_s": 0.02, "torso_position_noise_m": 0.003, "torso_velocity_noise_m_s": 0.01}
    spec = pert.make_spec(1, 0, stds)
    p = jax.tree.map(np.asarray, pert.as_batch([pert.draw(spec, 0)]))
    p = jax.tree.map(lambda x: x[0], p)
    qpos = np.array(robot.load_mj_model().qpos0, np.float32)
    qpos[3:7] = [np.cos(0.05), np.sin(0.05), 0.0, 0.0]  # rolled 0.1 rad
    obs = rollout.observation_from_state(qpos, np.zeros(robot.load_mj_model().nv, np.float32),
                                         robot.model_index(robot.load_mj_model()))
    sense = jax.jit(jax.vmap(lambda step: pert.sensed_observation(obs, p, step, spec)))
    seen = sense(np.arange(4000))
    angle = np.asarray(seen.joint_angles - obs.joint_angles).reshape(4000, -1)
    rate = np.asarray(seen.joint_rates - obs.joint_rates).reshape(4000, -1)
    for err, std in ((angle, 1e-3), (rate, 0.05),
                     (np.asarray(seen.torso.com_position - obs.torso.com_position), 0.003),
                     (np.asarray(seen.torso.linear_velocity - obs.torso.linear_velocity), 0.01),
                     (np.asarray(seen.torso.angular_velocity - obs.torso.angular_velocity), 0.02),
                     (np.asarray(seen.torso.roll_pitch - obs.torso.roll_pitch), 2e-3)):
        assert np.allclose(err.std(axis=0), std, rtol=0.06), (std, err.std(axis=0))
        assert np.all(np.abs(err.mean(axis=0)) < 5 * std / np.sqrt(4000))  # 5 sigma over 17 channel means
        lag1 = np.mean(err[1:] * err[:-1], axis=0) / err.var(axis=0)
        assert np.all(np.abs(lag1) < 0.06)  # a fresh sample every step
    assert np.all(angle[0] != angle[1])


def test_noise_uniforms_stay_inside_the_open_unit_interval_so_every_normal_is_finite():
    """The top 24 bits all ones gave 1 - 2^-25, which float32 rounds to 1.0, and the normal quantile of 1.0
    is NaN: draw 7 of seed 3 read it at step 2120 (IMU channel 25) and its wheeled rollout went non-finite."""
    bits = np.array([0, 255, 256, 0xFFFFFEFF, 0xFFFFFF00, 0xFFFFFFFF], np.uint32)
    uniform = np.asarray(pert.uniform_from_bits(bits), np.float64)
    assert np.all((uniform > 0.0) & (uniform < 1.0)), uniform
    normals = np.asarray(pert.normal_quantile(pert.uniform_from_bits(bits)))
    assert np.all(np.isfinite(normals)) and normals[-1] > 5.0 and normals[0] < -5.0, normals
    spec = pert.make_spec(32, 3, {"joint_angle_noise_rad": 2e-4})
    key = np.asarray(pert.draw(spec, 7).noise_key)
    n = np.asarray(jax.vmap(lambda s: pert.step_normals(key, s, pert.NOISE_SIZE))(np.arange(2110, 2130)))
    assert np.all(np.isfinite(n)) and np.abs(n[10, 25]) > 5.0  # the clamped value: the far tail, not NaN


def test_encoders_quantise_the_joint_angles():
    spec = pert.make_spec(1, 0, {"encoder_resolution_rad": 0.01})
    p = jax.tree.map(lambda x: np.asarray(x)[0], pert.as_batch([pert.draw(spec, 0)]))
    model = robot.load_mj_model()
    qpos = np.array(model.qpos0, np.float32)
    index = robot.model_index(model)
    qpos[index.leg_qpos] = np.linspace(-1.0, 1.0, 12).reshape(6, 2) + 0.00123
    obs = rollout.observation_from_state(qpos, np.zeros(model.nv, np.float32), index)
    seen = np.asarray(pert.sensed_observation(obs, p, 0, spec).joint_angles)
    assert np.allclose(seen / 0.01, np.round(seen / 0.01), atol=1e-3)
    assert np.all(np.abs(seen - np.asarray(obs.joint_angles)) <= 0.005 + 1e-6)


# ---------------------------------------------------------------------------------------------- timing


@pytest.fixture(scope="module")
def timed(mj_model):
    """Three draws on C MuJoCo, every step recorded: 1 step of latency; 3 steps; a 4-step control period.
    The torso position noise is on so that the metrics' true-state bookkeeping is tested too."""
    spec = pert.make_spec(3, 0, {"latency_steps": (0, 3), "control_period_steps": (1, 4),
                                 "torso_position_noise_m": 0.002})
    base = pert.draw(spec, 0)
    draws = [base._replace(latency_steps=np.asarray(1), control_period_steps=np.asarray(1)),
             base._replace(latency_steps=np.asarray(3), control_period_steps=np.asarray(1)),
             base._replace(latency_steps=np.asarray(0), control_period_steps=np.asarray(4))]
    return _run_mujoco(mj_model, spec, draws, 0.2)


def test_latency_shifts_the_applied_controls_by_exactly_its_steps(timed):
    _, traj = timed
    for b, lag in ((0, 1), (1, 3)):
        issued, applied = traj.torques[b], traj.applied_torques[b]
        assert np.array_equal(applied[lag:], issued[:-lag])
        assert np.array_equal(applied[:lag], np.repeat(issued[:1], lag, axis=0))  # the first command, held
        assert not np.array_equal(issued[lag:], issued[:-lag])  # the commands do change from step to step


def test_control_period_holds_the_torques_between_controller_runs(timed):
    _, traj = timed
    issued, applied = traj.torques[2], traj.applied_torques[2]
    assert np.array_equal(issued, applied)  # no latency on this draw
    blocks = issued.reshape(-1, 4, issued.shape[-1])
    assert np.all(blocks == blocks[:, :1])  # constant over each 4-step period
    assert np.all(np.any(blocks[1:, 0] != blocks[:-1, 0], axis=-1))  # and recomputed at every period


def test_metrics_and_records_keep_the_true_state(timed, mj_model):
    """The controller read a noisy torso position; the recorded pose is the true one of the recorded qpos."""
    _, traj = timed
    index = robot.model_index(mj_model)
    for k in (0, 50, 199):
        true = rollout.observation_from_state(traj.qpos[0, k].astype(np.float32), np.zeros(mj_model.nv, np.float32),
                                              index)
        assert np.allclose(traj.torso_pose[0, k, :2], [true.torso.com_position[0], true.torso.com_position[2]],
                           atol=1e-6)


# ------------------------------------------------------------------------------------ push and terrain


def test_push_forces_ahead_are_the_steps_own():
    """The mujoco backend reads the push of PUSH_AHEAD_STEPS steps at once (``push_forces``): row j of the
    block from step k is ``push_force`` at step k + j, bit for bit, for a push that spans two blocks."""
    spec = pert.make_spec(1, 3, {"push": {"force_n": 80.0, "duration_s": 0.011, "time_s": 0.0205}})
    draws = [pert.draw(spec, 0)._replace(push_direction_rad=np.asarray(h)) for h in (0.3, 2.0)]
    p = jax.tree.map(jax.numpy.asarray, pert.as_batch(draws))
    block = jax.jit(jax.vmap(lambda d, k: pert.push_forces(d, k, 25, robot.paper_robot().control_dt_s), in_axes=(0, None)))
    one = jax.jit(jax.vmap(lambda d, k: pert.push_force(k * robot.paper_robot().control_dt_s, d), in_axes=(0, None)))
    ahead = np.concatenate([np.asarray(block(p, np.int32(k))) for k in (0, 25)], axis=1)
    own = np.stack([np.asarray(one(p, jax.numpy.int32(k))) for k in range(50)], axis=1)
    assert np.array_equal(ahead, own)
    on = np.flatnonzero(np.linalg.norm(ahead[0], axis=1) > 0)
    assert on[0] == 21 and on[-1] == 31  # [20.5 ms, 31.5 ms): steps 21-31, across the blocks' boundary at 25
    assert np.allclose(np.linalg.norm(ahead[:, on], axis=-1), 80.0)


def test_push_moves_the_torso_the_way_it_pushes(mj_model):
    """300 N for 0.2 s along +x, +y and 135 deg: against the unpushed robot, the torso is displaced with the
    sign of each component of the force, and nothing differs before the push starts. (The stance legs
    regulate x and resist; y, which TeCVP leaves uncontrolled, gives more.)"""
    spec = pert.make_spec(1, 5, {"push": {"force_n": 300.0, "duration_s": 0.2, "time_s": 0.1}})
    base = pert.draw(spec, 0)
    headings = (0.0, np.pi / 2, 0.75 * np.pi)
    draws = [base._replace(push_force_n=np.asarray(0.0))] + [base._replace(push_direction_rad=np.asarray(h))
                                                             for h in headings]
    sc = scenarios.make_scenario("tripod", "tecvp", periods=1, mj_model=mj_model, duration_s=0.3)
    run = backend_mujoco.MujocoRollout(mj_model, sc.setup, 0.3, record_every=1, perturbations=spec)
    _, traj = run.run(_stack([gains.tuned_gains()] * 4), _stack([sc.terrain] * 4), pert.as_batch(draws))
    moved = traj.qpos[1:, -1, :2] - traj.qpos[0, -1, :2]
    for b, h in enumerate(headings):
        force = np.array([np.cos(h), np.sin(h)])
        assert np.array_equal(traj.qpos[0, :100], traj.qpos[1 + b, :100])
        assert moved[b] @ force > 0.001, (h, moved[b])
        for axis in (0, 1):
            if abs(force[axis]) > 0.2:
                assert np.sign(moved[b, axis]) == np.sign(force[axis]), (h, moved[b])
    assert abs(moved[0, 1]) < 0.1 * abs(moved[0, 0]) and abs(moved[1, 0]) < 0.1 * abs(moved[1, 1])


def test_heightfield_raises_the_contact_points(mj_model):
    """A 3 cm rough ground: after one tripod period the stance feet rest on the bumps, each at the field's
    height under it (within 3 mm), not at the flat ground's 0."""
    spec = pert.make_spec(1, 2, {"terrain_roughness_m": 0.03, "terrain_wavelength_m": 0.3})
    model = robot.load_mj_model(heightfield=pert.heightfield_kwargs(spec))
    sc = scenarios.make_scenario("tripod", "tecvp", periods=1, mj_model=model)
    spots = pert.start_contacts_xy(model, rollout.initial_qpos(model, sc.setup.plan))
    p = pert.draw(spec, 0, spots)
    run = backend_mujoco.MujocoRollout(model, sc.setup, None, record_every=50, perturbations=spec)
    metrics, traj = run.run(_stack([gains.tuned_gains()]), _stack([sc.terrain]), pert.as_batch([p]))
    assert metrics["status"][0] == 0
    physical = pert.perturbed_mj_model(model, p, pert.model_addresses(model))
    d = mujoco.MjData(physical)
    d.qpos[:] = traj.qpos[0, -1]
    mujoco.mj_forward(physical, d)
    nrow, ncol = pert.hfield_shape()
    field = p.terrain_heights.reshape(nrow, ncol) * spec.max_roughness_m
    xs = pert.HFIELD_CENTRE_X_M + np.linspace(-pert.HFIELD_HALF_X_M, pert.HFIELD_HALF_X_M, ncol)
    ys = np.linspace(-pert.HFIELD_HALF_Y_M, pert.HFIELD_HALF_Y_M, nrow)
    from scipy.interpolate import RegularGridInterpolator

    height_at = RegularGridInterpolator((ys, xs), field)
    bottoms, under = [], []
    for name in robot.LEG_NAMES:
        gid = mujoco.mj_name2id(physical, mujoco.mjtObj.mjOBJ_GEOM, f"{name}_foot")
        x, y, z = d.geom_xpos[gid]
        bottoms.append(z - robot.paper_robot().foot_radius_m)
        under.append(float(height_at([y, x])[0]))
    bottoms, under = np.array(bottoms), np.array(under)
    assert np.all(np.abs(bottoms - under) < 0.003), (bottoms, under)
    assert under.max() > 0.005  # some foot stands on a bump
    assert field.max() == pytest.approx(0.03) and field.min() == 0.0


# ------------------------------------------------------------------ sweeps, compilations, backends


def _sweep_config(tmp_path, backend, name="psweep"):
    raw = yaml.safe_load(open(os.path.join(DATA, "tiny_sweep.yaml")))
    raw.update({"name": name, "backend": backend, "batch_size": 8,
                "objective": {"aggregate": {"method": "cvar", "alpha": 0.5}, "min_success_rate": 0.5},
                "perturbations": {"samples": 3, "seed": 4, "payload_kg": {"low": 0, "high": 15},
                                  "latency_steps": {"low": 0, "high": 2}, "joint_angle_noise_rad": 1.0e-4,
                                  "friction": {"low": 0.5, "high": 1.0},
                                  "push": {"force_n": 60, "duration_s": 0.05, "time_s": 0.1}}})
    path = tmp_path / f"{name}_{backend}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def _sweep(path, out):
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(["sweep", path, "--out", str(out), "--quiet"]) == 0
    import json

    return json.load(open(os.path.join(out, "summary.json")))


@pytest.mark.parametrize("backend", ["mujoco", "mjx"])
def test_a_perturbed_sweep_compiles_once_per_scenario_and_ranks_by_survival(tmp_path, backend):
    summary = _sweep(_sweep_config(tmp_path, backend), tmp_path / "a")
    assert summary["compilations"] == {"tripod": 1}
    assert summary["rollouts"] == 10 * 3 and summary["perturbations"]["samples"] == 3
    rates = [entry["success_rate"] for entry in summary["top"]]
    meets = [r >= 0.5 for r in rates]
    assert meets == sorted(meets, reverse=True)  # every set that meets min_success_rate ranks first
    assert summary["gain_sets_meeting_min_success_rate"] == sum(meets)
    import csv

    rows = list(csv.DictReader(open(tmp_path / "a" / "results.csv")))
    assert [int(r["draw"]) for r in rows[:6]] == [0, 1, 2] * 2
    for g in {r["gain_set"] for r in rows}:
        mine = [r for r in rows if r["gain_set"] == g]
        objective = risk.aggregate([float(r["objective"]) for r in mine], "cvar", 0.5)
        assert float(mine[0]["gain_set_objective"]) == pytest.approx(objective, rel=1e-5)
        assert float(mine[0]["gain_set_success_rate"]) == pytest.approx(np.mean([r["status"] == "ok" for r in mine]))
    if backend == "mujoco":  # deterministic: the same config and seed, the same file bit for bit
        _sweep(_sweep_config(tmp_path, backend), tmp_path / "b")
        assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()


# The two engines' heightfield contacts differ: on this 1 cm rough ground the torso x of the second draw leads or
# lags by up to 3.9 mm (mujoco 4.0.1 / mujoco-mjx 3.17.0) or 9.9 mm (4.2.0 / 4.2.0) while the feet land, and the gap
# closes again (0.07 mm at 1 s); the same draws without the rough ground agree to 0.01 mm (issue 29, measured)
@pytest.mark.locked
def test_backends_agree_on_a_seeded_draw(mj_model):
    """Model, timing, push and rough-ground draws (no sensor noise, which would decorrelate the two float
    precisions): torso x, z and pitch of MJX and C MuJoCo within the bounds of test_backends.py."""
    spec = pert.make_spec(2, 9, {"payload_kg": (5.0, 15.0), "payload_offset_m": 0.05, "friction": (0.5, 0.9),
                                 "joint_damping_scale": (0.5, 2.0), "motor_strength_scale": (0.85, 1.0),
                                 "link_length_error_m": (-0.003, 0.003), "latency_steps": (1, 2),
                                 "control_period_steps": (1, 2), "terrain_roughness_m": 0.01,
                                 "push": {"force_n": 80.0, "duration_s": 0.1, "time_s": (0.2, 0.6)}})
    model = robot.load_mj_model(heightfield=pert.heightfield_kwargs(spec))
    sc = scenarios.make_scenario("tripod", "tecvp", periods=1, mj_model=model, duration_s=1.0)
    spots = pert.start_contacts_xy(model, rollout.initial_qpos(model, sc.setup.plan))
    draws = pert.draws(spec, [0, 1], spots)
    g, t = _stack([gains.tuned_gains()] * 2), _stack([sc.terrain] * 2)
    run = rollout.make_rollout(model, sc.setup, 1.0, record_every=10, perturbations=spec)
    _, mjx_traj = jax.jit(jax.vmap(run.run))(g, t, draws)
    _, traj = backend_mujoco.MujocoRollout(model, sc.setup, 1.0, record_every=10, perturbations=spec).run(g, t, draws)
    mine, theirs = traj.torso_pose, np.asarray(mjx_traj.torso_pose)
    assert mine[0, -1, 0] - mine[0, 0, 0] > 0.02  # it walked
    gap = np.abs(mine - theirs)
    assert np.max(gap[..., 0]) <= 0.012 and np.max(gap[:, -1, 0]) <= 0.001  # x: while the feet land; at the end
    for axis in (1, 3):
        assert np.max(gap[..., axis]) <= 0.005, axis
    assert np.array_equal(traj.applied_torques[:, :5] == 0, np.asarray(mjx_traj.applied_torques)[:, :5] == 0)


# ----------------------------------------------------------------------------------------- config


BAD = [
    ({"samples": 0}, "perturbations.samples: must be >= 1"),
    ({"payload_kg": 5}, "perturbations.samples: is missing"),
    ({"samples": 2, "latency_steps": 1.5}, "perturbations.latency_steps: must be an integer"),
    ({"samples": 2, "friction": {"low": 1.0, "high": 0.5}}, "perturbations.friction: low 1 must not exceed high"),
    ({"samples": 2, "friction": {"low": 1.0}}, "perturbations.friction.high: is missing"),
    ({"samples": 2, "payload_kg": -1}, "perturbations.payload_kg: must be >= 0"),
    ({"samples": 2, "gravity": 1}, "perturbations.gravity: unknown key; allowed: samples, seed, payload_kg"),
    ({"samples": 2, "push": {"duration_s": 1}}, "perturbations.push.force_n: is missing"),
    ({"samples": 2, "push": {"force_n": 1, "angle": 3}}, "perturbations.push.angle: unknown key"),
    ({"samples": 2, "terrain_wavelength_m": 1}, "perturbations.terrain_wavelength_m: needs terrain_roughness_m"),
    ({"samples": 2, "joint_rate_noise_rad_s": "loud"}, "perturbations.joint_rate_noise_rad_s: must be a number"),
    ({"samples": 2, "control_period_steps": 0}, "perturbations.control_period_steps: must be >= 1"),
]


@pytest.mark.parametrize("section,expected", BAD)
def test_bad_perturbations_are_refused_in_one_line(tmp_path, section, expected):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"perturbations": section}))
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["sweep", str(path), "--out", str(tmp_path / "never")])
    lines = err.getvalue().strip().splitlines()
    assert code == cli.EXIT_BAD_INPUT and len(lines) == 1 and expected in lines[0], lines
    assert not (tmp_path / "never").exists()


def test_risk_settings_need_perturbations_and_are_validated():
    with pytest.raises(config.ConfigError, match="objective.aggregate: applies to perturbed runs only"):
        experiment.validate({"objective": {"aggregate": {"method": "cvar"}}}, "x")
    base = {"perturbations": {"samples": 2, "payload_kg": 1}}
    with pytest.raises(config.ConfigError, match="objective.aggregate.method: unknown value 'median'"):
        experiment.validate({**base, "objective": {"aggregate": {"method": "median"}}}, "x")
    with pytest.raises(config.ConfigError, match="objective.aggregate.alpha: must be > 0"):
        experiment.validate({**base, "objective": {"aggregate": {"method": "cvar", "alpha": 0}}}, "x")
    cfg = experiment.validate(base, "x").config
    assert cfg.objective.min_success_rate == 1.0 and cfg.objective.aggregate.method == "mean"
    assert "aggregate" not in experiment.validate({"name": "nominal"}, "x").config.objective.as_spec()  # as before


def test_risk_aggregates_and_ranking():
    values = np.array([1.0, 5.0, 2.0, 9.0])
    assert risk.aggregate(values, "mean") == 4.25 and risk.aggregate(values, "worst") == 9.0
    assert risk.aggregate(values, "cvar", 0.5) == 7.0  # the worst half
    assert risk.aggregate(values, "cvar", 0.2) == 9.0 and risk.aggregate(values, "cvar", 1.0) == 4.25
    assert risk.aggregate([1.0, np.nan], "worst") == np.inf
    order = risk.rank_order(np.array([0.1, 0.2, 0.05, 0.3]), np.array([1.0, 1.0, 0.5, 0.75]), 0.9)
    assert list(order) == [0, 1, 3, 2]  # the two that survive every draw, then by success rate
