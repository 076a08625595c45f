"""Closed-loop physics tests in MJX: physical outcomes of the paper's three simulations (Section 5).

Each scenario is compiled once per session (conftest) and batched over gain sets or terrains."""

import numpy as np

from tests.conftest import WHEELED_CASES

TUNED, TABLE3 = 0, 1


def _at(traj, t, batch=0):
    return int(np.argmin(np.abs(traj.time[batch] - t)))


def test_tripod_tecvp_tracks_the_torso_reference(tripod_tecvp):
    m, _ = tripod_tecvp
    assert not m["fell"][TUNED]
    assert m["x_rmse_m"][TUNED] <= 0.01
    assert m["z_rmse_m"][TUNED] <= 0.005
    assert m["roll_max_abs_rad"][TUNED] <= 0.02 and m["pitch_max_abs_rad"][TUNED] <= 0.02
    assert m["progress_ratio"][TUNED] >= 0.9


def test_tripod_alternates_support_groups(tripod_tecvp):
    _, traj = tripod_tecvp
    group_a, group_b = [1, 3, 5], [4, 0, 2]
    mid_first, mid_second = _at(traj, 1.0), _at(traj, 2.0)  # A swings in 0.5-1.5 s, B in 1.5-2.5 s
    feet = traj.foot_force[TUNED]
    assert np.all(feet[mid_first, group_a] == 0) and np.all(feet[mid_first, group_b] > 50)
    assert np.all(feet[mid_second, group_b] == 0) and np.all(feet[mid_second, group_a] > 50)


def test_table3_stance_gains_are_unstable_on_this_robot(tripod_tecvp):
    """The paper's Table 3 stance gains fail the stability bound n Kd (Kd K + Kk) > m Kk K (gains.py):
    the same compiled program as the tuned set, a different row of the batch."""
    m, _ = tripod_tecvp
    assert m["fell"][TABLE3] or m["z_rmse_m"][TABLE3] > 0.05


def test_tripod_vmc_walks(tripod_vmc):
    m, _ = tripod_vmc
    assert not m["fell"][0]
    assert m["progress_ratio"][0] >= 0.9
    assert m["x_rmse_m"][0] <= 0.02 and m["z_rmse_m"][0] <= 0.02


def test_switching_tecvp_leg_to_wheel_and_back(switching_both):
    m, traj = switching_both["tecvp"]
    assert not m["fell"][0]
    assert m["pitch_max_abs_rad"][0] <= 0.005 and m["roll_max_abs_rad"][0] <= 0.005  # Fig. 13
    wheeled = _at(traj, 2.99)  # last sample of leg-to-wheel: the wheels carry the robot
    assert traj.active_wheel_force[0, wheeled] > 50
    assert np.all(traj.knee_wheel_force[0, wheeled, [0, 2, 3, 5]] > 20)
    assert np.all(traj.foot_force[0, wheeled] == 0)
    legged = -1  # 6 s: the feet carry it
    assert np.all(traj.foot_force[0, legged] > 5)
    assert np.all(traj.knee_wheel_force[0, legged] == 0) and traj.active_wheel_force[0, legged] == 0


def test_switching_vmc_completes_without_falling(switching_both):
    m, traj = switching_both["vmc"]
    assert not m["fell"][0]
    assert np.all(traj.foot_force[0, -1, [0, 1, 2, 4]] > 5)  # the four legs that lifted the torso
    assert np.all(traj.knee_wheel_force[0, -1] == 0) and traj.active_wheel_force[0, -1] == 0


def test_wheeled_slope_keeps_the_active_wheel_down_on_every_variant(wheeled_batch):
    m, traj = wheeled_batch
    for i, (variant, slope) in enumerate(WHEELED_CASES):
        label = f"{variant} {slope} deg"
        assert not m["fell"][i], label
        assert m["active_wheel_contact_fraction"][i] == 1.0, label
        assert m["active_wheel_min_fz_n"][i] > 0, label
        assert m["passive_wheel_fz_min_n"][i] > 0, label
        assert m["progress_ratio"][i] >= 0.9, label


def test_wheeled_slope_climbs_onto_the_ramp(wheeled_batch):
    _, traj = wheeled_batch
    rise_all = traj.torso_pose[0, -1, 1] - traj.torso_pose[0, 0, 1]
    assert rise_all > 0.1  # all wheels on a 10 degree ramp: the torso rose with the active wheel
    rise_one_side = traj.torso_pose[1, -1, 1] - traj.torso_pose[1, 0, 1]
    assert abs(rise_one_side) < 0.02 and traj.torso_pose[1, -1, 2] > 0.1  # one side up: it rolls, not rises
    rise_5deg = traj.torso_pose[3, -1, 1] - traj.torso_pose[3, 0, 1]
    assert 0.3 * rise_all < rise_5deg < 0.7 * rise_all  # a slope of the batch is data, and it acts
