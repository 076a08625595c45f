"""Uncertainty as batch data: what differs between the robot of the simulation and the robot on the ground.

A perturbation *draw* (``Perturbation``) is a pytree of arrays, one per rollout, batched like gains and
terrains, so one compiled program runs a whole batch of different draws. It acts in four places, each a small
pure function used by both backends (MJX: ``rollout``; C MuJoCo: ``backend_mujoco``):

- the physics model (``model_fields``): a payload the controller does not know (mass, CoM offset and
  inertia of the torso body), the friction of every contact, joint damping and armature, motor strength
  (torque delivered / torque commanded), the thigh and shank lengths of the physics (the controller keeps
  the robot's nominal ones, ``Robot.lengths_m``), and the heights of a bumpy heightfield under feet and wheels;
- what the controller sees (``sensed_observation``): white Gaussian noise on joint angles and rates, IMU
  attitude and rate, torso position and velocity, and encoder quantisation; the metrics keep the true state;
- when the controls arrive (``timed_controls``): the controller runs every ``control_period_steps`` physics
  steps and holds its torques between, and its torques reach the motors ``latency_steps`` steps late;
- an external push on the torso (``push_wrench``): a horizontal force in a random direction.

Each key is declared once, in ``perturbation_keys.KEYS`` (its nominal value, unit, allowed range, random
stream, the draw's leaves it fills); ``MODEL_KEYS`` and the other tables here are views of it.

The *spec* (``PerturbationSpec``, from a config's ``perturbations:`` section) is static: it says which of
these are on, so a run without a key traces no code for it. The draws themselves (``draw``) are numbers,
seeded per draw index and per key, so draw ``d`` is the same whatever the number of samples, whatever other
keys are on, and for every gain set (common random numbers). The same function decides every draw on both
backends.
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from tecvp_jax.control import controllers as ctl
from tecvp_jax.model import kinematics, robot
from tecvp_jax.sim import perturbation_keys

# Views of the table of keys (``perturbation_keys.KEYS``: units, bounds, streams, ...): each group's key -> its
# nominal value (the value of a run without it; None: the MJCF's own)
MODEL_KEYS = perturbation_keys.nominals("model")
SENSOR_KEYS = perturbation_keys.nominals("sensor")
NOISE_KEYS = tuple(k for k in SENSOR_KEYS if k != "encoder_resolution_rad")  # white Gaussian noise stds
TIMING_KEYS = perturbation_keys.nominals("timing")
PUSH_KEYS = {name.removeprefix("push."): v for name, v in perturbation_keys.nominals("push").items()}  # under "push:"
TERRAIN_KEYS = perturbation_keys.nominals("terrain")
INTEGER_KEYS = tuple(name for name, k in perturbation_keys.KEYS.items() if k.integer)
SCALAR_KEYS = (*MODEL_KEYS, *SENSOR_KEYS, *TIMING_KEYS, *TERRAIN_KEYS)
_STREAMS = perturbation_keys.STREAMS

# the heightfield: a grid of cells under the robot's paths, bumps as a sum of plane waves
HFIELD_HALF_X_M, HFIELD_HALF_Y_M = 6.0, 1.5
HFIELD_CENTRE_X_M = 3.0  # covers x in [-3, 9] m, y in [-1.5, 1.5] m
HFIELD_CELL_M = 0.05
HFIELD_WAVES = 12


class Range(NamedTuple):
    """A closed interval of one perturbation key, in the key's unit; ``low == high`` for a fixed value.

    Attributes:
      low: the smallest value a draw takes.
      high: the largest value a draw takes.
    """
    low: float
    high: float


class PerturbationSpec(NamedTuple):
    """A config's ``perturbations:`` section: which keys are on and their ranges.

    Static: hashable, closed over, never traced.

    Attributes:
      samples: the number of draws (draw indices 0 to ``samples - 1``).
      seed: the seed of every draw's random streams.
      ranges: ``((key, Range), ...)`` sorted by key, one entry per key given: the names of ``SCALAR_KEYS``, and
        ``push.force_n``, ``push.duration_s``, ``push.time_s`` for the push.
    """

    samples: int
    seed: int
    ranges: tuple  # ((key, Range), ...) sorted by key

    def get(self, key: str):
        """The range of one key.

        Args:
          key: a name of ``SCALAR_KEYS``, or ``push.force_n``, ``push.duration_s``, ``push.time_s``.

        Returns:
          Its ``Range``, or None when the spec leaves the key out.
        """
        return dict(self.ranges).get(key)

    def has(self, *keys) -> bool:
        """Whether the spec gives at least one of ``keys`` (key names, as for ``get``)."""
        return any(self.get(k) is not None for k in keys)

    @property
    def model_on(self) -> bool:
        """Whether the spec gives a key of ``MODEL_KEYS`` (the physics model is perturbed)."""
        return self.has(*MODEL_KEYS)

    @property
    def sensing_on(self) -> bool:
        """Whether the spec gives a key of ``SENSOR_KEYS`` (noise or encoder quantisation)."""
        return self.has(*SENSOR_KEYS)

    @property
    def noise_on(self) -> bool:
        """Whether the spec gives a noise std of ``SENSOR_KEYS`` (any of them but ``encoder_resolution_rad``)."""
        return self.has(*NOISE_KEYS)

    @property
    def max_latency_steps(self) -> int:
        """The longest latency a draw can take [steps]: the high end of ``latency_steps``, 0 without it."""
        r = self.get("latency_steps")
        return 0 if r is None else int(r.high)

    @property
    def period_on(self) -> bool:
        """Whether a draw's ``control_period_steps`` can exceed 1 (the controller may hold its torques between runs)."""
        r = self.get("control_period_steps")
        return r is not None and r.high > 1

    @property
    def push_on(self) -> bool:
        """Whether a draw can push: ``push.force_n`` is given with a high end above 0 N."""
        r = self.get("push.force_n")
        return r is not None and r.high > 0

    @property
    def terrain_on(self) -> bool:
        """Whether a draw can be rough ground: ``terrain_roughness_m`` is given with a high end above 0 m."""
        r = self.get("terrain_roughness_m")
        return r is not None and r.high > 0

    @property
    def max_roughness_m(self) -> float:
        """The heightfield's full height [m]: the high end of ``terrain_roughness_m``, 0.0 without rough ground."""
        return float(self.get("terrain_roughness_m").high) if self.terrain_on else 0.0


