"""Gain sets as flat vectors, and the searched subspace of a sweep or a tuning run.

A compiled batch program takes gain sets as one array ``(batch, n)``: ``GainLayout`` maps such a vector to
the controller's gain pytree and back (pure ``jnp``, so it traces, vmaps and differentiates). A
``GainSpace`` picks which elements vary: each dimension is one gain element, or several elements tied
to one value, with bounds and a log or linear scale. Samplers draw points of the unit cube and the
space maps them to gain values; tuners work in log-gain space (``log_values``).
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from tecvp_jax.control import gains as gains_lib

# (section, name, length) in the flat vector's order (the gain pytree's leaf order, ``gains.gain_fields``);
# names are unique within a controller.
LAYOUTS = {controller: tuple(tuple(field) for field in gains_lib.gain_fields(controller))
           for controller in gains_lib.GAIN_TEMPLATES}
SAMPLERS = ("grid", "random", "sobol")
SCALES = ("log", "linear")


class GainLayout:
    """Flat-vector view of one controller's gains.

    Args:
      controller: a key of ``LAYOUTS`` (``gains.GAIN_TEMPLATES``: ``tecvp`` or ``vmc``).

    Attributes:
      controller: the controller's name.
      entries: ``(section, name, length)`` of each gain vector, in flat order.
      slices: gain name -> its ``slice`` of the flat vector.
      size: n, the length of the flat vector.
      names: the gain names, in flat order.
    """

    def __init__(self, controller: str):
        self.controller = controller
        self.entries = LAYOUTS[controller]
        self.slices, start = {}, 0
        for _, name, length in self.entries:
            self.slices[name] = slice(start, start + length)
            start += length
        self.size = start
        self.names = tuple(name for _, name, _ in self.entries)

    def element_labels(self):
        """Labels of the n flat elements in order: the gain's name and the element's index (``K0``, ``K1``, ...).

        Returns:
          A list of ``size`` strings.
        """
        return [f"{name}{i}" for _, name, length in self.entries for i in range(length)]

    def flatten(self, gains) -> np.ndarray:
        """The flat vector of one gain set.

        Args:
          gains: this controller's gain pytree (one gain set: each leaf a vector).

        Returns:
          (size,) float64, the leaves concatenated in ``gain_fields`` order.
        """
        return np.concatenate([np.asarray(leaf, np.float64).reshape(-1) for leaf in jax.tree.leaves(gains)])

    def unflatten(self, flat):
        """Gain pytree from flat vectors; works on numpy and traced jnp arrays.

        Args:
          flat: (..., size) flat gain vectors.

        Returns:
          This controller's gain pytree, each leaf (..., length) of ``flat``'s array type.
        """
        return gains_lib.gains_from_leaves(self.controller, [flat[..., self.slices[name]] for name in self.names])


class Dimension(NamedTuple):
    """One searched dimension: a gain element, or several tied to one value, with bounds [low, high] in the
    gain's own unit and a scale (``log`` or ``linear``)."""

    label: str  # e.g. "K" (all elements tied), "K[0,1]" (two tied), "Kd1" (one element)
    gain: str
    indices: tuple  # positions in the flat vector
    low: float
    high: float
    scale: str  # "log" or "linear"
    parameter: int = 0  # index of the config's gain_space.parameters entry that defines it
    relative: str | None = None  # "span" or "factors": the config gave the bounds relative to the base gain set


class BoundHit(NamedTuple):
    """A searched dimension whose value sits on one of its bounds."""

    label: str
    side: str  # "low" or "high"
    value: float
    field: str  # the config field to widen, e.g. "gain_space.parameters[0].high"


BOUND_RTOL = 1e-6  # a value within this relative distance of a bound is on it (grids hit bounds to rounding)


def bound_hits(space: "GainSpace", values: np.ndarray) -> list[BoundHit]:
    """The dimensions of ``space`` whose values sit on a bound (within ``BOUND_RTOL`` of it, relative).

    Args:
      space: the searched space.
      values: (ndim,) dimension values of one gain set.

    Returns:
      One ``BoundHit`` per (dimension, bound) hit, in dimension order; empty when none is.
    """
    hits = []
    for d, v in zip(space.dimensions, np.asarray(values, np.float64)):
        for side, bound in (("low", d.low), ("high", d.high)):
            if abs(v - bound) <= BOUND_RTOL * abs(bound):
                key = side if d.relative is None else d.relative
                hits.append(BoundHit(d.label, side, float(v), f"gain_space.parameters[{d.parameter}].{key}"))
    return hits


def bound_note(hits: list[BoundHit], what: str = "the best gain set") -> str | None:
    """One line naming each bound that ``what`` sits on and the config field to widen.

    Args:
      hits: ``bound_hits`` of one gain set.
      what: how the line names that gain set.

    Returns:
      The line, or ``None`` when ``hits`` is empty.
    """
    if not hits:
        return None
    where = "; ".join(f"{h.label} = {h.value:g} on its {'upper' if h.side == 'high' else 'lower'} bound "
                      f"({h.field})" for h in hits)
    return (f"{what} sits on a bound of the search space: {where}; widen {'it' if len(hits) == 1 else 'them'}, "
            "the optimum may lie beyond")


