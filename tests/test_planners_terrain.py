import jax.numpy as jnp
import numpy as np
import pytest

from tecvp_jax.control import controllers as ctl
from tecvp_jax.control import planners
from tecvp_jax.model import robot, terrain


def test_quintic_and_bump_boundary_conditions():
    for fn, end in ((planners.quintic, 1.0), (planners.accelerate, 1.0)):
        s0, d0 = fn(jnp.asarray(0.0))
        s1, _ = fn(jnp.asarray(1.0))
        assert float(s0) == 0 and float(d0) == 0 and float(s1) == pytest.approx(end)
    _, d1 = planners.quintic(jnp.asarray(1.0))
    assert float(d1) == 0
    b0, db0 = planners.lift_bump(jnp.asarray(0.0))
    bh, _ = planners.lift_bump(jnp.asarray(0.5))
    assert float(b0) == 0 and float(db0) == 0 and float(bh) == pytest.approx(1.0)


def test_tripod_plan_groups_and_torso_advance():
    plan = planners.tripod_plan(567.0, periods=2, step_length=0.12)
    assert plan.total_time == pytest.approx(4.5)
    ref = planners.reference_at(plan, 1.0)
    assert list(np.where(np.asarray(ref.leg_mode) == ctl.SWING)[0]) == sorted(robot.GROUP_A)
    ref = planners.reference_at(plan, 2.0)
    assert list(np.where(np.asarray(ref.leg_mode) == ctl.SWING)[0]) == sorted(robot.GROUP_B)
    assert float(planners.reference_at(plan, 4.5).torso_pose[0]) == pytest.approx(0.24, abs=1e-5)
    # swing feet lift by the swing height at mid-phase
    ref = planners.reference_at(plan, 1.0)
    assert float(ref.foot_position[robot.MF, 1] - planners.reference_at(plan, 0.5).foot_position[robot.MF, 1]) > 0.05


def test_switching_plan_sequence_matches_fig7():
    plan = planners.switching_plan(567.0, 0.001)
    mode = lambda t: np.asarray(planners.reference_at(plan, t).leg_mode)  # noqa: E731
    assert set(np.where(mode(0.5) == ctl.SWING)[0]) == set(robot.REAR_PAIR)
    assert set(np.where(mode(1.5) == ctl.SWING)[0]) == set(robot.FRONT_PAIR)
    assert set(np.where(mode(2.5) == ctl.SWING)[0]) == set(robot.END_PAIR)
    assert set(np.where(mode(3.5) == ctl.SWING)[0]) == set(robot.END_PAIR)
    assert set(np.where(mode(4.5) == ctl.SWING)[0]) == set(robot.FRONT_PAIR)
    assert set(np.where(mode(5.5) == ctl.SWING)[0]) == set(robot.REAR_PAIR)
    assert float(planners.reference_at(plan, 1.0).torso_pose[1]) == pytest.approx(robot.paper_robot().wheel_contact_com_height_m - 0.001)


def test_ramp_geometry_and_ground_height():
    ter = terrain.make_terrain("one_side", 10.0, 1.0)
    pos, quat = terrain.ramp_geom_poses(ter)
    normal_x = 2 * (quat[0, 1] * quat[0, 3] + quat[0, 0] * quat[0, 2])  # z axis of the plane, x component
    assert float(normal_x) == pytest.approx(-np.sin(np.deg2rad(10.0)), rel=1e-5)
    assert float(pos[1, 2]) == terrain.PARKED_Z and float(pos[0, 2]) == 0.0
    assert float(terrain.ground_height(2.0, ter, 0)) == pytest.approx(np.tan(np.deg2rad(10.0)), rel=1e-5)
    assert float(terrain.ground_height(2.0, ter, 1)) == 0.0


@pytest.mark.parametrize("variant,slope,field", [("bogus", 5.0, "variant"), ("all", -1.0, "slope_deg"),
                                                 ("all", float("nan"), "slope_deg"), ("all", 45.0, "slope_deg")])
def test_terrain_refuses_bad_input(variant, slope, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        terrain.make_terrain(variant, slope, 1.0)