def make_spec(samples: int, seed: int, ranges: dict) -> PerturbationSpec:
    """Build a ``PerturbationSpec`` from a config's ``perturbations:`` values.

    Args:
      samples: the number of draws.
      seed: the seed of every draw's random streams.
      ranges: key -> ``(low, high)`` or one number (a fixed value), in the key's unit (``MODEL_KEYS``,
        ``SENSOR_KEYS``, ``TIMING_KEYS``, ``TERRAIN_KEYS``); ``push``: a dict of ``PUSH_KEYS`` names -> a range or a
        number, the push keys it leaves out taking their nominal value.

    Returns:
      The spec, its ranges as floats sorted by key (the push's as ``push.force_n``, ``push.duration_s``,
      ``push.time_s``).
    """
    flat = {}
    for key, value in ranges.items():
        if key == "push":
            for sub, v in value.items():
                flat[f"push.{sub}"] = v
        else:
            flat[key] = value
    if any(k.startswith("push.") for k in flat):
        for sub, nominal in PUSH_KEYS.items():
            flat.setdefault(f"push.{sub}", nominal)
    out = []
    for key, value in sorted(flat.items()):
        low, high = (value, value) if np.isscalar(value) else value
        out.append((key, Range(float(low), float(high))))
    return PerturbationSpec(int(samples), int(seed), tuple(out))


class Perturbation(NamedTuple):
    """One draw of a ``PerturbationSpec`` (``draw``): SI units, each leaf's shape in its comment.

    A key the spec leaves out holds its nominal value (those of ``MODEL_KEYS``, ``SENSOR_KEYS``, ``TIMING_KEYS``,
    ``PUSH_KEYS``; ``nominal_draw``). In a batch (``as_batch``, ``draws``) every leaf gains a leading axis:
    (B,), (B, 2), (B, 6, 2), ...
    """

    payload_kg: np.ndarray  # ()
    payload_offset_m: np.ndarray  # (2,) [x, y] in the torso frame
    friction: np.ndarray  # () sliding friction of every geom (nan: the model's own)
    joint_damping_scale: np.ndarray  # ()
    joint_armature_scale: np.ndarray  # ()
    motor_strength_scale: np.ndarray  # ()
    link_length_error_m: np.ndarray  # (6, 2) [thigh, shank] per leg
    joint_angle_noise_rad: np.ndarray  # ()
    joint_rate_noise_rad_s: np.ndarray  # ()
    imu_attitude_noise_rad: np.ndarray  # ()
    imu_rate_noise_rad_s: np.ndarray  # ()
    torso_position_noise_m: np.ndarray  # ()
    torso_velocity_noise_m_s: np.ndarray  # ()
    encoder_resolution_rad: np.ndarray  # ()
    latency_steps: np.ndarray  # () int32
    control_period_steps: np.ndarray  # () int32
    push_force_n: np.ndarray  # ()
    push_direction_rad: np.ndarray  # () heading of the push in the world's x-y plane
    push_time_s: np.ndarray  # () start
    push_duration_s: np.ndarray  # ()
    terrain_heights: np.ndarray  # (nrow * ncol,) heightfield elevations as fractions of its height, or (0,)
    noise_key: np.ndarray  # (2,) uint32: the per-step sensor noise stream of this draw


def draw_scalar(spec: PerturbationSpec, key: str, draw_index: int, shape=()):
    """One key's value in draw ``draw_index``.

    Args:
      spec: the spec.
      key: a name of ``SCALAR_KEYS``, or ``push.force_n``, ``push.duration_s``, ``push.time_s``.
      draw_index: the draw (0 or more).
      shape: the value's shape (default: a scalar).

    Returns:
      A numpy value of ``shape`` in the key's unit: uniform over the key's range, from the key's own random stream
      (seeded by ``spec.seed``, ``draw_index`` and the key), integers inclusive of both ends for ``INTEGER_KEYS``;
      the key's nominal value (NaN for ``friction``: the MJCF's) when the spec leaves it out.

    Raises:
      KeyError: ``key`` is not a perturbation key.
    """
    r = spec.get(key)
    nominal = perturbation_keys.KEYS[key].nominal
    if r is None:
        value = np.nan if nominal is None else nominal
        return np.full(shape, value)
    rng = _rng(spec, draw_index, key)
    if key in INTEGER_KEYS:
        return rng.integers(int(r.low), int(r.high) + 1, size=shape)
    return r.low + (r.high - r.low) * rng.random(shape)


def _rng(spec: PerturbationSpec, draw_index: int, stream: str):
    return np.random.default_rng([spec.seed, draw_index, _STREAMS.index(stream)])


def hfield_shape() -> tuple[int, int]:
    """The heightfield grid's shape.

    Returns:
      (nrow, ncol) = (61, 241): rows along y, columns along x, one every ``HFIELD_CELL_M`` [m] over the
      ``HFIELD_HALF_X_M`` x ``HFIELD_HALF_Y_M`` half sizes.
    """
    return int(round(2 * HFIELD_HALF_Y_M / HFIELD_CELL_M)) + 1, int(round(2 * HFIELD_HALF_X_M / HFIELD_CELL_M)) + 1


