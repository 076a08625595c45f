"""What a unit test of a controller function needs: builders of observations, torso states, references and
controller states, and hypothesis strategies that draw them over the robot's physical ranges.

Install with the ``[testing]`` extra (``pip install "tecvp-jax[testing]"``: hypothesis and chex); the builders
need neither, the strategies need hypothesis. ``docs/testing.md`` shows a pytest example on eq. 8.

Builders (plain functions, SI units, float32 like the closed loop; every argument has a default that is the
robot standing in its legged posture):

    torso_state(position_m, roll_rad, pitch_rad, yaw_rad, linear_velocity_m_s, angular_velocity_rad_s)
    observation(torso, joint_angles_rad, joint_rates_rad_s, active_wheel_rate_rad_s)
    reference(scenario, time_s)              # the planner's reference of a scenario's plan at a time
    controller_state(torso, reference, stance_kk)
    sensed(observation, noise, step, seed)   # the observation as the perturbed robot's sensors read it

Strategies (``hypothesis.strategies`` objects; ``from tecvp_jax.testing import strategies as ts`` is not
needed, they live here):

    rotations()             any attitude (a uniformly random unit quaternion: fallen and upside down included)
    torso_states()          any attitude, |v| <= 20 m/s, |w| <= 100 rad/s, the CoM anywhere within 10 m
    joint_angles()          every joint anywhere in its range (6, 2)
    observations()          all of the above, joint rates up to 50 rad/s, the active wheel up to 200 rad/s
    references()            any scenario's reference at any time of its plan, every leg mode included
    sensor_noise()          noise stds up to 10x the robustness defaults, as ``sensed``'s ``noise`` argument
    gain_sets()             positive gains of every TeCVP family, log-uniform over 1e-2..1e6
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np

from tecvp_jax.control import controllers as ctl
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.control import planners
from tecvp_jax.model import kinematics, robot
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.sim import scenarios

MAX_SPEED_M_S = 20.0
MAX_BODY_RATE_RAD_S = 100.0
MAX_JOINT_RATE_RAD_S = 50.0
MAX_WHEEL_RATE_RAD_S = 200.0
MAX_POSITION_M = 10.0
NOISE_KEYS = pert.NOISE_KEYS
MAX_NOISE = {"joint_angle_noise_rad": 1e-2, "joint_rate_noise_rad_s": 1.0, "imu_attitude_noise_rad": 2e-2,
             "imu_rate_noise_rad_s": 0.5, "torso_position_noise_m": 0.05, "torso_velocity_noise_m_s": 0.2}


# ------------------------------------------------------------------------------------------------ builders

def rotation_from_euler(roll_rad=0.0, pitch_rad=0.0, yaw_rad=0.0) -> np.ndarray:
    """R_WC = Rz(yaw) Ry(pitch) Rx(roll) (the Z-Y-X convention of ``kinematics.roll_pitch_from_rotation``)."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll_rad), np.sin(roll_rad), np.cos(pitch_rad), np.sin(pitch_rad),
                              np.cos(yaw_rad), np.sin(yaw_rad))
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def torso_state(position_m=(0.0, 0.0, robot.paper_robot().legged_com_height_m), roll_rad=0.0, pitch_rad=0.0, yaw_rad=0.0,
                linear_velocity_m_s=(0.0, 0.0, 0.0), angular_velocity_rad_s=(0.0, 0.0, 0.0),
                rotation=None) -> ctl.TorsoState:
    """A measured torso state (world frame, SI); ``rotation`` (3, 3), if given, replaces the Euler angles."""
    rotation = rotation_from_euler(roll_rad, pitch_rad, yaw_rad) if rotation is None else np.asarray(rotation)
    rotation = jnp.asarray(rotation, jnp.float32)
    return ctl.TorsoState(com_position=jnp.asarray(position_m, jnp.float32), rotation=rotation,
                          roll_pitch=kinematics.roll_pitch_from_rotation(rotation),
                          linear_velocity=jnp.asarray(linear_velocity_m_s, jnp.float32),
                          angular_velocity=jnp.asarray(angular_velocity_rad_s, jnp.float32))