class GainSpace:
    """Dimensions searched around a base gain set (the values of every element not searched).

    Args:
      layout: the controller's flat layout.
      base_flat: (size,) the base gain set, flat.
      dimensions: the searched dimensions, in order.

    Attributes:
      layout, base, dimensions: the arguments (``base`` as float64).
      ndim: the number of dimensions.
      low, high: (ndim,) float64 bounds of each dimension.
      log_low, log_high: (ndim,) their natural logs (the bounds of a tuner's theta).
      labels: each dimension's label.
    """

    def __init__(self, layout: GainLayout, base_flat: np.ndarray, dimensions: list[Dimension]):
        self.layout = layout
        self.base = np.asarray(base_flat, np.float64)
        self.dimensions = list(dimensions)
        self.ndim = len(self.dimensions)
        self.low = np.array([d.low for d in self.dimensions], np.float64)
        self.high = np.array([d.high for d in self.dimensions], np.float64)
        self.log_low, self.log_high = np.log(self.low), np.log(self.high)
        self.labels = [d.label for d in self.dimensions]

    # unit cube <-> values
    def from_unit(self, unit: np.ndarray) -> np.ndarray:
        """Dimension values of points of the unit cube.

        Args:
          unit: (..., ndim) points in [0, 1]^ndim.

        Returns:
          (..., ndim) float64 values: exp(log_low + u (log_high - log_low)) on a log scale,
          low + u (high - low) on a linear one.
        """
        unit = np.asarray(unit, np.float64)
        out = np.empty_like(unit)
        for j, d in enumerate(self.dimensions):
            if d.scale == "log":
                out[..., j] = np.exp(self.log_low[j] + unit[..., j] * (self.log_high[j] - self.log_low[j]))
            else:
                out[..., j] = d.low + unit[..., j] * (d.high - d.low)
        return out

    def to_flat(self, values):
        """Full flat gain vectors from dimension values; numpy or jnp (it traces and differentiates).

        Args:
          values: (..., ndim) dimension values; a ``np.ndarray`` gives numpy, anything else ``jnp``.

        Returns:
          (..., layout.size): the base gain set with every element of each dimension (all its tied
          indices) set to that dimension's value.
        """
        xp = jnp if not isinstance(values, np.ndarray) else np
        values = xp.asarray(values)
        flat = xp.broadcast_to(xp.asarray(self.base), values.shape[:-1] + (self.layout.size,))
        for j, d in enumerate(self.dimensions):
            idx = np.asarray(d.indices)
            column = values[..., j:j + 1]
            if xp is np:
                flat = flat.copy()
                flat[..., idx] = column
            else:
                flat = flat.at[..., idx].set(jnp.broadcast_to(column, values.shape[:-1] + (len(idx),)))
        return flat

    def values_of(self, flat: np.ndarray) -> np.ndarray:
        """Dimension values of full flat vectors (the first element of each tied group).

        Args:
          flat: (..., layout.size) flat gain vectors.

        Returns:
          (..., ndim) float64 values ((..., 0) without dimensions).
        """
        flat = np.asarray(flat, np.float64)
        if not self.dimensions:
            return np.zeros(flat.shape[:-1] + (0,))
        return np.stack([flat[..., d.indices[0]] for d in self.dimensions], axis=-1)


def sample_unit(sampler: str, ndim: int, count: int | None, points: int | None, seed: int) -> np.ndarray:
    """Points of the unit cube [0, 1]^ndim; deterministic in ``seed``.

    Args:
      sampler: one of ``SAMPLERS``: ``grid`` (a full grid of ``points`` per axis, cell edges included; one
        point at 0.5 when ``points`` is 1), ``random`` (uniform) or ``sobol`` (scrambled Sobol).
      ndim: the cube's dimension.
      count: the points drawn (``random`` and ``sobol``).
      points: points per axis (``grid``).
      seed: the random seed (``random`` and ``sobol``).

    Returns:
      (N, ndim) float64 points: N = points^ndim for ``grid``, ``count`` otherwise; (1, 0) when ``ndim`` is 0.
    """
    if ndim == 0:
        return np.zeros((1, 0))
    if sampler == "grid":
        axis = np.linspace(0.0, 1.0, points) if points > 1 else np.array([0.5])
        mesh = np.meshgrid(*([axis] * ndim), indexing="ij")
        return np.stack([m.reshape(-1) for m in mesh], axis=-1)
    if sampler == "random":
        return np.random.default_rng(seed).random((count, ndim))
    from scipy.stats import qmc  # lazy: keeps `tecvp --help` fast (scipy.stats ~0.9 s; on tecvp's parser path)

    with warnings.catch_warnings():  # a count that is not a power of two only loses balance properties
        warnings.simplefilter("ignore")
        return qmc.Sobol(d=ndim, scramble=True, seed=seed).random(count)
