"""The C-MuJoCo backend against MJX on the same closed loop (the tripod fixture of conftest)."""

import jax
import numpy as np
import pytest

from tecvp_jax.control import gains
from tecvp_jax.model import robot
from tecvp_jax.sim import backend_mujoco, scenarios

TUNED = 0


@pytest.fixture(scope="module")
def tripod_on_mujoco(mj_model):
    """The first second of conftest's tripod (2 periods, flat) on C MuJoCo, tuned gains and a NaN set."""
    sc = scenarios.make_scenario("tripod", "tecvp", periods=2, mj_model=mj_model, duration_s=1.0)
    tuned = gains.tuned_gains()
    broken = tuned._replace(stance=tuned.stance._replace(K=tuned.stance.K * np.nan))
    batch = jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), tuned, broken)
    terrains = jax.tree.map(lambda x: np.stack([np.asarray(x)] * 2), sc.terrain)
    run = backend_mujoco.MujocoRollout(mj_model, sc.setup, sc.duration_s, record_every=10)
    metrics, traj = run.run(batch, terrains)
    return metrics, traj, run


def test_backends_agree_on_one_second_of_tripod(tripod_tecvp, tripod_on_mujoco):
    """Torso x and z within 5 mm and pitch within 0.005 rad at every recorded step (10 ms apart)."""
    mjx_metrics, mjx_traj = tripod_tecvp
    metrics, traj, _ = tripod_on_mujoco
    n = traj.time.shape[1]
    assert n == 100 and np.allclose(traj.time[TUNED], mjx_traj.time[TUNED, :n])
    mine, theirs = traj.torso_pose[TUNED], mjx_traj.torso_pose[TUNED, :n]
    assert mine[-1, 0] - mine[0, 0] > 0.02  # the torso walked (2.6 cm by 1 s): not two robots standing still
    assert np.max(np.abs(mine[:, 0] - theirs[:, 0])) <= 0.005
    assert np.max(np.abs(mine[:, 1] - theirs[:, 1])) <= 0.005
    assert np.max(np.abs(mine[:, 3] - theirs[:, 3])) <= 0.005
    assert not metrics["fell"][TUNED] and metrics["survival_fraction"][TUNED] == 1.0
    # the same feet carry the robot at the same instants
    assert np.array_equal(traj.foot_force[TUNED] > 0, mjx_traj.foot_force[TUNED, :n] > 0)


def test_mujoco_backend_flags_non_finite_controls_like_mjx(tripod_on_mujoco):
    """NaN gains: MJX carries the NaN into the state; C MuJoCo would zero the controls and walk on. The
    backend marks such an environment dead at once, so it is non-finite with no standing step."""
    metrics, _, run = tripod_on_mujoco
    assert metrics["nonfinite"][1] and metrics["fell"][1] and metrics["survival_fraction"][1] == 0.0
    assert np.isfinite(metrics["x_rmse_m"][1])
    assert run.warnings == 0  # its controls were zeroed before MuJoCo saw them


def test_terrain_models_pose_the_ramps(mj_model):
    """Per-environment models carry their own ramps; a flat scenario's model has no ramp contacts."""
    sc = scenarios.make_scenario("wheeled_slope", "tecvp", slope_deg=10.0, mj_model=mj_model)
    model = backend_mujoco.terrain_model(mj_model, sc.terrain, sc.setup.index.ramp_geoms)
    normal_x = []
    for g in sc.setup.index.ramp_geoms:
        w, x, y, z = model.geom_quat[g]
        normal_x.append(2 * (x * z + w * y))  # x component of the plane's rotated z axis
        assert model.geom_pos[g][2] == 0.0
    assert np.allclose(normal_x, -np.sin(np.deg2rad(10.0)), atol=1e-6)
    flat = robot.contact_model(mj_model, scenarios.make_scenario("tripod", mj_model=mj_model).setup.ramp_contacts)
    assert all(flat.geom_conaffinity[g] == 0 for g in sc.setup.index.ramp_geoms)
    assert mj_model.geom_conaffinity[sc.setup.index.ramp_geoms[0]] != 0  # the shared model is untouched
