"""``tecvp identify``: the perturbation keys of a robot fitted to its logs with ``mujoco.sysid``.

**Multiple shooting.** A legged robot's open-loop replay drifts within a second (a foot that lands a
millimetre early changes everything after it), so the fit never replays a whole log. It cuts each log into
short windows (``window_s``, default 20 ms, one every ``stride_s``), starts each window from the logged
state and replays the logged commands through the candidate model with plain C MuJoCo (``mujoco.rollout``,
every window and every finite-difference column in one call, one model per column): the commands issued
``latency_steps`` earlier, scaled by the motor strength as the actuators' gain. The residual is the
predicted minus the logged joint angles, joint rates, wheel rate, attitude (as a rotation vector), IMU rate
and, when logged, torso position and velocity, every ``residual_every``-th step, each channel divided by its
scale (``CHANNEL_SCALES``). Where the log has no torso position and velocity, each window's initial torso
height and velocity are four more parameters of the fit (first guess: the lowest foot or wheel on flat
ground, kept still), fitted alone for the nominal robot first; their Jacobian columns are computed for all
windows at once (a window's state moves only its own residual). The knee wheels' rates, never logged, are
set so that a wheel in contact rolls without sliding.

**The fit.** The physical parameters are a ``mujoco.sysid`` ``ParameterDict`` (bounds, nominal values),
fitted by ``sysid.optimize`` (MuJoCo's bounded Levenberg-Marquardt, ``mujoco.minimize``) with the block
finite-difference Jacobian above and a window-robust norm (``WindowCauchy``): on the wheeled logs a few
windows flip the active wheel from grip to slip for a slightly wrong model, and the robust norm keeps them
from holding the fit away from the optimum the other windows agree on.
Longer windows carry more information but a rougher cost: ``--window-s`` longer than ``coarse_window_s``
first fits the short windows and starts the long ones from there. The latency is an integer: it is
*profiled*, the other parameters fitted at every latency from 0 to ``max_latency_steps``; its value is the
best of the profile and its 95 % interval the latencies whose cost lies within the chi-square(1) bound of the
best (3.84 x the residual variance).

**Intervals.** The 95 % half-width of each parameter is the largest of three: ``sysid.calculate_intervals``
(residuals taken as independent), the window-clustered sandwich (``window_intervals``: a window's residuals
share the error of its logged initial state), and a delete-one-log jackknife (``jackknife_half_widths``:
what the logs' different motions disagree on, from refits and from one Gauss-Newton step each).

**Identifiable or not.** A parameter the logs do not constrain shows as a near-null direction of J^T J: its
interval from ``calculate_intervals`` is infinite or wider than ``IDENTIFIABLE_FRACTION`` of its search
range. Such a parameter is frozen at its nominal value (one warning line), the others are fitted again
without it, and ``identified.json`` marks it ``identifiable: false`` with no interval. Only when none of the
asked parameters is identifiable is it an error.

**Held out.** The last window of each log is never fitted: its residual, before (nominal model) and after
the fit, says whether the fit generalises beyond the windows it saw (without a logged torso, its initial
torso state is fitted for each model, the parameters fixed).
"""

from __future__ import annotations

import importlib.util
import io
import math
import os
from typing import NamedTuple

import numpy as np
import scipy.stats

from tecvp_jax.identify import log as log_lib
from tecvp_jax.identify.intervals import CHI2_1_95, intervals, rms, window_intervals
from tecvp_jax.identify.keys import GEOMETRY, IdentifyError, fit_keys, key_of
from tecvp_jax.identify.problem import (
    CHANNEL_SCALES,
    FD_FRACTION,
    FREE_STATE,
    FREE_STATE_FD,
    FREE_STATE_SCALE,
    Fit,
    Problem,
    row_owners,
    window_rows,
)
from tecvp_jax.identify.settings import Settings, coarse
from tecvp_jax.identify.windows import window_starts


def check_available() -> None:
    """Refuse to start when ``mujoco.sysid`` cannot be used (its own imports: absl, tabulate, ...).

    It runs before any log is read.

    Raises:
      IdentifyError: one line naming the missing modules and the extra that installs them.
    """
    missing = [m for m in ("absl", "tabulate", "colorama", "jinja2") if importlib.util.find_spec(m) is None]
    if missing:
        raise IdentifyError(f"tecvp identify needs mujoco.sysid's extra ({', '.join(missing)} missing): "
                            "pip install -e \".[sysid]\"")


