"""The tuners of ``tecvp tune`` as values (optax style): ``init(theta0, settings) -> State``, ``ask(state,
settings) -> thetas (P, d)`` to evaluate, and a pure ``step(state, settings, fitness) -> State``.

A State is an immutable NamedTuple of numpy arrays and Python scalars (the ES's optax state, a pytree, sits
inside it): nothing is changed in place, ``ask`` is a pure function of the state (its random numbers come
from ``np.random.default_rng([seed, iteration])``, so no generator object is kept), and a checkpoint is the
state's leaves (``leaves`` / ``from_leaves``, rebuilt on the structure of a fresh ``init``). ``make_es`` and
``make_cmaes`` bind the settings into a ``Tuner`` of the three functions and two for the history
(``reported``: which evaluated row a history line shows; ``diagnostic``: its ``grad_norm`` column).

``fitness`` is a ``Fitness``: the objectives of the evaluated rows and their rank status (0 ok; with
perturbations, 0 for a set that meets ``objective.min_success_rate``). Each tuner folds the status in its
own way: ES ranks the raw objectives (non-finite ones as 1e9) and uses the status for its best point and its
backtracking; CMA-ES minimises ``objective + 1e3 * status`` (or, where the fitness carries an ``order``, each
row's place in it).

- ES (``es_*``): antithetic Gaussian perturbations theta +- sigma * eps (``population`` of them, after the
  centre), the estimate g = sum_i u_i eps_i / (population * sigma) of centred ranks (or centred values) u fed
  to the optax optimizer, theta clipped into the bounds, sigma on a cosine schedule, and backtracking: a
  centre whose status is worse than the best point's returns to the best point with fresh optimizer moments
  (the learning-rate schedule's count goes on).
- CMA-ES (``cmaes_*``): Hansen's (mu/mu_w, lambda)-CMA-ES (N. Hansen, "The CMA Evolution Strategy: A
  Tutorial", arXiv:1604.00772, 2016: the default weights, c_sigma, d_sigma, c_c, c_1, c_mu of its table 1,
  the cumulative step-size adaptation (eqs. 43-44), the rank-one and rank-mu covariance update with the h_sigma
  stall (eqs. 45-47), c_m = 1), one eigendecomposition of C per iteration (d <= 16 here). Pure numpy
  functions: a checkpoint stores the state's arrays directly (nothing is replayed on resume), and every
  iteration's normals are ``default_rng([seed, iteration])``'s.
  **Bounds**: the points are sampled from N(m, sigma^2 C) and clipped into [log_low, log_high] to be
  evaluated; the update uses the *repaired* (clipped) points, the ones whose fitness it was told, so the
  mean, a weighted mean of points inside the bounds, stays inside (Hansen 2016, appendix B, "repair"); a
  repaired step y = (x_clipped - m) / sigma longer in the Mahalanobis norm than sqrt(d) + 2 d / (d + 2) is
  shortened to it, so that clipping far outside the bounds cannot blow up the step-size path.
- Gradient descent (``gradient_*``, ``tune.method: autodiff``): the optimizer step of a value and gradient; it
  asks for one row, its theta, and its fitness carries the gradient (``Fitness.gradient``).

theta is the log of the searched dimensions (``gain_space``) throughout.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from tecvp_jax.tuning import objective as obj

NO_STATUS = 2**31 - 1  # the status of "no point yet": any evaluated point is better
NONFINITE_VALUE = 1e9  # what ES and CMA-ES rank a non-finite objective as
STATUS_PENALTY = 1e3  # CMA-ES minimises objective + STATUS_PENALTY * rank status


class Fitness(NamedTuple):
    """What a step is told about the rows of ``ask`` (each (P,)).

    ``objective`` and ``status`` (rank status) always; with ``tune.ranking: feasibility_first`` or a race over
    draws (``tuning/halving.py``) also ``shortfall`` (the worst scenario's success rate below the minimum),
    ``order`` (int indices best first: the ranking the tuner follows in place of its own) and ``full`` (bool:
    the row saw every draw; only those may become the best point or a candidate); a race also gives
    ``draws`` (int: the draws each row saw; None: every draw)."""

    objective: np.ndarray
    status: np.ndarray
    shortfall: np.ndarray | None = None
    order: np.ndarray | None = None
    full: np.ndarray | None = None
    draws: np.ndarray | None = None  # int: the draws each row saw in a race (None: every draw)
    gradient: np.ndarray | None = None  # (P, d) the objective's gradient w.r.t. each row (a gradient tuner's)


class Best(NamedTuple):
    """The best point so far (success-rate shortfall first, then status, then objective) and the iteration
    that evaluated it.

    Attributes:
      theta: (d,) float64 the point (log of the searched dimensions).
      objective: its objective (+inf for no point yet).
      status: its rank status (``NO_STATUS``: no point yet).
      iteration: the iteration that evaluated it (1-based; 0 for no point yet).
      shortfall: its worst scenario's success rate below the minimum (0 without feasibility ranking).
    """

    theta: np.ndarray
    objective: float
    status: int
    iteration: int
    shortfall: float = 0.0


def no_best(theta0: np.ndarray) -> Best:
    """The ``Best`` of no point yet, at ``theta0`` (d,): objective and shortfall +inf, status ``NO_STATUS``
    (any evaluated point is better), iteration 0."""
    return Best(np.array(theta0, np.float64), float("inf"), NO_STATUS, 0, float("inf"))


def rank_key(objective, status, shortfall=0.0) -> tuple:
    """The order of points: success-rate shortfall first (0 without feasibility ranking), then status, then
    objective (non-finite ones last).

    Args:
      objective: the point's objective.
      status: its rank status.
      shortfall: its success-rate shortfall (compared rounded to 9 decimals).

    Returns:
      ``(shortfall, status, objective)``; a smaller tuple is a better point.
    """
    return (round(float(shortfall), 9), int(status), float(objective) if np.isfinite(objective) else np.inf)


def updated_best(best: Best, thetas: np.ndarray, fitness: Fitness, iteration: int) -> Best:
    """``best`` after seeing ``thetas`` in order (a later point replaces it only if strictly better; rows that
    did not see every draw are skipped).

    Args:
      best: the best point so far.
      thetas: (P, d) the evaluated points.
      fitness: their fitness (each field (P,)); ``full`` ``False`` skips a row.
      iteration: the iteration that evaluated them (recorded in a new best point).

    Returns:
      The new ``Best`` (``best`` itself when no row is strictly better by ``rank_key``).
    """
    best_key = rank_key(best.objective, best.status, best.shortfall if np.isfinite(best.shortfall) else 0.0)
    if best.status == NO_STATUS:
        best_key = (np.inf, NO_STATUS, np.inf)
    for i in range(len(thetas)):
        if fitness.full is not None and not fitness.full[i]:
            continue
        short = 0.0 if fitness.shortfall is None else float(fitness.shortfall[i])
        key = rank_key(fitness.objective[i], fitness.status[i], short)
        if key < best_key:
            best = Best(np.array(thetas[i], np.float64), float(fitness.objective[i]), int(fitness.status[i]),
                        int(iteration), short)
            best_key = key
    return best


class Tuner(NamedTuple):
    """A tuner with its settings bound: ``init(theta0)``, ``ask(state)``, ``step(state, fitness)``,
    ``reported(thetas, fitness)`` (the row a history line shows), ``diagnostic(state)`` (its grad_norm
    column: the ES estimate's norm, CMA-ES's sigma), ``centre(state)`` (where the search stands: a candidate of
    the tune's selection) and ``gradient`` (its ``step`` needs ``Fitness.gradient``; it asks for one row, not a
    population)."""

    name: str
    init: Callable
    ask: Callable
    step: Callable
    reported: Callable
    diagnostic: Callable
    centre: Callable  # state -> the search's current centre (ES theta, CMA-ES mean)
    gradient: bool = False


# ---------------------------------------------------------------------------------------------------- ES

class EsSettings(NamedTuple):
    """The settings of an ES tune.

    Attributes:
      optimizer: the optax transformation fed the gradient estimate.
      population: perturbed points per iteration (even: antithetic pairs), evaluated after the centre.
      sigma: the initial perturbation scale, in log-gain units (theta is the natural log of the gains).
      sigma_decay_to: the last iteration's scale as a fraction of ``sigma`` (``es_sigma``), in (0, 1].
      iterations: the length of the sigma schedule.
      fitness_shaping: ``centered_ranks`` or ``none`` (the objectives minus their mean).
      backtrack: return to the best point when the centre's status is worse than the best point's.
      seed: the noise seed (``es_noise``).
      log_low, log_high: (d,) the bounds of theta.
    """

    optimizer: optax.GradientTransformation
    population: int  # antithetic perturbations (even), evaluated after the centre
    sigma: float
    sigma_decay_to: float
    iterations: int  # of the sigma schedule
    fitness_shaping: str  # centered_ranks | none
    backtrack: bool
    seed: int
    log_low: np.ndarray
    log_high: np.ndarray


class EsState(NamedTuple):
    """An ES search: iterations done, the centre theta (d,), the optax state, the best point and the last
    estimate's norm."""

    iteration: int  # iterations done
    theta: np.ndarray  # (d,) the centre
    opt_state: Any  # the optax state (a pytree)
    best: Best
    grad_norm: float  # of the last iteration's estimate (nan before the first)


def es_init(theta0: np.ndarray, s: EsSettings) -> EsState:
    """The ES state before the first iteration: centre ``theta0`` (d,), a fresh optimizer state, no best point."""
    theta0 = np.array(theta0, np.float64)
    return EsState(0, theta0, s.optimizer.init(jnp.asarray(theta0, jnp.float32)), no_best(theta0), float("nan"))


def es_sigma(s: EsSettings, iteration: int) -> float:
    """Perturbation scale at ``iteration`` (1-based): a cosine from sigma to sigma * sigma_decay_to."""
    frac = (iteration - 1) / max(s.iterations - 1, 1)
    end = s.sigma_decay_to
    return s.sigma * (end + (1.0 - end) * 0.5 * (1.0 + np.cos(np.pi * frac)))


def es_noise(s: EsSettings, iteration: int, ndim: int) -> np.ndarray:
    """(population, d) antithetic directions of ``iteration`` (1-based): eps then -eps."""
    half = np.random.default_rng([s.seed, iteration]).standard_normal((s.population // 2, ndim))
    return np.concatenate([half, -half])


def es_ask(state: EsState, s: EsSettings) -> np.ndarray:
    """(population + 1, d): the centre, then the perturbed points clipped into the bounds."""
    it = state.iteration + 1
    eps = es_noise(s, it, len(state.theta))
    candidates = np.clip(state.theta + es_sigma(s, it) * eps, s.log_low, s.log_high)
    return np.concatenate([state.theta[None], candidates])


def centred_ranks(values: np.ndarray) -> np.ndarray:
    """(P,) the ranks of ``values`` (P,) mapped linearly onto [-0.5, 0.5], smallest first, ties by index."""
    ranks = np.empty(len(values))
    ranks[np.lexsort((np.arange(len(values)), values))] = np.arange(len(values))
    return ranks / max(len(values) - 1, 1) - 0.5


def es_gradient(state: EsState, s: EsSettings, fitness: Fitness) -> np.ndarray:
    """The antithetic estimate of the objective's gradient at the centre from the perturbed rows.

    Args:
      state: the state whose ``es_ask`` rows were evaluated.
      s: the settings.
      fitness: the fitness of those (population + 1) rows; the centre's (row 0) does not enter, a non-finite
        objective counts as ``NONFINITE_VALUE``.

    Returns:
      (d,) float64 g = sum_i u_i eps_i / (population * sigma), u the shaped objectives.
    """
    it = state.iteration + 1
    sigma = es_sigma(s, it)
    eps = es_noise(s, it, len(state.theta))
    values = np.asarray(fitness.objective, np.float64)[1:]
    values = np.where(np.isfinite(values), values, NONFINITE_VALUE)
    utility = centred_ranks(values) if s.fitness_shaping == "centered_ranks" else values - values.mean()
    return (utility[:, None] * eps).sum(0) / (s.population * sigma)


def es_step(state: EsState, s: EsSettings, fitness: Fitness) -> EsState:
    """One ES iteration from the fitness of ``es_ask(state, s)``'s rows.

    Args:
      state: the current state.
      s: the settings.
      fitness: of the (population + 1) asked rows, the centre first.

    Returns:
      The next ``EsState``: the optimizer's step along ``es_gradient``, clipped into the bounds, and the best
      point updated with every asked row. With ``backtrack``, a centre whose status is worse than the best
      point's returns to the best point with fresh optimizer moments and the learning-rate schedule's count
      of ``state``.
    """
    it = state.iteration + 1
    theta = state.theta
    grad = es_gradient(state, s, fitness)
    updates, opt_state = s.optimizer.update(jnp.asarray(grad, jnp.float32), state.opt_state,
                                            jnp.asarray(theta, jnp.float32))
    new_theta = np.clip(theta + np.asarray(updates, np.float64), s.log_low, s.log_high)
    best = updated_best(state.best, es_ask(state, s), fitness, it)
    if s.backtrack and int(fitness.status[0]) > best.status:
        # The centre fell where a gain set evaluated before stood: step back to the best one and forget the
        # optimizer's moments, so momentum does not carry the search over the stability edge again.
        # The schedule's count is the one this step started from (not advanced by it), as the first ES did:
        # tune_tripod_es and robust_tripod_es regenerate their committed histories bit for bit only so.
        new_theta = np.array(best.theta)
        opt_state = keep_schedule_count(s.optimizer.init(jnp.asarray(new_theta, jnp.float32)), state.opt_state)
    return EsState(it, new_theta, opt_state, best, float(np.linalg.norm(grad)))


def keep_schedule_count(fresh, old):
    """``fresh`` optimizer state, but with the learning-rate schedule's step count of ``old`` (the schedule
    goes on; the moments and their bias correction start over)."""
    if isinstance(fresh, optax.ScaleByScheduleState):
        return old
    if isinstance(fresh, tuple):
        items = [keep_schedule_count(f, o) for f, o in zip(fresh, old)]
        return type(fresh)(*items) if hasattr(fresh, "_fields") else type(fresh)(items)
    return fresh


def make_es(s: EsSettings) -> Tuner:
    """The ES ``Tuner`` of settings ``s``: name ``es``; its history line shows row 0 (the centre), its
    diagnostic is ``grad_norm``, its centre ``theta``."""
    return Tuner("es", lambda theta0: es_init(theta0, s), lambda st: es_ask(st, s),
                 lambda st, fitness: es_step(st, s, fitness), lambda thetas, fitness: 0,
                 lambda st: st.grad_norm, lambda st: st.theta)


# ------------------------------------------------------------------------------------------------ CMA-ES

class CmaesSettings(NamedTuple):
    """The settings of the pure-numpy CMA-ES: lambda (``population``, >= 2), the initial step size, the seed
    of the normals and the (d,) bounds of theta (``None``: unbounded)."""

    population: int  # lambda
    sigma: float  # the initial step size (log-gain units)
    seed: int
    log_low: np.ndarray | None  # None: unbounded
    log_high: np.ndarray | None


class CmaesState(NamedTuple):
    """A CMA-ES search: generations done, m (d,), sigma, C (d, d), p_sigma (d,), p_c (d,) and the best point."""

    iteration: int  # generations done
    mean: np.ndarray  # (d,) m
    sigma: float  # step size
    cov: np.ndarray  # (d, d) C
    path_sigma: np.ndarray  # (d,) p_sigma, the conjugate evolution path
    path_c: np.ndarray  # (d,) p_c, the evolution path of C
    best: Best


class CmaesConstants(NamedTuple):
    """The strategy parameters of Hansen (2016) table 1 (``cmaes_constants``)."""

    mu: int
    weights: np.ndarray  # (mu,) positive recombination weights, summing to 1
    mu_eff: float
    c_sigma: float
    d_sigma: float
    c_c: float
    c_1: float
    c_mu: float
    chi_n: float  # E||N(0, I)||


def cmaes_constants(ndim: int, population: int) -> CmaesConstants:
    """Hansen (2016) table 1 defaults for dimension ``ndim`` and ``population`` = lambda (positive weights)."""
    n, lam = float(ndim), population
    mu = lam // 2
    raw = np.log((lam + 1) / 2.0) - np.log(np.arange(1, mu + 1))
    weights = raw / raw.sum()
    mu_eff = 1.0 / float(np.sum(weights ** 2))
    c_sigma = (mu_eff + 2.0) / (n + mu_eff + 5.0)
    d_sigma = 1.0 + 2.0 * max(0.0, np.sqrt((mu_eff - 1.0) / (n + 1.0)) - 1.0) + c_sigma
    c_c = (4.0 + mu_eff / n) / (n + 4.0 + 2.0 * mu_eff / n)
    c_1 = 2.0 / ((n + 1.3) ** 2 + mu_eff)
    c_mu = min(1.0 - c_1, 2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((n + 2.0) ** 2 + mu_eff))
    chi_n = np.sqrt(n) * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n))
    return CmaesConstants(mu, weights, mu_eff, c_sigma, d_sigma, c_c, c_1, c_mu, float(chi_n))


def cmaes_init(theta0: np.ndarray, s: CmaesSettings) -> CmaesState:
    """The CMA-ES state before the first generation: m = ``theta0`` (d,), sigma = ``s.sigma``, C = I, both
    paths 0, no best point."""
    theta0 = np.array(theta0, np.float64)
    d = len(theta0)
    return CmaesState(0, theta0, float(s.sigma), np.eye(d), np.zeros(d), np.zeros(d), no_best(theta0))


def _eigen(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, D): C = B diag(D^2) B^T (D floored at a tiny positive value)."""
    values, basis = np.linalg.eigh(cov)
    return basis, np.sqrt(np.maximum(values, 1e-300))


def cmaes_samples(state: CmaesState, s: CmaesSettings) -> tuple[np.ndarray, np.ndarray]:
    """(y, x), each (lambda, d), of generation ``state.iteration + 1``: y_k = B D z_k ~ N(0, C),
    x_k = m + sigma y_k (not clipped), with z from ``default_rng([seed, generation])``."""
    basis, scale = _eigen(state.cov)
    z = np.random.default_rng([s.seed, state.iteration + 1]).standard_normal((s.population, len(state.mean)))
    y = (z * scale) @ basis.T
    return y, state.mean + state.sigma * y


def cmaes_ask(state: CmaesState, s: CmaesSettings) -> np.ndarray:
    """(lambda, d): the generation's points, clipped into the bounds (what is evaluated)."""
    _, x = cmaes_samples(state, s)
    return x if s.log_low is None else np.clip(x, s.log_low, s.log_high)


def cmaes_values(fitness: Fitness) -> np.ndarray:
    """What CMA-ES minimises: the objective (non-finite: 1e9) + 1e3 x the rank status; where the fitness
    carries its own ``order``, each row's place in it."""
    if fitness.order is not None:
        return order_values(fitness.order)
    objective = np.asarray(fitness.objective, np.float64)
    return np.where(np.isfinite(objective), objective, NONFINITE_VALUE) + STATUS_PENALTY * np.asarray(fitness.status)


def order_values(order) -> np.ndarray:
    """(P,) float: each row's place in ``order`` (indices best first)."""
    values = np.empty(len(order))
    values[np.asarray(order)] = np.arange(len(order), dtype=np.float64)
    return values


def cmaes_step(state: CmaesState, s: CmaesSettings, fitness: Fitness) -> CmaesState:
    """One generation's update from the fitness of ``cmaes_ask(state, s)``'s points.

    The mu best points by ``cmaes_values`` update m (c_m = 1), p_sigma and sigma (eqs. 43-44), p_c and C
    (eqs. 45-47), with the repaired steps of clipped points (``(x_clipped - m) / sigma``, at most
    sqrt(d) + 2 d / (d + 2) long in the Mahalanobis norm).

    Args:
      state: the current state.
      s: the settings.
      fitness: of the lambda asked points, in ask order.

    Returns:
      The next ``CmaesState``, the best point updated with the (clipped) asked points.
    """
    n = len(state.mean)
    k = cmaes_constants(n, s.population)
    y_raw, x_raw = cmaes_samples(state, s)
    x = cmaes_ask(state, s)
    # the repaired steps of the clipped points (the raw ones, bit for bit, where nothing was clipped)
    clipped = np.any(x != x_raw, axis=1)
    y = np.where(clipped[:, None], (x - state.mean) / state.sigma, y_raw)
    basis, scale = _eigen(state.cov)
    inv_sqrt = (basis / scale) @ basis.T  # C^(-1/2)
    longest = np.sqrt(n) + 2.0 * n / (n + 2.0)
    length = np.linalg.norm(y @ inv_sqrt.T, axis=1)
    y = np.where((clipped & (length > longest))[:, None], y * (longest / np.maximum(length, 1e-300))[:, None], y)
    order = np.argsort(cmaes_values(fitness), kind="stable")[:k.mu]
    y_w = k.weights @ y[order]
    mean = state.mean + state.sigma * y_w  # c_m = 1
    it = state.iteration + 1
    path_sigma = (1.0 - k.c_sigma) * state.path_sigma + np.sqrt(k.c_sigma * (2.0 - k.c_sigma) * k.mu_eff) * (
        inv_sqrt @ y_w)
    norm_ps = float(np.linalg.norm(path_sigma))
    h_sigma = float(norm_ps / np.sqrt(1.0 - (1.0 - k.c_sigma) ** (2 * it)) < (1.4 + 2.0 / (n + 1.0)) * k.chi_n)
    path_c = (1.0 - k.c_c) * state.path_c + h_sigma * np.sqrt(k.c_c * (2.0 - k.c_c) * k.mu_eff) * y_w
    rank_mu = (y[order].T * k.weights) @ y[order]
    delta = (1.0 - h_sigma) * k.c_c * (2.0 - k.c_c)
    cov = ((1.0 - k.c_1 - k.c_mu) * state.cov + k.c_1 * (np.outer(path_c, path_c) + delta * state.cov)
           + k.c_mu * rank_mu)
    cov = 0.5 * (cov + cov.T)
    sigma = state.sigma * float(np.exp(k.c_sigma / k.d_sigma * (norm_ps / k.chi_n - 1.0)))
    best = updated_best(state.best, x, fitness, it)
    return CmaesState(it, mean, sigma, cov, path_sigma, path_c, best)


def cmaes_reported(thetas: np.ndarray, fitness: Fitness) -> int:
    """The generation's best row (the history line of a CMA-ES iteration)."""
    return int(np.argmin(cmaes_values(fitness)))


def make_cmaes(s: CmaesSettings) -> Tuner:
    """The pure-numpy CMA-ES ``Tuner`` of settings ``s``: name ``cmaes``; its history line shows the
    generation's best row, its diagnostic is sigma, its centre the mean m."""
    return Tuner("cmaes", lambda theta0: cmaes_init(theta0, s), lambda st: cmaes_ask(st, s),
                 lambda st, fitness: cmaes_step(st, s, fitness), cmaes_reported, lambda st: st.sigma,
                 lambda st: st.mean)


# ----------------------------------------------------------------------- CMA-ES of the cmaes library, IPOP

class IpopSettings(NamedTuple):
    """The settings of the ``cmaes`` library's CMA-ES with IPOP restarts: the first run's lambda, the step
    size of every run (log-gain units), the seed, the (d,) bounds of theta, the tune's iterations, the
    restarts allowed and the learning-rate adaptation flag."""

    population: int  # lambda of the first run; each restart doubles it (IPOP)
    sigma: float  # the initial step size of every run (log-gain units)
    seed: int
    log_low: np.ndarray
    log_high: np.ndarray
    iterations: int  # of the whole tune: the size of the told-values record
    max_restarts: int  # 0: plain CMA-ES
    lr_adapt: bool  # the library's learning-rate adaptation (Nomura et al. 2023), for noisy objectives


class IpopState(NamedTuple):
    """Everything a run of ``cmaes.CMA`` is rebuilt from: the library's object is replayed from its seed,
    its start and the values it was told (``ipop_optimizer``), so the state is arrays a checkpoint stores."""

    iteration: int  # generations done, over every run
    restart: int  # runs before the current one
    run_start: int  # the generation the current run began after
    run_mean: np.ndarray  # (d,) its initial mean
    told: np.ndarray  # (iterations, largest population): the values told at each generation (nan: unused)
    best: Best
    mean: np.ndarray  # (d,) the current run's mean (where the search stands)


def ipop_population(s: IpopSettings, restart: int) -> int:
    """lambda of run ``restart`` (0 for the first): ``s.population * 2**restart``."""
    return s.population * 2 ** restart


def ipop_init(theta0: np.ndarray, s: IpopSettings) -> IpopState:
    """The state before the first generation: the first run from ``theta0`` (d,), nothing told yet
    (``told`` all NaN, (iterations, population * 2**max_restarts)), no best point."""
    theta0 = np.array(theta0, np.float64)
    told = np.full((s.iterations, ipop_population(s, s.max_restarts)), np.nan)
    return IpopState(0, 0, 0, theta0, told, no_best(theta0), theta0.copy())


def ipop_optimizer(state: IpopState, s: IpopSettings):
    """(the library's CMA of the current run after its generations so far, its next asks (lambda, d))."""
    import cmaes

    lam = ipop_population(s, state.restart)
    bounds = np.stack([s.log_low, s.log_high], axis=1)
    run = cmaes.CMA(mean=np.clip(state.run_mean, s.log_low, s.log_high), sigma=s.sigma, bounds=bounds,
                    seed=int(np.random.SeedSequence([s.seed, state.restart]).generate_state(1)[0] % (2**31 - 1)),
                    population_size=lam, lr_adapt=s.lr_adapt)
    for generation in range(state.run_start, state.iteration):
        asks = [run.ask() for _ in range(lam)]
        run.tell(list(zip(asks, state.told[generation, :lam])))
    return run, np.array([run.ask() for _ in range(lam)])


def ipop_ask(state: IpopState, s: IpopSettings) -> np.ndarray:
    """(lambda, d): the current run's next points (``ipop_optimizer``'s asks)."""
    return ipop_optimizer(state, s)[1]


def ipop_step(state: IpopState, s: IpopSettings, fitness: Fitness) -> IpopState:
    """Tell the run the generation's values (``cmaes_values``); a run the library stops (its should_stop:
    flat values, tiny or huge steps, an ill-conditioned C) is followed, while restarts are left, by a run of
    twice the population from the best point so far.

    Args:
      state: the current state.
      s: the settings.
      fitness: of the (lambda,) points of ``ipop_ask(state, s)``, in ask order.

    Returns:
      The next ``IpopState``, its values recorded in ``told`` and the best point updated.
    """
    run, asks = ipop_optimizer(state, s)
    values = cmaes_values(fitness)
    run.tell(list(zip(asks, values)))
    told = state.told.copy()
    told[state.iteration, :len(values)] = values
    it = state.iteration + 1
    best = updated_best(state.best, asks, fitness, it)
    if state.restart < s.max_restarts and run.should_stop():
        return IpopState(it, state.restart + 1, it, np.array(best.theta), told, best, np.array(best.theta))
    return state._replace(iteration=it, told=told, best=best, mean=np.array(run.mean, np.float64))


def ipop_reported(thetas: np.ndarray, fitness: Fitness) -> int:
    """The generation's best row by ``cmaes_values`` (the history line of an iteration)."""
    return int(np.argmin(cmaes_values(fitness)))


def make_ipop(s: IpopSettings) -> Tuner:
    """The ``Tuner`` of the ``cmaes`` library's CMA-ES with IPOP restarts, settings ``s``: name ``cmaes``; its
    history line shows the generation's best row, its diagnostic is the current run's step size, its centre
    the current run's mean. The ``cmaes`` package is imported when the tuner first asks."""
    def centre(state):
        return state.mean

    def diagnostic(state):
        run = ipop_optimizer(state, s)[0]
        return float(run._sigma)  # the library's step size (no public accessor)

    return Tuner("cmaes", lambda theta0: ipop_init(theta0, s), lambda st: ipop_ask(st, s),
                 lambda st, fitness: ipop_step(st, s, fitness), ipop_reported, diagnostic, centre)


# ------------------------------------------------------------------------------------------ gradient descent

class GradientState(NamedTuple):
    """A gradient descent: steps done, theta (d,), the optax state, the best point and the last gradient's
    norm (nan before the first)."""

    iteration: int
    theta: np.ndarray
    opt_state: Any
    best: Best
    grad_norm: float


def gradient_init(theta0: np.ndarray, optimizer: optax.GradientTransformation) -> GradientState:
    """The state before the first step: theta = ``theta0`` (d,), a fresh ``optimizer`` state, no best point."""
    theta0 = np.array(theta0, np.float64)
    return GradientState(0, theta0, optimizer.init(jnp.asarray(theta0, jnp.float32)), no_best(theta0),
                         float("nan"))


def gradient_step(state: GradientState, optimizer, log_low, log_high, value: float, grad) -> GradientState:
    """One optimizer step from the objective ``value`` at ``state.theta`` and its gradient (non-finite
    entries as 0); a non-finite value counts as status ``nonfinite`` for the best point.

    Args:
      state: the current state.
      optimizer: the optax transformation of ``gradient_init``.
      log_low, log_high: (d,) the bounds of theta.
      value: the objective at ``state.theta``.
      grad: (d,) its gradient with respect to theta.

    Returns:
      The next ``GradientState``: theta moved by the optimizer's update and clipped into the bounds, the best
      point updated with ``state.theta``, ``grad_norm`` the norm of the gradient used.
    """
    it = state.iteration + 1
    grad = np.asarray(grad, np.float64)
    grad = np.where(np.isfinite(grad), grad, 0.0)
    updates, opt_state = optimizer.update(jnp.asarray(grad, jnp.float32), state.opt_state,
                                          jnp.asarray(state.theta, jnp.float32))
    status = 0 if np.isfinite(value) else obj.STATUSES.index("nonfinite")
    best = updated_best(state.best, state.theta[None], Fitness(np.array([value]), np.array([status])), it)
    theta = np.clip(state.theta + np.asarray(updates, np.float64), log_low, log_high)
    return GradientState(it, theta, opt_state, best, float(np.linalg.norm(grad)))


class GradientSettings(NamedTuple):
    """The settings of a gradient descent.

    Attributes:
      optimizer: the optax transformation fed the gradient.
      log_low: (d,) the lower bounds of theta.
      log_high: (d,) the upper bounds of theta.
    """

    optimizer: Any
    log_low: np.ndarray
    log_high: np.ndarray


def make_gradient(s: GradientSettings) -> Tuner:
    """The gradient-descent ``Tuner`` of settings ``s`` (``tune.method: autodiff``).

    Args:
      s: the settings.

    Returns:
      A ``Tuner`` named ``autodiff``: it asks for its theta (one row), steps with the row's value and
      ``Fitness.gradient`` (``gradient_step``), shows that row in the history, its diagnostic is the gradient's
      norm and its centre its theta.
    """
    return Tuner("autodiff", lambda theta0: gradient_init(theta0, s.optimizer), lambda st: st.theta[None],
                 lambda st, fitness: gradient_step(st, s.optimizer, s.log_low, s.log_high, float(fitness.objective[0]),
                                                   fitness.gradient[0]),
                 lambda thetas, fitness: 0, lambda st: st.grad_norm, lambda st: st.theta, gradient=True)


# ---------------------------------------------------------------------------------------------- checkpoints

def leaves(state) -> list[np.ndarray]:
    """The state's leaves as numpy arrays (what a checkpoint stores)."""
    return [np.asarray(leaf) for leaf in jax.tree.leaves(jax.device_get(state))]


def from_leaves(fresh, stored: list[np.ndarray]):
    """The state of ``fresh``'s structure (a fresh ``init``) with the ``stored`` leaves, each back in the type
    of ``fresh``'s leaf (Python bool, int or float, numpy array, JAX array).

    Args:
      fresh: a state of the config's tuner (its structure, leaf types, shapes and dtypes).
      stored: the leaves of a checkpoint (``leaves``), in order.

    Returns:
      The restored state.

    Raises:
      ValueError: the count, a shape or a dtype of ``stored`` does not fit ``fresh`` (a plain ``ValueError``;
        ``tune_checkpoint`` turns it into its ``ResumeError``).
    """
    expected = jax.tree.leaves(fresh)
    if len(expected) != len(stored) or any(np.shape(a) != np.shape(b) or np.asarray(a).dtype != b.dtype
                                           for a, b in zip(expected, stored)):
        raise ValueError("the checkpoint's tuner state does not fit this config's tuner")

    def typed(like, value):
        if isinstance(like, bool):
            return bool(value)
        if isinstance(like, int):
            return int(value)
        if isinstance(like, float):
            return float(value)
        if isinstance(like, jax.Array):
            return jnp.asarray(value)
        return np.array(value)

    return jax.tree.unflatten(jax.tree.structure(fresh), [typed(a, b) for a, b in zip(expected, stored)])