def stance_joint_angles() -> np.ndarray:
    """(6, 2) [hip, knee] of the legged standing posture [rad]."""
    return np.asarray(planners.stance_joints(robot.paper_robot().legged_com_height_m), np.float64)


def observation(torso: ctl.TorsoState | None = None, joint_angles_rad=None, joint_rates_rad_s=None,
                active_wheel_rate_rad_s=0.0) -> ctl.Observation:
    """What the controller measures (``controllers.Observation``): by default the robot standing still."""
    torso = torso_state() if torso is None else torso
    q = stance_joint_angles() if joint_angles_rad is None else joint_angles_rad
    qd = np.zeros((6, 2)) if joint_rates_rad_s is None else joint_rates_rad_s
    return ctl.Observation(torso=torso, joint_angles=jnp.asarray(q, jnp.float32).reshape(6, 2),
                           joint_rates=jnp.asarray(qd, jnp.float32).reshape(6, 2),
                           active_wheel_rate=jnp.asarray(active_wheel_rate_rad_s, jnp.float32))


@functools.lru_cache(maxsize=None)
def scenario_plan(name: str) -> planners.Plan:
    """The plan of one of the paper's scenarios (``tripod``: one period) for the nominal robot."""
    return scenarios.make_scenario(name, periods=1).setup.plan


def reference(scenario: str = "tripod", time_s: float = 0.0) -> ctl.Reference:
    """The planner's reference (``controllers.Reference``) of ``scenario``'s plan at ``time_s`` [s]."""
    return planners.reference_at(scenario_plan(scenario), jnp.float32(time_s))


def controller_state(torso: ctl.TorsoState | None = None, ref: ctl.Reference | None = None,
                     stance_kk=None) -> ctl.ControllerState:
    """TeCVP's memory at the start of a run: each stance leg already carries its planned load."""
    torso = torso_state() if torso is None else torso
    ref = reference() if ref is None else ref
    kk = gains_lib.tuned_gains().stance.Kk if stance_kk is None else jnp.asarray(stance_kk, jnp.float32)
    return ctl.initial_controller_state(torso, ref, kk)


def sensed(obs: ctl.Observation, noise: dict | None = None, step: int = 0, seed: int = 0) -> ctl.Observation:
    """``obs`` as the perturbed robot's sensors read it at control ``step``: white Gaussian noise of the stds in
    ``noise`` ({perturbation key: std}, keys of ``NOISE_KEYS``) from draw 0 of a spec seeded ``seed``."""
    noise = {} if noise is None else noise
    unknown = sorted(set(noise) - set(NOISE_KEYS))
    if unknown:
        raise ValueError(f"noise: unknown keys {unknown}; allowed: {', '.join(NOISE_KEYS)}")
    spec = pert.make_spec(1, seed, {k: float(v) for k, v in noise.items()})
    draw = pert.draw(spec, 0)
    draw = type(draw)(*[jnp.asarray(x) for x in draw])
    return pert.sensed_observation(obs, draw, jnp.int32(step), spec) if spec.sensing_on else obs


def tecvp_gains(stance=(25.0, 2000.0, 2.0e4), swing=(100.0, 3000.0), wheeled=(1000.0, 10.0, 200.0)):
    """A TeCVP gain pytree with every element of a family equal: stance (K, Kd, Kk), swing (Kdf, Kkf),
    wheeled (Ks, Kds, Kks); the defaults are the ``tuned`` set's stance with Table 3's swing and wheeled."""
    given = {"stance": iter(stance), "swing": iter(swing), "wheeled": iter(wheeled)}  # in each family's field order
    return gains_lib.gains_from_leaves("tecvp", [jnp.full((f.length,), next(given[f.section]), jnp.float32)
                                                 for f in gains_lib.gain_fields("tecvp")])


# ---------------------------------------------------------------------------------------------- strategies

def _st():
    try:
        from hypothesis import strategies  # lazy: optional dependency hypothesis (extra [testing])
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError("tecvp_jax.testing's strategies need hypothesis: pip install \"tecvp-jax[testing]\"") from None
    return strategies