IDENTIFIABLE_FRACTION = 0.1  # a 95 % half-width above this fraction of the search range: not identifiable


# ----------------------------------------------------------------------------------------------- models


# ---------------------------------------------------------------------------------------------- windows


# --------------------------------------------------------------------------------------------- rollouts


# ------------------------------------------------------------------------------------------------ fitting


def _values(names: list[str], x: np.ndarray, frozen: dict) -> dict:
    out = dict(frozen)
    out.update({n: float(v) for n, v in zip(names, x)})
    return out


class WindowCauchy:
    """A ``mujoco.minimize`` norm that robustifies each window's cost s_w = |r_w|^2 / 2 as c log(1 + s_w / c).

    A window whose replay has flipped a contact from grip to slip (a cost far above the others') pulls with weight
    c / (c + s_w) instead of 1, so a few such windows cannot hold the fit away from the optimum the others agree on;
    near the optimum, where every window fits, it is the quadratic norm. Gauss-Newton Hessian with those weights
    (positive semi-definite).

    Args:
      rows_per_window: residual rows of one window (``problem.window_rows``); r is read as (windows, rows).
      c: the scale of the robust cost (> 0), in units of the scaled squared residual.
    """

    def __init__(self, rows_per_window: int, c: float):
        self.rows, self.c = rows_per_window, float(c)

    def _costs(self, r):
        return 0.5 * np.sum(np.asarray(r).reshape(-1, self.rows) ** 2, axis=1)

    def value(self, r):
        """The robust cost sum_w c log(1 + s_w / c).

        Args:
          r: the flat residual, (windows x rows_per_window,).

        Returns:
          The cost.
        """
        s = self._costs(r)
        return float(np.sum(self.c * np.log1p(s / self.c)))

    def grad_hess(self, r, proj):
        """Gradient and Gauss-Newton Hessian of the robust cost through the residual's Jacobian.

        Args:
          r: the flat residual, (m, 1), m = windows x rows_per_window.
          proj: (m, n) the Jacobian of ``r`` (or its projection) on n directions.

        Returns:
          (proj^T W r, proj^T W proj), W the diagonal of each row's window weight c / (c + s_w).
        """
        w = 1.0 / (1.0 + self._costs(r) / self.c)
        weights = np.repeat(w, self.rows)[:, None]
        return proj.T @ (weights * r), proj.T @ (weights * proj)


ROBUST_ROUNDS = 3  # outer rounds of the robust fit, each with c from the current windows' costs
ROBUST_C_FACTOR = 3.0  # c = this x the median window cost at the round's start


def fit_at_latency(problem: Problem, free: list[str], frozen: dict, latency: int, x0: np.ndarray, v0: np.ndarray,
                   max_iters: int) -> Fit:
    """Least squares of the free parameters (and window velocities) at one latency with ``sysid.optimize``.

    ``ROBUST_ROUNDS`` rounds of the window-robust norm (``WindowCauchy``), c set at each round's start to
    ``ROBUST_C_FACTOR`` x the current windows' median cost; the rounds stop early once a round leaves its start.

    Args:
      problem: the replay problem.
      free: the fitted parameter names (``keys.fit_keys``).
      frozen: name -> value of the parameters held fixed.
      latency: the latency [control steps].
      x0: (len(free),) the start values, in each key's unit.
      v0: (4 x windows,) the start of the free-velocity windows' initial torso states [z m, vx, vy, vz m/s], or
        (0,).
      max_iters: the optimizer's iterations per round.

    Returns:
      The ``Fit``.
    """
    fit = None
    for _ in range(ROBUST_ROUNDS):
        fit = _fit_once(problem, free, frozen, latency, x0, v0, max_iters)
        if fit.x.size + fit.velocities.size == 0 or (np.allclose(fit.x, x0, rtol=1e-6, atol=0)
                                                     and np.allclose(fit.velocities, v0, rtol=1e-6, atol=0)):
            break
        x0, v0 = fit.x, fit.velocities
    return fit


