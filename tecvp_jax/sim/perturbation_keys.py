"""Every perturbation key, declared once (``KEYS``): its group, nominal value, unit, the range a config allows,
the ``Perturbation`` leaves its draw fills, its random stream, how it scales to another robot and how
``tecvp identify`` fits it.

Plain data, nothing traced: ``perturbations`` draws from it, ``tuning/config.py`` builds the ``perturbations:``
section's fields from it, ``tuning/defaults.py`` scales the default ranges with it, ``identify/keys.py`` takes its
fit parameters from it.
"""

from __future__ import annotations

from typing import NamedTuple

GROUPS = ("model", "sensor", "timing", "push", "terrain")


class Identified(NamedTuple):
    """How ``tecvp identify`` fits a key (``identify/keys.py``).

    Attributes:
      asked_as: the ``--params`` name that asks for it (the key itself, or the name of the pair it belongs to).
      low: the fit's lower search bound, in the key's unit; None for a key profiled over whole steps.
      high: the fit's upper search bound; None likewise.
      nominal: the fit's start, the nominal robot's value; None likewise.
      scale: the key's typical size (the fit's parameter scale and finite-difference step); None likewise.
      late: whether it is released only once the others have converged (the geometry: its valley with the payload
        is narrow).
    """

    asked_as: str
    low: float | None = None
    high: float | None = None
    nominal: float | None = None
    scale: float | None = None
    late: bool = False


class PerturbationKey(NamedTuple):
    """One perturbation key.

    Attributes:
      name: the key as a draw's spec names it: a key of the ``perturbations:`` section, or ``push.<key>`` for a
        key of its ``push:`` section.
      group: where it acts, one of ``GROUPS``.
      nominal: its value in a run without it (None: the MJCF's own).
      low: the smallest value a config allows, in ``unit``.
      high: the largest value a config allows.
      unit: its unit ('' for a pure number).
      description: what the config's JSON Schema says of it.
      stream: the index of its random stream (``STREAMS``): it decides every draw of the key.
      fills: the ``Perturbation`` leaves its draw sets.
      integer: whether its values are whole numbers (drawn inclusive of both ends).
      scales_with: how a default range carries over to another robot: ``"weight"``, ``"size"``, ``"period"`` (a
        count of control periods that keeps its time: x the paper robot's period / the robot's, low end rounded
        down and high end up to whole periods) or None (kept).
      identified: how ``tecvp identify`` fits it, or None.
    """

    name: str
    group: str
    nominal: float | int | None
    low: float | int
    high: float | int
    unit: str
    description: str
    stream: int
    fills: tuple[str, ...]
    integer: bool = False
    scales_with: str | None = None
    identified: Identified | None = None