FLAT_SPOT_RADIUS_M = 0.06  # the ground is flat this close to a contact point of the start pose ...
FLAT_SPOT_BLEND_M = 0.12  # ... and reaches its full bumps this much farther out


def heightfield_kwargs(spec: PerturbationSpec) -> dict | None:
    """The heightfield of ``robot.load_mj_model`` that ``spec`` needs.

    Args:
      spec: the spec.

    Returns:
      The keyword arguments ``shape`` (``hfield_shape()``), ``half_size_m`` ((6.0, 1.5) m), ``centre_x_m``
      (3.0 m) and ``max_height_m`` (``spec.max_roughness_m``) of ``model.robot.heightfield_xml``, or None when the
      spec draws no rough ground.
    """
    if not spec.terrain_on:
        return None
    return {"shape": hfield_shape(), "half_size_m": (HFIELD_HALF_X_M, HFIELD_HALF_Y_M),
            "centre_x_m": HFIELD_CENTRE_X_M, "max_height_m": spec.max_roughness_m}


def start_contacts_xy(mj_model, qpos0) -> np.ndarray:
    """Where the robot touches the flat ground in its start pose.

    Args:
      mj_model: the C MjModel the rollout runs on.
      qpos0: (nq,) the start pose.

    Returns:
      (k, 2) world x, y [m] of the feet, knee wheels and active wheel whose lowest point is less than 0.01 m above
      z = 0 in ``qpos0``; (0, 2) when none is.
    """
    import mujoco  # lazy: on tecvp's parser path: MuJoCo after MUJOCO_GL is set (cli.main), --help fast

    data = mujoco.MjData(mj_model)
    data.qpos[:] = qpos0
    mujoco.mj_forward(mj_model, data)
    spots = []
    for name in [f"{n}_foot" for n in robot.LEG_NAMES] + [f"{n}_wheel" for n in robot.LEG_NAMES] + ["active_wheel"]:
        gid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if gid >= 0 and data.geom_xpos[gid, 2] - mj_model.geom_size[gid, 0] < 0.01:
            spots.append(data.geom_xpos[gid, :2].copy())
    return np.array(spots).reshape(-1, 2)


def bump_field(wavelength_m: float, rng, flat_spots_xy=()) -> np.ndarray:
    """Heights in [0, 1] on the heightfield grid (``hfield_shape``), as fractions of the heightfield's height.

    ``HFIELD_WAVES`` plane waves of wavelength 0.7-1.4 x ``wavelength_m`` in random directions and phases,
    normalised so the lowest point is 0 and the highest 1. Around each of ``flat_spots_xy`` the field blends
    smoothly (smoothstep) down to 0: flat within ``FLAT_SPOT_RADIUS_M`` of the spot, full bumps
    ``FLAT_SPOT_BLEND_M`` farther out, so the robot starts standing on flat ground and meets the bumps as it moves.

    Args:
      wavelength_m: the typical distance between bumps [m].
      rng: a ``numpy.random.Generator``: the waves' directions, lengths and phases.
      flat_spots_xy: (k, 2) world x, y [m] to keep flat (the start pose's contacts, ``start_contacts_xy``).

    Returns:
      (nrow * ncol,) float64, row-major: row i at the grid's i-th y, as MuJoCo lays out ``hfield_data``.
    """
    nrow, ncol = hfield_shape()
    x = HFIELD_CENTRE_X_M + np.linspace(-HFIELD_HALF_X_M, HFIELD_HALF_X_M, ncol)
    y = np.linspace(-HFIELD_HALF_Y_M, HFIELD_HALF_Y_M, nrow)
    xx, yy = np.meshgrid(x, y)  # (nrow, ncol): row i is y[i], as MuJoCo lays out hfield data
    heading = rng.uniform(0.0, 2 * np.pi, HFIELD_WAVES)
    length = wavelength_m * rng.uniform(0.7, 1.4, HFIELD_WAVES)
    phase = rng.uniform(0.0, 2 * np.pi, HFIELD_WAVES)
    k = 2 * np.pi / length
    h = sum(np.cos(k[i] * (np.cos(heading[i]) * xx + np.sin(heading[i]) * yy) + phase[i]) for i in range(HFIELD_WAVES))
    h = (h - h.min()) / (h.max() - h.min())
    for x0, y0 in np.asarray(flat_spots_xy, np.float64).reshape(-1, 2):
        r = np.hypot(xx - x0, yy - y0)
        blend = np.clip((r - FLAT_SPOT_RADIUS_M) / FLAT_SPOT_BLEND_M, 0.0, 1.0)
        h = h * blend * blend * (3 - 2 * blend)  # smoothstep
    return h.reshape(-1)


