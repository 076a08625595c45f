"""Reference planners: a plan is a table of timed segments, evaluated at time t by a pure function.

Each segment holds, for its duration, the torso pose at its start and end (interpolated by a quintic, so
velocity and acceleration are zero at both ends, Section 3.3), each leg's mode (stance / swing / wheel), the
joint-space start and end of every moving leg (its foot reference is the forward kinematics of the quintic
joint path plus a lift bump), the knee angle held in one-joint support, and each stance leg's planned load.
Plans are built in numpy once per scenario; ``reference_at`` is jittable and costs a few hundred flops.

Builders: ``tripod_plan`` (Section 5.1), ``switching_plan`` (Fig. 7, Section 5.2), ``wheeled_plan``
(Section 5.3).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from tecvp_jax.control import postures
from tecvp_jax.control.controllers import STANCE, SWING, WHEEL, Reference
from tecvp_jax.control.postures import (  # noqa: F401  (the poses the plans are built of; callers read them here)
    h_height_above_ground,
    outward_sign,
    stance_joints,
    wheeled_com_height,
    wheeled_joints,
)
from tecvp_jax.model import kinematics
from tecvp_jax.model import terrain as terrain_lib
from tecvp_jax.model.robot import END_PAIR, FRONT_PAIR, GROUP_A, GROUP_B, REAR_PAIR, Robot, resolve

QUINTIC, ACCELERATE, LINEAR = 0, 1, 2


def quintic(tau):
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and ds/dtau: 0 -> 1 with zero end velocity and acceleration.

    Args:
      tau: normalised time, any shape (clipped to [0, 1]).

    Returns:
      (s, ds/dtau), each of ``tau``'s shape.
    """
    tau = jnp.clip(tau, 0.0, 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2
    return s, ds


def accelerate(tau):
    """Normalised integral of the quintic: the position of a start from rest to constant speed.

    s(1) = 1, ds/dtau(0) = 0 and ds/dtau(1) = 2 (so a segment of length D ends at speed 2 D / T).

    Args:
      tau: normalised time, any shape (clipped to [0, 1]).

    Returns:
      (s, ds/dtau), each of ``tau``'s shape.
    """
    tau = jnp.clip(tau, 0.0, 1.0)
    s = 2.0 * tau**4 * (2.5 - 3.0 * tau + tau**2)
    ds = 2.0 * tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    return s, ds


def lift_bump(tau):
    """b(tau) = 64 tau^3 (1 - tau)^3 and db/dtau: 0 -> 1 (at tau = 1/2) -> 0, smooth at both ends.

    Args:
      tau: normalised time, any shape (clipped to [0, 1]).

    Returns:
      (b, db/dtau), each of ``tau``'s shape.
    """
    tau = jnp.clip(tau, 0.0, 1.0)
    b = 64.0 * tau**3 * (1.0 - tau) ** 3
    db = 192.0 * tau**2 * (1.0 - tau) ** 2 * (1.0 - 2.0 * tau)
    return b, db


class Plan(NamedTuple):
    """Segment table (S segments); all arrays numpy or jnp."""

    start_time: np.ndarray  # (S,) [s]
    duration: np.ndarray  # (S,) [s]
    torso_start: np.ndarray  # (S, 4) [x, z, roll, pitch]
    torso_end: np.ndarray  # (S, 4)
    torso_profile: np.ndarray  # (S,) QUINTIC, ACCELERATE or LINEAR
    leg_mode: np.ndarray  # (S, 6)
    joints_start: np.ndarray  # (S, 6, 2) joint path of legs that are not in stance
    joints_end: np.ndarray  # (S, 6, 2)
    lift: np.ndarray  # (S, 6) foot lift bump height [m]
    knee_hold: np.ndarray  # (S, 6) [rad]
    support_load: np.ndarray  # (S, 6) [N]
    contact_force: np.ndarray  # (S, 6) desired knee-wheel force F_c of legs in one-joint support (eq. 21) [N]
    stance_pose_mask: np.ndarray  # (S, 4)
    follow_terrain: np.ndarray  # (S,) 1.0: torso height follows the terrain under the active wheel

    @property
    def total_time(self) -> float:
        """The plan's length [s]: the end of its last segment."""
        return float(self.start_time[-1] + self.duration[-1])


def _profile(kind, tau):
    sq, dq = quintic(tau)
    sa, da = accelerate(tau)
    tau_c = jnp.clip(tau, 0.0, 1.0)
    s = jnp.where(kind == QUINTIC, sq, jnp.where(kind == ACCELERATE, sa, tau_c))
    ds = jnp.where(kind == QUINTIC, dq, jnp.where(kind == ACCELERATE, da, jnp.ones_like(tau)))
    return s, ds


def reference_at(plan: Plan, t, torso_x=None, terrain: terrain_lib.Terrain | None = None,
                 press_m=0.0, robot: Robot | None = None) -> Reference:
    """The reference at time ``t`` (jittable). Past the end of the plan the last segment's end holds.

    With ``terrain`` and ``torso_x`` given, segments flagged ``follow_terrain`` raise the height reference
    by the terrain under the active wheel at the measured torso x, and their roll reference follows the ground
    under the knee wheels (``lateral_terrain_angle``).

    Args:
      plan: the ``Plan``.
      t: the time [s].
      torso_x: the measured torso CoM x [m] (needed with ``terrain``).
      terrain: the rollout's unbatched ``Terrain``, or None (flat ground).
      press_m: lowers the height reference of ``follow_terrain`` segments by this much [m].
      robot: the robot the plan is of (default: the paper's).

    Returns:
      The ``controllers.Reference`` at ``t``.
    """
    robot = resolve(robot)
    index = jnp.clip(jnp.searchsorted(jnp.asarray(plan.start_time), t, side="right") - 1, 0,
                     len(plan.start_time) - 1)
    take = lambda a: jnp.asarray(a)[index]  # noqa: E731
    duration = take(plan.duration)
    tau = (t - take(plan.start_time)) / duration
    s, ds = _profile(take(plan.torso_profile), tau)
    p0, p1 = take(plan.torso_start), take(plan.torso_end)
    torso_pose = p0 + (p1 - p0) * s
    torso_velocity = (p1 - p0) * ds / duration
    sq, dsq = quintic(tau)
    q0, q1 = take(plan.joints_start), take(plan.joints_end)
    q_ref = q0 + (q1 - q0) * sq
    qd_ref = (q1 - q0) * dsq / duration
    bump, dbump = lift_bump(tau)
    lift = take(plan.lift)
    foot = kinematics.foot_position(q_ref, robot.lengths_m) + jnp.stack([jnp.zeros(6), lift * bump], -1)
    foot_velocity = jnp.einsum("lij,lj->li", kinematics.foot_jacobian(q_ref, robot.lengths_m), qd_ref) + jnp.stack(
        [jnp.zeros(6), lift * dbump / duration], -1)
    if terrain is not None:
        follow = take(plan.follow_terrain)
        wheel_centre = terrain_lib.sphere_centre_height(torso_x, robot.active_wheel_radius_m, terrain, 1)
        rise = wheel_centre - robot.active_wheel_radius_m
        torso_pose = torso_pose.at[1].add(follow * rise)
        roll = follow * lateral_terrain_angle(torso_x, terrain, robot)
        torso_pose = torso_pose.at[2].add(roll)
        # the active wheel hangs robot.wheel_drop_m below the CoM along the torso's z axis: tilting raises it
        tilt = jnp.cos(torso_pose[2]) * jnp.cos(torso_pose[3]) - 1.0
        torso_pose = torso_pose.at[1].add(follow * robot.wheel_drop_m * tilt)
    torso_pose = torso_pose.at[1].add(-take(plan.follow_terrain) * press_m)
    drive_speed = jnp.where(take(plan.leg_mode) == WHEEL, 1.0, 0.0).max() * torso_velocity[0]
    return Reference(
        torso_pose=torso_pose,
        torso_velocity=torso_velocity,
        leg_mode=take(plan.leg_mode).astype(jnp.int32),
        foot_position=foot,
        foot_velocity=foot_velocity,
        knee_hold_angle=take(plan.knee_hold),
        support_load_n=take(plan.support_load),
        contact_force_n=take(plan.contact_force),
        stance_pose_mask=take(plan.stance_pose_mask),
        drive_speed=drive_speed,
    )


def lateral_terrain_angle(torso_x, terrain: terrain_lib.Terrain, robot: Robot | None = None):
    """Roll of the plane through the four knee-wheel contacts (left side up positive).

    The wheeled roll reference follows it, so the torso stays parallel to the ground under the knee wheels
    and a slope under one side stays within the legs' travel (about 0.18 m above the nominal knee).

    Args:
      torso_x: the torso CoM's x [m].
      terrain: one (unbatched) ``Terrain``.
      robot: the robot (default: the paper's): its knee wheels' x and hips' y.

    Returns:
      () the roll [rad].
    """
    robot = resolve(robot)
    xs = torso_x + jnp.array([robot.knee_wheel_x_m, -robot.knee_wheel_x_m])
    left_heights, right_heights = terrain_lib.ground_height(xs, terrain, 0), terrain_lib.ground_height(xs, terrain, 2)
    left = (left_heights[0] + left_heights[1]) / 2  # not .mean(): the same bits at every batch size
    right = (right_heights[0] + right_heights[1]) / 2
    return jnp.arctan2(left - right, 2 * robot.hip_xy_in_c_m[0, 1])


# ------------------------------------------------------------------------------- leg configurations


def retracted_joints(robot: Robot | None = None):
    """Joint angles of the end legs lifted clear in wheeled motion (``postures.retracted_joints``: the robot
    file's ``posture.retracted_foot_in_h_m`` or the pose derived from the leg).

    Args:
      robot: the robot (default: the paper's).

    Returns:
      (6, 2) [hip, knee] [rad], for every leg (the plans use the end legs' rows).

    Raises:
      postures.PoseError: no such pose fits the robot (one line naming the robot-file key).
    """
    return np.array(postures.retracted_joints(resolve(robot)))


# ---------------------------------------------------------------------------------------- builders


class _Builder:
    def __init__(self, contact_force=0.0):
        self.rows = []
        self.contact_force = contact_force  # default F_c of legs in one-joint support [N]

    def add(self, duration, torso_start, torso_end, mode, joints_start, joints_end, lift=0.0, knee_hold=None,
            support_load=None, stance_pose_mask=(1, 1, 1, 1), profile=QUINTIC, follow_terrain=0.0,
            contact_force=None):
        start = self.rows[-1]["start_time"] + self.rows[-1]["duration"] if self.rows else 0.0
        self.rows.append(dict(
            start_time=start, duration=duration, torso_start=np.asarray(torso_start, float),
            torso_end=np.asarray(torso_end, float), torso_profile=profile, leg_mode=np.asarray(mode),
            joints_start=np.asarray(joints_start, float), joints_end=np.asarray(joints_end, float),
            lift=np.broadcast_to(np.asarray(lift, float), (6,)).copy(),
            knee_hold=np.zeros(6) if knee_hold is None else np.asarray(knee_hold, float),
            support_load=np.zeros(6) if support_load is None else np.asarray(support_load, float),
            contact_force=np.where(np.asarray(mode) == WHEEL,
                                   self.contact_force if contact_force is None else contact_force, 0.0),
            stance_pose_mask=np.asarray(stance_pose_mask, float), follow_terrain=float(follow_terrain)))

    def build(self) -> Plan:
        fields = {k: np.stack([np.asarray(r[k]) for r in self.rows]) for k in Plan._fields}
        fields["leg_mode"] = fields["leg_mode"].astype(np.int32)
        fields["torso_profile"] = fields["torso_profile"].astype(np.int32)
        return Plan(**{k: v.astype(np.float32) if v.dtype == np.float64 else v for k, v in fields.items()})


def _modes(stance=(), swing=(), wheel=()):
    mode = np.full(6, -1)
    mode[list(stance)] = STANCE
    mode[list(swing)] = SWING
    mode[list(wheel)] = WHEEL
    assert (mode >= 0).all(), "every leg needs a mode"
    return mode


def _loads(weight_n, legs, share=1.0):
    load = np.zeros(6)
    load[list(legs)] = share * weight_n / len(legs)
    return load


# The paper robot's knee-wheel presses; another robot's are these times Robot.weight_scale (docs/robot.md). Its
# step lengths, lifts and retracted pose come from its own leg (``postures``).
SWITCHING_CONTACT_FORCE_N = 90.0
WHEELED_CONTACT_FORCE_N = 120.0


def _scaled(value, default, scale):
    return default * scale if value is None else value


def tripod_plan(weight_n, periods=2, step_length=None, swing_height=None, phase_duration=1.0,
                settle_duration=0.5, robot: Robot | None = None) -> Plan:
    """Tripod gait (Section 5.1): groups A = {MF, LR, RR} and B = {MR, LF, RF} alternate, one per phase.

    The torso advances step_length / 2 per phase along a quintic (at rest at every phase switch, Fig. 10);
    a swing foot travels step_length in the world, landing step_length / 4 ahead of its nominal spot.

    Args:
      weight_n: the robot's weight [N], shared by the stance legs (``Plan.support_load``).
      periods: gait periods (two phases each).
      step_length: [m] (default: the robot's, ``postures.tripod_step``).
      swing_height: the swing foot's lift [m] (default: the robot's, ``postures.tripod_step``).
      phase_duration: one phase [s].
      settle_duration: the all-stance segment before the first phase [s].
      robot: the robot (default: the paper's).

    Returns:
      The ``Plan``: 1 + 2 ``periods`` segments, settle_duration + 2 periods phase_duration seconds long.
    """
    robot = resolve(robot)
    own_step, own_swing = postures.tripod_step(robot)
    step_length = own_step if step_length is None else step_length
    swing_height = own_swing if swing_height is None else swing_height
    z = robot.legged_com_height_m
    hip_x = robot.hip_xy_in_c_m[:, 0]
    nominal = outward_sign(robot) * robot.stance_foot_offset_m
    foot_world_x = hip_x + nominal  # torso starts at x = 0
    b = _Builder()
    all_legs = range(6)
    q_home = stance_joints(z, robot=robot)
    b.add(settle_duration, [0, z, 0, 0], [0, z, 0, 0], _modes(stance=all_legs), q_home, q_home,
          support_load=_loads(weight_n, all_legs))
    x = 0.0
    for phase in range(2 * periods):
        swing = GROUP_A if phase % 2 == 0 else GROUP_B
        stance = GROUP_B if phase % 2 == 0 else GROUP_A
        x_end = x + step_length / 2
        lift_off = foot_world_x - (x + hip_x)
        land_world = x_end + hip_x + nominal + step_length / 4
        landing = land_world - (x_end + hip_x)
        q0 = stance_joints(z, lift_off, robot)
        q1 = stance_joints(z, landing, robot)
        lift = np.zeros(6)
        lift[list(swing)] = swing_height
        b.add(phase_duration, [x, z, 0, 0], [x_end, z, 0, 0], _modes(stance=stance, swing=swing), q0, q1, lift=lift,
              support_load=_loads(weight_n, stance))
        foot_world_x = np.where(np.isin(np.arange(6), swing), land_world, foot_world_x)
        x = x_end
    return b.build()


def switching_plan(weight_n, press_m, phase_duration=1.0, knee_lift=None, contact_force_n=None,
                   robot: Robot | None = None) -> Plan:
    """Leg-to-wheel (0-3 s) then wheel-to-leg (3-6 s), one symmetric leg pair per phase (Fig. 7).

    Leg-to-wheel: (LR, RR) fold onto their knee wheels while the other four lower the torso until the active
    wheel lands; then (LF, RF) fold; then (MF, MR) lift clear. Wheel-to-leg reverses it: (MF, MR) to their
    feet, (LF, RF), then (LR, RR) while the torso rises back to the legged height. While the active wheel
    carries the torso, stance legs hold x, roll and pitch but not z (the wheel fixes the height), and share
    ``weight_n`` with the wheels as the planned loads say.

    Args:
      weight_n: the robot's weight [N].
      press_m: how far the wheeled height sits below the active wheel's contact height [m].
      phase_duration: one phase [s] (the times above are for 1.0).
      knee_lift: a swinging leg's knee lift [m] (default: the robot's, ``postures.switching_knee_lift_m``).
      contact_force_n: the knee wheels' press F_c [N] (default: ``SWITCHING_CONTACT_FORCE_N`` x
        ``robot.weight_scale``).
      robot: the robot (default: the paper's).

    Returns:
      The ``Plan``: 6 segments of ``phase_duration``.
    """
    robot = resolve(robot)
    knee_lift = postures.switching_knee_lift_m(robot) if knee_lift is None else knee_lift
    contact_force_n = _scaled(contact_force_n, SWITCHING_CONTACT_FORCE_N, robot.weight_scale)
    z_leg = robot.legged_com_height_m
    z_wheel = wheeled_com_height(press_m, robot)
    pose_leg = [0, z_leg, 0, 0]
    pose_wheel = [0, z_wheel, 0, 0]
    q_stand_high = stance_joints(z_leg, robot=robot)
    q_stand_low = stance_joints(z_wheel, robot=robot)
    q_wheel = wheeled_joints(z_wheel, robot)
    q_retract = retracted_joints(robot)
    hold = q_wheel[:, 1]
    rear, front, ends = REAR_PAIR, FRONT_PAIR, END_PAIR
    no_z = (1, 0, 1, 1)

    def pick(default, **legs):
        q = default.copy()
        for source, idx in legs.values():
            q[list(idx)] = source[list(idx)]
        return q

    def lifts(legs, q0, q1, z0, z1, base):
        return postures.clearing_lift(robot, legs, q0, q1, z0, z1, base)

    b = _Builder(contact_force=contact_force_n)
    # leg-to-wheel
    q0, q1 = pick(q_stand_high, r=(q_stand_high, rear)), pick(q_stand_low, r=(q_wheel, rear))
    b.add(phase_duration, pose_leg, pose_wheel, _modes(stance=front + ends, swing=rear), q0, q1,
          lift=lifts(rear, q0, q1, z_leg, z_wheel, knee_lift), knee_hold=hold,
          support_load=_loads(weight_n, front + ends))
    q0, q1 = q_stand_low, pick(q_stand_low, f=(q_wheel, front))
    b.add(phase_duration, pose_wheel, pose_wheel, _modes(stance=ends, swing=front, wheel=rear), q0, q1,
          lift=lifts(front, q0, q1, z_wheel, z_wheel, knee_lift), knee_hold=hold,
          support_load=_loads(weight_n, ends, 0.25), stance_pose_mask=no_z)
    q0, q1 = pick(q_wheel, e=(q_stand_low, ends)), pick(q_wheel, e=(q_retract, ends))
    b.add(phase_duration, pose_wheel, pose_wheel, _modes(swing=ends, wheel=front + rear), q0, q1,
          lift=lifts(ends, q0, q1, z_wheel, z_wheel, knee_lift), knee_hold=hold)
    # wheel-to-leg
    q0, q1 = pick(q_wheel, e=(q_retract, ends)), pick(q_wheel, e=(q_stand_low, ends))
    b.add(phase_duration, pose_wheel, pose_wheel, _modes(swing=ends, wheel=front + rear), q0, q1,
          lift=lifts(ends, q0, q1, z_wheel, z_wheel, 0.0), knee_hold=hold)
    q0, q1 = pick(q_wheel, e=(q_stand_low, ends)), pick(q_stand_low, r=(q_wheel, rear))
    b.add(phase_duration, pose_wheel, pose_wheel, _modes(stance=ends, swing=front, wheel=rear), q0, q1,
          lift=lifts(front, q0, q1, z_wheel, z_wheel, knee_lift), knee_hold=hold,
          support_load=_loads(weight_n, ends, 0.25), stance_pose_mask=no_z)
    q0, q1 = pick(q_stand_low, r=(q_wheel, rear)), q_stand_high
    b.add(phase_duration, pose_wheel, pose_leg, _modes(stance=front + ends, swing=rear), q0, q1,
          lift=lifts(rear, q0, q1, z_wheel, z_leg, knee_lift), knee_hold=hold,
          support_load=_loads(weight_n, front + ends))
    return b.build()


def wheeled_plan(speed=0.6, duration=3.3, accelerate_duration=0.5, press_m=0.0, contact_force_n=None,
                 robot: Robot | None = None) -> Plan:
    """Wheeled driving (Section 5.3): from rest to ``speed``, torso height and pitch held.

    The four knee-wheel legs are in one-joint support, MF and MR lifted clear. The height reference follows
    the terrain under the active wheel (see ``reference_at``). The knee wheels are pressed with
    ``contact_force_n`` (eq. 21): more than in switching, so that a wheel rising onto a ramp on one side
    does not unload the diagonal one.

    Args:
      speed: the driving speed [m/s].
      duration: the plan's length [s].
      accelerate_duration: the start from rest [s].
      press_m: how far the height reference sits below the active wheel's contact height [m].
      contact_force_n: the knee wheels' press F_c [N] (default: ``WHEELED_CONTACT_FORCE_N`` x
        ``robot.weight_scale``).
      robot: the robot (default: the paper's).

    Returns:
      The ``Plan``: an accelerating segment of ``accelerate_duration``, then constant ``speed``.
    """
    robot = resolve(robot)
    contact_force_n = _scaled(contact_force_n, WHEELED_CONTACT_FORCE_N, robot.weight_scale)
    z = wheeled_com_height(press_m, robot)
    q_wheel = wheeled_joints(z, robot)
    q = q_wheel.copy()
    q[list(END_PAIR)] = retracted_joints(robot)[list(END_PAIR)]
    mode = _modes(swing=END_PAIR, wheel=FRONT_PAIR + REAR_PAIR)
    x_acc = speed * accelerate_duration / 2
    x_end = x_acc + speed * (duration - accelerate_duration)
    b = _Builder(contact_force=contact_force_n)
    b.add(accelerate_duration, [0, z, 0, 0], [x_acc, z, 0, 0], mode, q, q, knee_hold=q_wheel[:, 1],
          profile=ACCELERATE, follow_terrain=1.0)
    b.add(duration - accelerate_duration, [x_acc, z, 0, 0], [x_end, z, 0, 0], mode, q, q, knee_hold=q_wheel[:, 1],
          profile=LINEAR, follow_terrain=1.0)
    return b.build()