_K = PerturbationKey
# In the order of the config's perturbations: section (its JSON Schema, its refusals); each entry is
# name, group, nominal, low, high, unit, description, stream, fills[, integer, scales_with, identified]
KEYS = {k.name: k for k in (
    _K("payload_kg", "model", 0.0, 0.0, 200.0, "kg", "mass on the torso the controller does not know [kg]", 0,
       ("payload_kg",), scales_with="weight",
       identified=Identified("payload_kg", -10.0, 60.0, 0.0, 5.0)),  # negative: the robot is lighter than its model
    _K("payload_offset_m", "model", 0.0, 0.0, 0.5, "m", "its horizontal distance from the torso CoM [m]", 1,
       ("payload_offset_m",), scales_with="size"),  # in a uniform direction (stream "payload.direction")
    _K("friction", "model", None, 0.01, 5.0, "", "sliding friction coefficient of every contact", 2, ("friction",),
       identified=Identified("friction", 0.05, 2.0, 1.0, 0.3)),  # nominal: the MJCF's 1.0
    _K("joint_damping_scale", "model", 1.0, 0.0, 100.0, "", "factor on every joint's damping", 3,
       ("joint_damping_scale",), identified=Identified("joint_damping_scale", 0.05, 10.0, 1.0, 0.3)),
    _K("joint_armature_scale", "model", 1.0, 0.01, 100.0, "", "factor on every joint's armature", 4,
       ("joint_armature_scale",), identified=Identified("joint_armature_scale", 0.05, 10.0, 1.0, 0.3)),
    _K("motor_strength_scale", "model", 1.0, 0.01, 10.0, "", "torque delivered / torque commanded", 5,
       ("motor_strength_scale",), identified=Identified("motor_strength_scale", 0.3, 2.0, 1.0, 0.1)),
    _K("link_length_error_m", "model", 0.0, -0.1, 0.1, "m", "thigh and shank length errors of the physics [m]", 6,
       ("link_length_error_m",), scales_with="size"),  # 12 draws: each leg's thigh and shank
    # one value each, what identification fits (docs/identify.md); their streams come after the others'
    _K("payload_offset_x_m", "model", 0.0, -0.5, 0.5, "m",
       "the payload's offset along the torso's x (with _y_m: replaces payload_offset_m's random direction) [m]", 25,
       ("payload_offset_m",), identified=Identified("payload_offset_xy_m", -0.3, 0.3, 0.0, 0.05, late=True)),
    _K("payload_offset_y_m", "model", 0.0, -0.5, 0.5, "m", "the payload's offset along the torso's y [m]", 26,
       ("payload_offset_m",), identified=Identified("payload_offset_xy_m", -0.3, 0.3, 0.0, 0.05, late=True)),
    _K("thigh_length_error_m", "model", 0.0, -0.1, 0.1, "m",
       "one thigh length error for all legs, added to link_length_error_m's [m]", 27, ("link_length_error_m",),
       identified=Identified("link_length_error_m", -0.05, 0.05, 0.0, 0.005, late=True)),
    _K("shank_length_error_m", "model", 0.0, -0.1, 0.1, "m", "one shank length error for all legs, added [m]", 28,
       ("link_length_error_m",), identified=Identified("link_length_error_m", -0.05, 0.05, 0.0, 0.005, late=True)),
    _K("joint_angle_noise_rad", "sensor", 0.0, 0.0, 0.5, "rad", "std of joint-angle noise [rad]", 7,
       ("joint_angle_noise_rad",)),  # each leg joint
    _K("joint_rate_noise_rad_s", "sensor", 0.0, 0.0, 50.0, "rad/s", "std of joint-rate noise [rad/s]", 8,
       ("joint_rate_noise_rad_s",)),  # legs and active wheel
    _K("imu_attitude_noise_rad", "sensor", 0.0, 0.0, 0.5, "rad", "std of attitude noise per axis [rad]", 9,
       ("imu_attitude_noise_rad",)),  # a small rotation about each axis of the torso
    _K("imu_rate_noise_rad_s", "sensor", 0.0, 0.0, 50.0, "rad/s", "std of angular-rate noise [rad/s]", 10,
       ("imu_rate_noise_rad_s",)),
    _K("torso_position_noise_m", "sensor", 0.0, 0.0, 1.0, "m", "std of torso position noise [m]", 11,
       ("torso_position_noise_m",)),  # each component of the torso CoM position
    _K("torso_velocity_noise_m_s", "sensor", 0.0, 0.0, 10.0, "m/s", "std of torso velocity noise [m/s]", 12,
       ("torso_velocity_noise_m_s",)),
    _K("encoder_resolution_rad", "sensor", 0.0, 0.0, 0.1, "rad", "joint angles read rounded to this step [rad]", 13,
       ("encoder_resolution_rad",)),  # 0: exact
    _K("latency_steps", "timing", 0, 0, 100, "steps", "control delay in control periods (1 ms on the paper robot)", 14,
       ("latency_steps",), integer=True, scales_with="period", identified=Identified("latency_steps")),  # the fit profiles it over whole steps
    _K("control_period_steps", "timing", 1, 1, 100, "steps", "the controller runs every k steps", 15,
       ("control_period_steps",), integer=True),  # holding its torques between
    _K("push.force_n", "push", 0.0, 0.0, 5000.0, "N", "horizontal force on the torso [N], random direction", 18,
       ("push_force_n", "push_direction_rad"), scales_with="weight"),  # the direction: stream "push.direction"
    _K("push.duration_s", "push", 0.0, 0.0, 10.0, "s", "[s]", 19, ("push_duration_s",)),
    _K("push.time_s", "push", 0.0, 0.0, 100.0, "s", "start [s]", 20, ("push_time_s",)),
    _K("terrain_roughness_m", "terrain", 0.0, 0.0, 0.2, "m", "height of the heightfield's bumps [m]", 16,
       ("terrain_heights",), scales_with="size"),  # the highest bump above the lowest point
    _K("terrain_wavelength_m", "terrain", 0.5, 0.1, 20.0, "m", "typical distance between bumps [m]", 17,
       ("terrain_heights",), scales_with="size"),
)}

# the streams of a draw that belong to no key (``perturbations.draw``), by index
OTHER_STREAMS = {"push.direction": 21, "payload.direction": 22, "noise_key": 23, "terrain.phases": 24}
_STREAM_INDEX = {**{name: k.stream for name, k in KEYS.items()}, **OTHER_STREAMS}
# every random stream, at its index: never renumber one, only add (draw d stays the same)
STREAMS = tuple(sorted(_STREAM_INDEX, key=_STREAM_INDEX.get))


def nominals(group: str) -> dict:
    """The nominal values of one group's keys.

    Args:
      group: one of ``GROUPS``.

    Returns:
      Key name -> its ``nominal``, in ``KEYS``' order.
    """
    return {name: k.nominal for name, k in KEYS.items() if k.group == group}

# Identified ranges (an identified.json's keys as a perturbations section: ``tecvp identify``'s perturbations.yaml
# and a config's ``perturbations: {from: identified.json}``): value +- widen x the half-width of its 95 % interval,
# drawn this many times unless the section says otherwise.
IDENTIFIED_WIDEN = 2.0
IDENTIFIED_SAMPLES = 16