def draw(spec: PerturbationSpec, draw_index: int, flat_spots_xy=()) -> Perturbation:
    """Draw ``draw_index`` of ``spec``.

    Deterministic in (``spec.seed``, ``draw_index``, key): draw d is the same whatever ``spec.samples`` and the
    other keys given.

    Args:
      spec: the spec.
      draw_index: the draw (0 or more).
      flat_spots_xy: (k, 2) world x, y [m] of the scenario's start contacts, where the rough ground stays flat
        (``bump_field``).

    Returns:
      One unbatched ``Perturbation`` of numpy values; ``terrain_heights`` is (nrow * ncol,) fractions of
      ``spec.max_roughness_m`` when ``spec.terrain_on``, else (0,).
    """
    d = draw_index
    offset = draw_scalar(spec, "payload_offset_m", d)
    heading = _rng(spec, d, "payload.direction").uniform(0.0, 2 * np.pi)
    payload_offset = np.array([offset * np.cos(heading), offset * np.sin(heading)])
    if spec.has("payload_offset_x_m", "payload_offset_y_m"):  # the offset as x and y (identification's form)
        payload_offset = np.array([draw_scalar(spec, "payload_offset_x_m", d),
                                   draw_scalar(spec, "payload_offset_y_m", d)], np.float64)
    links = draw_scalar(spec, "link_length_error_m", d, (robot.NUM_LEGS, 2))
    links = links + np.array([draw_scalar(spec, "thigh_length_error_m", d), draw_scalar(spec, "shank_length_error_m", d)])
    if spec.terrain_on:
        roughness = float(draw_scalar(spec, "terrain_roughness_m", d))
        wavelength = float(draw_scalar(spec, "terrain_wavelength_m", d))
        heights = roughness / spec.max_roughness_m * bump_field(wavelength, _rng(spec, d, "terrain.phases"),
                                                                     flat_spots_xy)
    else:
        heights = np.zeros(0)
    return Perturbation(
        payload_kg=draw_scalar(spec, "payload_kg", d),
        payload_offset_m=payload_offset,
        friction=draw_scalar(spec, "friction", d),
        joint_damping_scale=draw_scalar(spec, "joint_damping_scale", d),
        joint_armature_scale=draw_scalar(spec, "joint_armature_scale", d),
        motor_strength_scale=draw_scalar(spec, "motor_strength_scale", d),
        link_length_error_m=links,
        joint_angle_noise_rad=draw_scalar(spec, "joint_angle_noise_rad", d),
        joint_rate_noise_rad_s=draw_scalar(spec, "joint_rate_noise_rad_s", d),
        imu_attitude_noise_rad=draw_scalar(spec, "imu_attitude_noise_rad", d),
        imu_rate_noise_rad_s=draw_scalar(spec, "imu_rate_noise_rad_s", d),
        torso_position_noise_m=draw_scalar(spec, "torso_position_noise_m", d),
        torso_velocity_noise_m_s=draw_scalar(spec, "torso_velocity_noise_m_s", d),
        encoder_resolution_rad=draw_scalar(spec, "encoder_resolution_rad", d),
        latency_steps=draw_scalar(spec, "latency_steps", d),
        control_period_steps=draw_scalar(spec, "control_period_steps", d),
        push_force_n=draw_scalar(spec, "push.force_n", d),
        push_direction_rad=np.asarray(_rng(spec, d, "push.direction").uniform(0.0, 2 * np.pi)),
        push_time_s=draw_scalar(spec, "push.time_s", d),
        push_duration_s=draw_scalar(spec, "push.duration_s", d),
        terrain_heights=heights,
        noise_key=_rng(spec, d, "noise_key").integers(0, 2**32, 2, dtype=np.uint32),
    )


def nominal_draw(spec: PerturbationSpec) -> Perturbation:
    """The ideal robot as a draw of ``spec``'s shape.

    Args:
      spec: the spec whose shape the draw takes.

    Returns:
      An unbatched ``Perturbation`` with every key nominal, and ``terrain_heights`` zeros (nrow * ncol,) (flat
      ground) when ``spec.terrain_on``, else (0,).
    """
    empty = PerturbationSpec(1, spec.seed, ())
    p = draw(empty, 0)
    if spec.terrain_on:
        nrow, ncol = hfield_shape()
        p = p._replace(terrain_heights=np.zeros(nrow * ncol))
    return p


def as_batch(draws: list[Perturbation]) -> Perturbation:
    """Stack draws into one batched pytree with the dtypes the programs take.

    Args:
      draws: B unbatched ``Perturbation`` of equal shapes.

    Returns:
      A ``Perturbation`` of numpy arrays with a leading axis B: ``INTEGER_KEYS`` int32, ``noise_key`` uint32, the
      rest float32.
    """
    def stack(name, *xs):
        x = np.stack([np.asarray(v) for v in xs])
        if name in INTEGER_KEYS:
            return x.astype(np.int32)
        return x.astype(np.uint32) if name == "noise_key" else x.astype(np.float32)

    return Perturbation(*[stack(name, *xs) for name, *xs in zip(Perturbation._fields, *draws)])


def draws(spec: PerturbationSpec, indices, flat_spots_xy=()) -> Perturbation:
    """The batched draws of ``indices``.

    Args:
      spec: the spec.
      indices: a draw index per rollout (B of them; repeats are drawn once).
      flat_spots_xy: (k, 2) world x, y [m] where the rough ground stays flat (``draw``).

    Returns:
      ``as_batch`` of the draws: a ``Perturbation`` whose leaves have a leading axis B.
    """
    cache = {}
    for d in indices:
        if int(d) not in cache:
            cache[int(d)] = draw(spec, int(d), flat_spots_xy)
    return as_batch([cache[int(d)] for d in indices])


# ------------------------------------------------------------------------------------------------ model


class ModelAddresses(NamedTuple):
    """Static indices of the model entries that perturbations change (numpy ints)."""

    torso_body: int
    thigh_children: np.ndarray  # (6, k) bodies whose position along the thigh is the thigh's length (shank, wheel)
    foot_geoms: np.ndarray  # (6,)
    foot_sites: np.ndarray  # (6,)
    hinge_dofs: np.ndarray  # dofs of every hinge joint (legs and wheels)
    thigh_m: float  # the model's nominal thigh length (the shank body's distance down the thigh) [m]
    shank_m: float  # its nominal shank length (the foot sphere's distance down the shank) [m]