def _fit_once(problem: Problem, free: list[str], frozen: dict, latency: int, x0: np.ndarray, v0: np.ndarray,
              max_iters: int) -> Fit:
    from mujoco import sysid  # lazy: optional dependency mujoco.sysid (extra [sysid])

    keys = [key_of(n) for n in free]
    params = sysid.ParameterDict()
    for k, value in zip(keys, x0):
        params.add(sysid.Parameter(k.name, float(value), k.low, k.high))
    if v0.size:
        params.add(sysid.Parameter("window_torso_z_m_and_velocity_m_s", v0, v0 - 1.0, v0 + 1.0))
    nx = len(keys)
    steps = np.array([FD_FRACTION * k.scale for k in keys])

    def split(x):
        x = np.asarray(x, np.float64).reshape(-1)
        return x[:nx], x[nx:]

    def flat(x):
        xp, xv = split(x)
        return np.concatenate(problem.residual_vectors([_values(free, xp, frozen)], latency,
                                                       xv[None] if xv.size else None)[0])

    def residual_fn(x, _params):
        return [flat(x)[:, None]], None, None

    def jacobian(x, r):
        xp, xv = split(x)
        r = np.asarray(r).reshape(-1)
        cands, deltas = [], []
        for j in range(nx):
            h = steps[j] if xp[j] + steps[j] <= keys[j].high else -steps[j]
            e = xp.copy()
            e[j] += h
            cands.append((e, xv))
            deltas.append(h)
        blocks = []
        if xv.size:
            for comp in range(FREE_STATE):
                e = xv.copy()
                e[comp::FREE_STATE] += FREE_STATE_FD[comp]
                blocks.append(e)
        values = [_values(free, c[0], frozen) for c in cands] + [_values(free, xp, frozen)] * len(blocks)
        vel = None
        if xv.size:
            vel = np.stack([c[1] for c in cands] + blocks)
        rows = problem.residual_vectors(values, latency, vel) if values else []
        jac = np.zeros((r.size, nx + xv.size))
        for j in range(nx):
            jac[:, j] = (np.concatenate(rows[j]) - r) / deltas[j]
        if xv.size:
            dr = [np.concatenate(rows[nx + comp]) - r for comp in range(FREE_STATE)]
            # a window's velocity moves only its own rows: map each velocity column to its window's rows
            owners = row_owners(problem)
            for col in range(xv.size):
                comp, window = col % FREE_STATE, col // FREE_STATE
                sel = owners == window
                jac[sel, nx + col] = dr[comp][sel] / FREE_STATE_FD[comp]
        return jac

    x_start = np.concatenate([x0, v0])
    rows = window_rows(problem)
    costs = 0.5 * np.sum(flat(x_start).reshape(-1, rows) ** 2, axis=1)
    norm = WindowCauchy(rows, max(ROBUST_C_FACTOR * float(np.median(costs)), 1e-9))
    output = io.StringIO()
    # sysid's own warnings (a start at a bound) are ours to report
    from absl import logging as absl_logging  # lazy: optional dependency absl (extra [sysid])

    level = absl_logging.get_verbosity()
    absl_logging.set_verbosity(absl_logging.ERROR)
    try:
        opt_params, result = sysid.optimize(params, residual_fn, optimizer="mujoco", verbose=False, jacobian=jacobian,
                                            max_iters=max_iters, output=output, norm=norm,
                                            x_scale=np.concatenate([[k.scale for k in keys],
                                                                    np.tile(FREE_STATE_SCALE, v0.size // FREE_STATE)]))
    finally:
        absl_logging.set_verbosity(level)
    x = np.asarray(result.x, np.float64).reshape(-1) if result.x is not None else x_start
    r = flat(x)
    jac = np.asarray(result.jac) if getattr(result, "jac", None) is not None else jacobian(x[:, None], r[:, None])
    if jac.shape != (r.size, x.size):
        jac = jacobian(x[:, None], r[:, None])
    xp, xv = split(x)
    per_log = problem.residual_vectors([_values(free, xp, frozen)], latency, xv[None] if xv.size else None)[0]
    lines = [line for line in output.getvalue().splitlines() if line.startswith("Terminated")]
    return Fit(xp, xv, float(r @ r), int(r.size), jac, per_log,
               {"objective": [float(o) for o in result.extras.get("objective", [])],
                "candidate": [np.asarray(c, np.float64).reshape(-1)[:nx] for c in result.extras.get("candidate", [])],
                "message": lines[-1] if lines else ""})


def _groups(problem: Problem) -> list[list[tuple[int, np.ndarray]]]:
    """The jackknife's groups: [(log index, windows left out)] per group, a log each with 3 or more logs, else 3
    interleaved groups of windows."""
    if len(problem.logs) >= 3:
        return [[(g, np.ones(problem.fit_windows[g].starts.size, bool))] for g in range(len(problem.logs))]
    return [[(i, np.arange(w.starts.size) % 3 == g) for i, w in enumerate(problem.fit_windows)] for g in range(3)]


def _jackknife(estimates: np.ndarray) -> np.ndarray:
    g = estimates.shape[0]
    if g < 2:
        return np.full(estimates.shape[1], np.inf)
    variance = (g - 1) / g * np.sum((estimates - estimates.mean(axis=0)) ** 2, axis=0)
    return float(scipy.stats.t.ppf(0.975, g - 1)) * np.sqrt(variance)


def jackknife_half_widths(problem: Problem, free: list[str], frozen: dict, latency: int, fit: Fit,
                          max_iters: int) -> np.ndarray:
    """95 % half-widths from a delete-one-group jackknife (``_groups``).

    Variance (G - 1) / G sum (x_g - mean)^2, Student's t with G - 1 degrees of freedom, the larger of two estimates
    x_g of the fit without group g: the fit repeated from the optimum, and one Gauss-Newton step from it,
    x_g = x - (J_-g^T J_-g)^-1 J_-g^T r_-g (the infinitesimal jackknife: it needs no rollout and does not stall
    where the optimizer stops at once on a rough cost). Unlike the Jacobian's intervals, it sees what differs
    between the logs' motions (a bias of the replay that one gait shows and another does not), not only the noise.

    Args:
      problem: the replay problem (its masks are restored after each refit).
      free: the fitted parameter names.
      frozen: name -> value of the parameters held fixed.
      latency: the chosen latency [control steps].
      fit: the fit at that latency.
      max_iters: the optimizer's iterations per round of each refit.

    Returns:
      (len(free),) half-widths in each key's unit; inf everywhere with fewer than two groups.
    """
    groups = _groups(problem)
    refits, steps = [], []
    r = np.concatenate(fit.residuals)
    j = fit.jacobian
    rows = window_rows(problem)
    offsets = np.cumsum([0] + [w.starts.size for w in problem.fit_windows])
    for group in groups:
        keep = np.ones(r.size, bool)
        for i, leave in group:
            for w in np.flatnonzero(leave):
                at = (offsets[i] + w) * rows
                keep[at:at + rows] = False
        if not keep.any():
            continue
        jk, rk = j[keep], r[keep]
        step = np.linalg.lstsq(jk, -rk, rcond=None)[0]
        steps.append(fit.x + step[:fit.x.size])
        saved = [m.copy() for m in problem.masks]
        for i, leave in group:
            problem.masks[i] = np.where(leave, 0.0, problem.masks[i])
        try:
            refits.append(fit_at_latency(problem, free, frozen, latency, fit.x, fit.velocities, max_iters).x)
        finally:
            problem.masks = saved
    if not steps:
        return np.full(fit.x.size, np.inf)
    return np.maximum(_jackknife(np.stack(refits)), _jackknife(np.stack(steps)))


def staged_fit(problem: Problem, free: list[str], frozen: dict, latency: int, x0: np.ndarray, v0: np.ndarray,
               max_iters: int) -> Fit:
    """``fit_at_latency`` in two stages when geometry is fitted with other parameters.

    First with the geometric parameters (``keys.GEOMETRY``) held at their start values, then all of them from there:
    the payload-length valley is narrow, and a fit of everything at once from the nominal robot can stall in it.

    Args:
      problem, free, frozen, latency, x0, v0, max_iters: as for ``fit_at_latency``.

    Returns:
      The final ``Fit``.
    """
    geo = [n for n in free if n.split(".")[0] in GEOMETRY]
    if not geo or len(geo) == len(free):
        return fit_at_latency(problem, free, frozen, latency, x0, v0, max_iters)
    start = dict(zip(free, x0))
    dyn = [n for n in free if n not in geo]
    first = fit_at_latency(problem, dyn, {**frozen, **{n: start[n] for n in geo}}, latency,
                           np.array([start[n] for n in dyn]), v0, max_iters)
    start.update(zip(dyn, first.x))
    return fit_at_latency(problem, free, frozen, latency, np.array([start[n] for n in free]), first.velocities,
                          max_iters)


def _profile(problem: Problem, first: Problem | None, free: list[str], frozen: dict, latencies: list[int],
             x_start: np.ndarray, v0: np.ndarray, settings: Settings, say) -> tuple[dict, dict]:
    """({latency: cost}, {latency: Fit}) of the final windows.

    Multiple shooting's continuation: every latency is first fitted on the short windows of ``first`` from
    ``x_start`` (their residual is nearly linear in the parameters, while the final windows' cost is rough with the
    active wheel's grip and slip); the final windows then start from that fit, for the best short-window latency,
    its neighbours and every latency within the short windows' 95 % bound.
    """
    starts = {lat: (x_start, v0) for lat in latencies}
    candidates = list(latencies)
    if first is not None:
        short = {}
        for lat in latencies:
            short[lat] = staged_fit(first, free, frozen, lat, x_start, v0, settings.max_iters)
            say(f"latency {lat} steps, {first.settings.window_s:g} s windows: cost {short[lat].cost:.6g}"
                + "".join(f", {n} {v:.5g}" for n, v in zip(free, short[lat].x)))
        best = min(short, key=lambda k: (short[k].cost, k))
        s2 = short[best].cost / max(short[best].residual_count - short[best].x.size - short[best].velocities.size, 1)
        candidates = sorted({lat for lat in latencies if short[lat].cost - short[best].cost <= CHI2_1_95 * s2}
                            | {lat for lat in (best - 1, best, best + 1) if lat in latencies})
        starts = {lat: (short[lat].x, short[lat].velocities) for lat in latencies}
    profile, fits = {}, {}
    for lat in candidates:
        fit = staged_fit(problem, free, frozen, lat, *starts[lat], settings.max_iters)
        profile[lat], fits[lat] = fit.cost, fit
        say(f"latency {lat} steps, {settings.window_s:g} s windows: cost {fit.cost:.6g}"
            + "".join(f", {n} {v:.5g}" for n, v in zip(free, fit.x)))
    return profile, fits


class Identification(NamedTuple):
    """What ``identify`` found (``export.identified_document`` writes it as identified.json).

    Attributes:
      asked: the names ``--params`` gave.
      parameters: name -> its estimate: value, low95, high95, half_width95 (the largest of the independent,
        window-clustered and jackknife half-widths) and each of them, identifiable, nominal, search_range, in the
        key's unit; ``{value: None, identifiable: False, nominal, search_range}`` where it is not identifiable;
        ``latency_steps``: value, low95, high95 in whole steps and its profile's cost per latency.
      residual: the RMS of the scaled residual channels before and after, on the fitted and the held-out windows,
        the channel scales and the residual variance.
      conditioning: the scaled condition number of J^T J and the names frozen as unidentifiable.
      logs: per log its path, steps, torso, windows, residual RMS and (a bag's) alignment.
      settings: the fit's ``settings.Settings``.
      warnings: one line per parameter that could not be identified.
      held_out: per log the held-out window's logged, nominal and fitted signals (fit.png, fit_traces.csv).
      fit: the final ``Fit`` at the chosen latency.
      free: the fitted parameter names, in the order of ``fit.x``.
    """

    asked: list
    parameters: dict
    residual: dict
    conditioning: dict
    logs: list
    settings: Settings
    warnings: list
    held_out: list
    fit: Fit
    free: list


def identify(logs: list[log_lib.RobotLog], asked: list[str], settings: Settings, progress=None) -> Identification:
    """Fit ``asked`` (``--params``) to ``logs``.

    Args:
      logs: the robot's logs (``log.RobotLog``, checked by ``check_logs``).
      asked: the names ``--params`` gave (``keys.parse_params``).
      settings: the windows and the optimiser (``settings.Settings``).
      progress: a callable taking one line, or None.

    Returns:
      An ``Identification``: the estimates, residuals and conditioning, and what the plots and the correlation
      need.

    Raises:
      IdentifyError: bad logs for the asked keys, or none of them identifiable.
    """
    say = progress or (lambda line: None)
    names, profile_latency = fit_keys(asked, settings.per_leg)
    check_logs(logs, names, profile_latency, settings)
    problem = Problem(logs, settings, names)
    short = coarse(settings)
    first_problem = Problem(logs, short, names) if short is not None else None
    nominal = {n: key_of(n).nominal for n in names}
    v0 = problem.initial_velocities()
    latencies = list(range(settings.max_latency_steps + 1)) if profile_latency else [0]
    if v0.size:  # no torso logged: first the windows' initial torso states alone, for the nominal robot
        v0 = fit_at_latency(first_problem or problem, [], dict(nominal), 0, np.zeros(0), v0, settings.max_iters).velocities
    before_fit = problem.residual_vectors([nominal], 0, v0[None] if v0.size else None)[0]
    held_nominal = problem.held_states(nominal, 0)
    before_held = problem.residual_vectors([nominal], 0, None if held_nominal is None else held_nominal[None],
                                           held=True)[0]
    free, frozen = list(names), {}
    warnings, unidentifiable = [], []
    x_start = np.array([nominal[n] for n in free])
    while True:
        profile, fits = _profile(problem, first_problem, free, frozen, latencies, x_start, v0, settings, say)
        best = min(profile, key=lambda k: (profile[k], k))
        fit = fits[best]
        dof = max(fit.residual_count - fit.x.size - fit.velocities.size, 1)
        s2 = fit.cost / dof
        half_iid = intervals(fit, fit.x.size) if free else np.zeros(0)
        half = np.maximum(window_intervals(fit, problem, fit.x.size), half_iid) if free else np.zeros(0)
        newly = []
        for n, h in zip(free, half_iid):
            k = key_of(n)
            if not math.isfinite(h) or h > IDENTIFIABLE_FRACTION * (k.high - k.low):
                newly.append(n)
        if not newly:
            break
        for n in newly:
            unidentifiable.append(n)
            frozen[n] = nominal[n]
            warnings.append(f"{n}: not identifiable from these logs (its 95 % half-width from J^T J exceeds "
                            f"{IDENTIFIABLE_FRACTION:g} of its search range [{key_of(n).low:g}, {key_of(n).high:g}]); "
                            f"kept at its nominal {nominal[n]:g}")
        last = dict(zip(free, fit.x))
        free = [n for n in free if n not in newly]
        x_start = np.array([last[n] for n in free])
        if not free and not profile_latency:
            break
    if free:
        half_jk = jackknife_half_widths(problem, free, frozen, best, fit, settings.max_iters)
        half = np.maximum(half, half_jk)
    else:
        half_jk = np.zeros(0)
    threshold = CHI2_1_95 * s2
    latency_doc = None
    if profile_latency:
        inside = [lat for lat, c in profile.items() if c - profile[best] <= threshold]
        latency_ok = len(inside) < len(latencies) or len(latencies) == 1
        latency_doc = {"value": int(best), "low95": int(min(inside)), "high95": int(max(inside)),
                       "identifiable": bool(latency_ok), "profile_cost": {str(k): v for k, v in profile.items()}}
        if not latency_ok:
            warnings.append(f"latency_steps: not identifiable from these logs (every latency 0-{latencies[-1]} fits "
                            "within the 95 % bound of the best)")
            latency_doc = {"value": None, "identifiable": False, "profile_cost": latency_doc["profile_cost"]}
    if not free and not (latency_doc and latency_doc["identifiable"]):
        raise IdentifyError("none of the asked parameters can be identified from these logs: " + "; ".join(warnings))
    fitted_values = _values(free, fit.x, frozen)
    held_fitted = problem.held_states(fitted_values, best)
    after_held = problem.residual_vectors([fitted_values], best, None if held_fitted is None else held_fitted[None],
                                          held=True)[0]
    parameters = {}
    for n in names:
        k = key_of(n)
        if n in free:
            j = free.index(n)
            value, h = float(fit.x[j]), float(half[j])
            parameters[n] = {"value": value, "low95": value - h, "high95": value + h, "half_width95": h,
                             "half_width95_independent_residuals": float(half_iid[j]),
                             "half_width95_jackknife": float(half_jk[j]),
                             "identifiable": True, "nominal": k.nominal, "search_range": [k.low, k.high]}
        else:
            parameters[n] = {"value": None, "identifiable": False, "nominal": k.nominal,
                             "search_range": [k.low, k.high]}
    if latency_doc is not None:
        parameters["latency_steps"] = latency_doc
    per_log = []
    for i, log in enumerate(logs):
        per_log.append({"path": log.path, "steps": log.steps, "torso_logged": log.has_torso,
                        "fitted_windows": int(problem.fit_windows[i].starts.size),
                        "held_out_window_start_s": float(log.time_s[problem.held_windows[i].starts[0]]),
                        "residual_rms": {"fitted_before": rms([before_fit[i]]), "fitted_after": rms([fit.residuals[i]]),
                                         "held_out_before": rms([before_held[i]]), "held_out_after": rms([after_held[i]])},
                        **({"alignment": log.alignment} if log.alignment else {})})
    residual = {"fitted": {"before": rms(before_fit), "after": rms(fit.residuals)},
                "held_out": {"before": rms(before_held), "after": rms(after_held)},
                "units": "RMS of the residual channels, each divided by its scale",
                "channel_scales": CHANNEL_SCALES, "residual_variance": s2}
    conditioning = {"cond_jtj_scaled": _scaled_condition(fit, free), "unidentifiable": unidentifiable}
    return Identification(list(asked), parameters, residual, conditioning, per_log, settings, warnings,
                          held_out_signals(problem, nominal, fitted_values, best, held_nominal, held_fitted), fit, free)


def held_out_signals(problem: Problem, nominal: dict, fitted: dict, latency: int, held_nominal=None,
                     held_fitted=None) -> list[dict]:
    """Per log, its held-out window: time, logged signals, and the nominal (latency 0) and fitted models'.

    Args:
      problem: the replay problem.
      nominal: name -> nominal value of every fitted parameter.
      fitted: name -> fitted value (frozen ones included).
      latency: the fitted latency [control steps].
      held_nominal: without a logged torso, the held-out windows' initial torso states for the nominal model
        (``Problem.held_states``), else None.
      held_fitted: the same for the fitted model.

    Returns:
      Per log {path, time_s (k,) [s], measured, before, after}: (k, C) signals at the compared steps (channel
      units, the attitude as a quaternion).
    """
    before = problem.predicted(problem.models([nominal]), 0, None if held_nominal is None else held_nominal[None],
                               held=True)[0]
    after = problem.predicted(problem.models([fitted]), latency, None if held_fitted is None else held_fitted[None],
                              held=True)[0]
    out = []
    every = problem.settings.residual_every
    for i, w in enumerate(problem.held_windows):
        k = int(w.starts[0])
        t = problem.logs[i].time_s[k + np.arange(every, problem.steps + 1, every)]
        out.append({"path": problem.logs[i].path, "time_s": t, "measured": w.measured[0], "before": before[i][0],
                    "after": after[i][0]})
    return out


def _scaled_condition(fit: Fit, free: list[str]) -> float | None:
    """cond(J^T J) of the physical parameters' columns, each scaled by its key's scale (what sysid's
    ``optimize(check_conditioning=True)`` warns on above 1e12)."""
    if not free:
        return None
    j = fit.jacobian[:, :len(free)] * np.array([key_of(n).scale for n in free])
    s = np.linalg.svd(j, compute_uv=False)
    return float((s[0] / s[-1]) ** 2) if s[-1] > 0 else float("inf")


def check_logs(logs: list[log_lib.RobotLog], names: list[str], latency: bool, settings: Settings) -> None:
    """Refuse logs that cannot serve the fit: too short for the parameters asked, mixed torso columns.

    Args:
      logs: the logs.
      names: the fitted parameter names (``keys.fit_keys``).
      latency: whether the latency is profiled (one more unknown).
      settings: the fit's settings.

    Raises:
      IdentifyError: some logs have the torso columns and others not, a log has no room for a fitted and a
        held-out window, or all logs together have fewer fitted windows than max(2, unknowns).
    """
    dt = settings.dt_s
    w = int(round(settings.window_s / dt))
    if len({log.has_torso for log in logs}) > 1:
        raise IdentifyError("the logs must all have the torso columns (pos_*, vel_*) or all lack them")
    unknowns = len(names) + (1 if latency else 0)
    total_windows = 0
    for log in logs:
        fitted, held = window_starts(log.steps, settings)
        if held < 0 or fitted.size < 1:
            need = settings.max_latency_steps + 1 + 2 * max(int(round(settings.stride_s / dt)), w) + w
            raise IdentifyError(f"{os.path.basename(log.path)}: {log.steps * dt:g} s is too short: "
                                f"a log needs at least {need * dt:g} s (a fitted and a held-out window of "
                                f"{settings.window_s:g} s, every {settings.stride_s:g} s)")
        total_windows += fitted.size
    if total_windows < max(2, unknowns):
        raise IdentifyError(f"the logs are too short for {unknowns} parameters: {total_windows} fitted windows of "
                            f"{settings.window_s:g} s; give at least {max(2, unknowns)} (longer logs or a smaller "
                            "--stride-s)")

