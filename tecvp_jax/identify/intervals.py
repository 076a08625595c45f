"""95 % intervals of a fit: residuals taken as independent (``intervals``) and the window-clustered sandwich
(``window_intervals``: a window's residuals share the error of its logged initial state)."""

from __future__ import annotations

import numpy as np

from tecvp_jax.identify.problem import Fit, Problem

CHI2_1_95 = 3.841458820694124  # the 95 % quantile of chi-square with 1 degree of freedom


def rms(vectors: list[np.ndarray]) -> float:
    """The root mean square of every element of ``vectors`` together.

    Args:
      vectors: arrays of any shape.

    Returns:
      The RMS, NaN when they hold no element.
    """
    v = np.concatenate([np.asarray(x).reshape(-1) for x in vectors])
    return float(np.sqrt(np.mean(v ** 2))) if v.size else float("nan")


def intervals(fit: Fit, count: int) -> np.ndarray:
    """95 % half-widths of the fit's first ``count`` parameters from ``sysid.calculate_intervals``.

    The residuals are taken as independent.

    Args:
      fit: the fit at its optimum.
      count: how many of its parameters (the physical ones, before the window states).

    Returns:
      (count,) half-widths in each parameter's unit; inf where J^T J is singular along a parameter.
    """
    from mujoco import sysid  # lazy: optional dependency mujoco.sysid (extra [sysid])

    with np.errstate(invalid="ignore", divide="ignore"):  # an all-zero J^T J: every interval infinite
        _, half = sysid.calculate_intervals([np.concatenate(fit.residuals)], fit.jacobian)
    return np.nan_to_num(np.asarray(half, np.float64)[:count], nan=np.inf)


def window_intervals(fit: Fit, problem: Problem, count: int) -> np.ndarray:
    """95 % half-widths that take each window as one independent sample.

    A cluster-robust "sandwich" covariance (J^T J)^-1 (sum_w J_w^T r_w r_w^T J_w) (J^T J)^-1, G / (G - 1)
    corrected, normal quantile. A window's residuals are not independent: the error of its logged initial state
    (sensor noise, the knee wheels' unlogged rates) moves all of them together, so the independent-residual
    interval of ``calculate_intervals`` is too narrow; windows are independent of each other.

    Args:
      fit: the fit at its optimum.
      problem: its replay problem (the rows of a window).
      count: how many of its parameters (the physical ones, before the window states).

    Returns:
      (count,) half-widths in each parameter's unit; all inf if J^T J's pseudo-inverse fails.
    """
    r = np.concatenate(fit.residuals)
    j = fit.jacobian
    per = len(np.arange(problem.settings.residual_every, problem.steps + 1, problem.settings.residual_every))
    rows = per * len(problem.channels)
    g = r.size // rows
    h = j.T @ j
    try:
        h_inv = np.linalg.pinv(h, rcond=1e-15, hermitian=True)
    except np.linalg.LinAlgError:
        return np.full(count, np.inf)
    meat = np.zeros_like(h)
    for w in range(g):
        s = j[w * rows:(w + 1) * rows].T @ r[w * rows:(w + 1) * rows]
        meat += np.outer(s, s)
    cov = h_inv @ meat @ h_inv * (g / max(g - 1, 1))
    return 1.959963984540054 * np.sqrt(np.maximum(np.diag(cov)[:count], 0.0))