def model_addresses(mj_model) -> ModelAddresses:
    """The ``ModelAddresses`` of a model of the hexapod's MJCF.

    Args:
      mj_model: the C MjModel; bodies, geoms and sites are found by name (``torso``, ``{leg}_shank``,
        ``{leg}_wheel``, ``{leg}_foot``).

    Returns:
      Its addresses: ``thigh_children`` (6, 2) (a leg without a knee wheel lists its shank twice), and the nominal
      thigh and shank lengths [m] of leg LF.
    """
    import mujoco  # lazy: on tecvp's parser path: MuJoCo after MUJOCO_GL is set (cli.main), --help fast

    def oid(kind, name):
        return mujoco.mj_name2id(mj_model, kind, name)

    body, geom, site = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_SITE
    children = []
    for leg, name in enumerate(robot.LEG_NAMES):
        kids = [oid(body, f"{name}_shank")]
        if oid(body, f"{name}_wheel") >= 0:
            kids.append(oid(body, f"{name}_wheel"))
        children.append(kids + kids[:1] * (2 - len(kids)))  # pad with the shank: setting it twice is harmless
    hinge = np.flatnonzero(mj_model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    return ModelAddresses(
        torso_body=oid(body, "torso"),
        thigh_children=np.array(children),
        foot_geoms=np.array([oid(geom, f"{n}_foot") for n in robot.LEG_NAMES]),
        foot_sites=np.array([oid(site, f"{n}_foot") for n in robot.LEG_NAMES]),
        hinge_dofs=np.asarray(mj_model.jnt_dofadr[hinge]),
        thigh_m=float(-mj_model.body_pos[oid(body, "LF_shank"), 2]),
        shank_m=float(-mj_model.geom_pos[oid(geom, "LF_foot"), 2]),
    )


# the draw's leaves that change the physics model (the rest act on the controller's side)
MODEL_DRAW_FIELDS = tuple(dict.fromkeys(field for k in perturbation_keys.KEYS.values()
                                       if k.group in ("model", "terrain") for field in k.fills))
MODEL_FIELDS = ("body_mass", "body_ipos", "body_inertia", "geom_friction", "dof_damping", "dof_armature",
                "actuator_gainprm", "body_pos", "geom_pos", "site_pos")


def model_fields(base: dict, p: Perturbation, addr: ModelAddresses, xp=jnp) -> dict:
    """New values of ``MODEL_FIELDS`` for draw ``p``, from the nominal ones in ``base``.

    Payload: a point mass at the torso CoM's height, ``payload_offset_m`` away horizontally. The torso body's
    mass, CoM (``body_ipos``) and diagonal inertia about the new CoM change by the parallel-axis theorem
    (the torso's principal axes are those of frame C; the products of inertia of an off-axis payload are
    dropped, at most m_p |dx dy| = 0.1 kg m^2 for 20 kg at 0.1 m against the torso's 1.3-3.0 kg m^2).
    Friction: the sliding coefficient of every geom (NaN: each geom keeps its own). Damping and armature of every
    hinge dof, and every actuator's gain, are scaled. Link lengths: the shank (and knee wheel) body sits
    ``l1 + e_thigh`` down the thigh, the foot sphere and its touch site ``l2 + e_shank`` down the shank (l1, l2:
    the model's, ``ModelAddresses``); the links' masses and inertias keep their nominal values.

    Args:
      base: ``MODEL_FIELDS`` name -> its nominal array, shaped as in the model (``nominal_fields``).
      p: one unbatched draw.
      addr: the model's ``ModelAddresses``.
      xp: ``jnp`` (MJX, traceable) or ``np`` (C MuJoCo copies).

    Returns:
      ``MODEL_FIELDS`` name -> new array of the same shape as in ``base``, plus ``hfield_data`` (nrow * ncol,)
      when ``p.terrain_heights`` is not empty.
    """
    def setrows(array, rows, values):
        if xp is jnp:
            return array.at[rows].set(values)
        out = array.copy()
        out[rows] = values
        return out

    t = addr.torso_body
    m0, c0, i0 = base["body_mass"][t], base["body_ipos"][t], base["body_inertia"][t]
    mp = p.payload_kg
    offset = xp.stack([p.payload_offset_m[0], p.payload_offset_m[1], xp.zeros_like(mp)])
    total = m0 + mp
    com = c0 + mp / total * offset
    d_torso, d_payload = c0 - com, c0 + offset - com  # both masses' positions about the new CoM

    def point_inertia(mass, d):
        return mass * xp.stack([d[1] ** 2 + d[2] ** 2, d[0] ** 2 + d[2] ** 2, d[0] ** 2 + d[1] ** 2])

    inertia = i0 + point_inertia(m0, d_torso) + point_inertia(mp, d_payload)
    out = {
        "body_mass": setrows(base["body_mass"], t, total),
        "body_ipos": setrows(base["body_ipos"], t, com),
        "body_inertia": setrows(base["body_inertia"], t, inertia),
    }
    friction = base["geom_friction"]
    new_sliding = xp.where(xp.isnan(p.friction), friction[:, 0], p.friction)
    out["geom_friction"] = setrows(friction.T, 0, new_sliding).T
    dofs = addr.hinge_dofs
    out["dof_damping"] = setrows(base["dof_damping"], dofs, base["dof_damping"][dofs] * p.joint_damping_scale)
    out["dof_armature"] = setrows(base["dof_armature"], dofs, base["dof_armature"][dofs] * p.joint_armature_scale)
    gain = base["actuator_gainprm"]
    out["actuator_gainprm"] = setrows(gain.T, 0, gain[:, 0] * p.motor_strength_scale).T
    thigh = addr.thigh_m + p.link_length_error_m[:, 0]  # (6,)
    shank = addr.shank_m + p.link_length_error_m[:, 1]
    body_pos = base["body_pos"]
    for k in range(addr.thigh_children.shape[1]):
        rows = addr.thigh_children[:, k]
        body_pos = setrows(body_pos, rows, xp.stack([body_pos[rows, 0], body_pos[rows, 1], -thigh], -1))
    out["body_pos"] = body_pos
    g, s = addr.foot_geoms, addr.foot_sites
    out["geom_pos"] = setrows(base["geom_pos"], g, xp.stack([base["geom_pos"][g, 0], base["geom_pos"][g, 1], -shank], -1))
    out["site_pos"] = setrows(base["site_pos"], s, xp.stack([base["site_pos"][s, 0], base["site_pos"][s, 1], -shank], -1))
    if p.terrain_heights.shape[-1]:
        out["hfield_data"] = p.terrain_heights
    return out


def nominal_fields(mj_model) -> dict:
    """The values of ``MODEL_FIELDS`` in ``mj_model``: name -> a float64 numpy copy, shaped as in the model."""
    return {name: np.array(getattr(mj_model, name), np.float64) for name in MODEL_FIELDS}


def perturbed_mjx_model(mjx_model, p: Perturbation, addr: ModelAddresses):
    """An ``mjx.Model`` with one draw applied, its derived constants recomputed (vmap it over a batch of draws).

    Args:
      mjx_model: the model, terrain already applied (its ramp poses are kept).
      p: one draw (``model_fields``).
      addr: the model's ``ModelAddresses``.

    Returns:
      ``mjx_model`` with the fields of ``model_fields`` (cast to the model's dtypes) and the constants of
      ``mjx_set_const`` derived from its masses, inertias, armature and lengths, as ``mj_setConst`` does for the C
      backend's models.
    """
    base = {k: getattr(mjx_model, k) for k in MODEL_FIELDS}
    fields = model_fields(base, p, addr, jnp)
    model = mjx_model.tree_replace({k: v.astype(getattr(mjx_model, k).dtype) for k, v in fields.items()})
    return model.tree_replace(mjx_set_const(model))


def mjx_set_const(m) -> dict:
    """The constants of ``mj_setConst`` that MJX's step reads, computed for an ``mjx.Model`` (MJX has no
    ``mj_setConst``).

    At ``qpos0``: the inverse weights ``body_invweight0`` (the mean diagonal of J M^-1 J^T for the translation and
    the rotation of each body's CoM) and ``dof_invweight0`` (M^-1's diagonal; a free joint's averaged over its 3
    translations and 3 rotations), which scale the softness of the contacts and joint limits. World and static
    bodies weigh 0.

    Args:
      m: the ``mjx.Model``.

    Returns:
      ``{"body_subtreemass": (nbody,) [kg], "body_invweight0": (nbody, 2), "dof_invweight0": (nv,)}``, in the
      model's dtypes.
    """
    from mujoco import mjx  # lazy: mujoco.mjx (~1 s) after configure()'s quiet hook; on tecvp's parser path

    d = mjx.make_data(m).replace(qpos=m.qpos0)
    d = mjx.crb(m, mjx.com_pos(m, mjx.kinematics(m, d)))
    minv = jnp.linalg.inv(mjx.full_m(m, d))
    bodies = np.arange(1, m.nbody)

    def body_weights(b):
        jacp, jacr = mjx.jac(m, d, d.xipos[b], b)  # (nv, 3) each
        return jnp.stack([jnp.trace(jacp.T @ minv @ jacp), jnp.trace(jacr.T @ minv @ jacr)]) / 3.0

    moving = np.asarray(m.body_weldid)[bodies] != 0
    weights = jnp.where(moving[:, None], jax.vmap(body_weights)(bodies), 0.0)
    diagonal = jnp.diagonal(minv)
    dof = diagonal
    for j in np.flatnonzero(np.asarray(m.jnt_type) == 0):  # free joints: mjJNT_FREE
        a = int(m.jnt_dofadr[j])
        dof = dof.at[a:a + 3].set(jnp.mean(diagonal[a:a + 3])).at[a + 3:a + 6].set(jnp.mean(diagonal[a + 3:a + 6]))
    parent = np.asarray(m.body_parentid)
    subtree = np.eye(m.nbody)  # subtree[i, j]: body j is in the subtree of body i
    for j in range(m.nbody - 1, 0, -1):
        subtree[parent[j]] += subtree[j]
    return {"body_subtreemass": jnp.asarray(subtree, m.body_mass.dtype) @ m.body_mass,
            "body_invweight0": jnp.concatenate([jnp.zeros((1, 2), weights.dtype), weights]).astype(
                m.body_invweight0.dtype),
            "dof_invweight0": dof.astype(m.dof_invweight0.dtype)}


def perturbed_mj_model(mj_model, p: Perturbation, addr: ModelAddresses):
    """A copy of a C MjModel with one draw applied.

    Args:
      mj_model: the model, terrain already applied.
      p: one unbatched draw (``model_fields``).
      addr: the model's ``ModelAddresses``.

    Returns:
      The copy. Its derived constants are not recomputed (``backend_mujoco.environment_model`` runs
      ``mj_setConst``).
    """
    model = copy.copy(mj_model)
    one = Perturbation(*[np.asarray(x, np.float64) if np.asarray(x).dtype.kind == "f" else np.asarray(x) for x in p])
    for name, value in model_fields(nominal_fields(model), one, addr, np).items():
        getattr(model, name)[:] = np.asarray(value).reshape(getattr(model, name).shape)
    return model


# --------------------------------------------------------------------------------------------- sensing

NOISE_SIZE = 12 + 13 + 3 + 3 + 3 + 3  # joint angles, joint rates (+ active wheel), attitude, rate, position, velocity


def small_rotation(rotation_vector):
    """Rotation matrix of a rotation vector (Rodrigues' formula; exact for any angle).

    Args:
      rotation_vector: (3,) axis times angle [rad].

    Returns:
      (3, 3) rotation matrix (the identity for a zero vector).
    """
    squares = rotation_vector ** 2  # summed in order, not jnp.sum: the same bits at every batch size
    angle = jnp.sqrt(squares[0] + squares[1] + squares[2] + 1e-30)
    k = rotation_vector / angle
    skew = jnp.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]], rotation_vector.dtype)
    return jnp.eye(3, dtype=rotation_vector.dtype) + jnp.sin(angle) * skew + (1 - jnp.cos(angle)) * skew @ skew


