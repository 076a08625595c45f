"""The tuning criterion: a weighted sum of tracking-error, contact-force and effort terms, plus a fall penalty.

Every term is >= 0 and 0 is ideal; a term whose criterion does not apply to a rollout (no wheeled steps,
say) is 0. With metrics ``m`` of one rollout (``sim/metrics.py``) and the config's ``weights``:

    x_rmse_m, z_rmse_m              weight * RMS torso tracking error [m]
    roll_max_abs_rad, pitch_max_abs_rad   weight * peak |roll|, |pitch| [rad]
    active_wheel_force_deficit      weight * relu(F_min_target - min active-wheel force) / F_min_target
    active_wheel_contact_loss       weight * (1 - fraction of wheeled steps with the active wheel in contact)
    passive_wheel_band              weight * (relu(lo - min passive force) / lo + relu(max - hi) / hi)
    torque_rms_nm                   weight * RMS leg joint torque [N m]
    fall (always on)                fall_penalty * (1 + (1 - survival_fraction)) if the rollout fell,
                                    plus fall_penalty more if it went non-finite

The errors are those of the time before a fall (``sim/metrics.py``), so the fall term dominates a fallen rollout
and shrinks the longer it stood. A gain set's objective is the mean over its rollouts (scenarios x slopes);
its status is the worst of its rollouts' (ok < torque_saturated < joint_limit < fell < nonfinite, decided
inside the compiled program: ``sim/metrics.py``) and ranking puts any status other than ok after every ok gain set,
the worse statuses later. The functions use ``jnp`` and differentiate (the autodiff tuner) and run on
numpy arrays alike.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from tecvp_jax.sim import metrics as metrics_lib

WEIGHT_TERMS = ("x_rmse_m", "z_rmse_m", "roll_max_abs_rad", "pitch_max_abs_rad", "active_wheel_force_deficit",
                "active_wheel_contact_loss", "passive_wheel_band", "torque_rms_nm")
DEFAULT_WEIGHTS = {"x_rmse_m": 100.0, "z_rmse_m": 100.0, "roll_max_abs_rad": 10.0, "pitch_max_abs_rad": 10.0,
                   "active_wheel_force_deficit": 1.0, "active_wheel_contact_loss": 1.0, "passive_wheel_band": 1.0,
                   "torque_rms_nm": 0.0}
DEFAULT_SPEC = {"weights": DEFAULT_WEIGHTS, "active_wheel_min_force_n": 50.0, "passive_wheel_band_n": [20.0, 300.0],
                "fall_penalty": 10.0}
# What each term's weight multiplies: (description, unit shown, factor from the quantity's own unit to it)
TERM_QUANTITIES = {
    "x_rmse_m": ("RMS torso x error", "mm", 1e3),
    "z_rmse_m": ("RMS torso z error", "mm", 1e3),
    "roll_max_abs_rad": ("peak abs(roll)", "mrad", 1e3),
    "pitch_max_abs_rad": ("peak abs(pitch)", "mrad", 1e3),
    "active_wheel_force_deficit": ("active-wheel force below its target, / target", "1", 1.0),
    "active_wheel_contact_loss": ("wheeled steps without active-wheel contact", "fraction", 1.0),
    "passive_wheel_band": ("passive-wheel force outside its band, / band edge", "1", 1.0),
    "torque_rms_nm": ("RMS leg joint torque", "N m", 1.0),
    "fall": ("fell: 2 - survival fraction (+1 if non-finite)", "1", 1.0),
}
STATUSES = metrics_lib.STATUSES  # ok, torque_saturated, joint_limit, fell, nonfinite (in order of severity)


def _applicable(value):
    return jnp.where(jnp.isfinite(value), value, 0.0)


def objective_terms(metrics: dict, spec: dict) -> dict:
    """Weighted terms of one rollout's (or a batch's) metrics, and their sum under ``"total"``.

    Args:
      metrics: metric name -> value of ``sim/metrics.py``: scalars of one rollout, or arrays of one shape
        (e.g. (R,)) of a batch. Reads ``x_rmse_m``, ``z_rmse_m`` [m], ``roll_max_abs_rad``,
        ``pitch_max_abs_rad`` [rad], ``torque_rms_nm`` [N m], ``active_wheel_min_fz_n``,
        ``passive_wheel_fz_min_n``, ``passive_wheel_fz_max_n`` [N], ``active_wheel_contact_fraction``,
        ``survival_fraction`` (fractions), ``fell`` and ``nonfinite`` (bool).
      spec: the objective spec (the keys of ``DEFAULT_SPEC``): ``weights`` (term -> weight),
        ``active_wheel_min_force_n`` (F_min_target [N], > 0), ``passive_wheel_band_n`` ([lo, hi] [N], > 0)
        and ``fall_penalty``.

    Returns:
      term name -> ``jnp`` value of the metrics' shape, for every name of ``WEIGHT_TERMS``, ``"fall"`` and
      ``"total"`` (the sum of the others). A term whose value is not finite (its criterion did not apply:
      NaN metrics) is 0.
    """
    w = spec["weights"]
    target = spec["active_wheel_min_force_n"]
    lo, hi = spec["passive_wheel_band_n"]
    relu = lambda v: jnp.maximum(v, 0.0)  # noqa: E731
    terms = {key: w[key] * _applicable(metrics[key]) for key in ("x_rmse_m", "z_rmse_m", "roll_max_abs_rad",
                                                                 "pitch_max_abs_rad", "torque_rms_nm")}
    terms["active_wheel_force_deficit"] = w["active_wheel_force_deficit"] * _applicable(
        relu(target - metrics["active_wheel_min_fz_n"]) / target)
    terms["active_wheel_contact_loss"] = w["active_wheel_contact_loss"] * _applicable(
        1.0 - metrics["active_wheel_contact_fraction"])
    terms["passive_wheel_band"] = w["passive_wheel_band"] * (
        _applicable(relu(lo - metrics["passive_wheel_fz_min_n"]) / lo)
        + _applicable(relu(metrics["passive_wheel_fz_max_n"] - hi) / hi))
    fell = jnp.asarray(metrics["fell"], jnp.float32)
    nonfinite = jnp.asarray(metrics["nonfinite"], jnp.float32)
    terms["fall"] = spec["fall_penalty"] * (fell * (2.0 - _applicable(metrics["survival_fraction"])) + nonfinite)
    terms["total"] = sum(terms[k] for k in (*WEIGHT_TERMS, "fall"))
    return terms


def term_weights(spec: dict) -> dict:
    """The weight of every term (the fall term's is ``fall_penalty``).

    Args:
      spec: the objective spec (``DEFAULT_SPEC``'s keys).

    Returns:
      term name -> weight, for every name of ``WEIGHT_TERMS`` and ``"fall"``.
    """
    return {**{k: spec["weights"][k] for k in WEIGHT_TERMS}, "fall": spec["fall_penalty"]}


def unweighted_terms(metrics: dict, spec: dict) -> dict:
    """What each weight multiplies: ``objective_terms`` with every weight and the fall penalty 1.

    Args:
      metrics: metric name -> value (scalars or arrays of one shape), as for ``objective_terms``.
      spec: the objective spec; only its force target and band are used, not its weights.

    Returns:
      term name -> value of the metrics' shape, for every name of ``WEIGHT_TERMS`` and ``"fall"`` (no
      ``"total"``), in the quantity's own unit (``TERM_QUANTITIES``: m, rad, N m or dimensionless); a term
      that does not apply is 0, as in the objective.
    """
    ones = {**spec, "weights": {k: 1.0 for k in WEIGHT_TERMS}, "fall_penalty": 1.0}
    terms = objective_terms(metrics, ones)
    terms.pop("total")
    return terms


def status_codes(metrics: dict) -> np.ndarray:
    """Each rollout's status code (index into ``STATUSES``), as the compiled program decided it.

    Args:
      metrics: metric name -> value; reads ``"status"`` (int codes, e.g. (R,)).

    Returns:
      The codes as int64, of ``metrics["status"]``'s shape.
    """
    return np.asarray(metrics["status"], np.int64)


def rank_order(objective: np.ndarray, status: np.ndarray) -> np.ndarray:
    """Indices of gain sets best first: by status code, then objective, then index.

    Status codes order by severity (``STATUSES``: every ok gain set first, non-finite last); a non-finite
    objective ranks as +inf. The order is deterministic (ties by index).

    Args:
      objective: (G,) objective of each gain set (lower is better).
      status: (G,) int status code of each gain set (index into ``STATUSES``).

    Returns:
      (G,) int indices into the gain sets, best first.
    """
    objective = np.where(np.isfinite(objective), objective, np.inf)
    return np.lexsort((np.arange(len(objective)), objective, status))
