"""Terrains as data: the ramp planes' poses are fields of the (batched) ``mjx.Model``.

The MJCF has a flat ground plane and three ramp planes, each seen only by one lateral group of contact
geoms (left: LF, LR; centre: MF, MR, active wheel; right: RF, RR). A ramp of slope ``slope_rad`` starts at
``ramp_start_x`` [m]; a disabled ramp is parked 10 m under the ground. So the terrains of the paper are
  flat:            no ramp enabled
  uniform slope:   all ramps, start far behind the robot
  flat-to-slope:   all ramps ("all", Fig. 14)
  one-sided slope: left ramp only ("one_side", Fig. 16), or left + centre ("one_side_active", Fig. 18)
and a batch of slopes or variants is one array axis, compiled once.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

VARIANTS = {
    "flat": (0.0, 0.0, 0.0),
    "all": (1.0, 1.0, 1.0),
    "one_side": (1.0, 0.0, 0.0),
    "one_side_active": (1.0, 1.0, 0.0),
}
RAMP_Y = (0.55, 0.0, -0.55)  # where the ramp planes are drawn (collision ignores it: planes are infinite)
PARKED_Z = -10.0
MAX_SLOPE_DEG = 30.0


class Terrain(NamedTuple):
    """One terrain as arrays (a batch of them: each leaf with a leading batch axis, for ``jax.vmap``).

    Attributes:
      slope_rad: () the ramps' slope [rad].
      ramp_start_x: () world x where the ramps start rising [m].
      enabled: (3,) 1.0 where the left / centre / right ramp exists, 0.0 where it is parked.
    """

    slope_rad: jnp.ndarray  # ()
    ramp_start_x: jnp.ndarray  # () [m]
    enabled: jnp.ndarray  # (3,) 1.0 where the left / centre / right ramp exists


def make_terrain(variant: str, slope_deg: float, ramp_start_x: float) -> Terrain:
    """The ``Terrain`` of a named variant, as float32 arrays.

    Args:
      variant: a key of ``VARIANTS`` ("flat", "all", "one_side", "one_side_active").
      slope_deg: the ramps' slope [deg], in [0, ``MAX_SLOPE_DEG``].
      ramp_start_x: world x where the ramps start [m].

    Returns:
      The terrain (slope converted to rad).

    Raises:
      ValueError: an unknown ``variant``, or a ``slope_deg`` that is not finite or outside [0, ``MAX_SLOPE_DEG``].
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant: unknown terrain variant {variant!r}; allowed: {sorted(VARIANTS)}")
    if not np.isfinite(slope_deg) or not 0.0 <= slope_deg <= MAX_SLOPE_DEG:
        raise ValueError(f"slope_deg: {slope_deg} is outside the terrain's range [0, {MAX_SLOPE_DEG}] degrees")
    return Terrain(
        slope_rad=jnp.asarray(np.deg2rad(slope_deg), jnp.float32),
        ramp_start_x=jnp.asarray(ramp_start_x, jnp.float32),
        enabled=jnp.asarray(VARIANTS[variant], jnp.float32),
    )


def ramp_geom_poses(terrain: Terrain):
    """Poses of the three ramp planes (left, centre, right) for ``terrain``.

    Each enabled ramp is a plane through (x0, y, 0) whose normal is (-sin a, 0, cos a): the z axis rotated
    about y by -a, with x0 = ``ramp_start_x``, y from ``RAMP_Y`` and a = ``slope_rad``; a disabled one is at
    z = ``PARKED_Z``.

    Args:
      terrain: one (unbatched) terrain.

    Returns:
      (geom_pos (3, 3) [m], geom_quat (3, 4) [w, x, y, z]), one row per ramp.
    """
    half = -0.5 * terrain.slope_rad
    quat = jnp.stack([jnp.cos(half), 0.0 * half, jnp.sin(half), 0.0 * half])
    quats = jnp.tile(quat[None], (3, 1))
    z = jnp.where(terrain.enabled > 0.5, 0.0, PARKED_Z)
    pos = jnp.stack([jnp.full(3, terrain.ramp_start_x), jnp.asarray(RAMP_Y), z], axis=-1)
    return pos, quats


def apply_terrain(mjx_model, terrain: Terrain, ramp_geom_ids):
    """A copy of ``mjx_model`` with the ramps of ``terrain`` (vmap this over a batch of terrains).

    Args:
      mjx_model: an ``mjx.Model`` whose geoms include the three ramp planes.
      terrain: one (unbatched) terrain.
      ramp_geom_ids: (3,) geom ids of ramp_left, ramp_center, ramp_right (``ModelIndex.ramp_geoms``).

    Returns:
      ``mjx_model`` with ``geom_pos`` and ``geom_quat`` of the ramps replaced (``ramp_geom_poses``).
    """
    pos, quat = ramp_geom_poses(terrain)
    ids = jnp.asarray(ramp_geom_ids)
    return mjx_model.tree_replace({
        "geom_pos": mjx_model.geom_pos.at[ids].set(pos),
        "geom_quat": mjx_model.geom_quat.at[ids].set(quat),
    })


def ground_height(x, terrain: Terrain, group: int):
    """Terrain height under lateral group ``group`` at world ``x``.

    Args:
      x: world x [m], any shape.
      terrain: one (unbatched) terrain.
      group: the lateral group of contact geoms: 0 left, 1 centre, 2 right.

    Returns:
      The height [m], shaped like ``x``: 0 on flat ground and before the ramp's start, the ramp's height after.
    """
    ramp = (x - terrain.ramp_start_x) * jnp.tan(terrain.slope_rad)
    return jnp.where(terrain.enabled[group] > 0.5, jnp.maximum(0.0, ramp), 0.0)


def sphere_centre_height(x, radius, terrain: Terrain, group: int):
    """Height of the centre of a sphere resting on the terrain at world ``x`` (envelope of the two planes).

    Args:
      x: world x of the sphere's centre [m], any shape.
      radius: the sphere's radius [m].
      terrain: one (unbatched) terrain.
      group: the lateral group of contact geoms: 0 left, 1 centre, 2 right.

    Returns:
      The centre's height [m], shaped like ``x``: at least ``radius`` (resting on the ground).
    """
    ramp = (x - terrain.ramp_start_x) * jnp.tan(terrain.slope_rad) + radius / jnp.cos(terrain.slope_rad)
    return jnp.where(terrain.enabled[group] > 0.5, jnp.maximum(radius, ramp), radius)
