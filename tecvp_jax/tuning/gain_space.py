"""Gain sets as flat vectors, and the searched subspace of a sweep or a tuning run.

A compiled batch program takes gain sets as one array ``(batch, n)``: ``GainLayout`` maps such a vector to
the controller's gain pytree and back (pure ``jnp``, so it traces, vmaps and differentiates). A
``GainSpace`` picks which elements vary: each dimension is one gain element, or several elements tied
to one value, with bounds and a log or linear scale. Samplers draw points of the unit cube and the
space maps them to gain values; tuners work in log-gain space (``log_values``).
"""

from __future__ import annotations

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
    """Flat-vector view of one controller's gains."""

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
        return [f"{name}{i}" for _, name, length in self.entries for i in range(length)]

    def flatten(self, gains) -> np.ndarray:
        return np.concatenate([np.asarray(leaf, np.float64).reshape(-1) for leaf in jax.tree.leaves(gains)])

    def unflatten(self, flat):
        """Gain pytree from ``flat`` (..., size); works on numpy and traced jnp arrays."""
        return gains_lib.gains_from_leaves(self.controller, [flat[..., self.slices[name]] for name in self.names])


class Dimension(NamedTuple):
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
    """The dimensions of ``space`` whose ``values`` (one gain set, (ndim,)) sit on a bound."""
    hits = []
    for d, v in zip(space.dimensions, np.asarray(values, np.float64)):
        for side, bound in (("low", d.low), ("high", d.high)):
            if abs(v - bound) <= BOUND_RTOL * abs(bound):
                key = side if d.relative is None else d.relative
                hits.append(BoundHit(d.label, side, float(v), f"gain_space.parameters[{d.parameter}].{key}"))
    return hits


def bound_note(hits: list[BoundHit], what: str = "the best gain set") -> str | None:
    """One line naming each bound that ``what`` sits on and the field to widen (None: no bound hit)."""
    if not hits:
        return None
    where = "; ".join(f"{h.label} = {h.value:g} on its {'upper' if h.side == 'high' else 'lower'} bound "
                      f"({h.field})" for h in hits)
    return (f"{what} sits on a bound of the search space: {where}; widen {'it' if len(hits) == 1 else 'them'}, "
            "the optimum may lie beyond")


class GainSpace:
    """Dimensions searched around a base gain set (the values of every element not searched)."""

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
        unit = np.asarray(unit, np.float64)
        out = np.empty_like(unit)
        for j, d in enumerate(self.dimensions):
            if d.scale == "log":
                out[..., j] = np.exp(self.log_low[j] + unit[..., j] * (self.log_high[j] - self.log_low[j]))
            else:
                out[..., j] = d.low + unit[..., j] * (d.high - d.low)
        return out

    def to_flat(self, values):
        """Full flat gain vectors (..., layout.size) from dimension values (..., ndim); numpy or jnp."""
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
        """Dimension values of full flat vectors (the first element of each tied group)."""
        flat = np.asarray(flat, np.float64)
        if not self.dimensions:
            return np.zeros(flat.shape[:-1] + (0,))
        return np.stack([flat[..., d.indices[0]] for d in self.dimensions], axis=-1)


def sample_unit(sampler: str, ndim: int, count: int | None, points: int | None, seed: int) -> np.ndarray:
    """Points of the unit cube [0, 1]^ndim: a full grid of ``points`` per axis (cell edges included), or
    ``count`` uniform-random or scrambled-Sobol points; deterministic in ``seed``."""
    if ndim == 0:
        return np.zeros((1, 0))
    if sampler == "grid":
        axis = np.linspace(0.0, 1.0, points) if points > 1 else np.array([0.5])
        mesh = np.meshgrid(*([axis] * ndim), indexing="ij")
        return np.stack([m.reshape(-1) for m in mesh], axis=-1)
    if sampler == "random":
        return np.random.default_rng(seed).random((count, ndim))
    import warnings

    from scipy.stats import qmc

    with warnings.catch_warnings():  # a count that is not a power of two only loses balance properties
        warnings.simplefilter("ignore")
        return qmc.Sobol(d=ndim, scramble=True, seed=seed).random(count)