def _floats(low, high):
    """float32 values in [low, high] (the bounds rounded inward to float32)."""
    lo, hi = np.float32(low), np.float32(high)
    lo = np.nextafter(lo, np.float32(np.inf)) if lo < low else lo
    hi = np.nextafter(hi, np.float32(-np.inf)) if hi > high else hi
    return _st().floats(float(lo), float(hi), allow_nan=False, allow_infinity=False, width=32)


def _vectors(n, bound):
    return _st().lists(_floats(-bound, bound), min_size=n, max_size=n).map(lambda v: np.asarray(v, np.float32))


def rotations():
    """Any attitude: a unit quaternion from 4 normals (uniform on the rotation group), as R_WC (3, 3)."""
    st = _st()

    def to_rotation(q):
        q = np.asarray(q, np.float64)
        q = q / np.linalg.norm(q) if np.linalg.norm(q) > 1e-6 else np.array([1.0, 0.0, 0.0, 0.0])
        return np.asarray(kinematics.rotation_matrix_from_quat(jnp.asarray(q, jnp.float32)))
    return st.lists(_floats(-1.0, 1.0), min_size=4, max_size=4).map(to_rotation)


def torso_states(max_speed_m_s=MAX_SPEED_M_S, max_rate_rad_s=MAX_BODY_RATE_RAD_S, max_position_m=MAX_POSITION_M):
    """Torso states of any attitude (upside down included), speeds and body rates within the bounds."""
    st = _st()
    return st.builds(lambda p, r, v, w: torso_state(position_m=p, rotation=r, linear_velocity_m_s=v,
                                                     angular_velocity_rad_s=w),
                     _vectors(3, max_position_m), rotations(), _vectors(3, max_speed_m_s), _vectors(3, max_rate_rad_s))


def joint_angles():
    """(6, 2) joint angles [rad], each anywhere in its range (``robot.paper_robot().leg_joint_range_rad``)."""
    st = _st()
    bound = np.asarray(robot.paper_robot().leg_joint_range_rad, np.float64).reshape(-1)
    return st.tuples(*[_floats(-float(b), float(b)) for b in bound]).map(
        lambda v: np.asarray(v, np.float32).reshape(6, 2))


def observations(max_joint_rate_rad_s=MAX_JOINT_RATE_RAD_S, max_wheel_rate_rad_s=MAX_WHEEL_RATE_RAD_S):
    """Observations over the physical ranges: any torso state, joints anywhere in range, fast joint rates."""
    st = _st()
    return st.builds(lambda t, q, qd, w: observation(t, q, qd.reshape(6, 2), w), torso_states(), joint_angles(),
                     _vectors(12, max_joint_rate_rad_s), _floats(-max_wheel_rate_rad_s, max_wheel_rate_rad_s))


def references():
    """The reference of any scenario (tripod, switching, wheeled_slope) at any time of its plan (and past
    its end), so every leg mode and every plan segment is drawn."""
    st = _st()
    lengths = {name: float(scenario_plan(name).total_time) for name in scenarios.SCENARIOS}
    return st.sampled_from(scenarios.SCENARIOS).flatmap(
        lambda name: _floats(0.0, lengths[name] + 1.0).map(lambda t: reference(name, t)))


def sensor_noise():
    """Noise stds ({key: std}) from 0 up to ``MAX_NOISE`` (10x the robustness defaults or more)."""
    st = _st()
    return st.fixed_dictionaries({k: _floats(0.0, MAX_NOISE[k]) for k in NOISE_KEYS})


def gain_sets(low=1e-2, high=1e6):
    """TeCVP gain pytrees, every element log-uniform in [low, high] (positive, as the gain space requires)."""
    st = _st()
    log = _floats(float(np.log10(low)), float(np.log10(high))).map(lambda e: float(10.0 ** e))
    return st.builds(lambda k, kd, kk, kdf, kkf, ks, kds, kks: tecvp_gains((k, kd, kk), (kdf, kkf), (ks, kds, kks)),
                     *([log] * 8))
