"""The controllers' torques are finite for every observation within physical ranges (issue 18): any attitude
(fallen and upside down included), body rates up to 100 rad/s, velocities up to 20 m/s, joints anywhere in
their range, sensor noise on top, every scenario's reference at any time (every leg mode), any positive gains.

One compiled function per controller (jit), drawn over by hypothesis; ``tecvp_jax.testing`` builds the inputs.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tecvp_jax import testing as tt
from tecvp_jax.control import controllers as ctl
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.model import robot
from tecvp_jax.model import robot as _robot_mod

PAPER_LENGTHS = _robot_mod.paper_robot().lengths_m  # (l0, l1, l2) of the paper robot [m]

PARAMS = gains_lib.ControlParams()
EXAMPLES = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                    derandomize=True)


@jax.jit
def _tecvp(obs, ref, integral, gains):
    state = ctl.ControllerState(integral, jnp.zeros(6, jnp.int32))  # every leg "entered" its mode: both paths run
    torques, new_state = ctl.tecvp_control(obs, ref, state, gains, PARAMS)
    kept, kept_state = ctl.tecvp_control(obs, ref, new_state, gains, PARAMS)  # and the step after, mode kept
    return torques, kept, new_state.velocity_error_integral, kept_state.velocity_error_integral


@jax.jit
def _vmc(obs, ref):
    state = ctl.ControllerState(jnp.zeros((6, 2), jnp.float32), ref.leg_mode)
    return ctl.vmc_control(obs, ref, state, gains_lib.table4_gains(), PARAMS, 57.8 * robot.GRAVITY)[0]


integrals = st.lists(st.floats(-1.0, 1.0, width=32), min_size=12, max_size=12).map(
    lambda v: np.asarray(v, np.float32).reshape(6, 2))


@EXAMPLES
@given(obs=tt.observations(), ref=tt.references(), noise=tt.sensor_noise(), step=st.integers(0, 2**31 - 1),
       seed=st.integers(0, 2**31 - 1), integral=integrals, gains=tt.gain_sets())
def test_tecvp_torques_are_finite_over_the_physical_ranges(obs, ref, noise, step, seed, integral, gains):
    sensed = tt.sensed(obs, noise, step, seed)
    for name, value in zip(("torques", "next torques", "integral", "next integral"),
                           _tecvp(sensed, ref, integral, gains)):
        assert np.all(np.isfinite(np.asarray(value))), (name, value)


@EXAMPLES
@given(obs=tt.observations(), ref=tt.references(), noise=tt.sensor_noise(), step=st.integers(0, 2**31 - 1))
def test_vmc_torques_are_finite_over_the_physical_ranges(obs, ref, noise, step):
    torques = np.asarray(_vmc(tt.sensed(obs, noise, step), ref))
    assert np.all(np.isfinite(torques)), torques


def test_builders_give_the_standing_robot_and_its_plan():
    """The default observation is the robot standing still at its legged height with feet on the ground
    (forward kinematics of the built joints), and the built reference is the plan's (stance legs at t = 0)."""
    obs = tt.observation()
    np.testing.assert_allclose(np.asarray(obs.torso.com_position), [0.0, 0.0, robot.paper_robot().legged_com_height_m], atol=1e-6)
    np.testing.assert_allclose(np.asarray(obs.torso.roll_pitch), 0.0, atol=1e-7)
    from tecvp_jax.model import kinematics

    feet = np.asarray(kinematics.foot_position(obs.joint_angles, PAPER_LENGTHS))
    # frame H sits H_Z_IN_C above frame C's origin, which is TORSO_COM_IN_C above the CoM
    ground_in_h = -(robot.paper_robot().legged_com_height_m - robot.paper_robot().torso_com_in_c_m[2] + robot.paper_robot().hip_z_in_c_m) + robot.paper_robot().foot_radius_m
    np.testing.assert_allclose(feet[:, 1], ground_in_h, atol=1e-5)
    ref = tt.reference("tripod", 0.0)
    assert np.all(np.asarray(ref.leg_mode) == ctl.STANCE)
    ref = tt.reference("switching", 2.5)
    assert np.any(np.asarray(ref.leg_mode) == ctl.WHEEL)
    pitched = tt.torso_state(pitch_rad=0.3, roll_rad=-0.2)
    np.testing.assert_allclose(np.asarray(pitched.roll_pitch), [-0.2, 0.3], atol=1e-6)