def _mix32(x):
    """The murmur3 finaliser: a bijective avalanche of uint32 ``x``."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x85EBCA6B)
    x = x ^ (x >> 13)
    x = x * jnp.uint32(0xC2B2AE35)
    return x ^ (x >> 16)


# Acklam's rational approximation of the standard normal quantile (relative error below 1.2e-9)
_ACKLAM_A = (-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02, 1.383577518672690e+02,
             -3.066479806614716e+01, 2.506628277459239e+00)
_ACKLAM_B = (-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02, 6.680131188771972e+01,
             -1.328068155288572e+01, 1.0)
_ACKLAM_C = (-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00, -2.549732539343734e+00,
             4.374664141464968e+00, 2.938163982698783e+00)
_ACKLAM_D = (7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00, 3.754408661907416e+00, 1.0)
_ACKLAM_P_LOW = 0.02425


def _poly(coefficients, x):
    out = jnp.full_like(x, coefficients[0])
    for c in coefficients[1:]:
        out = out * x + c
    return out


def normal_quantile(u):
    """The standard normal quantile (Acklam's approximation).

    A central rational function, and a rational function of sqrt(-2 log u) in the tails. Only multiplications,
    one log, one sqrt: no trigonometry.

    Args:
      u: probabilities in (0, 1), any shape.

    Returns:
      The quantiles, same shape (NaN at u = 0 or 1).
    """
    q = u - 0.5
    r = q * q
    central = q * _poly(_ACKLAM_A, r) / _poly(_ACKLAM_B, r)
    t = jnp.sqrt(-2.0 * jnp.log(jnp.minimum(u, 1.0 - u)))
    tail = _poly(_ACKLAM_C, t) / _poly(_ACKLAM_D, t)
    return jnp.where(jnp.abs(q) <= 0.5 - _ACKLAM_P_LOW, central, jnp.where(q < 0, tail, -tail))


def step_normals(noise_key, step, count: int):
    """Standard normal samples of one control step of one draw.

    A counter-based hash (murmur3's finaliser over key, step and index, twice) gives uniforms
    (``uniform_from_bits``), the normal quantile turns them into normals. Integer arithmetic and a few
    multiplications per number: the same numbers on every backend.

    Args:
      noise_key: (2,) uint32, the draw's stream (``Perturbation.noise_key``).
      step: the control step (integer, may be traced).
      count: how many samples.

    Returns:
      (count,) float32, finite.
    """
    index = jnp.arange(count, dtype=jnp.uint32)
    counter = jnp.asarray(step, jnp.uint32) * jnp.uint32(0x9E3779B9) + noise_key[0]
    bits = _mix32(_mix32(index ^ counter) + noise_key[1])
    return normal_quantile(uniform_from_bits(bits))


def uniform_from_bits(bits):
    """A float32 uniform in (0, 1) from uint32 ``bits``: the top 24 bits k as (k + 1/2) / 2^24, k at most 2^24 - 2.

    The largest k, 2^24 - 1, would give 1 - 2^-25, which float32 cannot hold: it rounds to 1.0 (half to even),
    and ``normal_quantile(1.0)`` is log(0) -> inf / inf = NaN. So k is clamped, on the integer: 2^24 - 1 reads as
    2^24 - 2, and every other k gives its own (k + 1/2) / 2^24 (docs/engineering.md, "Non-finite rollouts").

    Args:
      bits: uint32, any shape.

    Returns:
      float32 of the same shape, in [2^-25, 1 - 2^-23]: never 0 or 1.
    """
    top = jnp.minimum(bits >> 8, jnp.uint32((1 << 24) - 2))
    return top.astype(jnp.float32) * (1.0 / (1 << 24)) + (0.5 / (1 << 24))


def sensed_observation(obs: ctl.Observation, p: Perturbation, step, spec: PerturbationSpec) -> ctl.Observation:
    """What the controller reads at control step ``step``: the true observation quantised by the encoders and
    with white Gaussian noise of the draw's stds.

    Joint angles are read as round(q / resolution) * resolution + noise (no rounding where the resolution is 0);
    joint rates, the active wheel's rate, the torso's CoM position and velocity and its angular velocity get
    additive noise; the attitude is read as R_true exp([n]x) with n ~ N(0, std^2 I) in the torso frame, roll and
    pitch recomputed from it. A fresh sample every step (``step_normals``, ``NOISE_SIZE`` numbers) from the draw's
    own stream.

    Args:
      obs: the true ``controllers.Observation`` (unbatched).
      p: one draw.
      step: the control step (integer, may be traced).
      spec: the spec (static: only the channels it gives are traced).

    Returns:
      The sensed ``controllers.Observation``; without noise keys, ``obs`` with its joint angles quantised.
    """
    q = obs.joint_angles
    if spec.has("encoder_resolution_rad"):
        res = p.encoder_resolution_rad
        q = jnp.where(res > 0, jnp.round(q / jnp.where(res > 0, res, 1.0)) * res, q)
    if not spec.noise_on:
        return obs._replace(joint_angles=q)
    n = step_normals(p.noise_key, step, NOISE_SIZE).astype(q.dtype)
    q = q + p.joint_angle_noise_rad * n[0:12].reshape(6, 2)
    qd = obs.joint_rates + p.joint_rate_noise_rad_s * n[12:24].reshape(6, 2)
    wheel_rate = obs.active_wheel_rate + p.joint_rate_noise_rad_s * n[24]
    torso = obs.torso
    rotation = torso.rotation @ small_rotation(p.imu_attitude_noise_rad * n[25:28])
    torso = ctl.TorsoState(
        com_position=torso.com_position + p.torso_position_noise_m * n[31:34],
        rotation=rotation,
        roll_pitch=kinematics.roll_pitch_from_rotation(rotation),
        linear_velocity=torso.linear_velocity + p.torso_velocity_noise_m_s * n[34:37],
        angular_velocity=torso.angular_velocity + p.imu_rate_noise_rad_s * n[28:31],
    )
    return ctl.Observation(torso=torso, joint_angles=q, joint_rates=qd, active_wheel_rate=wheel_rate)


# ---------------------------------------------------------------------------------------------- timing


class TimingState(NamedTuple):
    """Carried between steps: the commands not yet delivered and the command held between controller runs."""

    pipeline: jnp.ndarray  # (max latency + 1, nu): pipeline[j] is the command issued j steps ago
    held: jnp.ndarray  # (nu,) the last command the controller issued


def initial_timing(nu: int, spec: PerturbationSpec) -> TimingState:
    """An empty pipeline as deep as the longest latency; ``timed_controls`` fills it at step 0.

    Args:
      nu: the number of actuators.
      spec: the spec (its ``max_latency_steps``).

    Returns:
      ``TimingState`` of zeros: ``pipeline`` (max_latency_steps + 1, nu), ``held`` (nu,), float32.
    """
    return TimingState(jnp.zeros((spec.max_latency_steps + 1, nu), jnp.float32), jnp.zeros(nu, jnp.float32))


def controller_runs(step, p: Perturbation):
    """Whether the controller computes a new command at physics step ``step``.

    Args:
      step: the physics step (integer, may be traced).
      p: the draw (its ``control_period_steps`` k; values below 1 count as 1).

    Returns:
      A bool: ``step % k == 0``.
    """
    return step % jnp.maximum(p.control_period_steps, 1) == 0


def timed_controls(state: TimingState, command, runs, p: Perturbation, first=False):
    """Hold and delay the controller's command.

    The command issued now (or the held one, when the controller does not run this step) enters the pipeline;
    the one issued ``latency_steps`` ago leaves it. At the first step (``first``) the pipeline fills with the
    first command: the controller is taken to have issued it all along, so a delayed robot does not start
    unpowered.

    Args:
      state: the ``TimingState`` before this step.
      command: (nu,) the controller's output at this step [N m].
      runs: bool, whether the controller ran this step (``controller_runs``).
      p: the draw (its ``latency_steps``, clipped to the pipeline's depth).
      first: bool, whether this is step 0.

    Returns:
      (torques the motors get at this step (nu,) [N m], the new ``TimingState``).
    """
    issued = jnp.where(runs | first, command, state.held)
    shifted = jnp.concatenate([issued[None], state.pipeline[:-1]], axis=0)
    pipeline = jnp.where(first, jnp.broadcast_to(issued, state.pipeline.shape), shifted)
    applied = pipeline[jnp.clip(p.latency_steps, 0, pipeline.shape[0] - 1)]
    return applied, TimingState(pipeline, issued)


# -------------------------------------------------------------------------------------------------- push


def push_force(time, p: Perturbation):
    """The push on the torso at one time.

    Args:
      time: the time [s].
      p: the draw: ``push_force_n`` along ``push_direction_rad`` during
        [``push_time_s``, ``push_time_s + push_duration_s``).

    Returns:
      (3,) world force on the torso CoM [N] (zero outside the push, and its z always 0).
    """
    on = (time >= p.push_time_s) & (time < p.push_time_s + p.push_duration_s)
    magnitude = jnp.where(on, p.push_force_n, 0.0)
    return jnp.stack([magnitude * jnp.cos(p.push_direction_rad), magnitude * jnp.sin(p.push_direction_rad),
                      jnp.zeros_like(magnitude)])


def push_forces(p: Perturbation, first_step, steps: int, dt_s: float):
    """``push_force`` at each of ``steps`` control steps from ``first_step`` on, in one call.

    Args:
      p: the draw.
      first_step: the first control step (integer).
      steps: how many steps.
      dt_s: the robot's control period [s]: step k is at time k x ``dt_s``.

    Returns:
      (steps, 3) world forces [N], the numbers of the steps' own ``push_force`` calls.
    """
    return jax.vmap(lambda k: push_force(k * dt_s, p))(first_step + jnp.arange(steps, dtype=jnp.int32))


def push_xfrc(force, nbody: int, torso_body: int):
    """``xfrc_applied`` holding one force on the torso body.

    Args:
      force: (3,) world force [N], applied at the torso's CoM.
      nbody: the model's number of bodies.
      torso_body: the torso's body id.

    Returns:
      (nbody, 6) [force, torque] rows, zero but the torso's force.
    """
    return jnp.zeros((nbody, 6), force.dtype).at[torso_body, :3].set(force)
