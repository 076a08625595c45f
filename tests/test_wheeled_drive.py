"""The active wheel's speed loop stays stable when the wheel slips (issue 18, docs/engineering.md).

A slipping wheel turns against its own inertia only, and at 1 kHz the loop torque = k (omega_ref - omega) is
then a discrete loop of gain k dt / I: the first k = 30 N m s/rad (2.4, above 2) chattered between the +-60 N m
limits on low friction; the default k = 10 (0.8) does not. Both on the same draw, C MuJoCo, 0.8 s."""

from __future__ import annotations

import glob
import os

import jax
import mujoco
import numpy as np
import pytest

from tecvp_jax.control import gains
from tecvp_jax.model import robot, robot_file
from tecvp_jax.sim import backend_mujoco, scenarios
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.tuning import evaluate as ev

DURATION_S = 0.8


def _wheel_commands(drive_gain: float, drive_position_gain: float):
    spec = pert.make_spec(1, 0, {"friction": 0.4})
    model = ev.mj_model(spec)
    params = gains.ControlParams(drive_gain=drive_gain, drive_position_gain=drive_position_gain)
    sc = scenarios.make_scenario("wheeled_slope", variant="all", slope_deg=0.0, params=params, mj_model=model,
                                 duration_s=DURATION_S)
    run = backend_mujoco.MujocoRollout(model, sc.setup, sc.duration_s, record_every=1, perturbations=spec)
    one = lambda tree: jax.tree.map(lambda x: np.asarray(x)[None], tree)  # noqa: E731
    spots = pert.start_contacts_xy(robot.contact_model(model, sc.setup.ramp_contacts), run.qpos0)
    metrics, traj = run.run(one(gains.tuned_gains()), one(sc.terrain), pert.draws(spec, [0], spots))
    return metrics, np.asarray(traj.torques)[0, :, 12]


def test_the_drive_loop_is_stable_on_a_slipping_wheel_and_was_not_at_the_first_gain():
    assert gains.ControlParams().drive_gain * robot.paper_robot().control_dt_s / 0.0125 < 2.0  # the default's discrete loop gain
    metrics, command = _wheel_commands(gains.ControlParams().drive_gain,
                                                gains.ControlParams().drive_position_gain)
    assert metrics["torque_saturated_fraction"][0] == 0.0
    assert np.max(np.abs(command)) < robot.paper_robot().wheel_torque_nm
    assert not metrics["fell"][0]
    old, old_command = _wheel_commands(30.0, 2.0)
    assert old["torque_saturated_fraction"][0] > 0.05  # the chatter between its limits
    assert np.max(np.abs(old_command)) > robot.paper_robot().wheel_torque_nm


def _robot_files():
    here = os.path.dirname(os.path.abspath(__file__))
    shipped = [os.path.join(here, "..", "configs", "robots", n) for n in ("paper_hexapod.yaml", "compact_hexapod.yaml",
                                                                          "large_hexapod.yaml")]
    drawn = sorted(glob.glob(os.path.join(here, "data", "robots", "*.yaml")))
    return shipped + drawn


def test_every_robots_drive_loop_has_the_paper_robots_discrete_gain_whatever_its_control_period():
    """k dt / I of the drive loop on a free wheel, I its compiled model's (the wheel's rotational inertia about
    its axle plus the joint's armature), is the paper robot's 0.8 on every committed robot (2 is unstable without
    delay, 2 sin(pi / 6) = 1 with one period of it), the 2 ms robot's included."""
    seen_periods, paper = set(), None
    for path in _robot_files():
        try:
            r = robot.Robot.load(path)
        except robot_file.RobotError:  # refused for its motors (tests/test_design_space.py)
            continue
        m = r.mj_model()
        wheel = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "active_wheel")
        body = m.jnt_bodyid[wheel]
        axis = int(np.argmax(np.abs(m.jnt_axis[wheel])))
        inertia = m.body_inertia[body][axis] + m.dof_armature[m.jnt_dofadr[wheel]]
        loop_gain = gains.default_params(r).drive_gain * r.control_dt_s / inertia
        paper = loop_gain if paper is None else paper
        assert loop_gain == pytest.approx(paper, rel=1e-5), path
        seen_periods.add(r.control_dt_s)
    assert seen_periods == {0.001, 0.002}
